"""Robust closed-loop training: the rows, the recipe's robust section, a short run."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rfl_inverse_controller.training.robust import build_rows
from rfl_inverse_controller.training.rollout import step_episodes
from rfl_inverse_controller.training.specialized import train_specialized
from rfl_inverse_controller.training.specialized_recipe import (
    SpecializedError,
    SpecializedRecipe,
)
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.profile import load_profile

MODEL = load_model_file(paper_model_path())
ROBUST = {"profile": "uncertain", "seed": 4, "plants_per_episode": 2,
          "corner_pairs_deg": [[0, 20]], "weight": 1.0,
          "loss": {"settle_after_s": 1.4},
          "margins": {"levels_deg": [0.0], "modulus_min": 0.5,
                      "crossover_modulus_min": 0.77, "weight": 10.0}}


def test_rows_hold_the_nominal_episodes_then_drawn_plants_then_the_corners() -> None:
    ep = step_episodes([(0.0, 10.0), (10.0, -10.0)], 0.1, 1.2, 20, MODEL.dt)
    rows = build_rows(MODEL, ROBUST, ep, 20)
    corners = load_profile("uncertain").corners()
    assert rows.plants.size == 2 + 2 * 2 + len(corners)
    assert rows.perturbed.r0.tolist() == [0.0, 10.0, 0.0, 10.0] + [0.0] * len(corners)
    # the nominal rows are the nominal plant with no sensor effect; the corners the corners
    assert np.array_equal(rows.plants.models[0].A, MODEL.A)
    assert np.all(rows.plants.quantization_deg == 0.0)  # rounding trained as noise
    assert rows.plants.noise_deg is not None and np.all(rows.plants.noise_deg[:2] == 0.0)
    assert rows.plants.input_delay_samples[-len(corners):].tolist() == \
        [c.actuator.input_delay_samples for c in corners]
    # drawn once from the seed: the same rows again
    again = build_rows(MODEL, ROBUST, ep, 20)
    assert np.array_equal(again.plants.noise_deg, rows.plants.noise_deg)
    assert all(np.array_equal(a.A, b.A) for a, b in zip(again.plants.models, rows.plants.models))
    # each row starts at rest on its own plant
    for i, m in enumerate(rows.plants.models):
        assert np.allclose(m.A @ rows.x0[i] + m.B[:, 0] * rows.u0[i], 0.0, atol=1e-9)


@pytest.mark.parametrize("robust, message", [
    ({**ROBUST, "typo": 1}, "robust: unknown field 'typo'"),
    ({k: v for k, v in ROBUST.items() if k != "margins"}, "robust: missing field 'margins'"),
    ({**ROBUST, "margins": {**ROBUST["margins"], "modulus_min": 3.0}},
     "robust.margins.modulus_min must be in"),
])
def test_bad_robust_sections_are_named(robust: dict, message: str) -> None:
    with pytest.raises(SpecializedError, match=message):
        SpecializedRecipe(robust=robust)


def test_short_robust_run_logs_its_parts_and_exports(tmp_path: Path) -> None:
    recipe = dataclasses.replace(
        SpecializedRecipe(), name="Rtiny",
        robust={**ROBUST, "warm_start_from": "S200"},
        loss={**SpecializedRecipe().loss, "settle_after_s": 1.2},
        episodes={"pre_s": 0.2, "post_s": 1.6, "step_sizes_deg": [20], "start_levels_deg": [0],
                  "level_limit_deg": 22.0, "extra_pairs_deg": []},
        lbfgs={"max_iter": 3, "history": 10, "stages": [{"rounds": 2}]})
    path = train_specialized(MODEL, tmp_path, recipe, evaluate=False)
    side = json.loads(path.read_text())
    assert side["training"]["recipe"]["robust"]["profile"] == "uncertain"
    log = [json.loads(line) for line in (tmp_path / "Rtiny.log.jsonl").read_text().splitlines()]
    assert len(log) == 2
    for entry in log:
        assert entry["robust_loss"] > 0.0 and entry["margin_penalty"] >= 0.0
        assert 0.0 < entry["min_modulus"] < 2.0
    assert log[-1]["loss"] <= log[0]["loss"]


def test_margin_projection_moves_the_start_inside_the_bound(tmp_path: Path) -> None:
    """S200 starts at min |1 + L| = 0.09; the projection brings it near the 0.5 bound."""
    recipe = dataclasses.replace(
        SpecializedRecipe(), name="Rproj",
        robust={**ROBUST, "warm_start_from": "S200",
                "margin_projection": {"rounds": 2, "weight": 100.0, "samples": 5000},
                "margins": {**ROBUST["margins"], "levels_deg": [0.0, 20.0]}},
        warm_start={**SpecializedRecipe().warm_start, "episodes": 6},
        loss={**SpecializedRecipe().loss, "settle_after_s": 1.2},
        episodes={"pre_s": 0.2, "post_s": 1.6, "step_sizes_deg": [20], "start_levels_deg": [0],
                  "level_limit_deg": 22.0, "extra_pairs_deg": []},
        lbfgs={"max_iter": 1, "history": 5, "stages": [{"rounds": 1}]})
    lines: list[str] = []
    train_specialized(MODEL, tmp_path, recipe, evaluate=False, progress=lines.append)
    projected = [line for line in lines if line.startswith("margin projection")]
    assert len(projected) == 2
    assert float(projected[-1].rsplit(" ", 1)[1]) > 0.3


def test_margin_projection_needs_a_start() -> None:
    with pytest.raises(SpecializedError, match="margin_projection needs robust.warm_start_from"):
        SpecializedRecipe(robust={**ROBUST, "margin_projection": {"rounds": 1, "weight": 1.0,
                                                                   "samples": 10}})


# --- the shipped robust controller ------------------------------------------------------------


def test_shipped_r200_is_what_the_shipped_recipe_trains() -> None:
    from rfl_inverse_controller.policy.exported import models_dir
    from rfl_inverse_controller.training.specialized_recipe import load_specialized_recipe
    from rfl_plant_sim.common.files import package_data_dir

    recipe = load_specialized_recipe(package_data_dir("rfl_inverse_controller", "config")
                                     / "robust.yaml")
    side = json.loads((models_dir() / "R200.json").read_text())
    assert recipe.name == "R200" and side["kind"] == "mlp_specialized"
    assert side["training"]["recipe"] == json.loads(json.dumps(recipe.to_dict()))
    assert side["training"]["preview_samples"] == 200


def test_shipped_r200_holds_on_every_corner_with_its_margins() -> None:
    """What chose R200's round, recomputed from the shipped ONNX: every corner run of U meets
    the criteria, and the nominal loop keeps 6 dB / 45 deg at every level of the recipe.
    """
    from rfl_inverse_controller.policy.exported import load_policy
    from rfl_inverse_controller.training.robust import margin_check, robust_score

    policy = load_policy("R200")
    over = robust_score(policy, policy.regressor, MODEL, load_profile("uncertain").corners())
    assert over["criteria_met"] == over["runs"] == 48
    assert over["plateaus_in_goal"] >= 296  # P50's count on the same corners
    margins = margin_check(policy, policy.regressor, MODEL, [-20, -10, 0, 10, 20])
    assert margins["meets"] and margins["gain_margin_db"] > 20.0
