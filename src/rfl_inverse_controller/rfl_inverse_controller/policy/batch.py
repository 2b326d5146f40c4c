"""A policy's batch form: many regressor vectors at once."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.onnx_graph import read_layered_graph

__all__ = ["BatchPolicy", "as_batch"]

FloatArray = NDArray[np.float64]


def as_batch(policy: Callable[[FloatArray], float]) -> Callable[[FloatArray], FloatArray]:
    """``policy.batch`` where the policy has one, else ``policy`` applied row by row.

    Parameters
    ----------
    policy
        Maps one regressor vector (the sidecar's units) to a voltage, V.

    Returns
    -------
    callable
        Maps a (batch, L) matrix of regressors to (batch,) voltages, V.
    """
    if hasattr(policy, "batch"):
        return policy.batch  # type: ignore[no-any-return]
    return lambda X: np.array([float(policy(row)) for row in np.atleast_2d(X)])


def _torch() -> Any:
    """Torch on one thread, or None where it is not installed."""
    try:
        import torch
    except ImportError:
        return None
    torch.set_num_threads(1)
    return torch


class BatchPolicy:
    """An exported controller evaluated on (P, L) blocks of regressors, float64.

    Built from the one reader of the exported graph
    (:func:`~rfl_inverse_controller.policy.onnx_graph.read_layered_graph`). The input
    normalisation is folded into the first layer. The layers' products run in numpy (BLAS),
    their activations in place on torch where it is installed (its vectorised ``exp`` makes
    the sigmoid layers several times faster than numpy's on wide batches), else in numpy.
    Measured on a (1024, 16) block of S200: 315 µs against 378 µs with torch's ``addmm`` for the
    products too. The voltages agree with the single-vector evaluator to round-off (about
    1e-13 V), not bit for bit.
    """

    def __init__(self, onnx_path: str | Path) -> None:
        graph = read_layered_graph(onnx_path)
        scale = np.ones(graph.n_inputs)
        offset = np.zeros(graph.n_inputs)
        for step in graph.input_affine:
            if step.op == "Mul":
                scale, offset = scale * step.const, offset * step.const
            else:
                offset = offset + step.const
        first = graph.layers[0]
        weights = [first.weight * scale] + [layer.weight for layer in graph.layers[1:]]
        biases = [first.bias + first.weight @ offset] + [layer.bias for layer in graph.layers[1:]]
        self.activations = tuple(layer.activation for layer in graph.layers)
        self.output_affine = graph.output_affine
        self._torch = _torch()
        self._weights_t = [np.ascontiguousarray(w.T) for w in weights]
        self._biases = [np.ascontiguousarray(b) for b in biases]

    def __call__(self, X: FloatArray) -> FloatArray:
        """Voltages (V), (P,), for a (P, L) block of regressors in the sidecar's units."""
        torch = self._torch
        h = np.asarray(X, dtype=np.float64)
        for w, b, act in zip(self._weights_t, self._biases, self.activations):
            h = h @ w
            h += b
            if act == "Sigmoid":
                if torch is not None:
                    torch.sigmoid_(torch.from_numpy(h))
                else:
                    with np.errstate(over="ignore"):
                        h = 1.0 / (1.0 + np.exp(-h))
            elif act == "Tanh":
                np.tanh(h, out=h)
            elif act == "Relu":
                np.maximum(h, 0.0, out=h)
        y = h[:, 0]
        for op, value in self.output_affine:
            y = y * value if op == "Mul" else y + value
        return y
