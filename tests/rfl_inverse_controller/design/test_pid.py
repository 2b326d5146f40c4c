"""The PID baseline: its law, its anti-windup, its linear analysis, and the shipped model."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfl_inverse_controller.design.pid import (
    PID_REGRESSOR,
    PidError,
    PidGains,
    closed_loop_matrix,
    export_pid,
    load_pid_config,
    pid_weights,
    spectral_radius,
)
from rfl_inverse_controller.loop.offline_metrics import closed_loop_metrics
from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import OnnxPolicy, load_policy, models_dir
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_plant_sim.common.files import package_data_dir
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import parse_scenario

MODEL = load_model_file(paper_model_path())
CONFIG = package_data_dir("rfl_inverse_controller", "config") / "pid.yaml"
GAINS = PidGains(kp=2.0, ki=5.0, kd=-0.1, setpoint_weight=0.5)


def test_weights_are_the_velocity_form_law() -> None:
    rng = np.random.default_rng(0)
    w = pid_weights(GAINS, 0.002)
    for _ in range(20):
        r, r1, th, th1, thd, thd1, u1 = rng.normal(scale=5.0, size=7)
        expected = (u1 + GAINS.kp * (GAINS.setpoint_weight * (r - r1) - (th - th1))
                    + GAINS.ki * 0.002 * (r - th) - GAINS.kd * (thd - thd1))
        assert w @ [r, r1, th, th1, thd, thd1, u1] == pytest.approx(expected, abs=1e-12)


def test_anti_windup_increment_starts_from_the_applied_voltage() -> None:
    """While saturated the base is the applied 10 V, not the (unbounded) previous command."""
    w = pid_weights(GAINS, 0.002)
    # a 20 deg error held: every command is 10 V + a small increment, never a growing sum
    phi = np.array([20.0, 20.0, 0.0, 0.0, 0.0, 0.0, 10.0])
    assert w @ phi == pytest.approx(10.0 + GAINS.ki * 0.002 * 20.0)
    # once the error changes sign the command leaves saturation at once
    phi_back = np.array([20.0, 20.0, 20.5, 20.4, 0.0, 0.0, 10.0])
    assert w @ phi_back < 10.0


def test_no_windup_in_a_saturated_closed_loop() -> None:
    """A 60 deg step saturates the amplifier for seconds; the loop still does not overshoot
    much, unlike a positional PID whose integral keeps growing while saturated.
    """
    sc = parse_scenario("big", {"segments": [{"hold": 0.0, "duration_s": 0.2},
                                             {"hold": 60.0, "duration_s": 9.8}]})
    w_pid = pid_weights(GAINS, 0.002)
    rec = simulate_closed_loop(PlantSimulator(MODEL), lambda p: float(w_pid @ p), PID_REGRESSOR, sc)
    saturated = np.mean(np.abs(rec.applied_v[:-1]) >= 10.0)
    assert saturated > 0.2
    assert rec.theta_deg.max() < 60.0 * 1.02
    # the same gains in positional form on the window's running integral e_int wind up
    spec = RegressorSpec.parse(["theta_ref@0", "theta@0", "theta_dot@0", "e_int@0"])
    w = np.array([GAINS.setpoint_weight * GAINS.kp, -GAINS.kp, -GAINS.kd, GAINS.ki])
    positional = simulate_closed_loop(PlantSimulator(MODEL), lambda p: float(w @ p), spec, sc)
    assert positional.theta_deg.max() > 60.0 * 1.3


def test_closed_loop_matrix_matches_simulation() -> None:
    """Linear analysis == simulate_closed_loop (unsaturated), with and without delay."""
    x0 = np.array([0.02, -0.01, 0.005, 0.003])
    sc = parse_scenario("zero", {"segments": [{"hold": 0.0, "duration_s": 0.4}]})
    policy = lambda p: float(pid_weights(GAINS, MODEL.dt) @ p)  # noqa: E731
    for delay in (0, 2):
        rec = simulate_closed_loop(PlantSimulator(MODEL, initial_state=x0), policy,
                                   PID_REGRESSOR, sc, delay_samples=delay)
        Z = closed_loop_matrix(MODEL, GAINS, delay_samples=delay)
        thd0 = MODEL.C[0] @ MODEL.A @ x0
        z = np.concatenate([x0, [0.0, MODEL.C[0] @ x0, thd0], np.zeros(delay)])
        theta = []
        for _ in range(rec.n_samples):
            theta.append(MODEL.C[0] @ z[:4])
            z = Z @ z
        assert np.max(np.abs(rec.applied_v[:-1])) < 10.0
        assert_allclose(theta, rec.theta_deg, atol=1e-9)


def test_config_errors(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("gains: {kp: 1.0, ki: 1.0}\n")
    with pytest.raises(PidError, match="gains.kd"):
        load_pid_config(bad)
    bad.write_text("gains: {kp: -1.0, ki: 1.0, kd: 0.0}\n")
    with pytest.raises(PidError, match="kp and ki must be >= 0"):
        load_pid_config(bad)
    with pytest.raises(PidError, match="not found"):
        load_pid_config(tmp_path / "missing.yaml")


def test_shipped_pid_is_what_the_config_exports(tmp_path) -> None:
    path = export_pid(CONFIG, tmp_path, evaluate=False)
    fresh = json.loads(path.read_text())
    shipped = json.loads((models_dir() / "pid.json").read_text())
    assert shipped["kind"] == fresh["kind"] == "pid"
    assert_allclose(fresh["training"]["regressor_weights"],
                    shipped["training"]["regressor_weights"], rtol=1e-12)
    X = np.random.default_rng(1).normal(size=(20, 7))
    gains = load_pid_config(CONFIG)["gains"]
    assert_allclose(load_policy("pid").batch(X), X @ pid_weights(gains, MODEL.dt), atol=1e-12)
    assert_allclose(OnnxPolicy(path).batch(X), load_policy("pid").batch(X), atol=1e-12)


def test_shipped_pid_closed_loop_values() -> None:
    """What the tuned PID achieves offline (values; see the sidecar for all of them)."""
    policy = load_policy("pid")
    runs = closed_loop_metrics(policy, policy.regressor, MODEL)
    shipped = json.loads((models_dir() / "pid.json").read_text())["metrics"]["scenarios"]
    for name, m in runs.items():
        assert m["iae"] == pytest.approx(shipped[name]["iae"], rel=1e-9)
        assert m["settling_time_s"] is not None and m["settling_time_s"] < 2.2, name
        assert m["overshoot_pct"] < 2.5, name
        assert abs(m["ess_deg"]) < 0.01, name
        assert m["alpha_peak_deg"] < 1.0, name
    assert runs["step"]["settling_time_s"] < 1.6


def test_shipped_pid_is_stable_with_delay_and_gain_error() -> None:
    gains = load_pid_config(CONFIG)["gains"]
    for ig in (0.8, 1.0, 1.2):
        for d in (0, 1, 2, 3):
            assert spectral_radius(MODEL, gains, ig, d) < 1.0, (ig, d)
    # the plain PI (kd = 0) with the same gains is not: the stale-base mode at z = -1
    pi = PidGains(gains.kp, gains.ki, 0.0, gains.setpoint_weight)
    ev = np.linalg.eigvals(closed_loop_matrix(MODEL, pi, delay_samples=1))
    worst = ev[np.argmax(np.abs(ev))]
    assert abs(worst) > 1.0 and worst.real < -0.99
