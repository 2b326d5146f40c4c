"""The error of the identification (docs/conventions.md, Exit codes and errors)."""

from __future__ import annotations

from rfl_plant_sim.common.errors import RflError

__all__ = ["IdentificationError"]


class IdentificationError(RflError):
    """The data cannot support the requested identification (too short, malformed, singular)."""
