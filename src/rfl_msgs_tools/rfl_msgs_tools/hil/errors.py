"""The error of an ``rfl hil`` run: bad input, a graph that did not connect, or a stall."""

from __future__ import annotations

from rfl_plant_sim.common.errors import RflError

__all__ = ["HilError"]


class HilError(RflError):
    """The run's input is not valid, or its graph did not connect or stalled (one line)."""
