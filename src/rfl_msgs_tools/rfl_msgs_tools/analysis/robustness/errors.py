"""The error of the robustness sweeps (docs/conventions.md, Exit codes and errors)."""

from __future__ import annotations

from rfl_plant_sim.common.errors import RflError

__all__ = ["RobustnessError"]


class RobustnessError(RflError):
    """Bad sweep definition or a model without a flexible mode."""
