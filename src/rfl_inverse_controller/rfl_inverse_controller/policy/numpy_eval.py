"""A numpy evaluator of an exported controller's ONNX graph (issue 5: inference per step).

:class:`NumpyOnnxPolicy` reads the ``.onnx`` file's graph and initializers with ``onnx`` and
runs the same operators in the same order with numpy on float64: for one regressor vector this
avoids onnxruntime's per-call overhead (``docs/benchmarks.md`` holds the measured numbers). It
knows the operators the RFL export writes (``Mul``, ``Add``, ``Sub``, ``Gemm``, ``MatMul``,
``Sigmoid``, ``Tanh``, ``Relu``, ``Identity``); any other graph raises :class:`PolicyError`,
and :func:`numpy_policy` checks the result against onnxruntime on random regressors before it
is used. The two agree to round-off (float64 summation order), not bit for bit.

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
from rfl_inverse_controller.policy.onnx_export import INPUT_NAME, OUTPUT_NAME

__all__ = ["BACKENDS", "NumpyOnnxPolicy", "fast_policy", "make_policy", "numpy_policy"]

FloatArray = NDArray[np.float64]
BACKENDS = ("auto", "onnxruntime", "numpy")
#: Agreement required between the numpy evaluator and onnxruntime at load time (V).
CHECK_ATOL_V = 1e-9


def _sigmoid(z: FloatArray) -> FloatArray:
    with np.errstate(over="ignore"):  # exp(-z) -> inf gives the exact limit 0
        return 1.0 / (1.0 + np.exp(-z))


class NumpyOnnxPolicy:
    """Runs a small ONNX graph (the RFL export's operator set) with numpy, float64.

    Parameters
    ----------
    onnx_path
        The model file.
    regressor, name
        Carried for the callers that use an :class:`OnnxPolicy`-like object.
    """

    def __init__(self, onnx_path: str | Path, regressor: Any = None, name: str = "") -> None:
        import onnx
        from onnx import numpy_helper

        self.onnx_path = Path(onnx_path)
        self.regressor = regressor
        self.name = name or self.onnx_path.stem
        model = onnx.load(str(self.onnx_path))
        graph = model.graph
        consts: dict[str, FloatArray] = {
            init.name: np.asarray(numpy_helper.to_array(init), dtype=np.float64)
            for init in graph.initializer
        }
        if [i.name for i in graph.input if i.name not in consts] != [INPUT_NAME]:
            raise PolicyError(f"{self.onnx_path}: expected one input named '{INPUT_NAME}'")
        if [o.name for o in graph.output] != [OUTPUT_NAME]:
            raise PolicyError(f"{self.onnx_path}: expected one output named '{OUTPUT_NAME}'")
        self._program: list[tuple[Callable[..., FloatArray], tuple[Any, ...], str]] = []
        for node in graph.node:
            self._program.append(self._compile(node, consts))
        self._consts = consts
        self._layers = self._match_export(graph, consts)

    @staticmethod
    def _match_export(graph: Any, consts: dict[str, FloatArray]) -> Any:
        """The layers of a graph written by :func:`export_onnx`, or None for another graph.

        Pattern: ``Mul(in_scale), Add(in_offset), [Gemm(transB=1) [Sigmoid]]*, Add(one),
        Mul(out_half_span), Add(out_min)``; evaluated on 1-D vectors with ``W @ h + b``.
        """
        nodes = list(graph.node)
        ops = [n.op_type for n in nodes]
        if len(ops) < 6 or ops[:2] != ["Mul", "Add"] or ops[-3:] != ["Add", "Mul", "Add"]:
            return None
        try:
            scale = consts[nodes[0].input[1]].ravel()
            offset = consts[nodes[1].input[1]].ravel()
            one = float(consts[nodes[-3].input[1]].ravel()[0])
            half = float(consts[nodes[-2].input[1]].ravel()[0])
            out_min = float(consts[nodes[-1].input[1]].ravel()[0])
            layers = []
            i = 2
            while i < len(nodes) - 3:
                gemm = nodes[i]
                attrs = {a.name: a.i for a in gemm.attribute if a.name in ("transA", "transB")}
                if gemm.op_type != "Gemm" or attrs.get("transA", 0) or attrs.get("transB") != 1:
                    return None
                if any(a.name in ("alpha", "beta") and a.f != 1.0 for a in gemm.attribute):
                    return None
                W = np.ascontiguousarray(consts[gemm.input[1]])
                b = consts[gemm.input[2]].ravel() if len(gemm.input) > 2 else np.zeros(len(W))
                sigmoid = i + 1 < len(nodes) - 3 and nodes[i + 1].op_type == "Sigmoid"
                layers.append((W, b, sigmoid))
                i += 2 if sigmoid else 1
        except (KeyError, IndexError):
            return None
        if not layers or layers[-1][0].shape[0] != 1:
            return None
        return scale, offset, tuple(layers), one, half, out_min

    def _compile(
        self, node: Any, consts: dict[str, FloatArray]
    ) -> tuple[Callable[..., FloatArray], tuple[Any, ...], str]:
        op = node.op_type
        attrs = {a.name: a for a in node.attribute}
        args = tuple(consts.get(name, name) for name in node.input)
        out = node.output[0]
        if op == "Mul":
            return np.multiply, args, out
        if op == "Add":
            return np.add, args, out
        if op == "Sub":
            return np.subtract, args, out
        if op == "MatMul":
            return np.matmul, args, out
        if op == "Sigmoid":
            return _sigmoid, args, out
        if op == "Tanh":
            return np.tanh, args, out
        if op == "Relu":
            return (lambda z: np.maximum(z, 0.0)), args, out
        if op == "Identity":
            return (lambda z: z), args, out
        if op == "Gemm":
            alpha = attrs["alpha"].f if "alpha" in attrs else 1.0
            beta = attrs["beta"].f if "beta" in attrs else 1.0
            trans_a = attrs["transA"].i if "transA" in attrs else 0
            trans_b = attrs["transB"].i if "transB" in attrs else 0
            if alpha != 1.0 or beta != 1.0 or trans_a:
                raise PolicyError(f"{self.onnx_path}: Gemm with alpha/beta/transA not supported")
            a, b = args[0], args[1]
            c = args[2] if len(args) > 2 else 0.0
            if not isinstance(b, np.ndarray):
                raise PolicyError(f"{self.onnx_path}: Gemm weights must be initializers")
            bt = np.ascontiguousarray(b.T) if trans_b else b

            def gemm(x: FloatArray, _b: Any = None, _c: Any = None) -> FloatArray:
                return x @ bt + c

            return gemm, (a,), out
        raise PolicyError(f"{self.onnx_path}: operator {op} is not supported by the numpy backend")

    def batch(self, X: FloatArray) -> FloatArray:
        """Voltages (V) for a (batch, L) matrix of regressors."""
        env: dict[str, Any] = {INPUT_NAME: np.asarray(X, dtype=np.float64)}
        for fn, args, out in self._program:
            env[out] = fn(*[env[a] if isinstance(a, str) else a for a in args])
        return np.asarray(env[OUTPUT_NAME])[:, 0]

    def __call__(self, phi: FloatArray) -> float:
        """One voltage (V) for one regressor vector."""
        if self._layers is not None:
            scale, offset, layers, one, half, out_min = self._layers
            h = phi * scale + offset
            for W, b, sigmoid in layers:
                h = W @ h + b
                if sigmoid:
                    h = 1.0 / (1.0 + np.exp(-h))
            return (float(h[0]) + one) * half + out_min
        value = np.asarray(phi, dtype=np.float64).reshape(1, -1)
        env: dict[str, Any] = {INPUT_NAME: value}
        for fn, args, out in self._program:
            value = fn(*[env[a] if isinstance(a, str) else a for a in args])
            env[out] = value
        return float(env[OUTPUT_NAME][0, 0])


def numpy_policy(policy: OnnxPolicy, check: bool = True) -> NumpyOnnxPolicy:
    """The numpy evaluator of ``policy``'s ONNX file, checked against onnxruntime.

    Raises
    ------
    PolicyError
        If the graph uses an unsupported operator or the two disagree by more than
        ``CHECK_ATOL_V`` on random regressors.
    """
    fast = NumpyOnnxPolicy(policy.onnx_path, policy.regressor, policy.name)
    fast.sidecar = policy.sidecar  # type: ignore[attr-defined]
    if check:
        rng = np.random.default_rng(0)
        X = rng.normal(0.0, 10.0, size=(64, len(policy.regressor)))
        ref = policy.batch(X)
        with np.errstate(over="ignore"):
            got = fast.batch(X)
            one = np.array([fast(x) for x in X[:4]])
        if not (np.allclose(got, ref, rtol=0, atol=CHECK_ATOL_V)
                and np.allclose(one, ref[:4], rtol=0, atol=CHECK_ATOL_V)):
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
