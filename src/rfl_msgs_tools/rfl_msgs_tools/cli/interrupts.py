"""SIGINT and SIGTERM as a :class:`KeyboardInterrupt` that cannot be lost.

Python runs a signal handler in the main thread between two bytecodes of whatever runs there.
When that is a garbage-collector callback (Dask registers one), a ``__del__`` method or a weak
reference's finaliser, the interpreter prints "Exception ignored in ..." for the handler's
exception and carries on: the interrupt is lost and the command runs on (seen: SIGINT of
``rfl robustness --monte-carlo --workers 2`` ignored while the main thread waited for its
tasks). :func:`interrupt_handler` looks at where it landed first; in such a place it raises
nothing and sends the signal again a moment later, until it lands where the exception reaches
the command.
"""

from __future__ import annotations

import gc
import os
import threading
import weakref
from types import CodeType, FrameType

__all__ = ["REDELIVER_S", "interrupt_handler", "swallows_exceptions"]

#: Delay before a signal that landed where its exception would be lost is sent again, s.
REDELIVER_S = 0.05


def _codes_of_gc_callbacks() -> set[CodeType]:
    codes = set()
    for callback in gc.callbacks:
        func = getattr(callback, "__func__", callback)
        code = getattr(func, "__code__", None)
        if code is not None:
            codes.add(code)
    return codes


def swallows_exceptions(frame: FrameType | None) -> bool:
    """Whether an exception raised in ``frame`` would be printed and dropped by the interpreter:
    ``frame`` or a caller of it is a garbage-collector callback, a ``__del__`` method or a weak
    reference's finaliser.
    """
    gc_codes = _codes_of_gc_callbacks()
    finaliser = weakref.finalize.__call__.__code__
    while frame is not None:
        code = frame.f_code
        if code in gc_codes or code is finaliser or code.co_name == "__del__":
            return True
        frame = frame.f_back
    return False


def interrupt_handler(signum: int, frame: FrameType | None) -> None:
    """Signal handler: raise :class:`KeyboardInterrupt`, or, where it would be lost, send
    ``signum`` again after :data:`REDELIVER_S`.
    """
    if swallows_exceptions(frame):
        timer = threading.Timer(REDELIVER_S, os.kill, (os.getpid(), signum))
        timer.daemon = True
        timer.start()
        return
    raise KeyboardInterrupt
