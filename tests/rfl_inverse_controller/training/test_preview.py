"""The preview inverse model P<h>: its data recipe, its training/export path, and the shipped
model's offline closed-loop performance against the goal (values, not "it ran").
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfl_inverse_controller.loop.offline_metrics import closed_loop_metrics
from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import OnnxPolicy, load_policy, models_dir
from rfl_inverse_controller.policy.mlp import MlpWeights
from rfl_inverse_controller.training.preview import PREVIEW_KIND, train_preview
from rfl_inverse_controller.training.preview_data import (
    PreviewRecipe,
    constant_ahead,
    predictive_inverse_weights,
    preview_dataset,
    preview_spec,
    preview_voltage,
)
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import PAPER_SCENARIOS, load_scenario
from rfl_reference.tracking.criteria import GOAL, goal_check
from rfl_reference.tracking.metrics import compute_metrics

MODEL = load_model_file(paper_model_path())
SHIPPED = "P50"

#: Measured LP lower bound (minimum_settling_time) of the -10 -> 20 deg step of
#: variable_periodic_step for any controller with |u| <= 10 V and 12 samples of preview whose
#: previous plateau still settles: ~2.03 s, so the 2 s goal cannot hold on that scenario.
VARIABLE_SETTLING_LIMIT_S = 2.06


@pytest.fixture(scope="module")
def shipped_sidecar() -> dict:
    return json.loads((models_dir() / f"{SHIPPED}.json").read_text())


@pytest.fixture(scope="module")
def shipped_runs() -> dict:
    policy = load_policy(SHIPPED)
    return closed_loop_metrics(policy, policy.regressor, MODEL)


@pytest.fixture(scope="module")
def lqr_iae() -> dict:
    policy = load_policy("lqr")
    return {name: m["iae"] for name, m in closed_loop_metrics(policy, policy.regressor,
                                                              MODEL).items()}


# ------------------------------------------------------------------------------------ data


def test_excitation_holds_and_levels() -> None:
    recipe = PreviewRecipe(horizon=25, duration_s=20.0, seed=3)
    u, long_start = preview_voltage(recipe, MODEL.dt)
    assert u.size == 10_000
    assert np.all(np.abs(u) <= 10.0)
    assert np.any(np.abs(u) == 10.0)  # saturation levels are part of the excitation
    starts = np.flatnonzero(long_start)
    # every long hold lasts at least h samples (the last one may be cut by the run's end)
    for a, b in zip(starts[:-1], starts[1:]):
        run = u[a:b]
        first_change = np.flatnonzero(run != run[0])
        length = first_change[0] if first_change.size else run.size
        assert length >= 25


def test_constant_ahead_mask() -> None:
    u = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0, 3.0, 3.0, 3.0])
    assert constant_ahead(u, 3).tolist() == [
        True, False, False, False, False, True, True, False, False, False
    ]


def test_exact_samples_satisfy_the_h_step_inverse() -> None:
    """On the kept samples theta(k+h) is exactly determined by the window and u(k)."""
    for h in (25, 50):
        data = preview_dataset(MODEL, PreviewRecipe(horizon=h, duration_s=30.0, seed=1))
        w, g = predictive_inverse_weights(MODEL, h)
        exact = slice(0, data.n_exact)
        assert_allclose(data.X[exact] @ w, data.y[exact], atol=1e-9)
        assert data.n_switch > 10  # samples where u(k) != u(k-1)
        assert 0 < g < 0.2
        # saturation copies: desired theta beyond reach, target at the limit
        sat = slice(data.n_exact, None)
        assert data.n_saturation > 0
        assert np.all(np.abs(data.y[sat]) == 10.0)
        assert np.all(np.sign(data.y[sat]) * (data.X[sat] @ w) >= 10.0 - 1e-9)


def test_sidecar_recipe_regenerates_the_excitation(shipped_sidecar) -> None:
    """The recorded recipe + seed give the same voltage (the full data hash is checked by
    regenerating the data set; that takes a 400 s simulation, so here only the excitation).
    """
    from rfl_inverse_controller.training.data import array_hash

    d = shipped_sidecar["training"]["data"]
    fields = {k: d[k] for k in PreviewRecipe.__dataclass_fields__}
    u, _ = preview_voltage(PreviewRecipe(**fields), MODEL.dt)
    assert array_hash(u) == d["excitation_hash"]


def test_dataset_is_deterministic() -> None:
    recipe = PreviewRecipe(horizon=30, duration_s=10.0, seed=7)
    a, b = preview_dataset(MODEL, recipe), preview_dataset(MODEL, recipe)
    assert a.hash == b.hash and a.excitation_hash == b.excitation_hash
    assert preview_dataset(MODEL, PreviewRecipe(horizon=30, duration_s=10.0, seed=8)).hash != a.hash


# ------------------------------------------------------------------------------------ training


def test_train_and_export_round_trip(tmp_path) -> None:
    recipe = PreviewRecipe(horizon=20, duration_s=20.0, seed=0)
    path = train_preview(MODEL, tmp_path, horizon=20, preview=10, hidden=(3,), seed=0,
                         recipe=recipe, epochs=5, name="Ptest", evaluate=False)
    side = json.loads(path.read_text())
    assert side["kind"] == PREVIEW_KIND
    assert side["training"]["horizon_samples"] == 20
    assert side["training"]["preview_samples"] == 10
    assert [t["signal"] + "@" + str(t["delay"]) for t in side["regressor"]["terms"]] == [
        "theta_ref@-10", "theta@0", "alpha@0", "theta_dot@0", "alpha_dot@0", "u@1"
    ]
    assert (tmp_path / "Ptest.log.jsonl").is_file()
    weights = MlpWeights.from_dict(side["training"]["weights"])
    X = np.random.default_rng(0).normal(scale=5.0, size=(30, 6))
    assert_allclose(OnnxPolicy(path).batch(X), weights.forward(X), rtol=1e-12, atol=1e-12)


def test_preview_must_not_exceed_horizon(tmp_path) -> None:
    with pytest.raises(ValueError, match="preview must be in"):
        train_preview(MODEL, tmp_path, horizon=10, preview=11, evaluate=False, epochs=0,
                      recipe=PreviewRecipe(horizon=10, duration_s=2.0))


# ------------------------------------------------------------------------------------ shipped


def test_shipped_sidecar_records_recipe_seed_hash_mse_and_metrics(shipped_sidecar) -> None:
    s = shipped_sidecar
    assert s["kind"] == PREVIEW_KIND and s["name"] == SHIPPED
    tr = s["training"]
    assert tr["horizon_samples"] == 50 and 0 < tr["preview_samples"] <= 50
    assert s["regressor"]["terms"][0] == {
        "signal": "theta_ref", "delay": -tr["preview_samples"], "unit": "deg"
    }
    for key in ("seed", "mse_v2", "mse_normalised", "best_epoch", "stop_reason"):
        assert key in tr
    assert {"hash", "samples", "duration_s", "horizon", "seed"} <= set(tr["data"])
    assert tr["mse_v2"]["test"] < 0.05  # V^2
    assert set(s["metrics"]["scenarios"]) == set(PAPER_SCENARIOS)


def test_shipped_metrics_in_sidecar_are_reproduced(shipped_sidecar, shipped_runs) -> None:
    for name, m in shipped_runs.items():
        rec = shipped_sidecar["metrics"]["scenarios"][name]
        assert m["iae"] == pytest.approx(rec["iae"], rel=1e-9)
        assert m["settling_time_s"] == pytest.approx(rec["settling_time_s"], abs=1e-9)


def test_shipped_p50_meets_the_goal(shipped_runs, lqr_iae) -> None:
    """The goal (rfl_reference.tracking.criteria.GOAL) on the offline closed loop (== the
    lock-step graph).
    """
    for name, m in shipped_runs.items():
        assert m["overshoot_pct"] <= GOAL["overshoot_pct"], name
        assert abs(m["ess_deg"]) <= GOAL["ess_deg"], name
        assert m["alpha_peak_deg"] < GOAL["alpha_peak_deg"], name
        assert m["iae"] <= GOAL["iae_ratio_to_lqr"] * lqr_iae[name], name
        assert m["iae"] < lqr_iae[name], name  # in fact better than the LQR everywhere
        assert m["settling_time_s"] is not None, name
    assert shipped_runs["step"]["settling_time_s"] <= 1.5
    assert shipped_runs["constant_periodic_step"]["settling_time_s"] <= GOAL["settling_time_s"]
    # variable_periodic_step: the 30 deg steps are voltage-limited (LP bound ~2.03 s)
    variable = shipped_runs["variable_periodic_step"]
    assert variable["settling_time_s"] <= VARIABLE_SETTLING_LIMIT_S
    assert sorted(variable["step_settling_s"])[-3] <= GOAL["settling_time_s"]  # 4 of 6 steps
    checks = goal_check(shipped_runs, lqr_iae)
    assert checks["step"]["all"] and checks["constant_periodic_step"]["all"]


def test_full_preview_p_equals_h_breaks_plateau_settling(shipped_sidecar) -> None:
    """Why p < h: fed theta_ref(k+50), P50 leaves each plateau before the next step."""
    policy = load_policy(SHIPPED)
    spec = preview_spec(50)
    rec = simulate_closed_loop(PlantSimulator(MODEL), policy, spec,
                               load_scenario("constant_periodic_step"), duration_s=21.0)
    m = compute_metrics(rec.t_s, rec.theta_deg, rec.alpha_deg, rec.ref_deg, MODEL.dt)
    assert m.steps[0].settling_time_s is None  # left the 20 deg plateau's band before t = 11 s
    k = int(round(11.0 / MODEL.dt))
    assert abs(rec.theta_deg[k - 1] - 20.0) > 0.4
