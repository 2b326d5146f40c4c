"""The one reader of exported ONNX graphs, and the evaluator and Jacobian built on it."""

from __future__ import annotations

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from onnx import TensorProto, helper, numpy_helper

from rfl_inverse_controller.policy.exported import PolicyError
from rfl_inverse_controller.policy.jacobian import OnnxJacobian, fd_jacobian
from rfl_inverse_controller.policy.mlp import mapminmax_affine
from rfl_inverse_controller.policy.numpy_eval import NumpyOnnxPolicy
from rfl_inverse_controller.policy.onnx_export import INPUT_NAME, OPSET, OUTPUT_NAME, export_onnx
from rfl_inverse_controller.policy.onnx_graph import read_layered_graph
from rfl_inverse_controller.training.initialisation import init_weights

N_IN = 5


def _save(nodes, inits, path):  # type: ignore[no-untyped-def]
    graph = helper.make_graph(
        nodes, "g",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.DOUBLE, ["batch", N_IN])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.DOUBLE, ["batch", 1])],
        initializer=[numpy_helper.from_array(np.asarray(v, dtype=np.float64), k)
                     for k, v in inits.items()],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = 8
    onnx.save_model(model, str(path))
    return path


def test_the_export_reads_as_its_weights(tmp_path) -> None:
    lo = -np.arange(1.0, N_IN + 1)
    weights = init_weights(N_IN, (4, 3), np.random.default_rng(2), input_min=lo,
                           input_max=-lo, output_min=-2.0, output_max=3.0)
    graph = read_layered_graph(export_onnx(weights, tmp_path / "m.onnx"))
    scale, offset = mapminmax_affine(weights.input_min, weights.input_max)
    assert [(e.op, e.const.tolist()) for e in graph.input_affine] == [
        ("Mul", scale.tolist()), ("Add", offset.tolist())]
    assert [layer.activation for layer in graph.layers] == ["Sigmoid", "Sigmoid", "Identity"]
    for layer, W, b in zip(graph.layers, weights.weights, weights.biases):
        assert_array_equal(layer.weight, W)
        assert_array_equal(layer.bias, b)
    assert graph.output_affine == (("Add", 1.0), ("Mul", 2.5), ("Add", -2.0))
    assert graph.n_inputs == N_IN


def test_sub_matmul_tanh_relu_and_gemm_attributes(tmp_path) -> None:
    """Every operator of the reader, against onnxruntime and central differences."""
    rng = np.random.default_rng(0)
    inits = {"c": rng.normal(size=N_IN), "A": rng.normal(size=(N_IN, 4)),
             "B": rng.normal(size=(4, 3)), "bb": rng.normal(size=3),
             "C": rng.normal(size=(1, 3)), "cb": rng.normal(size=1), "k": [2.0]}
    nodes = [
        helper.make_node("Sub", ["c", INPUT_NAME], ["s"]),         # c - x
        helper.make_node("MatMul", ["s", "A"], ["m"]),
        helper.make_node("Tanh", ["m"], ["t"]),
        helper.make_node("Gemm", ["t", "B", "bb"], ["g"], alpha=0.5, beta=2.0),
        helper.make_node("Relu", ["g"], ["r"]),
        helper.make_node("Gemm", ["r", "C", "cb"], ["o"], transB=1),
        helper.make_node("Identity", ["o"], ["i"]),
        helper.make_node("Sub", ["i", "k"], [OUTPUT_NAME]),       # o - 2
    ]
    path = _save(nodes, inits, tmp_path / "g.onnx")
    X = rng.normal(size=(40, N_IN))
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    ref = session.run([OUTPUT_NAME], {INPUT_NAME: X})[0][:, 0]
    fast = NumpyOnnxPolicy(path)
    assert_allclose(fast.batch(X), ref, rtol=0, atol=1e-12)
    assert_allclose([fast(x) for x in X], ref, rtol=0, atol=1e-12)
    jac = OnnxJacobian(path)
    for x in X[:5]:
        u, J = jac.value_and_jacobian(x)
        assert u == pytest.approx(fast(x), abs=1e-12)
        assert_allclose(J, fd_jacobian(fast, x), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize(("nodes", "message"), [
    ([helper.make_node("Exp", [INPUT_NAME], [OUTPUT_NAME])], "operator Exp is not supported"),
    ([helper.make_node("Sigmoid", [INPUT_NAME], [OUTPUT_NAME])], "Sigmoid must follow a Gemm"),
    ([helper.make_node("Mul", [INPUT_NAME, "k"], [OUTPUT_NAME])], "no Gemm or MatMul layer"),
])
def test_unsupported_graphs_name_the_operator_and_file(tmp_path, nodes, message) -> None:
    path = _save(nodes, {"k": [2.0]}, tmp_path / "bad.onnx")
    with pytest.raises(PolicyError, match=message) as info:
        read_layered_graph(path)
    assert "bad.onnx" in str(info.value)
