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
    normalisation is folded into the first layer. The chain runs feature-major: each layer is
    ``W h + b`` on an (H, P) block, the block's columns the loops, so every product has the
    batch as its long, contiguous dimension (S200 on 1024 loops: 319 µs a call against 375 µs
    with the loops as rows, R200 80 against 90 µs; medians of 15 alternating runs). A (P, L)
    input that is the transpose of an (L, P) block (:meth:`BatchRegressorWindow.vectors`)
    enters without a copy.

    Where torch is installed the whole chain runs there on one thread (``addmm`` per layer,
    the activation in place, into buffers kept per batch size), else in numpy. One thread,
    because the batch is one task of a Monte-Carlo or a training run and the cores run other
    tasks: numpy's products go to OpenBLAS, whose threads spin against every other process of
    the machine; on the shared 2-core host a (1024, 16) block of S200 took 1.2 ms with them
    and 0.26 ms on one thread (measured in one run). The voltages agree with the single-vector
    evaluator to round-off (about 1e-13 V), not bit for bit.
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
        # feature-major: (out, in) weights and (out, 1) bias columns
        self._weights = [np.ascontiguousarray(w) for w in weights]
        self._biases = [np.ascontiguousarray(b).reshape(-1, 1) for b in biases]
        self._buffers: dict[int, list[Any]] = {}
        if self._torch is not None:
            self._tw = [self._torch.from_numpy(w) for w in self._weights]
            self._tb = [self._torch.from_numpy(b) for b in self._biases]

    def __call__(self, X: FloatArray) -> FloatArray:
        """Voltages (V), (P,), for a (P, L) block of regressors in the sidecar's units."""
        h = np.asarray(X, dtype=np.float64)
        if h.ndim != 2 or h.shape[1] != self._weights[0].shape[1]:
            raise ValueError(f"regressors must have shape (P, {self._weights[0].shape[1]}), "
                             f"got {h.shape}")
        if self._torch is None:
            return self._numpy(h)
        torch = self._torch
        size = h.shape[0]
        buffers = self._buffers.get(size)
        if buffers is None:  # one output per layer, reused by every call of this batch size
            buffers = [torch.empty((w.shape[0], size), dtype=torch.float64) for w in self._tw]
            self._buffers = {size: buffers}
        if any(stride < 0 for stride in h.strides):
            h = np.ascontiguousarray(h)
        t = torch.from_numpy(h).T  # (L, P): a view
        for w, b, act, out in zip(self._tw, self._tb, self.activations, buffers):
            t = torch.addmm(b, w, t, out=out)
            if act == "Sigmoid":
                t.sigmoid_()
            elif act == "Tanh":
                t.tanh_()
            elif act == "Relu":
                t.relu_()
        return self._output(t.numpy()[0])

    def _numpy(self, X: FloatArray) -> FloatArray:
        """The chain in numpy (no torch)."""
        h = X.T
        for w, b, act in zip(self._weights, self._biases, self.activations):
            h = w @ h
            h += b
            if act == "Sigmoid":
                with np.errstate(over="ignore"):
                    h = 1.0 / (1.0 + np.exp(-h))
            elif act == "Tanh":
                np.tanh(h, out=h)
            elif act == "Relu":
                np.maximum(h, 0.0, out=h)
        return self._output(h[0])

    def _output(self, y: FloatArray) -> FloatArray:
        """The output affine on the last layer's (P,) row: a new array."""
        for op, value in self.output_affine:
            y = y * value if op == "Mul" else y + value
        return y if self.output_affine else y.copy()
