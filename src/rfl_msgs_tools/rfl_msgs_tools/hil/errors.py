"""The errors of an ``rfl hil`` run: bad input or a graph that did not connect
(:class:`HilError`, exit 2), and a run that failed once it ran (:class:`HilFault`, exit 1).
"""

from __future__ import annotations

from rfl_plant_sim.common.errors import RflError, RunFaultError

__all__ = ["HilError", "HilFault"]


class HilError(RflError):
    """The run's input is not valid, or its graph did not connect or stalled (one line)."""


class HilFault(HilError, RunFaultError):
    """A run that started and failed: the plant's watchdog or one-publisher fault, or a
    lock-step stall (``rfl hil`` exits 1, docs/conventions.md, Exit codes and errors).
    """
