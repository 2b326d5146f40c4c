"""The input Jacobian ``du/dphi`` of a controller: analytic from its ONNX graph, or by differences.

For a graph that :func:`~rfl_inverse_controller.policy.onnx_graph.read_layered_graph` reads (every
MLP, LQR and PID the project exports), :class:`OnnxJacobian` runs the forward pass and carries
the Jacobian through it: ``Mul`` scales its rows, ``Gemm`` multiplies it by the weight, and the
activations multiply it by their derivative (``Sigmoid``: ``s (1 - s)``, ``Tanh``:
``1 - t^2``, ``Relu``: the 0/1 mask). Any other policy falls back to **central finite
differences** (step ``1e-5 max(1, |phi_i|)``). :func:`controller_jacobian` chooses and, when
both were computed, reports their largest difference.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.batch import as_batch
from rfl_inverse_controller.policy.errors import PolicyError
from rfl_inverse_controller.policy.onnx_graph import LayeredGraph, read_layered_graph

__all__ = [
    "ANALYTIC_CHECK_RTOL",
    "FD_RELATIVE_STEP",
    "JACOBIAN_METHODS",
    "OnnxJacobian",
    "controller_jacobian",
    "fd_jacobian",
]

FloatArray = NDArray[np.float64]

#: Relative step of the central differences, times ``max(1, |phi_i|)``.
FD_RELATIVE_STEP = 1e-5
#: Relative agreement required between the analytic forward pass and the policy's own output.
ANALYTIC_CHECK_RTOL = 1e-8
#: What :func:`controller_jacobian` accepts as ``method``.
JACOBIAN_METHODS = ("auto", "analytic", "fd")


class OnnxJacobian:
    """Forward pass and exact input Jacobian of an exported controller's layered graph.

    Parameters
    ----------
    graph
        The graph, or the ``.onnx`` file to read it from.

    Raises
    ------
    PolicyError
        If the file is not a graph :func:`read_layered_graph` reads.
    """

    def __init__(self, graph: LayeredGraph | str | Path) -> None:
        self.graph = graph if isinstance(graph, LayeredGraph) else read_layered_graph(graph)

    def value_and_jacobian(self, phi: FloatArray) -> tuple[float, FloatArray]:
        """``(u, du/dphi)`` at one regressor vector (raw units: V and V per regressor unit)."""
        h = np.asarray(phi, dtype=np.float64).ravel().copy()
        jac = np.eye(h.size)  # d h / d phi
        for step in self.graph.input_affine:
            c = np.broadcast_to(step.const, h.shape)
            if step.op == "Mul":
                h, jac = h * c, jac * c[:, None]
            else:
                h = h + c
        for layer in self.graph.layers:
            W = layer.weight
            h, jac = W @ h + layer.bias, W @ jac
            if layer.activation == "Sigmoid":
                h = 1.0 / (1.0 + np.exp(-h))
                jac = (h * (1.0 - h))[:, None] * jac
            elif layer.activation == "Tanh":
                h = np.tanh(h)
                jac = (1.0 - h * h)[:, None] * jac
            elif layer.activation == "Relu":
                mask = (h > 0).astype(np.float64)
                h, jac = h * mask, mask[:, None] * jac
        for op, value in self.graph.output_affine:
            c = np.broadcast_to(value, h.shape)
            if op == "Mul":
                h, jac = h * c, jac * c[:, None]
            else:
                h = h + c
        return float(h[0]), jac[0].copy()


def fd_jacobian(policy: Callable[[FloatArray], float], phi: FloatArray) -> FloatArray:
    """Central-difference ``du/dphi`` of ``policy`` at ``phi`` (step :data:`FD_RELATIVE_STEP`)."""
    phi = np.asarray(phi, dtype=np.float64)
    h = FD_RELATIVE_STEP * np.maximum(1.0, np.abs(phi))
    eye = np.diag(h)
    out = as_batch(policy)(np.vstack([phi + eye, phi - eye]))
    L = phi.size
    return np.asarray((out[:L] - out[L:]) / (2.0 * h))


_CACHE: dict[tuple[str, float], OnnxJacobian] = {}


def _cached(path: Path) -> OnnxJacobian:
    key = (str(path.resolve()), path.stat().st_mtime)
    if key not in _CACHE:
        _CACHE[key] = OnnxJacobian(path)
    return _CACHE[key]


def controller_jacobian(
    policy: Callable[[FloatArray], float], phi: FloatArray, method: str = "auto"
) -> tuple[FloatArray, str, float | None]:
    """``du/dphi`` at ``phi``: ``(J, method_used, analytic_vs_fd_max_abs)``.

    Parameters
    ----------
    policy
        Maps one regressor vector to a voltage, V; an exported policy has ``onnx_path``.
    phi
        The regressor vector, in the sidecar's units.
    method
        ``"analytic"`` (from the ONNX graph; an error if the graph is not understood or its
        forward pass disagrees with the policy), ``"fd"`` (central differences through the
        policy) or ``"auto"`` (analytic when possible, else fd).

    Returns
    -------
    tuple
        ``J`` (L,), the method used, and the largest ``|J_analytic - J_fd|`` when both were
        computed (else None).

    Raises
    ------
    PolicyError
        An unknown ``method``, or ``"analytic"`` on a policy without a readable graph.
    """
    if method not in JACOBIAN_METHODS:
        raise PolicyError(f"jacobian method must be auto, analytic or fd, got {method!r}")
    phi = np.asarray(phi, dtype=np.float64)
    fd = fd_jacobian(policy, phi)
    if method == "fd":
        return fd, "fd", None
    onnx_path = getattr(policy, "onnx_path", None)
    try:
        if onnx_path is None:
            raise PolicyError("the policy has no ONNX file")
        u, J = _cached(Path(onnx_path)).value_and_jacobian(phi)
        u_ref = float(policy(phi))
        if abs(u - u_ref) > ANALYTIC_CHECK_RTOL * max(1.0, abs(u_ref)):
            raise PolicyError(f"analytic forward pass gives {u!r} V, the policy {u_ref!r} V")
    except PolicyError:
        if method == "analytic":
            raise
        return fd, "fd", None
    return J, "analytic", float(np.max(np.abs(J - fd)))
