"""ONNX export, the policy wrapper's checks, and the LQR baseline in closed loop."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfl_inverse_controller.design.lqr import LQR_REGRESSOR, design_lqr, export_lqr
from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import (
    OnnxPolicy,
    PolicyError,
    Sidecar,
    load_policy,
    models_dir,
    resolve_controller,
    write_sidecar,
)
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.policy.regressor import PAPER_REGRESSOR
from rfl_inverse_controller.training.initialisation import init_weights
from rfl_plant_sim.common.files import package_data_dir
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import load_scenario
from rfl_reference.tracking.metrics import compute_metrics

MODEL = load_model_file(paper_model_path())


def test_mlp_onnx_equals_numpy_forward(tmp_path) -> None:
    rng = np.random.default_rng(0)
    weights = init_weights(11, (12, 2), rng, input_min=-np.arange(1, 12),
                           input_max=np.arange(1, 12))
    export_onnx(weights, tmp_path / "m.onnx")
    write_sidecar(Sidecar("m", "mlp_inverse", "m.onnx", PAPER_REGRESSOR), tmp_path / "m.json")
    policy = OnnxPolicy(tmp_path / "m.json")
    X = rng.normal(scale=5, size=(50, 11))
    assert_allclose(policy.batch(X), weights.forward(X), rtol=1e-12, atol=1e-12)
    assert policy(X[3]) == pytest.approx(float(weights.forward(X[3])), abs=1e-12)


def test_sidecar_onnx_mismatch_fails_at_load(tmp_path) -> None:
    weights = init_weights(6, (3,), np.random.default_rng(1))
    export_onnx(weights, tmp_path / "m.onnx")
    write_sidecar(Sidecar("m", "mlp_inverse", "m.onnx", PAPER_REGRESSOR), tmp_path / "m.json")
    with pytest.raises(PolicyError, match="11 terms but m.onnx takes 6 inputs"):
        OnnxPolicy(tmp_path / "m.json")


def test_missing_onnx_and_sidecar_errors(tmp_path) -> None:
    write_sidecar(Sidecar("x", "lqr", "x.onnx", LQR_REGRESSOR), tmp_path / "x.json")
    with pytest.raises(PolicyError, match="x.onnx: ONNX model not found"):
        OnnxPolicy(tmp_path / "x.json")
    with pytest.raises(PolicyError, match="unknown controller 'nope'.*lqr"):
        resolve_controller("nope")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(PolicyError, match="not valid JSON"):
        OnnxPolicy(tmp_path / "bad.json")


def test_shipped_lqr_is_what_the_config_designs(tmp_path) -> None:
    path = export_lqr(package_data_dir("rfl_inverse_controller", "config") / "lqr.yaml", tmp_path)
    shipped = json.loads((models_dir() / "lqr.json").read_text())
    fresh = json.loads(path.read_text())
    assert_allclose(
        fresh["training"]["regressor_weights"], shipped["training"]["regressor_weights"],
        rtol=1e-9,
    )
    X = np.random.default_rng(2).normal(size=(20, 6))
    assert_allclose(
        OnnxPolicy(path).batch(X), load_policy("lqr").batch(X), rtol=1e-12, atol=1e-12
    )


def test_lqr_weights_reconstruct_the_state() -> None:
    """U from the regressor equals -K x + N r for the true state."""
    design = design_lqr(MODEL, (30.0, 30.0, 0.01, 0.01), 1.0)
    rng = np.random.default_rng(5)
    x, u_prev, r = rng.normal(size=4), 0.7, 12.0
    y = MODEL.C @ x
    ydot = MODEL.C @ (MODEL.A @ x + MODEL.B[:, 0] * u_prev)
    phi = np.r_[y, ydot, u_prev, r]
    assert float(design.weights @ phi) == pytest.approx(float((-design.K @ x)[0] + design.N * r))
    assert np.max(np.abs(design.closed_loop_poles)) < 1


def test_lqr_tracks_the_step_offline() -> None:
    policy = load_policy("lqr")
    rec = simulate_closed_loop(PlantSimulator(MODEL), policy, policy.regressor,
                               load_scenario("step"))
    m = compute_metrics(rec.t_s, rec.theta_deg, rec.alpha_deg, rec.ref_deg, MODEL.dt)
    assert m.settling_time_s is not None and m.settling_time_s < 6.0
    assert abs(m.ess_deg) < 0.5 and m.meets_criteria["all"]


def test_controller_core_holds_output_on_non_finite_input() -> None:
    from rfl_inverse_controller.policy.controller_core import ControllerCore

    policy = load_policy("lqr")
    core = ControllerCore(policy, policy.regressor, MODEL.dt)
    u1 = core.step(1.0, 0.0, 0.0, 0.0, 0.0, [10.0])
    assert core.step(np.nan, 0.0, 0.0, 0.0, 0.0, [10.0]) == u1
    assert core.step(1.0, 0.0, 0.0, 0.0, 0.0, [np.inf]) == u1
    assert core.non_finite_events == 2 and core.window.samples_seen == 1


def test_resolve_accepts_paths(tmp_path) -> None:
    for name in ("lqr.json", "lqr.onnx"):
        shutil.copy(models_dir() / name, tmp_path / name)
    assert resolve_controller(tmp_path / "lqr.onnx") == tmp_path / "lqr.json"
    assert resolve_controller(str(tmp_path / "lqr")) == tmp_path / "lqr.json"
