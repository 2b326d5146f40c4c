"""Robustness sweeps: basis-free plant perturbations, response flags, results, CLI, report."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import load_policy
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_msgs_tools.analysis.certificate import certify
from rfl_msgs_tools.analysis.robustness import (
    Perturbation,
    RobustnessError,
    RobustnessResult,
    flexible_mode,
    perturb_flexible_mode,
    response_flags,
    run_robustness,
    scale_input_gain,
)
from rfl_msgs_tools.present.robustness_report import robustness_html, write_robustness
from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import load_scenario
from rfl_reference.tracking.metrics import compute_metrics

MODEL = load_model_file(paper_model_path())


def test_the_modal_move_is_the_plants_own() -> None:
    """The sweeps move the flexible mode with rfl_plant_sim.plant.modal (its tests are there)."""
    from rfl_plant_sim.plant import modal

    assert flexible_mode is modal.flexible_mode
    assert perturb_flexible_mode is modal.perturb_flexible_mode


def test_input_gain_and_combined_perturbation() -> None:
    gained = scale_input_gain(MODEL, 0.8)
    np.testing.assert_allclose(gained.dc_gain(), 0.8 * MODEL.dc_gain())
    with pytest.raises(RobustnessError):
        scale_input_gain(MODEL, -1.0)
    both = Perturbation(freq_scale=1.1, input_gain=1.2).apply(MODEL)
    assert flexible_mode(both.A)[1] == pytest.approx(1.1 * flexible_mode(MODEL.A)[1])
    np.testing.assert_allclose(both.B, 1.2 * MODEL.B)


def _record(theta: np.ndarray, ref: np.ndarray, alpha: np.ndarray | None = None) -> RunRecord:
    n = theta.size
    z = np.zeros(n)
    return RunRecord(t_s=np.arange(n) * 0.002, theta_deg=theta,
                     alpha_deg=z if alpha is None else alpha, theta_rate_deg_s=z,
                     alpha_rate_deg_s=z, u_prev_v=z + 1.0, command_v=z + 1.0, ref_deg=ref)


def test_response_flags() -> None:
    n = 5000
    t = np.arange(n) * 0.002
    ref = np.where(t >= 1.0, 20.0, 0.0)
    still = np.where(t >= 1.0, 20.0, 0.0)
    assert response_flags(_record(still, ref), 10.0)["stable"]
    noisy = still + np.random.default_rng(0).normal(0, 0.1, n)
    assert response_flags(_record(noisy, ref), 10.0, noise_std_deg=0.1)["stable"]
    cycle = still + 1.0 * np.sin(2 * np.pi * 3.6 * t)
    flags = response_flags(_record(cycle, ref), 10.0)
    assert flags["bounded"] and not flags["settled"] and not flags["stable"]
    drift = still - 2.0 * t
    assert not response_flags(_record(drift, ref), 10.0)["settled"]
    away = np.where(t >= 1.0, 150.0, 0.0)
    assert not response_flags(_record(away, ref), 10.0)["bounded"]


@pytest.fixture(scope="module")
def small_result() -> RobustnessResult:
    return run_robustness(
        ["lqr"], sweeps=["input_gain", "delay", "noise", "saturation"],
        values={"input_gain": [0.8, 1.2], "delay": [0, 2], "noise": [0.05],
                "saturation": [5.0]},
        duration_s=6.0, progress=False)


def test_small_sweep_on_lqr(small_result) -> None:
    pts = small_result.points
    assert [p["sweep"] for p in pts] == ["input_gain"] * 2 + ["delay"] * 2 + ["noise",
                                                                           "saturation"]
    for p in pts:
        assert p["stable"] and p["metrics"]["meets_criteria"]["all"], p
        assert p["linear"]["stable"]
    nominal = small_result.select("lqr", "delay")[0]
    # the nominal point is the plain offline simulation
    policy = load_policy("lqr")
    rec = simulate_closed_loop(PlantSimulator(MODEL), policy, policy.regressor,
                               load_scenario("step"), 6.0)
    m = compute_metrics(rec.t_s, rec.theta_deg, rec.alpha_deg, rec.ref_deg, 0.002)
    assert nominal["metrics"]["iae"] == pytest.approx(m.iae, rel=1e-12)
    assert nominal["metrics"]["settling_time_s"] == pytest.approx(m.settling_time_s)
    cert = certify(policy)
    assert nominal["linear"]["spectral_radius"] == pytest.approx(cert.spectral_radius)
    low = small_result.select("lqr", "input_gain")[0]
    assert low["value"] == 0.8 and low["plant"]["dc_gain_theta_deg_per_v"] == pytest.approx(
        0.8 * MODEL.dc_gain()[0])
    assert low["linear"]["spectral_radius"] == pytest.approx(
        certify(policy, model=scale_input_gain(MODEL, 0.8)).spectral_radius)
    # slower with less gain, a little slower with a 2-sample delay
    assert low["metrics"]["settling_time_s"] > nominal["metrics"]["settling_time_s"]
    delayed = small_result.select("lqr", "delay")[1]
    assert delayed["perturbation"]["delay_samples"] == 2


def test_the_batched_sweep_gives_each_point_its_own_closed_loop() -> None:
    """An exported controller's points run in one batch: each point is what its own closed
    loop gives (evaluate_point), flags and margins exactly, numbers to round-off, for a delay,
    noise, a softer mode and a lower saturation together.
    """
    from rfl_msgs_tools.analysis.robustness.point import evaluate_point, evaluate_points

    policy = load_policy("R200")
    perts = [Perturbation(), Perturbation(delay_samples=2), Perturbation(noise_std_deg=0.05),
             Perturbation(freq_scale=0.8, damping_scale=1.2),
             Perturbation(input_gain=1.2, saturation_v=5.0)]
    scenario = load_scenario("step")
    batched = evaluate_points(policy, policy.regressor, MODEL, scenario, perts, 4.0)

    def close(a: object, b: object) -> None:
        if isinstance(a, dict):
            assert a.keys() == b.keys()  # type: ignore[union-attr]
            for key in a:
                close(a[key], b[key])  # type: ignore[index]
        elif isinstance(a, float) and isinstance(b, float):
            assert a == pytest.approx(b, rel=1e-9, abs=1e-9)
        else:
            assert a == b

    for pert, got in zip(perts, batched, strict=True):
        close(got, evaluate_point(policy, policy.regressor, MODEL, scenario, pert, 4.0))
    assert batched[1]["perturbation"]["delay_samples"] == 2
    assert batched[0]["metrics"]["iae"] != batched[3]["metrics"]["iae"]  # the plants differ


def test_result_files_and_report(small_result, tmp_path) -> None:
    data = small_result.to_dict()
    text = json.dumps(data, allow_nan=False)
    again = RobustnessResult.from_dict(json.loads(text))
    assert again.points == small_result.points
    paths = write_robustness(small_result, tmp_path / "robustness")
    assert paths["json"].is_file() and len(paths["figures"]) == 4
    assert all(p.stat().st_size > 10_000 for p in paths["figures"])
    md = paths["markdown"].read_text()
    assert "computation delay" in md and "| lqr | 0.8 |" in md
    html_body = robustness_html(paths["json"])
    assert html_body.count("<img") == 4 and "<table>" in html_body
    from rfl_msgs_tools.present.report import render_report

    (tmp_path / "campaign.json").write_text(json.dumps({"runs": [], "paper": {}}))
    report = render_report(tmp_path).read_text()
    assert "Robustness sweeps" in report and report.count("<img") == 4


def test_unstable_controller_is_flagged() -> None:
    spec = RegressorSpec.parse(["theta@0", "theta_ref@0"])

    def wrong_sign(phi: np.ndarray) -> float:
        return -0.5 * (phi[1] - phi[0])  # positive feedback

    result = run_robustness([("wrong_sign", wrong_sign, spec)], sweeps=["saturation"],
                            values={"saturation": [10.0]}, duration_s=6.0, progress=False)
    (point,) = result.points
    assert not point["stable"] and not point["metrics"]["meets_criteria"]["all"]
    assert point["linear"]["spectral_radius"] > 1.0 and not point["linear"]["stable"]
    assert result.controllers == {"wrong_sign": "callable"}


def test_bad_sweeps_are_refused() -> None:
    with pytest.raises(RobustnessError, match="unknown sweep"):
        run_robustness(["lqr"], sweeps=["wind"], progress=False)
    with pytest.raises(RobustnessError, match="delay values"):
        run_robustness(["lqr"], sweeps=["delay"], values={"delay": [1.5]}, progress=False)


def test_cli_robustness(tmp_path) -> None:
    run = [sys.executable, "-m", "rfl_msgs_tools.cli.main", "robustness"]
    out = tmp_path / "rob"
    r = subprocess.run([*run, "--controllers", "lqr", "--out", str(out), "--sweeps", "delay",
                        "--values", "delay=0,1", "--duration", "3", "--quiet", "--no-plots"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    data = json.loads((out / "robustness.json").read_text())
    assert [p["value"] for p in data["points"]] == [0.0, 1.0]
    assert all(math.isfinite(p["metrics"]["iae"]) for p in data["points"])
    assert (out / "robustness.md").is_file()
    r = subprocess.run([*run, "--controllers", "lqr", "--out", str(out), "--sweeps", "wind"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "unknown sweep 'wind'" in r.stderr
    assert "Traceback" not in r.stderr
