"""Specialized (closed-loop) training: the torch closed loop against the plant simulator, the
recipe file, a short training run, and the shipped S200 against the goal (values).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfl_inverse_controller.loop.offline_metrics import closed_loop_metrics
from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import OnnxPolicy, load_policy, models_dir
from rfl_inverse_controller.training.initialisation import init_weights
from rfl_inverse_controller.training.rollout import (
    Episodes,
    TorchMlp,
    closed_loop_loss,
    grid_pairs,
    initial_state,
    rollout,
    specialized_spec,
    step_episodes,
)
from rfl_inverse_controller.training.specialized import (
    CLOSED_LOOP_KIND,
    _as_policy,
    train_specialized,
)
from rfl_inverse_controller.training.specialized_recipe import (
    SpecializedError,
    SpecializedRecipe,
    load_specialized_recipe,
)
from rfl_inverse_controller.training.warm_start import teacher_dataset
from rfl_plant_sim.common.files import package_data_dir
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import load_scenario, seconds_to_ns
from rfl_reference.tracking.criteria import GOAL, goal_check

MODEL = load_model_file(paper_model_path())
SHIPPED = "S200"
OFFSETS = (0, 12, 50, 100)


def _random_weights(seed: int = 1):  # type: ignore[no-untyped-def]
    spec = specialized_spec(OFFSETS)
    lo = np.array([-20.0] * len(OFFSETS) + [-20.0, -5.0, -200.0, -800.0, -10.0])
    w = init_weights(len(spec), (8,), np.random.default_rng(seed), input_min=lo, input_max=-lo,
                     output_min=-10.0, output_max=10.0)
    return spec, w


def test_torch_closed_loop_is_the_plant_simulator(tmp_path: Path) -> None:
    """The differentiable rollout and simulate_closed_loop (== lock-step graph) agree."""
    spec, w = _random_weights()
    policy = _as_policy(w, spec, tmp_path, "T")
    scenario = load_scenario("step")
    rec = simulate_closed_loop(PlantSimulator(MODEL, saturation_v=10.0), policy, spec, scenario,
                               duration_s=2.0)
    assert np.max(np.abs(rec.command_v)) > 1.0  # the loop is exercised, not at rest
    n = rec.t_s.size
    dt_ns = seconds_to_ns(MODEL.dt)
    R = np.array([[scenario.value_at_ns(k * dt_ns) for k in range(n + max(OFFSETS))]])
    theta, alpha, u = rollout(MODEL, TorchMlp(w), OFFSETS, R, n, np.zeros((1, 4)), np.zeros(1))
    assert_allclose(theta.detach().numpy()[0], rec.theta_deg, atol=1e-9)
    assert_allclose(alpha.detach().numpy()[0], rec.alpha_deg, atol=1e-9)
    assert_allclose(u.detach().numpy()[0], rec.command_v, atol=1e-9)


def test_teacher_dataset_is_the_teachers_simulated_closed_loop() -> None:
    """The warm start's data: the student's regressors and the teacher's clamped voltages along
    the teacher's own loop, which is what simulate_closed_loop (== lock-step graph) runs.
    """
    teacher = load_policy("P50")
    scenario = load_scenario("step")
    rec = simulate_closed_loop(PlantSimulator(MODEL, saturation_v=10.0), teacher,
                               teacher.regressor, scenario, duration_s=2.0)
    n = rec.t_s.size
    dt_ns = seconds_to_ns(MODEL.dt)
    R = np.array([[scenario.value_at_ns(k * dt_ns) for k in range(n + max(OFFSETS))]])
    X, Y = teacher_dataset(MODEL, "P50", OFFSETS, Episodes(np.zeros(1), R[:, -1], R, 0, n))
    assert X.shape == (n, len(specialized_spec(OFFSETS))) and Y.shape == (n,)
    assert np.max(np.abs(Y)) == 10.0  # the step saturates the teacher: the clamp is exercised
    assert_allclose(Y, np.clip(rec.command_v, -10.0, 10.0), atol=1e-9)
    measured = np.column_stack([rec.theta_deg, rec.alpha_deg, rec.theta_rate_deg_s,
                                rec.alpha_rate_deg_s, rec.u_prev_v])
    assert_allclose(X[:, len(OFFSETS):], measured, atol=1e-9)
    assert_allclose(X[:, 0], rec.ref_deg, atol=0)
    assert_allclose(X[:-100, 3], rec.ref_deg[100:], atol=0)  # offset 100: 100 samples ahead


def test_teacher_with_past_measurements_is_refused() -> None:
    with pytest.raises(SpecializedError, match="teacher C5: its regressor"):
        teacher_dataset(MODEL, "C5", OFFSETS, step_episodes([(0.0, 20.0)], 0.1, 0.1, 100,
                                                            MODEL.dt))


def test_initial_state_is_at_rest_on_the_level() -> None:
    x, u = initial_state(MODEL, np.array([-10.0, 20.0]))
    assert_allclose(x @ MODEL.C[0], [-10.0, 20.0], rtol=1e-12)
    assert_allclose(MODEL.A @ x.T + MODEL.B @ u[None, :], 0.0, atol=1e-12)


def test_loss_penalises_what_the_goal_measures() -> None:
    """A trajectory inside every band costs only its IAE; leaving a band adds its penalty."""
    import torch

    recipe = SpecializedRecipe()
    ep = step_episodes([(0.0, 20.0)], 0.4, 3.0, 0, MODEL.dt)
    ideal = torch.tensor(ep.R[:, : ep.n])
    _, parts = closed_loop_loss(ideal, torch.zeros_like(ideal), ep, recipe.loss, MODEL.dt)
    assert parts["settle"] == parts["before"] == parts["overshoot"] == parts["ess"] == 0.0
    late = ideal.clone()
    late[:, ep.k_step + 1000:] -= 0.5  # 0.5 deg low from 2 s after the step: outside 0.4 deg
    _, parts = closed_loop_loss(late, torch.zeros_like(ideal), ep, recipe.loss, MODEL.dt)
    assert parts["settle"] > 0 and parts["ess"] > 0 and parts["overshoot"] == 0
    early = ideal.clone()
    early[:, ep.k_step - 10: ep.k_step] += 0.3  # leaves r0 by more than 0.7 x 0.2 deg
    _, parts = closed_loop_loss(early, torch.zeros_like(ideal), ep, recipe.loss, MODEL.dt)
    assert parts["before"] > 0 and parts["settle"] == 0


def test_grid_pairs_stay_within_the_level_limit() -> None:
    pairs = grid_pairs({"step_sizes_deg": [10, 30], "start_levels_deg": [-20, 0, 20],
                        "level_limit_deg": 22.0, "extra_pairs_deg": [[0, 10]]})
    assert (0.0, 10.0) in pairs and (-20.0, 10.0) in pairs and (20.0, -10.0) in pairs
    assert all(abs(a) <= 22 and abs(b) <= 22 for a, b in pairs)
    assert (20.0, 30.0) not in pairs


def test_shipped_recipe_loads() -> None:
    recipe = load_specialized_recipe(package_data_dir("rfl_inverse_controller", "config")
                                     / "specialized.yaml")
    assert recipe.name == SHIPPED and recipe.preview == 200
    stages = recipe.stages()
    assert [st["saturation_leak"] > 0 for st in stages] == [True, False, False]
    # a stage's loss overrides merge onto the base loss
    assert stages[2]["loss"]["settle_after_s"] == 1.95
    assert stages[2]["loss"]["weights"] == recipe.loss["weights"]
    assert stages[0]["loss"] == recipe.loss


@pytest.mark.parametrize(("text", "message"), [
    ("name: X\nwarm_up: {}\n", r"bad.yaml: unknown field 'warm_up'"),
    ("loss: {weights: {iae: -1}}\n", r"loss.weights.iae"),
    ("episodes: {post_s: 1.5}\n", r"post_s \(1.5\) must exceed"),
    ("lbfgs: {stages: [{rounds: 2, leak: 0.1}]}\n", r"stages\[0\]: unknown field 'leak'"),
    ("preview_offsets: [0, 12, 12]\n", "preview_offsets"),
    ("lbfgs: {stages: [{rounds: 2, adam: {steps: 0, lr: 0.001}}]}\n",
     r"stages\[0\].adam needs steps >= 1 and lr > 0"),
    ("lbfgs: {stages: [{rounds: 2, adam: {steps: 5}}]}\n", r"stages\[0\].adam needs"),
])
def test_bad_recipe_fields_are_named(tmp_path: Path, text: str, message: str) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(SpecializedError, match=message):
        load_specialized_recipe(bad)


#: The episodes of the short training runs below: one 20 deg step up and down from 0 deg.
TINY_EPISODES = {"pre_s": 0.2, "post_s": 2.0, "step_sizes_deg": [20], "start_levels_deg": [0],
                 "level_limit_deg": 22.0, "extra_pairs_deg": []}


def tiny_recipe(name: str, hidden: int, preview_offsets: tuple[int, ...], adam_steps: int,
                lbfgs_samples: int, stages: list[dict]) -> SpecializedRecipe:
    """A short training run's recipe: a P50-taught warm start of ``adam_steps`` Adam steps
    and ``lbfgs_samples`` L-BFGS samples, then ``stages`` of 4-iteration L-BFGS rounds on
    :data:`TINY_EPISODES`.
    """
    return dataclasses.replace(
        SpecializedRecipe(), name=name, preview_offsets=preview_offsets, hidden=(hidden,),
        warm_start={"teacher": "P50", "episodes": 4, "adam_steps": adam_steps,
                    "adam_lr": 3e-3, "lbfgs_samples": lbfgs_samples, "lbfgs_rounds": 1},
        episodes=dict(TINY_EPISODES),
        lbfgs={"max_iter": 4, "history": 10, "stages": stages})


def test_short_training_run_lowers_the_loss_and_exports_what_it_trained(tmp_path: Path) -> None:
    recipe = tiny_recipe("Stiny", 6, (0, 25, 50), adam_steps=50, lbfgs_samples=2000,
                         stages=[{"rounds": 1, "saturation_leak": 0.05}, {"rounds": 2}])
    path = train_specialized(MODEL, tmp_path, recipe, evaluate=False)
    side = json.loads(path.read_text())
    assert side["kind"] == CLOSED_LOOP_KIND
    assert side["training"]["preview_samples"] == 50
    assert side["training"]["episodes"] == [[0.0, -20.0], [0.0, 20.0]]
    log = [json.loads(line) for line in (tmp_path / "Stiny.log.jsonl").read_text().splitlines()]
    assert [(e["round"], e["stage"]) for e in log] == [(1, 1), (2, 2), (3, 2)]
    assert log[-1]["loss"] < log[0]["loss"]
    assert recipe.stages()[0]["adam"] is None
    # the exported ONNX is the trained network: the graph's controller reproduces its loop
    policy = OnnxPolicy(path)
    assert policy.regressor == specialized_spec((0, 25, 50))
    rec = simulate_closed_loop(PlantSimulator(MODEL, saturation_v=10.0), policy,
                               policy.regressor, load_scenario("step"), duration_s=1.5)
    assert np.all(np.isfinite(rec.theta_deg))


# --- the shipped controller -------------------------------------------------------------------


@pytest.fixture(scope="module")
def shipped_runs() -> dict:
    policy = load_policy(SHIPPED)
    return closed_loop_metrics(policy, policy.regressor, MODEL)


#: P50's slowest plateau (-10 -> 20 deg on variable_periodic_step), s, and the LP lower bound
#: of that step for any controller with |u| <= 10 V and 200 samples of preview.
P50_SLOWEST_S = 2.054
LP_BOUND_200_S = 1.944


def test_shipped_s200_meets_the_goal_offline(shipped_runs: dict) -> None:
    lqr = load_policy("lqr")
    lqr_iae = {k: v["iae"] for k, v in closed_loop_metrics(lqr, lqr.regressor, MODEL).items()}
    checks = goal_check(shipped_runs, lqr_iae)
    for name, m in shipped_runs.items():
        assert checks[name]["all"], (name, m, checks[name])
        assert all(t is not None and t <= GOAL["settling_time_s"] for t in m["step_settling_s"])
    # the binding plateau: under 2 s, above what any controller with this preview can do
    slowest = shipped_runs["variable_periodic_step"]["settling_time_s"]
    assert LP_BOUND_200_S <= slowest <= GOAL["settling_time_s"] < P50_SLOWEST_S


def test_shipped_s200_sidecar_matches_its_onnx(shipped_runs: dict) -> None:
    side = json.loads((models_dir() / f"{SHIPPED}.json").read_text())
    assert side["kind"] == CLOSED_LOOP_KIND
    for name, m in shipped_runs.items():
        recorded = side["metrics"]["scenarios"][name]
        assert recorded["settling_time_s"] == pytest.approx(m["settling_time_s"], abs=1e-9)
        assert recorded["iae"] == pytest.approx(m["iae"], rel=1e-9)


def test_adam_stages_take_their_steps_per_round_and_lower_the_loss(tmp_path: Path) -> None:
    recipe = tiny_recipe("Sadam", 4, (0, 25), adam_steps=30, lbfgs_samples=1000,
                         stages=[{"rounds": 3, "adam": {"steps": 4, "lr": 1e-3}}])
    assert recipe.stages()[0]["adam"] == {"steps": 4, "lr": 1e-3}
    path = train_specialized(MODEL, tmp_path, recipe, evaluate=False,
                             rounds_dir=tmp_path / "rounds")
    log = [json.loads(line) for line in (tmp_path / "Sadam.log.jsonl").read_text().splitlines()]
    # every round's network is kept; the last round's is the one it trained last
    kept = sorted(p.name for p in (tmp_path / "rounds").glob("*.onnx"))
    assert kept == ["Sadam_r01.onnx", "Sadam_r02.onnx", "Sadam_r03.onnx"]
    assert load_policy(str(tmp_path / "rounds" / "Sadam_r03.json")).regressor == \
        specialized_spec((0, 25))
    assert [e["round"] for e in log] == [1, 2, 3]
    # each round reports the loss before its last step: Adam lowers it round by round
    assert log[0]["loss"] > log[1]["loss"] > log[2]["loss"]
    assert json.loads(path.read_text())["kind"] == CLOSED_LOOP_KIND


def test_time_budget_stops_before_a_new_round(tmp_path: Path) -> None:
    """With stop_after_s spent, no round after the first starts, whatever the recipe's rounds;
    the first round always runs (something to export).
    """
    recipe = tiny_recipe("Sbudget", 4, (0, 25), adam_steps=5, lbfgs_samples=500,
                         stages=[{"rounds": 2, "adam": {"steps": 1, "lr": 1e-3}},
                                 {"rounds": 2, "adam": {"steps": 1, "lr": 1e-3}}])
    train_specialized(MODEL, tmp_path, recipe, evaluate=False, stop_after_s=0.0)
    log = [json.loads(line) for line in (tmp_path / "Sbudget.log.jsonl").read_text().splitlines()]
    assert [e["round"] for e in log] == [1]
    assert (tmp_path / "Sbudget.onnx").is_file()
    train_specialized(MODEL, tmp_path / "all", recipe, evaluate=False, stop_after_s=None)
    log = [json.loads(line)
           for line in (tmp_path / "all" / "Sbudget.log.jsonl").read_text().splitlines()]
    assert [e["round"] for e in log] == [1, 2, 3, 4]


class _StartRun:
    """What round 0 reads of a training run: the start's weights, its score, the robust rows."""

    def __init__(self, slowest: dict[str, float | None]) -> None:
        self.net = type("Net", (), {"weights": lambda _self: "start weights"})()
        self.robust = {"weight": 3.0, "loss": {"settle_after_s": 2.4, "band_margin": 0.85}}
        self._slowest = slowest

    def score(self, weights, name):  # type: ignore[no-untyped-def]
        times = [np.inf if t is None else t for t in self._slowest.values()]
        runs = {k: {"settling_time_s": t} for k, t in self._slowest.items()}
        return (7, -max(times), -sum(times)), runs, {"margins": {"meets": True}}


@pytest.mark.parametrize(("slowest", "target"), [
    ({"step": 1.3, "variable_periodic_step": 1.9, "constant_periodic_step": 1.3}, 1.8525),
    ({"step": 1.3, "variable_periodic_step": None, "constant_periodic_step": 1.3}, None),
])
def test_round_zero_scores_the_start_and_sets_the_settle_target_from_it(
        tmp_path: Path, slowest: dict, target: float | None) -> None:
    """Round 0: the start is a candidate behind any trained round of the same score, and every
    stage (the robust rows too) asks the band from the ratio times its slowest plateau on; a
    start that never settles leaves the targets as they were.
    """
    from rfl_inverse_controller.training.specialized import _start_round

    run = _StartRun(slowest)
    stages = [{"rounds": 2, "loss": {"settle_after_s": 2.0, "band_margin": 0.85}},
              {"rounds": 1, "loss": {"settle_after_s": 2.1, "band_margin": 0.85}}]
    with (tmp_path / "log.jsonl").open("w") as log:
        key, weights, runs, extra = _start_round(run, stages, log, lambda _m: None, "K", 0.975)
    (entry,) = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert weights == "start weights" and extra == {"margins": {"meets": True}}
    assert entry["round"] == 0 and entry["goal_points"] == 7
    assert entry["worst_settling_s"] == slowest
    assert key[:2] == (7, -max(np.inf if t is None else t for t in slowest.values()))
    assert key[3] == -np.inf
    assert key < (*key[:3], -1e9)  # a trained round of the same score comes first
    if target is None:
        assert "settle_after_s" not in entry
        assert [s["loss"]["settle_after_s"] for s in stages] == [2.0, 2.1]
        assert run.robust["loss"]["settle_after_s"] == 2.4
    else:
        assert entry["settle_after_s"] == pytest.approx(target)
        assert [s["loss"]["settle_after_s"] for s in stages] == [pytest.approx(target)] * 2
        assert run.robust["loss"] == {"settle_after_s": pytest.approx(target), "band_margin": 0.85}
        assert run.robust["weight"] == 3.0
