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

from rfl_inverse_controller.policy.mlp import MlpError, MlpWeights, mapminmax_affine
from rfl_inverse_controller.policy.onnx_io import INPUT_NAME, IR_VERSION, OPSET, OUTPUT_NAME
from rfl_plant_sim.common.files import write_atomic

__all__ = ["INPUT_NAME", "IR_VERSION", "OPSET", "OUTPUT_NAME", "export_onnx"]


def export_onnx(weights: MlpWeights, path: str | Path, name: str = "rfl_controller") -> Path:
    """Write ``weights`` as an ONNX model at ``path`` and check it with the ONNX checker.

    Parameters
    ----------
    weights
        The network, its normalisation ranges included (inputs in the regressor's units, the
        output in V).
    path
        The ``.onnx`` file to write.
    name
        The graph's name.

    Returns
    -------
    Path
        ``path``.
    """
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
            raise MlpError(f"layer {i}: unsupported activation {act!r}")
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
    model.ir_version = IR_VERSION
    onnx.checker.check_model(model)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, model.SerializeToString())
    return path
