"""Export a layered controller (an MLP, or a linear law as a one-layer MLP) to ONNX.

The graph computes, in float64, for a batch of raw regressors ``X`` (batch, L) in the
sidecar's units::

    Xn = X * scale + offset                 # mapminmax to [-1, 1] (inside the graph)
    h  = act_l(h W_l^T + b_l)               # Gemm per layer, Sigmoid for 'logsig'
    u  = (h + 1) * (out_max - out_min) / 2 + out_min    # inverse mapminmax, volts

Input ``regressor`` (dynamic batch × L), output ``voltage`` (batch × 1). The graph is built
with ``onnx.helper`` from the numpy weights, so exporting needs no torch.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from rfl_inverse_controller.policy.mlp import MlpWeights

__all__ = ["INPUT_NAME", "OPSET", "OUTPUT_NAME", "export_onnx", "mapminmax_affine"]

INPUT_NAME = "regressor"
OUTPUT_NAME = "voltage"
OPSET = 17


def mapminmax_affine(x_min: np.ndarray, x_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(scale, offset)`` with ``x * scale + offset`` mapping [x_min, x_max] to [-1, 1].

    A constant training input (``x_max == x_min``) uses a range of 1, as MATLAB's mapminmax
    and :func:`rfl_inverse_controller.policy.mlp.mapminmax` do.
    """
    x_min = np.asarray(x_min, dtype=np.float64)
    x_max = np.asarray(x_max, dtype=np.float64)
    span = x_max - x_min
    scale = 2.0 / np.where(span == 0.0, 1.0, span)
    offset = -1.0 - x_min * scale
    return scale, offset


def export_onnx(weights: MlpWeights, path: str | Path, name: str = "rfl_controller") -> Path:
    """Write ``weights`` as an ONNX model at ``path`` and check it with the ONNX checker."""
    path = Path(path)
    scale, offset = mapminmax_affine(weights.input_min, weights.input_max)
    inits = [
        numpy_helper.from_array(scale.reshape(1, -1), "in_scale"),
        numpy_helper.from_array(offset.reshape(1, -1), "in_offset"),
    ]
    nodes = [
        helper.make_node("Mul", [INPUT_NAME, "in_scale"], ["x_scaled"]),
        helper.make_node("Add", ["x_scaled", "in_offset"], ["h0"]),
    ]
    h = "h0"
    for i, (W, b, act) in enumerate(
        zip(weights.weights, weights.biases, weights.activations, strict=True)
    ):
        inits += [
            numpy_helper.from_array(np.asarray(W, dtype=np.float64), f"W{i}"),
            numpy_helper.from_array(np.asarray(b, dtype=np.float64).ravel(), f"b{i}"),
        ]
        z = f"z{i + 1}"
        nodes.append(helper.make_node("Gemm", [h, f"W{i}", f"b{i}"], [z], transB=1))
        if act == "logsig":
            h = f"h{i + 1}"
            nodes.append(helper.make_node("Sigmoid", [z], [h]))
        elif act == "linear":
            h = z
        else:
            raise ValueError(f"layer {i}: unsupported activation {act!r}")
    half_span = (float(weights.output_max) - float(weights.output_min)) / 2.0
    inits += [
        numpy_helper.from_array(np.array([1.0]), "one"),
        numpy_helper.from_array(np.array([half_span]), "out_half_span"),
        numpy_helper.from_array(np.array([float(weights.output_min)]), "out_min"),
    ]
    nodes += [
        helper.make_node("Add", [h, "one"], ["y_shift"]),
        helper.make_node("Mul", ["y_shift", "out_half_span"], ["y_scaled"]),
        helper.make_node("Add", ["y_scaled", "out_min"], [OUTPUT_NAME]),
    ]
    n_in = int(np.asarray(weights.weights[0]).shape[1])
    graph = helper.make_graph(
        nodes,
        name,
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.DOUBLE, ["batch", n_in])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.DOUBLE, ["batch", 1])],
        initializer=inits,
    )
    model = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="rfl-hil"
    )
    model.ir_version = 8
    onnx.checker.check_model(model)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save_model(model, str(path))
    return path
