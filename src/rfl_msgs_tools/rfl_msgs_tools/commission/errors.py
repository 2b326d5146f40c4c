"""The error of commissioning: bags that cannot support it, or a bad recipe."""

from __future__ import annotations

from rfl_plant_sim.common.errors import RflError

__all__ = ["CommissionError"]


class CommissionError(RflError):
    """The bags cannot support commissioning, or the recipe is invalid (one line, exit 2)."""
