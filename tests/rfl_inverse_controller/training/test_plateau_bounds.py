"""plateau_bounds: every plateau of a scenario, each distinct one solved once (the LP itself is
tested in test_preview.py).
"""

from __future__ import annotations

import pytest

from rfl_inverse_controller.training import settling_bound
from rfl_inverse_controller.training.settling_bound import _step_levels, plateau_bounds
from rfl_plant_sim.plant.model import load_model_file, paper_model_path

MODEL = load_model_file(paper_model_path())


def test_each_distinct_plateau_is_solved_once(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    def fake(model, levels, i, preview):  # type: ignore[no-untyped-def]
        calls.append((levels[i - 1] if i else None, levels[i], levels[i + 1]))
        return 1.0 + 0.01 * len(calls)

    monkeypatch.setattr(settling_bound, "step_bound", fake)
    levels = _step_levels("constant_periodic_step", MODEL.dt)
    rows = plateau_bounds(MODEL, "constant_periodic_step", 200)
    assert [r["index"] for r in rows] == list(range(len(levels) - 1))
    assert [r["step"] for r in rows] == [[levels[i], levels[i + 1]] for i in range(len(rows))]
    assert len(calls) == len(set(calls)) < len(rows)  # the repeated plateaus are reused
    by_key = {}
    for i, r in enumerate(rows):
        key = (levels[i - 1] if i else None, levels[i], levels[i + 1])
        assert by_key.setdefault(key, r["lower_bound_s"]) == r["lower_bound_s"]


def test_min_step_keeps_only_the_large_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(settling_bound, "step_bound", lambda *a: 2.0)
    rows = plateau_bounds(MODEL, "variable_periodic_step", 200, min_step_deg=30.0)
    assert rows and all(abs(r["step"][1] - r["step"][0]) >= 30.0 for r in rows)
    levels = _step_levels("variable_periodic_step", MODEL.dt)
    assert len(rows) == sum(abs(b - a) >= 30.0 for a, b in zip(levels[:-1], levels[1:]))
