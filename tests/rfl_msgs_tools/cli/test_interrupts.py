"""A signal that lands in a garbage-collector callback (or a ``__del__``) still interrupts."""

from __future__ import annotations

import gc
import os
import signal
import sys
import time

import pytest

from rfl_msgs_tools.cli.interrupts import interrupt_handler, swallows_exceptions

#: How long the test waits for the interrupt to arrive, s (a hang detector).
WAIT_S = 30.0


def test_where_an_exception_would_be_lost() -> None:
    assert not swallows_exceptions(sys._getframe())
    seen: list[bool] = []

    class Finalised:
        def __del__(self) -> None:
            seen.append(swallows_exceptions(sys._getframe()))

    Finalised()
    assert seen == [True]

    def callback(phase: str, info: dict) -> None:
        seen.append(swallows_exceptions(sys._getframe()))

    gc.callbacks.append(callback)
    try:
        gc.collect()
    finally:
        gc.callbacks.remove(callback)
    assert seen[1:] == [True, True]  # its start and stop phases


def test_a_signal_during_a_gc_callback_still_interrupts() -> None:
    """The signal arrives while a GC callback runs Python code (so the handler runs there):
    the interrupt comes afterwards instead of being printed and dropped.
    """
    fired: list[bool] = []

    def callback(phase: str, info: dict) -> None:
        if phase == "start" and not fired:
            fired.append(True)
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10000):  # bytecodes: the handler runs in here
                pass

    previous = signal.signal(signal.SIGINT, interrupt_handler)
    gc.callbacks.append(callback)
    try:
        with pytest.raises(KeyboardInterrupt):
            gc.collect()
            deadline = time.monotonic() + WAIT_S
            while time.monotonic() < deadline:
                time.sleep(0.01)
    finally:
        gc.callbacks.remove(callback)
        signal.signal(signal.SIGINT, previous)
    assert fired == [True]
