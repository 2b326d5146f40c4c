"""The numpy evaluator of exported ONNX controllers against onnxruntime."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import OnnxPolicy, PolicyError, load_policy, models_dir
from rfl_inverse_controller.policy.mlp import ARCHITECTURES
from rfl_inverse_controller.policy.numpy_eval import (
    NumpyOnnxPolicy,
    fast_policy,
    make_policy,
    numpy_policy,
)
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.training.initialisation import init_weights
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import load_scenario

SHIPPED = sorted(p.stem for p in models_dir().glob("*.json"))


@pytest.mark.parametrize("name", SHIPPED)
def test_numpy_evaluator_matches_onnxruntime(name: str) -> None:
    policy = load_policy(name)
    fast = numpy_policy(policy)
    # the RFL export pattern: mapminmax in, Gemm [Sigmoid] layers, inverse mapminmax out
    assert [e.op for e in fast.graph.input_affine] == ["Mul", "Add"]
    assert [op for op, _ in fast.graph.output_affine] == ["Add", "Mul", "Add"]
    assert {layer.activation for layer in fast.graph.layers} <= {"Sigmoid", "Identity"}
    X = np.random.default_rng(1).normal(0.0, 20.0, size=(200, len(policy.regressor)))
    single = np.array([fast(x) for x in X])
    assert_allclose(single, policy.batch(X), rtol=0, atol=1e-10)
    assert_allclose(fast.batch(X), policy.batch(X), rtol=0, atol=1e-10)


def test_generic_graph_path_and_backends(tmp_path) -> None:
    weights = init_weights(11, ARCHITECTURES["C5"], np.random.default_rng(3))
    path = export_onnx(weights, tmp_path / "m.onnx")
    fast = NumpyOnnxPolicy(path)
    X = np.random.default_rng(4).normal(size=(50, 11))
    assert_allclose([fast(x) for x in X], weights.forward(X), rtol=0, atol=1e-12)
    # the batch form (row-major, as the ONNX Gemm), one row at a time
    assert_allclose([fast.batch(x[None, :])[0] for x in X], weights.forward(X), rtol=0,
                    atol=1e-12)
    lqr = load_policy("lqr")
    assert make_policy(lqr, "onnxruntime") is lqr
    assert isinstance(make_policy(lqr, "numpy"), NumpyOnnxPolicy)
    assert isinstance(make_policy(lqr, "auto"), NumpyOnnxPolicy)
    with pytest.raises(PolicyError):
        make_policy(lqr, "tensorrt")
    plain = lambda phi: 0.0  # noqa: E731 - not an OnnxPolicy: returned unchanged
    assert fast_policy(plain) is plain
    assert isinstance(lqr, OnnxPolicy)


def test_offline_fast_path_equals_onnxruntime_path() -> None:
    policy = load_policy("lqr")
    model = load_model_file(paper_model_path())
    scen = load_scenario("step")
    a = simulate_closed_loop(PlantSimulator(model), policy, policy.regressor, scen, 4.0)
    b = simulate_closed_loop(PlantSimulator(model), policy, policy.regressor, scen, 4.0,
                             fast=False)
    for field in ("theta_deg", "alpha_deg", "theta_rate_deg_s", "u_prev_v", "command_v",
                  "ref_deg"):
        assert_allclose(getattr(a, field), getattr(b, field), rtol=0, atol=1e-9)
