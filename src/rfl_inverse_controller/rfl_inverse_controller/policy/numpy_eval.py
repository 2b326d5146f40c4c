"""A numpy evaluator of an exported controller's ONNX graph (fast inference per step).

:class:`NumpyOnnxPolicy` reads the ``.onnx`` file with
:func:`~rfl_inverse_controller.policy.onnx_graph.read_layered_graph` and runs the same
operations in the same order with numpy on float64: for one regressor vector this avoids
onnxruntime's per-call overhead (``docs/benchmarks.md`` holds the measured numbers). A graph the
reader does not understand raises :class:`PolicyError`, and :func:`numpy_policy` checks the
result against onnxruntime on random regressors before it is used. The two agree to round-off
(float64 summation order), not bit for bit.

The controller node uses it with the parameter ``backend: numpy``; the offline simulator uses
it through :func:`fast_policy` when asked for speed.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.exported import OnnxPolicy, PolicyError
from rfl_inverse_controller.policy.onnx_graph import LayeredGraph, read_layered_graph

__all__ = ["BACKENDS", "CHECK_ATOL_V", "NumpyOnnxPolicy", "fast_policy", "make_policy",
           "numpy_policy"]

FloatArray = NDArray[np.float64]
BACKENDS = ("auto", "onnxruntime", "numpy")
#: Agreement required between the numpy evaluator and onnxruntime at load time (V).
CHECK_ATOL_V = 1e-9
#: Standard deviation of the random regressors of the load-time check (regressor units).
CHECK_REGRESSOR_STD = 10.0
#: Number of random regressors of the load-time check (the first few also one by one).
CHECK_SAMPLES = 64
CHECK_SINGLE_SAMPLES = 4

Activation = Callable[[FloatArray], FloatArray]


def _sigmoid(z: FloatArray) -> FloatArray:
    return 1.0 / (1.0 + np.exp(-z))


def _sigmoid_quiet(z: FloatArray) -> FloatArray:
    with np.errstate(over="ignore"):  # exp(-z) -> inf gives the exact limit 0
        return _sigmoid(z)


def _relu(z: FloatArray) -> FloatArray:
    return np.maximum(z, 0.0)


#: Per activation: the function for one vector and the one for a batch (None: identity).
_ACTIVATIONS: dict[str, tuple[Activation | None, Activation | None]] = {
    "Sigmoid": (_sigmoid, _sigmoid_quiet),
    "Tanh": (np.tanh, np.tanh),
    "Relu": (_relu, _relu),
    "Identity": (None, None),
}
_ELEMENTWISE = {"Mul": np.multiply, "Add": np.add}


class NumpyOnnxPolicy:
    """Runs an exported controller's layered graph with numpy, float64.

    Parameters
    ----------
    onnx_path
        The model file.
    regressor, name
        Carried for the callers that use an :class:`OnnxPolicy`-like object.
    """

    def __init__(self, onnx_path: str | Path, regressor: Any = None, name: str = "") -> None:
        self.onnx_path = Path(onnx_path)
        self.regressor = regressor
        self.name = name or self.onnx_path.stem
        self.sidecar: Any = None
        self.graph: LayeredGraph = read_layered_graph(self.onnx_path)
        self._input = [(_ELEMENTWISE[e.op], e.const) for e in self.graph.input_affine]
        self._layers = [(layer.weight, layer.bias, *_ACTIVATIONS[layer.activation])
                        for layer in self.graph.layers]
        # the batch form multiplies rows by a C-contiguous (in, out) copy, as the ONNX Gemm does
        self._layers_t = [np.ascontiguousarray(layer.weight.T) for layer in self.graph.layers]
        self._output = [(op == "Mul", value) for op, value in self.graph.output_affine]

    def batch(self, X: FloatArray) -> FloatArray:
        """Voltages (V) for a (batch, L) matrix of regressors."""
        h = np.asarray(X, dtype=np.float64)
        for fn, const in self._input:
            h = fn(h, const)
        for (_w, b, _one, act), wt in zip(self._layers, self._layers_t):
            h = h @ wt + b
            if act is not None:
                h = act(h)
        for is_mul, value in self._output:
            h = h * value if is_mul else h + value
        return np.asarray(h[:, 0])

    def __call__(self, phi: FloatArray) -> float:
        """One voltage (V) for one regressor vector."""
        h = phi
        for fn, const in self._input:
            h = fn(h, const)
        for w, b, act, _batch in self._layers:
            h = w @ h + b
            if act is not None:
                h = act(h)
        y = float(h[0])
        for is_mul, value in self._output:
            y = y * value if is_mul else y + value
        return y


def numpy_policy(policy: OnnxPolicy, check: bool = True) -> NumpyOnnxPolicy:
    """The numpy evaluator of ``policy``'s ONNX file, checked against onnxruntime.

    Raises
    ------
    PolicyError
        If the graph is not one :func:`read_layered_graph` reads, or the two disagree by more
        than ``CHECK_ATOL_V`` on random regressors.
    """
    fast = NumpyOnnxPolicy(policy.onnx_path, policy.regressor, policy.name)
    fast.sidecar = policy.sidecar
    if check:
        rng = np.random.default_rng(0)
        X = rng.normal(0.0, CHECK_REGRESSOR_STD, size=(CHECK_SAMPLES, len(policy.regressor)))
        ref = policy.batch(X)
        with np.errstate(over="ignore"):
            got = fast.batch(X)
            one = np.array([fast(x) for x in X[:CHECK_SINGLE_SAMPLES]])
        if not (np.allclose(got, ref, rtol=0, atol=CHECK_ATOL_V)
                and np.allclose(one, ref[:CHECK_SINGLE_SAMPLES], rtol=0, atol=CHECK_ATOL_V)):
            raise PolicyError(f"{policy.onnx_path}: numpy evaluation disagrees with onnxruntime")
    return fast


def make_policy(policy: OnnxPolicy, backend: str) -> Callable[[FloatArray], float]:
    """``policy`` itself (``onnxruntime``), its checked numpy evaluator (``numpy``), or the
    numpy evaluator where the graph allows and onnxruntime otherwise (``auto``).
    """
    if backend == "auto":
        return fast_policy(policy)
    if backend == "onnxruntime":
        return policy
    if backend == "numpy":
        return numpy_policy(policy)
    raise PolicyError(f"backend must be one of {BACKENDS}, got {backend!r}")


def fast_policy(policy: Any) -> Callable[[FloatArray], float]:
    """The numpy evaluator for an :class:`OnnxPolicy` when its graph allows, else ``policy``."""
    if isinstance(policy, OnnxPolicy):
        try:
            return numpy_policy(policy)
        except PolicyError:
            return policy
    return policy
