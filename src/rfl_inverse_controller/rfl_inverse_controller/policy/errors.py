"""The error of the policy modules: a controller that cannot be found or does not check out."""

from __future__ import annotations

from rfl_plant_sim.common.errors import RflError

__all__ = ["PolicyError"]


class PolicyError(RflError):
    """A controller cannot be found or its ONNX file and sidecar do not agree."""
