"""An exported controller is checked completely at load: output name and width, finite weights,
a finite voltage at a zero regressor.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from rfl_inverse_controller.policy.exported import (
    OnnxPolicy,
    PolicyError,
    Sidecar,
    models_dir,
    write_sidecar,
)
from rfl_inverse_controller.policy.onnx_export import INPUT_NAME, IR_VERSION, OPSET, OUTPUT_NAME
from rfl_inverse_controller.policy.regressor import PAPER_REGRESSOR

N_IN = len(PAPER_REGRESSOR)
SHIPPED_MODELS = 11


def _controller(
    folder: Path,
    *,
    weight: np.ndarray | None = None,
    bias: np.ndarray | None = None,
    output_name: str = OUTPUT_NAME,
    output_shape: list[int | str] | None = None,
    tail: str | None = None,
) -> Path:
    """Write ``m.onnx`` (one Gemm, optionally followed by the unary ``tail``) and ``m.json``."""
    weight = np.full((1, N_IN), 0.1) if weight is None else weight
    bias = np.zeros(weight.shape[0]) if bias is None else bias
    gemm_out = "z" if tail else output_name
    nodes = [helper.make_node("Gemm", [INPUT_NAME, "W", "b"], [gemm_out], transB=1)]
    if tail:
        nodes.append(helper.make_node(tail, ["z"], [output_name]))
    graph = helper.make_graph(
        nodes, "g",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.DOUBLE, ["batch", N_IN])],
        [helper.make_tensor_value_info(output_name, TensorProto.DOUBLE,
                                       output_shape or ["batch", 1])],
        initializer=[numpy_helper.from_array(weight, "W"), numpy_helper.from_array(bias, "b")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = IR_VERSION
    onnx.save_model(model, str(folder / "m.onnx"))
    return write_sidecar(Sidecar("m", "mlp_inverse", "m.onnx", PAPER_REGRESSOR),
                         folder / "m.json")


def _refused(sidecar: Path, message: str) -> None:
    with pytest.raises(PolicyError) as info:
        OnnxPolicy(sidecar)
    text = str(info.value)
    assert "\n" not in text
    assert text == f"{sidecar.parent / 'm.onnx'}: {message}", text


def test_a_well_formed_controller_loads(tmp_path) -> None:
    policy = OnnxPolicy(_controller(tmp_path))
    assert policy(np.ones(N_IN)) == pytest.approx(0.1 * N_IN)


def test_an_output_not_named_voltage_is_refused(tmp_path) -> None:
    _refused(_controller(tmp_path, output_name="volts"),
             f"expected one output named '{OUTPUT_NAME}', got 'volts'")


def test_a_fixed_output_width_other_than_one_is_refused(tmp_path) -> None:
    sidecar = _controller(tmp_path, weight=np.full((2, N_IN), 0.1), output_shape=["batch", 2])
    _refused(sidecar, f"output '{OUTPUT_NAME}' has shape ['batch', 2], expected batch x 1")


def test_a_symbolic_width_inferred_wider_than_one_is_refused(tmp_path) -> None:
    sidecar = _controller(tmp_path, weight=np.full((2, N_IN), 0.1), output_shape=["batch", "n"])
    _refused(sidecar, f"output '{OUTPUT_NAME}' has shape ['batch', 2], expected batch x 1")


def test_a_symbolic_batch_is_fine(tmp_path) -> None:
    policy = OnnxPolicy(_controller(tmp_path, output_shape=["n", 1]))
    assert policy.batch(np.zeros((3, N_IN))).shape == (3,)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_initializer_is_refused(tmp_path, bad: float) -> None:
    weight = np.full((1, N_IN), 0.1)
    weight[0, 3] = bad
    _refused(_controller(tmp_path, weight=weight),
             "initializer 'W' holds non-finite values")


def test_a_non_finite_voltage_at_a_zero_regressor_is_refused(tmp_path) -> None:
    _refused(_controller(tmp_path, tail="Reciprocal"),
             "the voltage at a zero regressor is inf, expected a finite value")


def test_every_shipped_model_loads() -> None:
    sidecars = sorted(models_dir().glob("*.json"))
    assert len(sidecars) == SHIPPED_MODELS
    for sidecar in sidecars:
        policy = OnnxPolicy(sidecar)
        assert np.isfinite(policy(np.zeros(len(policy.regressor))))


def test_messages_are_one_line_and_name_the_file(tmp_path) -> None:
    sidecar = _controller(tmp_path, bias=np.array([np.nan]))
    with pytest.raises(PolicyError, match=re.escape(str(tmp_path / "m.onnx")) + ".*'b'"):
        OnnxPolicy(sidecar)
