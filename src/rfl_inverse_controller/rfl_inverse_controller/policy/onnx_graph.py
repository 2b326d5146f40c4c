"""The one reader of an exported controller's ONNX graph: a plain layered description.

:func:`read_layered_graph` walks the graph from its input ``regressor`` to its output
``voltage`` as a single chain and returns a :class:`LayeredGraph`:

* ``input_affine``: the element-wise ``Mul`` / ``Add`` by constants before the first layer
  (the export's ``mapminmax`` normalisation, ``x * in_scale + in_offset``);
* ``layers``: one :class:`DenseLayer` per ``Gemm`` or ``MatMul`` by a constant, with the
  element-wise activation that follows it (``Sigmoid``, ``Tanh``, ``Relu``; ``Identity`` or
  none is ``"Identity"``);
* ``output_affine``: the element-wise ``Mul`` / ``Add`` by scalar constants after the last layer
  (the export's inverse ``mapminmax``, ``(h + 1) * out_half_span + out_min``).

``Sub`` by a constant becomes ``Add`` of its negation (``c - h`` becomes ``Mul(-1), Add(c)``);
both are exact in floating point. ``Gemm`` folds ``alpha`` into the weight and ``beta`` into the
bias (``transA`` must be 0). Any other operator or structure raises :class:`PolicyError` naming
the operator and the file. The numpy evaluator
(:mod:`rfl_inverse_controller.policy.numpy_eval`) and the analytic Jacobian
(:mod:`rfl_inverse_controller.policy.jacobian`) are both built on this description.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.errors import PolicyError
from rfl_inverse_controller.policy.onnx_io import INPUT_NAME, OUTPUT_NAME
from rfl_inverse_controller.policy.onnx_proto import attribute_value, read_model, tensor_array

__all__ = [
    "ACTIVATIONS",
    "ELEMENTWISE_OPS",
    "DenseLayer",
    "Elementwise",
    "LayeredGraph",
    "check_finite_constants",
    "read_layered_graph",
]

FloatArray = NDArray[np.float64]

#: Element-wise activations a layer may end with (ONNX operator names).
ACTIVATIONS = ("Sigmoid", "Tanh", "Relu", "Identity")
#: Element-wise operations by a constant, after ``Sub`` is rewritten as ``Add``.
ELEMENTWISE_OPS = ("Mul", "Add")
_LINEAR_OPS = ("Gemm", "MatMul")
_CONSTANT_OPS = ("Mul", "Add", "Sub")
#: The attributes of a ``Constant`` node that hold numbers.
_CONSTANT_VALUE_ATTRIBUTES = ("value", "value_float", "value_floats")


@dataclass(frozen=True)
class Elementwise:
    """``h -> h * const`` (``op = "Mul"``) or ``h -> h + const`` (``op = "Add"``).

    ``const`` is 1-D (raveled) and broadcasts against ``h``.
    """

    op: str
    const: FloatArray


@dataclass(frozen=True)
class DenseLayer:
    """``h -> activation(weight @ h + bias)``.

    Attributes
    ----------
    weight
        (out, in), C-contiguous, in the units the previous stage produces.
    bias
        (out,).
    activation
        One of :data:`ACTIVATIONS`.
    """

    weight: FloatArray
    bias: FloatArray
    activation: str


@dataclass(frozen=True)
class LayeredGraph:
    """An exported controller graph as input affine map, dense layers and output affine map.

    Attributes
    ----------
    path
        The ``.onnx`` file it was read from.
    input_affine
        Element-wise operations on the raw regressor (deg, deg/s, V), in order.
    layers
        The dense layers, in order; the last has one output.
    output_affine
        ``(op, value)`` pairs (``op`` in :data:`ELEMENTWISE_OPS`, ``value`` a float) applied to
        the last layer's single output, in order; the result is the voltage, V.
    """

    path: Path
    input_affine: tuple[Elementwise, ...]
    layers: tuple[DenseLayer, ...]
    output_affine: tuple[tuple[str, float], ...]

    @property
    def n_inputs(self) -> int:
        """The regressor length the first layer takes."""
        return int(self.layers[0].weight.shape[1])


def check_finite_constants(graph: Any, where: str | Path) -> None:
    """Refuse a graph whose initializers or ``Constant`` nodes hold NaN or inf.

    Parameters
    ----------
    graph
        The ``GraphProto`` (:func:`~rfl_inverse_controller.policy.onnx_proto.read_model`, or
        ``onnx``'s own).
    where
        The file, for the message; its folder holds any external data.

    Raises
    ------
    PolicyError
        Naming the file and the first initializer (or ``Constant`` node's output) that holds a
        non-finite value.
    """
    base_dir = Path(where).parent

    def finite(values: Any) -> bool:
        array = np.asarray(values)
        return array.dtype.kind not in "fc" or bool(np.all(np.isfinite(array)))

    for init in graph.initializer:
        if not finite(tensor_array(init, base_dir)):
            raise PolicyError(f"{where}: initializer '{init.name}' holds non-finite values")
    for node in graph.node:
        if node.op_type != "Constant":
            continue
        for attr in node.attribute:
            if attr.name not in _CONSTANT_VALUE_ATTRIBUTES:
                continue
            if not finite(attribute_value(attr, base_dir)):
                raise PolicyError(f"{where}: Constant node '{node.output[0]}' holds "
                                  "non-finite values")


def _constant_op(
    node: Any, current: str, inits: dict[str, FloatArray], where: str
) -> list[Elementwise]:
    """``Mul`` / ``Add`` / ``Sub`` of ``current`` and one initializer, as :class:`Elementwise`."""
    others = [name for name in node.input if name != current]
    if len(node.input) != 2 or len(others) != 1 or others[0] not in inits:
        raise PolicyError(f"{where}: {node.op_type} must combine the chain with one constant")
    const = inits[others[0]].ravel()
    if node.op_type != "Sub":
        return [Elementwise(node.op_type, const)]
    if node.input[0] == current:  # h - c == h + (-c) exactly
        return [Elementwise("Add", -const)]
    return [Elementwise("Mul", -np.ones(1)), Elementwise("Add", const)]  # c - h


def _linear_op(
    node: Any, current: str, inits: dict[str, FloatArray], where: str
) -> tuple[FloatArray, FloatArray]:
    """``(weight (out, in), bias (out,))`` of a ``Gemm`` or ``MatMul`` by constants."""
    if node.input[0] != current or any(name not in inits for name in node.input[1:]):
        raise PolicyError(f"{where}: {node.op_type} must take the chain first and constants after")
    attrs = {a.name: attribute_value(a) for a in node.attribute}
    if node.op_type == "MatMul":
        weight = np.ascontiguousarray(inits[node.input[1]].T)
        return weight, np.zeros(weight.shape[0])
    if attrs.get("transA", 0):
        raise PolicyError(f"{where}: Gemm with transA is not supported")
    stored = inits[node.input[1]]
    oriented = stored if attrs.get("transB", 0) else stored.T
    weight = np.ascontiguousarray(float(attrs.get("alpha", 1.0)) * oriented)
    bias = (inits[node.input[2]].ravel() if len(node.input) > 2
            else np.zeros(weight.shape[0]))
    return weight, float(attrs.get("beta", 1.0)) * bias


def read_layered_graph(onnx_path: str | Path) -> LayeredGraph:
    """Read an exported controller's ONNX graph into a :class:`LayeredGraph`.

    Parameters
    ----------
    onnx_path
        The ``.onnx`` file (input ``regressor``, output ``voltage``, float64).

    Returns
    -------
    LayeredGraph
        Its affine input map, dense layers and affine output map.

    Raises
    ------
    PolicyError
        Naming the file and the operator: an operator other than ``Mul``, ``Add``, ``Sub``,
        ``Gemm``, ``MatMul``, ``Sigmoid``, ``Tanh``, ``Relu``, ``Identity``; a node off the
        single chain; inputs or outputs other than the export's; no layer, or more than one
        output; an initializer that holds NaN or inf.
    """
    path = Path(onnx_path)
    where = str(path)
    graph = read_model(path).graph
    check_finite_constants(graph, where)
    inits = {i.name: np.asarray(tensor_array(i, path.parent), dtype=np.float64)
             for i in graph.initializer}
    if [i.name for i in graph.input if i.name not in inits] != [INPUT_NAME]:
        raise PolicyError(f"{where}: expected one input named '{INPUT_NAME}'")
    if [o.name for o in graph.output] != [OUTPUT_NAME]:
        raise PolicyError(f"{where}: expected one output named '{OUTPUT_NAME}'")
    input_affine: list[Elementwise] = []
    layers: list[DenseLayer] = []
    trailing: list[Elementwise] = []
    current = INPUT_NAME
    for node in graph.node:
        op = node.op_type
        if current not in node.input:
            raise PolicyError(f"{where}: node {op} is off the main chain")
        if len(node.output) != 1:
            raise PolicyError(f"{where}: node {op} has several outputs")
        if op in _CONSTANT_OPS:
            (trailing if layers else input_affine).extend(
                _constant_op(node, current, inits, where))
        elif op in _LINEAR_OPS:
            if trailing:
                raise PolicyError(f"{where}: {trailing[0].op} between two layers is not "
                                  "supported")
            weight, bias = _linear_op(node, current, inits, where)
            layers.append(DenseLayer(weight, bias, "Identity"))
        elif op in ACTIVATIONS and len(node.input) == 1:
            if op != "Identity":
                if not layers or trailing or layers[-1].activation != "Identity":
                    raise PolicyError(f"{where}: {op} must follow a Gemm or MatMul directly")
                last = layers[-1]
                layers[-1] = DenseLayer(last.weight, last.bias, op)
        else:
            raise PolicyError(f"{where}: operator {op} is not supported")
        current = node.output[0]
    if current != OUTPUT_NAME:
        raise PolicyError(f"{where}: the chain does not end at the graph output")
    if not layers:
        raise PolicyError(f"{where}: no Gemm or MatMul layer")
    if layers[-1].weight.shape[0] != 1:
        raise PolicyError(f"{where}: the graph has {layers[-1].weight.shape[0]} outputs, "
                          "expected 1")
    if any(e.const.size != 1 for e in trailing):
        raise PolicyError(f"{where}: the output map must use scalar constants")
    output_affine = tuple((e.op, float(e.const[0])) for e in trailing)
    return LayeredGraph(path, tuple(input_affine), tuple(layers), output_affine)
