"""Local stability certificate: the linearised loop, the Jacobian, the equilibrium, margins."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from rfl_inverse_controller.loop.linearise import build_linear_loop
from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import Sidecar, load_policy, write_sidecar
from rfl_inverse_controller.policy.jacobian import controller_jacobian
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.policy.regressor import PAPER_REGRESSOR, RegressorSpec
from rfl_inverse_controller.training.initialisation import init_weights
from rfl_msgs_tools.analysis.certificate import CertificateError, certify, find_operating_point
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import load_scenario

MODEL = load_model_file(paper_model_path())


@pytest.fixture(scope="module")
def lqr():
    return load_policy("lqr")


@pytest.fixture(scope="module")
def lqr_cert(lqr):
    return certify(lqr)


def test_lqr_spectral_radius_equals_designed_poles(lqr, lqr_cert) -> None:
    training = lqr.sidecar.training
    designed = np.array([complex(re, im) for re, im in training["closed_loop_poles_z"]])
    assert lqr_cert.spectral_radius == pytest.approx(np.max(np.abs(designed)), rel=1e-10)
    # the same from K directly: max |eig(Ad - Bd K)|
    Ad, Bd = MODEL.discrete()
    K = np.array(training["K"]).reshape(1, -1)
    assert lqr_cert.spectral_radius == pytest.approx(
        np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K))), rel=1e-10)
    for p in designed:  # every designed pole is a closed-loop eigenvalue
        assert np.min(np.abs(lqr_cert.poles - p)) < 1e-9
    assert lqr_cert.stable
    assert lqr_cert.jacobian_method == "analytic"
    np.testing.assert_allclose(lqr_cert.jacobian, training["regressor_weights"], atol=1e-12)
    assert lqr_cert.jacobian_check < 1e-6
    op = lqr_cert.operating_point
    assert op.theta_deg == pytest.approx(20.0, abs=1e-9) and op.residual_v < 1e-9
    assert lqr_cert.dc_gain == pytest.approx(1.0, abs=1e-9)
    data = lqr_cert.to_dict()
    json.dumps(data, allow_nan=False)
    assert data["state_labels"][:5] == ["x1(k)", "x2(k)", "x3(k)", "x4(k)", "u(k-1)"]
    # a linear controller has the same certificate at the origin
    assert certify(lqr, theta_ref_deg=0.0).spectral_radius == pytest.approx(
        lqr_cert.spectral_radius, rel=1e-12)


def test_margins_are_the_stability_boundaries(lqr, lqr_cert) -> None:
    m = lqr_cert.margins
    gm, dm = m["gain_margin"], m["delay_margin_samples"]
    assert gm is not None and dm is not None and m["phase_margin_deg"] > 60
    J = lqr_cert.jacobian
    spec = lqr.regressor
    assert build_linear_loop(MODEL, spec, 0.999 * gm * J).spectral_radius() < 1.0
    assert build_linear_loop(MODEL, spec, 1.001 * gm * J).spectral_radius() > 1.0
    assert build_linear_loop(MODEL, spec, J, math.floor(dm)).spectral_radius() < 1.0
    assert build_linear_loop(MODEL, spec, J, math.floor(dm) + 1).spectral_radius() > 1.0
    # python-control's frequency-data margins agree on the phase margin
    control = pytest.importorskip("control")
    loop = lqr_cert.loop
    sys_ = control.ss(loop.A_ol, loop.B_ol.reshape(-1, 1), -loop.C_ol.reshape(1, -1), 0,
                      MODEL.dt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, pm, *_ = control.stability_margins(sys_, method="frd")
    assert m["phase_margin_deg"] == pytest.approx(float(pm), abs=1e-4)
    # the modulus margin is the minimum distance of L to -1 on a dense grid
    w = np.linspace(1e-4, math.pi, 20001)
    assert m["stability_margin"] <= np.min(np.abs(1 + loop.loop_transfer(w))) + 1e-9


def _synthetic_linear(lqr):
    spec = RegressorSpec.parse([
        "theta@0", "alpha@0", "theta_dot@0", "alpha_dot@0", "u@1", "theta_ref@0",
        "theta@2", "alpha_dot@1", "u@3", "e_int@0", "e_int@2", "theta_ref@-5", "theta_ref@2"])
    w = np.concatenate([lqr.sidecar.training["regressor_weights"],
                        [0.3, -0.001, 0.02, 0.05, 0.01, 0.2, -0.1]])
    w[5] -= 0.1
    return spec, w


@pytest.mark.parametrize("delay", [0, 2])
def test_linear_loop_reproduces_the_simulator(lqr, delay) -> None:
    spec, w = _synthetic_linear(lqr)
    scenario = load_scenario("step")
    plant = PlantSimulator(MODEL, saturation_v=1e9)
    record = simulate_closed_loop(plant, lambda phi: float(w @ phi), spec, scenario, 3.0,
                                  delay_samples=delay)
    loop = build_linear_loop(MODEL, spec, w, delay)
    ref = scenario.sample(record.n_samples, MODEL.dt, lead=spec.max_lead)
    theta, command = loop.simulate(ref, record.n_samples)
    np.testing.assert_allclose(theta, record.theta_deg, atol=1e-9)
    np.testing.assert_allclose(command, record.command_v, atol=1e-9)
    assert len(loop.state_labels) == 4 + 3 + 2 + 1 + 2 + delay
    assert loop.ref_offsets == (-2, 0, 5)


def test_integral_action_equilibrium(lqr) -> None:
    spec, w = _synthetic_linear(lqr)
    cert = certify(lambda phi: float(w @ phi), spec=spec, name="pi")
    op = cert.operating_point
    assert op.theta_deg == pytest.approx(20.0, abs=1e-9)
    assert op.command_v == pytest.approx(op.u_v, abs=1e-9)
    assert cert.jacobian_method == "fd"  # a plain callable has no ONNX graph
    np.testing.assert_allclose(cert.jacobian, w, rtol=1e-6, atol=1e-8)
    assert cert.dc_gain == pytest.approx(1.0, abs=1e-6)  # integral action
    with pytest.raises(CertificateError, match="beyond"):
        find_operating_point(lambda phi: float(w @ phi), spec, MODEL, 400.0)


@pytest.fixture(scope="module")
def mlp_policy(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mlp")
    rng = np.random.default_rng(3)
    lo = np.array([-30, -30, -30, -5, -5, -300, -300, -300, -2, -2, -2], float)
    weights = init_weights(11, (12, 2), rng, input_min=lo, input_max=-lo,
                           output_min=-2.0, output_max=2.0)
    export_onnx(weights, folder / "mlp.onnx")
    write_sidecar(Sidecar("mlp", "mlp_inverse", "mlp.onnx", PAPER_REGRESSOR), folder / "mlp.json")
    return load_policy(folder / "mlp.json"), weights


def test_mlp_analytic_jacobian(mlp_policy) -> None:
    policy, weights = mlp_policy
    phi = np.array([20, 19, 18, 0.5, 0.3, 10, 12, -40, 1.0, 0.9, 0.8])
    J, method, check = controller_jacobian(policy, phi)
    assert method == "analytic" and check < 1e-7
    h = 1e-6 * np.maximum(1, np.abs(phi))
    ref = np.array([(weights.forward(phi + np.eye(11)[i] * h[i])
                     - weights.forward(phi - np.eye(11)[i] * h[i])) / (2 * h[i])
                    for i in range(11)])
    np.testing.assert_allclose(J, ref, rtol=1e-5, atol=1e-9)
    J_fd, method_fd, _ = controller_jacobian(policy, phi, "fd")
    assert method_fd == "fd"
    np.testing.assert_allclose(J_fd, J, atol=1e-7)


def test_mlp_certificate_lists_equilibria(mlp_policy) -> None:
    policy, _ = mlp_policy
    cert = certify(policy)
    data = cert.to_dict()
    json.dumps(data, allow_nan=False)
    # x, u(k-1..3), theta(k-1, k-2), alpha(k-1, k-2), theta_dot(k-1, k-2), alpha_dot(k-1)
    assert data["state_dimension"] == 4 + 3 + 2 + 2 + 2 + 1
    op = cert.operating_point
    assert op.residual_v < 1e-9
    assert all("spectral_radius" in e for e in op.equilibria) or len(op.equilibria) == 1
    assert cert.spectral_radius == pytest.approx(
        np.max(np.abs(np.linalg.eigvals(cert.loop.A_cl))))


def test_cli_certificate(tmp_path) -> None:
    out = tmp_path / "cert.json"
    run = [sys.executable, "-m", "rfl_msgs_tools.cli.main", "certificate"]
    r = subprocess.run([*run, "--controller", "lqr", "--origin", "--json", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "locally stable" in r.stdout
    data = json.loads(out.read_text())
    assert data["stable"] and "origin" in data
    assert data["spectral_radius"] == pytest.approx(0.98161591931797, abs=1e-10)
    r = subprocess.run([*run, "--controller", "nope"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and r.stderr.startswith("rfl: error: ")
