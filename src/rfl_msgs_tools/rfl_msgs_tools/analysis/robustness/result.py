"""The result of a robustness campaign: every point, and its ``robustness.json`` form.

Tables, Markdown, HTML and figures of a result are in :mod:`rfl_msgs_tools.present`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rfl_msgs_tools.analysis.robustness.errors import RobustnessError
from rfl_plant_sim.common.files import content_of, read_json_file
from rfl_plant_sim.common.numeric import json_ready

__all__ = ["FORMAT", "FORMAT_VERSION", "RobustnessResult", "find_robustness_json"]

#: The ``format`` field of ``robustness.json`` ...
FORMAT = "rfl-hil-robustness"
#: ... and its ``version``.
FORMAT_VERSION = 1


@dataclass
class RobustnessResult:
    """All points of a robustness campaign; :meth:`to_dict` is the ``robustness.json``."""

    controllers: dict[str, str]
    scenario: str
    duration_s: float
    model: str
    noise_seed: int
    sweeps: list[dict[str, Any]]
    points: list[dict[str, Any]]
    definitions: dict[str, str]
    nominal_model: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (``json.dumps(..., allow_nan=False)`` works)."""
        return json_ready({
            "format": FORMAT, "version": FORMAT_VERSION,
            "controllers": self.controllers, "scenario": self.scenario,
            "duration_s": self.duration_s, "model": self.model,
            "nominal_model": self.nominal_model, "noise_seed": self.noise_seed,
            "sweeps": self.sweeps, "definitions": self.definitions, "points": self.points,
        })

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobustnessResult:
        """Inverse of :meth:`to_dict`."""
        if data.get("format") != FORMAT:
            raise RobustnessError("not a robustness.json (field 'format')")
        return cls(dict(data["controllers"]), str(data["scenario"]), float(data["duration_s"]),
                   str(data["model"]), int(data.get("noise_seed", 0)), list(data["sweeps"]),
                   list(data["points"]), dict(data.get("definitions", {})),
                   dict(data.get("nominal_model", {})))

    @classmethod
    def load(cls, path: str | Path) -> RobustnessResult:
        """Read ``robustness.json`` (a file or the folder holding it)."""
        path = Path(path)
        if path.is_dir():
            path = path / "robustness.json"
        data = read_json_file(path, "robustness result", RobustnessError)
        with content_of(path, RobustnessError):
            return cls.from_dict(data)

    def select(self, controller: str, sweep: str) -> list[dict[str, Any]]:
        """The points of one controller in one sweep, in sweep order."""
        return [p for p in self.points if p["controller"] == controller and p["sweep"] == sweep]

    def sweep(self, name: str) -> dict[str, Any]:
        """The definition of the sweep ``name`` (name, field, values, title, unit, nominal)."""
        return next(s for s in self.sweeps if s["name"] == name)


def find_robustness_json(folder: str | Path) -> Path | None:
    """``folder/robustness.json`` or ``folder/robustness/robustness.json``, if present."""
    folder = Path(folder)
    for cand in (folder / "robustness.json", folder / "robustness" / "robustness.json"):
        if cand.is_file():
            return cand
    return None
