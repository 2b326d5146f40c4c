"""``rfl commission`` end to end in a reduced form, and its record checked by recomputation.

The shipped bag of rig B, the reduced recipe (order 4, one Adam step on two episodes, the LP
bound left out: it takes minutes, :func:`test_lp_verdict` judges a record with one), 4
Monte-Carlo plants plus the profile's corners.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from rfl_inverse_controller.policy.exported import load_policy
from rfl_inverse_controller.training.data import open_loop_record, pseudo_random_square_voltage
from rfl_msgs_tools.bag import record_to_bag
from rfl_msgs_tools.cli import main as cli
from rfl_msgs_tools.commission.pipeline import _nominal_runs, rejudge
from rfl_msgs_tools.commission.recipe import load_commission_recipe
from rfl_msgs_tools.commission.verdict import VERDICT_GOAL, nominal_verdict, predicted_slowest
from rfl_plant_sim.common.exit_codes import EXIT_OK
from rfl_plant_sim.plant.profile import load_profile
from rfl_reference.tracking.criteria import goal_check
from rfl_reference.tracking.metrics import compute_metrics

ROOT = Path(__file__).resolve().parents[2]
RECIPE = Path(__file__).with_name("small_recipe.yaml")
PLANTS = 4
TRUE_RIG = ROOT / "bags" / "rig_b" / "true_rig.yaml"


@pytest.fixture(scope="module")
def commissioned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("commission")
    out = base / "rig_b"
    true = load_profile(TRUE_RIG)
    second = record_to_bag(open_loop_record(
        true.plant_spec(true.load_model()).model,
        pseudo_random_square_voltage(25.0, 0.002, seed=11), noise_std_deg=0.01, noise_seed=12),
        base / "second")
    code = cli.main(["commission", str(ROOT / "bags" / "lqr_step"),
                     str(ROOT / "bags" / "rig_b" / "excite"), str(second), "--out", str(out),
                     "--recipe", str(RECIPE), "--budget", "1", "--plants", str(PLANTS)])
    assert code == EXIT_OK
    return out


def test_outputs_exist(commissioned: Path) -> None:
    for name in ("K200.onnx", "K200.json", "profile.yaml", "commission.json", "report.html",
                 "settling_vs_bound.png", "monte_carlo/monte_carlo.json"):
        assert (commissioned / name).is_file(), name
    html = (commissioned / "report.html").read_text()
    for part in ("Verdict", "What was identified", "LP settling bound", "over the identified "
                 "profile", "data:image/png;base64,"):
        assert part in html
    # what rfl hil --controller DIR/K200.json loads
    policy = load_policy(str(commissioned / "K200.json"))
    assert policy.sidecar.name == "K200" and policy.sidecar.regressor.labels


def test_the_first_open_loop_bag_is_identified_the_others_validate(commissioned: Path) -> None:
    data = json.loads((commissioned / "commission.json").read_text())
    bags = data["bags"]
    assert bags["excitation"]["bag"].endswith("rig_b/excite")
    assert bags["closed_loop_not_used"][0].endswith("lqr_step")
    (val,) = bags["validation"]
    assert val["bag"].endswith("second")
    # a record of the same rig, from rest: the identified model runs free on it
    assert val["fit_free_run_pct"]["theta"] > 90.0 and val["fit_free_run_pct"]["alpha"] > 50.0


def test_profile_is_the_identification(commissioned: Path) -> None:
    data = json.loads((commissioned / "commission.json").read_text())
    ident = data["identification"]
    sel = next(o for o in ident["orders"] if o["n"] == ident["selected_order"])
    q = sel["uncertainty"]["quantities"]
    profile = load_profile(commissioned / "profile.yaml")
    model = profile.load_model()
    poles = model.poles()
    flex = poles[np.argmax(np.abs(poles.imag))]
    assert abs(flex) / (2 * math.pi) == pytest.approx(q["flex_natural_frequency_hz"]["value"],
                                                      rel=1e-6)
    # rig B's true flexible mode lies in the reported 95 % interval
    true = load_profile(ROOT / "bags" / "rig_b" / "true_rig.yaml")
    tp = true.plant_spec(true.load_model()).model.poles()
    f_true = abs(tp[np.argmax(np.abs(tp.imag))]) / (2 * math.pi)
    assert q["flex_natural_frequency_hz"]["low"] <= f_true <= q["flex_natural_frequency_hz"]["high"]
    # the profile holds the bag's sensors and actuator, as rfl identify finds them: rig B's
    # encoder and strain-gauge steps, its noise, no delay, deadzone or friction
    sensors, actuator = profile.sensors, profile.actuator
    assert sensors.theta_quantization_deg == pytest.approx(true.sensors.theta_quantization_deg)
    assert sensors.alpha_quantization_deg == pytest.approx(true.sensors.alpha_quantization_deg)
    assert sensors.alpha_noise_std_deg == pytest.approx(true.sensors.alpha_noise_std_deg,
                                                        rel=0.05)
    assert sensors.theta_noise_std_deg < 0.1 * true.sensors.theta_quantization_deg
    assert actuator.input_delay_samples == 0 and actuator.deadzone_v == 0.0
    lines = json.loads((commissioned / "commission.json").read_text())[
        "identification"]["effects"]["lines"]
    assert any(line.startswith("theta sensor: quantisation step 0.0878906") for line in lines)


def test_verdict_matches_a_recomputation(commissioned: Path) -> None:
    data = json.loads((commissioned / "commission.json").read_text())
    model = load_profile(commissioned / "profile.yaml").load_model()
    runs = _nominal_runs(commissioned / "K200.json", model)
    for name, m in runs.items():
        assert m["meets_criteria"] == data["nominal_runs"][name]["meets_criteria"]
        assert [s["settling_time_s"] for s in m["steps"]] == \
            [s["settling_time_s"] for s in data["nominal_runs"][name]["steps"]]
    assert data["lp_bound"]["plateaus"] == {}
    nominal = nominal_verdict(runs, {})
    assert nominal == data["verdict"]["identified_plant"]
    assert nominal["within_lp_margin"] is None and not data["verdict"]["met"]
    mc = json.loads((commissioned / "monte_carlo" / "monte_carlo.json").read_text())
    summary = mc["controllers"]["K200"]
    assert summary["plants"] == PLANTS and summary["corners"] == len(
        load_profile(commissioned / "profile.yaml").corners())
    assert predicted_slowest(summary) == data["verdict"]["predicted_slowest_plateau_s"]
    v = data["verdict"]
    assert v["certificate_stable"] == data["certificate"]["stable"]


def test_rejudge_is_the_same_verdict(commissioned: Path) -> None:
    before = json.loads((commissioned / "commission.json").read_text())
    after = rejudge(commissioned, plots=False)
    assert after["verdict"] == before["verdict"]
    assert json.loads((commissioned / "commission.json").read_text()) == before


def test_lp_verdict() -> None:
    """The LP comparison: the slowest bounded plateau against 1.1 x the slowest bound."""
    def run(times: list[float | None]) -> dict:
        return {"meets_criteria": {"all": True},
                "steps": [{"settling_time_s": t, "overshoot_pct": 1.0} for t in times]}

    bound = {"variable_periodic_step": [{"step": [0, 10], "lower_bound_s": 1.2},
                                        {"step": [10, 40], "lower_bound_s": 2.0}]}
    fast = nominal_verdict({"step": run([2.4]), "variable_periodic_step": run([1.5, 2.1])},
                           bound)
    assert fast["slowest_bounded_plateau_s"] == 2.1 and fast["lp_bound_slowest_s"] == 2.0
    assert fast["within_lp_margin"] is True and fast["slowest_plateau_s"] == 2.4
    slow = nominal_verdict({"variable_periodic_step": run([1.5, 2.3])}, bound)
    assert slow["within_lp_margin"] is False and slow["plateaus_in_goal"]
    unsettled = nominal_verdict({"variable_periodic_step": run([1.5, None])}, bound)
    assert unsettled["within_lp_margin"] is False and not unsettled["plateaus_in_goal"]


def _second_order_run(zeta: float, wn: float, offset_deg: float, alpha_deg: float) -> dict:
    """The metrics (``RunMetrics.to_dict``) of a 20 deg step at 1 s followed by a second-order
    response (damping ``zeta``, ``wn`` rad/s), settling ``offset_deg`` off the reference.
    """
    dt = 0.002
    t = np.arange(0.0, 7.0, dt)
    ref = np.where(t >= 1.0, 20.0, 0.0)
    tau = np.clip(t - 1.0, 0.0, None)
    wd = wn * math.sqrt(1.0 - zeta**2)
    shape = 1.0 - np.exp(-zeta * wn * tau) * (np.cos(wd * tau)
                                              + zeta / math.sqrt(1.0 - zeta**2) * np.sin(wd * tau))
    theta = (20.0 + offset_deg) * shape
    alpha = alpha_deg * np.sin(wn * tau) * np.exp(-tau)
    return compute_metrics(t, theta, alpha, ref, dt).to_dict()


def test_the_training_scores_rounds_by_what_the_verdict_judges() -> None:
    """A commissioning's training keeps the round with the most points of VERDICT_GOAL
    (goal_check, no IAE point): on responses either side of each threshold, all its points
    hold exactly when the verdict on the identified plant has the criteria on every scenario
    and every plateau in the goal.
    """
    outcomes = []
    for zeta in (0.45, 0.7, 0.75, 0.95):  # overshoot about 20, 4.6, 2.8 and 0 %
        for wn in (2.0, 3.0, 6.0):  # slowest settles beyond 2.5 s, about 2, about 1 s
            for offset in (0.0, 1.5, -2.5):  # |e_ss| within and beyond the 2 deg criterion
                for alpha in (2.0, 9.0):  # |alpha|peak within and beyond 8.6 deg
                    run = _second_order_run(zeta, wn, offset, alpha)
                    judged = nominal_verdict({"step": run}, {})
                    scored = goal_check({"step": run}, {}, VERDICT_GOAL)["step"]
                    assert "iae" not in scored
                    assert scored["all"] == (judged["criteria_all"] and
                                             judged["plateaus_in_goal"]), (zeta, wn, offset,
                                                                           alpha, run)
                    outcomes.append(scored["all"])
    assert any(outcomes) and not all(outcomes)


def test_the_shipped_commissioning_kept_the_fastest_round_in_the_verdicts_goal() -> None:
    """Rig B's shipped K200: its rounds were scored against VERDICT_GOAL, and the round kept is
    the one with the most points and, among those, the shortest slowest plateau.
    """
    shipped = ROOT / "bags" / "rig_b" / "commissioned"
    metrics = json.loads((shipped / "K200.json").read_text())["metrics"]
    assert metrics["goal"] == VERDICT_GOAL and metrics["lqr_iae"] == {}
    judged = json.loads((shipped / "commission.json").read_text())["verdict"]["identified_plant"]
    assert all(c["all"] for c in metrics["goal_check"].values()) == (
        judged["criteria_all"] and judged["plateaus_in_goal"])
    rounds = [json.loads(line) for line in (shipped / "K200.log.jsonl").read_text().splitlines()]
    # round 0 is the start (R200), and the rounds' settle target is the recipe's share of its
    # slowest plateau on the identified plant
    start = rounds[0]
    assert start["round"] == 0 and "loss" not in start
    ratio = load_commission_recipe().training["settle_target_of_start"]
    assert start["settle_after_s"] == round(ratio * max(start["worst_settling_s"].values()), 4)
    assert [r["round"] for r in rounds] == list(range(len(rounds)))
    most = max(r["goal_points"] for r in rounds)
    fastest = min(max(r["worst_settling_s"].values()) for r in rounds if r["goal_points"] == most)
    kept = max(m["settling_time_s"] for m in metrics["scenarios"].values())
    assert kept == pytest.approx(fastest, abs=1e-9)
