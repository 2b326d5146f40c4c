"""Levenberg-Marquardt training of single-output MLPs with MATLAB ``trainlm`` semantics (float64).

The algorithm follows MATLAB's ``trainlm`` (Neural Network Toolbox, 2012+ code base) step by step:

* **Normalisation** (``mapminmax`` on inputs and output, to [-1, 1]).  MATLAB computes the ranges
  in ``configure`` from *all* samples before the data division; that is the default here
  (``LMConfig.normalise_on = "all"``); ``"train"`` uses the training samples only.
* **Division** (``dividerand``): a random permutation drawn from ``seed``; the validation and
  test counts are ``round(ratio N)`` (half away from zero), the training set takes the rest.
* **Initialisation**: :func:`rfl_inverse_controller.training.initialisation.init_weights`
  (Nguyen-Widrow for the ``logsig`` layers, ``rands`` for the linear output layer, as
  ``initnw`` does).
* **Performance**: the mean squared error.  By default (``LMConfig.performance = "normalised"``)
  it is the MSE of the *normalised* output, the project's reading of the paper; ``"raw"`` gives
  MATLAB's default (``performParam.normalization = 'none'``): the MSE in V² on the raw output,
  which equals the normalised MSE times ``((output_max - output_min) / 2)²``.  The choice scales
  the goal, the gradient and the effective ``mu``; the reported ``mse_v2`` and
  ``mse_normalised`` of :class:`TrainResult` are always both given.
* **Epoch** ``k`` (``nnCalcLib.perfsJEJJ``): with ``e = t - y`` over the ``N`` training samples
  and ``J = dy/dw`` (one row per sample), ``jj = JᵀJ / N``, ``je = Jᵀe / N`` and
  ``gradient = 2 ‖je‖`` (the norm of the MSE gradient).  The step solves
  ``(jj + mu I) dw = je``; if it is solvable (Cholesky succeeds and the reciprocal condition
  number is at least machine epsilon, the test behind MATLAB's "nearly singular" warning) and
  the training performance strictly decreases, it is accepted and ``mu = max(mu mu_dec, 1e-20)``;
  otherwise ``mu *= mu_inc`` and the step is retried while ``mu <= mu_max``.
* **Stopping**, checked before each epoch in MATLAB's order: performance ``<= goal``, epoch
  ``== epochs``, elapsed time ``>= time_limit_s``, gradient ``<= min_grad``, ``mu >= mu_max``,
  validation failures ``>= max_fail``.  A validation failure is an epoch whose validation
  performance is *greater* than the best so far (equal does not count, a new best resets the
  count; ``nntraining.validation``).  Whatever the reason, the returned weights are those of
  the best validation epoch (``best_epoch``: the number of LM updates behind them; without a
  validation set, the best training epoch).

Scale: ``J`` is never held whole.  It is filled analytically (back-propagation of the single
output through the layers, one batched outer product per layer) chunk by chunk into a reused
``(chunk, P)`` buffer, and ``JᵀJ`` is accumulated with float64 GEMMs (``addmm``) over the upper
block triangle only (column blocks of about :data:`JTJ_BLOCK_COLUMNS`), then mirrored.
Memory is ``O(chunk P + P² + N n_in)``.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(1)
>>> X = rng.uniform(-1, 1, size=(400, 2))
>>> y = np.sin(2 * X[:, 0]) + X[:, 1] ** 2
>>> result = train_lm(X, y, hidden=(6,), seed=0, config=LMConfig(epochs=50))
>>> result.mse_normalised["train"] < 1e-3
True
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.linalg.lapack
import torch
from numpy.typing import ArrayLike, NDArray

from rfl_inverse_controller.policy.mlp import (
    MAPMINMAX_YMAX,
    MAPMINMAX_YMIN,
    MlpError,
    MlpWeights,
    mapminmax,
    mapminmax_ranges,
    mapminmax_reverse,
)
from rfl_inverse_controller.training.initialisation import init_weights
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.numeric import finite_or_none

__all__ = [
    "JTJ_BLOCK_COLUMNS",
    "MU_FLOOR",
    "RCOND_MIN",
    "STOP_EPOCHS",
    "STOP_GOAL",
    "STOP_MIN_GRAD",
    "STOP_MU_MAX",
    "STOP_TIME",
    "STOP_VALIDATION",
    "EpochLog",
    "LMConfig",
    "LMError",
    "TrainResult",
    "jtj_flops",
    "jtj_jte",
    "output_jacobian",
    "split_indices",
    "torch_forward",
    "train_lm",
]

FloatArray = NDArray[np.float64]

#: Target column-block width of the upper-triangular JᵀJ accumulation (GEMM-efficient size).
JTJ_BLOCK_COLUMNS: int = 256

#: Lower bound of mu after a successful step (MATLAB ``max(mu*mu_dec, 1e-20)``).
MU_FLOOR: float = 1e-20

#: Reciprocal condition number below which a step counts as singular (MATLAB mldivide warning).
RCOND_MIN: float = float(np.finfo(np.float64).eps)

STOP_GOAL = "Performance goal met."
STOP_EPOCHS = "Maximum epoch reached."
STOP_TIME = "Maximum time elapsed."
STOP_MIN_GRAD = "Minimum gradient reached."
STOP_MU_MAX = "Maximum MU reached."
STOP_VALIDATION = "Validation stop."

_SPLIT_NAMES = ("train", "validation", "test")
_DTYPE = torch.float64


class LMError(RflError):
    """Invalid training data or configuration."""


# --------------------------------------------------------------------------------------------
# configuration and results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LMConfig:
    """``trainlm`` parameters (defaults: the paper's Table 1 and MATLAB's defaults).

    Attributes
    ----------
    mu, mu_dec, mu_inc, mu_max : float
        Initial damping, its factor after a successful step, after a failed one, and its limit.
    max_fail : int
        Consecutive validation failures that stop training.
    min_grad : float
        Stop when ``2 ‖Jᵀe‖ / N`` (norm of the performance gradient) is at most this.
    epochs : int
        Maximum number of LM updates.
    goal : float
        Stop when the training performance is at most this.
    split : tuple of 3 floats
        Train / validation / test ratios (``dividerand``); normalised by their sum.
    chunk : int
        Rows of the Jacobian computed at a time (memory ``8 chunk P`` bytes).
    normalise_on : {'all', 'train'}
        Samples that define the ``mapminmax`` ranges ('all' is MATLAB's ``configure``).
    performance : {'normalised', 'raw'}
        MSE of the normalised output (project default) or of the raw output in V² (MATLAB's
        default ``normalization = 'none'``).
    time_limit_s : float
        Maximum training time in seconds (MATLAB ``time``).
    num_threads : int or None
        If set, ``torch.set_num_threads`` for the duration of the training (restored after).
    """

    mu: float = 1e-3
    mu_dec: float = 0.1
    mu_inc: float = 10.0
    mu_max: float = 1e10
    max_fail: int = 6
    min_grad: float = 1e-7
    epochs: int = 600
    goal: float = 1e-4
    split: tuple[float, float, float] = (0.85, 0.10, 0.05)
    chunk: int = 25_000
    normalise_on: str = "all"
    performance: str = "normalised"
    time_limit_s: float = math.inf
    num_threads: int | None = None

    def __post_init__(self) -> None:
        if not self.mu > 0:
            raise LMError(f"mu must be > 0, got {self.mu}")
        if not 0 < self.mu_dec < 1:
            raise LMError(f"mu_dec must be in (0, 1), got {self.mu_dec}")
        if not self.mu_inc > 1:
            raise LMError(f"mu_inc must be > 1, got {self.mu_inc}")
        if not self.mu_max > self.mu:
            raise LMError(f"mu_max must exceed mu, got mu_max={self.mu_max}, mu={self.mu}")
        if self.max_fail < 1:
            raise LMError(f"max_fail must be >= 1, got {self.max_fail}")
        if self.epochs < 0:
            raise LMError(f"epochs must be >= 0, got {self.epochs}")
        if self.min_grad < 0 or self.goal < 0:
            raise LMError(f"min_grad and goal must be >= 0, got {self.min_grad}, {self.goal}")
        split = tuple(float(s) for s in self.split)
        if len(split) != 3 or any(s < 0 for s in split) or split[0] <= 0:
            raise LMError(f"split must be 3 ratios >= 0 with train > 0, got {self.split}")
        object.__setattr__(self, "split", split)
        if self.chunk < 1:
            raise LMError(f"chunk must be >= 1, got {self.chunk}")
        if self.normalise_on not in ("all", "train"):
            raise LMError(f"normalise_on must be 'all' or 'train', got {self.normalise_on!r}")
        if self.performance not in ("normalised", "raw"):
            raise LMError(
                f"performance must be 'normalised' or 'raw', got {self.performance!r}"
            )
        if not self.time_limit_s > 0:
            raise LMError(f"time_limit_s must be > 0, got {self.time_limit_s}")
        if self.num_threads is not None and self.num_threads < 1:
            raise LMError(f"num_threads must be >= 1 or None, got {self.num_threads}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (an infinite time limit becomes ``None``)."""
        data = asdict(self)
        data["split"] = list(self.split)
        if math.isinf(self.time_limit_s):
            data["time_limit_s"] = None
        return data


@dataclass(frozen=True)
class EpochLog:
    """One row of the training record (MATLAB ``tr``), taken before epoch ``epoch``'s update.

    Attributes
    ----------
    epoch : int
        Number of LM updates done so far (0 = initial weights).
    train_mse, val_mse, test_mse : float
        Performance on each split (normalised-output MSE, or V² with ``performance='raw'``);
        NaN for an empty split.
    mu : float
        Damping in force for the next update.
    grad_norm : float
        ``2 ‖Jᵀe‖ / N_train``: norm of the gradient of the training performance.
    val_fail : int
        Consecutive validation failures so far.
    seconds : float
        Wall time since the start of training (s).
    """

    epoch: int
    train_mse: float
    val_mse: float
    test_mse: float
    mu: float
    grad_norm: float
    val_fail: int
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (NaN becomes ``None``)."""
        return {
            "epoch": self.epoch,
            "train_mse": finite_or_none(self.train_mse),
            "val_mse": finite_or_none(self.val_mse),
            "test_mse": finite_or_none(self.test_mse),
            "mu": self.mu,
            "grad_norm": self.grad_norm,
            "val_fail": self.val_fail,
            "seconds": self.seconds,
        }

    def progress_line(self, name: str) -> str:
        """One console line: ``NAME epoch E: train T val V mu M``."""
        return (f"{name} epoch {self.epoch:3d}: train {self.train_mse:.3e} "
                f"val {self.val_mse:.3e} mu {self.mu:.1e}")


@dataclass(frozen=True)
class TrainResult:
    """Outcome of :func:`train_lm`.

    Attributes
    ----------
    weights : MlpWeights
        Weights of the best validation epoch, with the ``mapminmax`` ranges used in training.
    hidden : tuple of int
        Hidden-layer sizes.
    seed : int
        Seed of the split and the initial weights.
    config : LMConfig
        Training parameters.
    best_epoch : int
        LM updates behind ``weights`` (index into ``log``).
    epochs_run : int
        LM updates performed before stopping.
    stop_reason : str
        MATLAB's stop message, e.g. ``'Validation stop.'``.
    log : tuple of EpochLog
        Training record, ``epochs_run + 1`` rows.
    mse_v2 : dict
        ``{'train', 'validation', 'test'}``: MSE of ``weights`` on the raw output, V².
    mse_normalised : dict
        Same on the normalised output (dimensionless, output range mapped to [-1, 1]).
    split_indices : dict of ndarray
        Sample indices of each split (sorted; not part of :meth:`to_dict`).
    seconds : float
        Wall time of the whole call (s).
    """

    weights: MlpWeights
    hidden: tuple[int, ...]
    seed: int
    config: LMConfig
    best_epoch: int
    epochs_run: int
    stop_reason: str
    log: tuple[EpochLog, ...]
    mse_v2: dict[str, float]
    mse_normalised: dict[str, float]
    split_indices: dict[str, NDArray[np.int64]] = field(repr=False)
    seconds: float

    @property
    def split_sizes(self) -> dict[str, int]:
        """Number of samples in each split."""
        return {name: int(idx.size) for name, idx in self.split_indices.items()}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: metrics, record, configuration and the (small) weights."""
        return {
            "hidden": list(self.hidden),
            "n_inputs": self.weights.n_inputs,
            "n_params": self.weights.n_params,
            "seed": self.seed,
            "config": self.config.to_dict(),
            "best_epoch": self.best_epoch,
            "epochs_run": self.epochs_run,
            "stop_reason": self.stop_reason,
            "mse_v2": {k: finite_or_none(v) for k, v in self.mse_v2.items()},
            "mse_normalised": {k: finite_or_none(v) for k, v in self.mse_normalised.items()},
            "split_sizes": self.split_sizes,
            "seconds": self.seconds,
            "log": [row.to_dict() for row in self.log],
            "weights": self.weights.to_dict(),
        }


# --------------------------------------------------------------------------------------------
# torch model: flat parameter vector <-> layers, forward, analytic Jacobian
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Layout:
    """Shapes and offsets of the layers in the flat parameter vector (``flat_params`` order)."""

    shapes: tuple[tuple[int, int], ...]
    activations: tuple[str, ...]
    offsets: tuple[int, ...]  # start of W_l; b_l starts at offsets[l] + out*in
    n_params: int

    @classmethod
    def of(cls, weights: MlpWeights) -> _Layout:
        shapes = tuple((int(w.shape[0]), int(w.shape[1])) for w in weights.weights)
        offsets = []
        offset = 0
        for out_size, in_size in shapes:
            offsets.append(offset)
            offset += out_size * in_size + out_size
        return cls(shapes, weights.activations, tuple(offsets), offset)

    def layers(self, params: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Views ``(W_l, b_l)`` into ``params``."""
        result = []
        for (out_size, in_size), off in zip(self.shapes, self.offsets):
            w = params[off:off + out_size * in_size].view(out_size, in_size)
            b = params[off + out_size * in_size:off + out_size * in_size + out_size]
            result.append((w, b))
        return result


def _forward_layers(
    layout: _Layout, params: torch.Tensor, x: torch.Tensor, keep: bool
) -> list[torch.Tensor]:
    """Activations ``[x, a_1, ..., a_L]`` (only ``[a_L]`` if not ``keep``); ``a_L`` is (n, 1)."""
    acts = [x]
    a = x
    for (w, b), act in zip(layout.layers(params), layout.activations):
        z = torch.addmm(b, a, w.mT)
        a = torch.sigmoid(z) if act == "logsig" else z
        if keep:
            acts.append(a)
    return acts if keep else [a]


def _jacobian_into(
    layout: _Layout, params: torch.Tensor, x: torch.Tensor, jac: torch.Tensor
) -> torch.Tensor:
    """Fill ``jac`` (n, P) with ``d y_n / d params`` for each row of ``x``; return ``y_n`` (n,)."""
    acts = _forward_layers(layout, params, x, keep=True)
    layers = layout.layers(params)
    n = x.shape[0]
    delta = torch.ones(n, 1, dtype=_DTYPE)  # d y / d z_L (linear output layer)
    for layer in range(len(layers) - 1, -1, -1):
        w, _ = layers[layer]
        out_size, in_size = layout.shapes[layer]
        off = layout.offsets[layer]
        a_prev = acts[layer]
        block = jac[:, off:off + out_size * in_size].view(n, out_size, in_size)
        torch.mul(delta.unsqueeze(2), a_prev.unsqueeze(1), out=block)
        jac[:, off + out_size * in_size:off + out_size * in_size + out_size] = delta
        if layer > 0:
            delta = delta @ w
            if layout.activations[layer - 1] == "logsig":
                delta *= a_prev * (1.0 - a_prev)
    return acts[-1][:, 0]


def _as_tensor(x: ArrayLike | torch.Tensor) -> torch.Tensor:
    """float64 tensor sharing memory with ``x`` where possible (read-only arrays are copied)."""
    if isinstance(x, torch.Tensor):
        return x.to(_DTYPE)
    arr = np.asarray(x, dtype=np.float64)
    if not arr.flags.writeable:
        arr = arr.copy()
    return torch.from_numpy(arr)


def output_jacobian(
    weights: MlpWeights, x_normalised: ArrayLike | torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised output and its Jacobian w.r.t. all parameters (analytic back-propagation).

    Parameters
    ----------
    weights : MlpWeights
        The network (its normalisation is not applied: inputs are already normalised).
    x_normalised : array_like or Tensor, shape (n, n_inputs)
        Normalised inputs.

    Returns
    -------
    y : Tensor, shape (n,)
        Normalised output.
    jacobian : Tensor, shape (n, n_params)
        ``d y_i / d w_j``, parameters in :meth:`MlpWeights.flat_params` order.
    """
    layout = _Layout.of(weights)
    params = torch.as_tensor(weights.flat_params())
    x = _as_tensor(x_normalised)
    if x.ndim != 2 or x.shape[1] != weights.n_inputs:
        raise LMError(f"x_normalised must have shape (n, {weights.n_inputs}), got {tuple(x.shape)}")
    jac = torch.empty(x.shape[0], layout.n_params, dtype=_DTYPE)
    y = _jacobian_into(layout, params, x, jac)
    return y, jac


def torch_forward(weights: MlpWeights, x: ArrayLike | torch.Tensor) -> torch.Tensor:
    """The torch model used in training, on raw inputs: normalise, layers, de-normalise.

    Parameters
    ----------
    weights : MlpWeights
    x : array_like or Tensor, shape (batch, n_inputs)
        Raw inputs.

    Returns
    -------
    Tensor, shape (batch,)
        Raw output (V), float64; equals :meth:`MlpWeights.forward` to rounding.
    """
    xt = _as_tensor(x)
    if xt.ndim != 2 or xt.shape[1] != weights.n_inputs:
        raise LMError(f"x must have shape (batch, {weights.n_inputs}), got {tuple(xt.shape)}")
    lo = _as_tensor(weights.input_min)
    hi = _as_tensor(weights.input_max)
    span = hi - lo
    span = torch.where(span == 0.0, torch.ones_like(span), span)
    yrange = MAPMINMAX_YMAX - MAPMINMAX_YMIN
    xn = yrange * (xt - lo) / span + MAPMINMAX_YMIN
    layout = _Layout.of(weights)
    y_n = _forward_layers(layout, torch.as_tensor(weights.flat_params()), xn, keep=False)[0][:, 0]
    return (weights.output_max - weights.output_min) * (y_n - MAPMINMAX_YMIN) / yrange + (
        weights.output_min
    )


# --------------------------------------------------------------------------------------------
# JᵀJ accumulation
# --------------------------------------------------------------------------------------------


def _column_blocks(n_params: int) -> tuple[int, ...]:
    """Block edges ``0 = e_0 < ... < e_k = P`` of the upper-triangular JᵀJ accumulation."""
    k = max(1, round(n_params / JTJ_BLOCK_COLUMNS))
    return tuple(round(i * n_params / k) for i in range(k + 1))


def jtj_flops(n_rows: int, n_params: int) -> float:
    """Floating-point operations of one JᵀJ accumulation as this module performs it.

    ``JᵀJ`` is symmetric, so only the upper block triangle is computed: for column blocks
    ``[e_i, e_{i+1})`` the GEMM ``J[:, e_i:e_{i+1}]ᵀ J[:, e_i:]`` costs
    ``2 n_rows (e_{i+1} - e_i) (P - e_i)`` flops (multiply + add).  With one block (small ``P``)
    this is the full ``2 n_rows P²``.

    Parameters
    ----------
    n_rows : int
        Jacobian rows (training samples).
    n_params : int
        Jacobian columns (parameters).

    Returns
    -------
    float
        Flops actually executed.

    Examples
    --------
    >>> jtj_flops(1000, 100) == 2 * 1000 * 100 ** 2
    True
    """
    edges = _column_blocks(n_params)
    total = 0.0
    for start, stop in zip(edges[:-1], edges[1:]):
        total += 2.0 * n_rows * (stop - start) * (n_params - start)
    return total


def _accumulate_upper(jj: torch.Tensor, jac: torch.Tensor, edges: Sequence[int]) -> None:
    """``jj[upper block triangle] += jacᵀ jac`` (lower blocks left untouched)."""
    for start, stop in zip(edges[:-1], edges[1:]):
        jj[start:stop, start:].addmm_(jac[:, start:stop].mT, jac[:, start:])


def _symmetrise_upper(jj: torch.Tensor) -> torch.Tensor:
    """Exactly symmetric matrix from the upper block triangle filled by :func:`_accumulate_upper`.

    The upper triangle is kept and mirrored. A diagonal block computed as ``Jᵀ J`` by the BLAS is
    not always symmetric to the last bit (it depends on the kernel the CPU gets), so its lower
    half is not used either. The Cholesky solve reads the upper triangle only.
    """
    return torch.triu(jj) + torch.triu(jj, diagonal=1).mT


class _Accumulator:
    """Reusable buffers for chunked ``JᵀJ``, ``Jᵀe`` and sums of squared errors."""

    def __init__(self, layout: _Layout, chunk: int, n_rows: int) -> None:
        self.layout = layout
        self.chunk = max(1, min(chunk, n_rows))
        self.edges = _column_blocks(layout.n_params)
        self.jac = torch.empty(self.chunk, layout.n_params, dtype=_DTYPE)
        self.jj = torch.empty(layout.n_params, layout.n_params, dtype=_DTYPE)
        self.je = torch.empty(layout.n_params, dtype=_DTYPE)

    def run(
        self, params: torch.Tensor, x: torch.Tensor, t: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, float]:
        """Sums ``JᵀJ`` (P, P), ``Jᵀe`` (P,) and ``eᵀe`` over all rows, ``e = t - y``."""
        self.jj.zero_()
        self.je.zero_()
        sse = 0.0
        n = x.shape[0]
        for start in range(0, n, self.chunk):
            stop = min(start + self.chunk, n)
            jac = self.jac[:stop - start]
            y = _jacobian_into(self.layout, params, x[start:stop], jac)
            err = t[start:stop] - y
            sse += float(err @ err)
            _accumulate_upper(self.jj, jac, self.edges)
            self.je.addmv_(jac.mT, err)
        return _symmetrise_upper(self.jj), self.je.clone(), sse


def jtj_jte(
    weights: MlpWeights,
    x_normalised: ArrayLike | torch.Tensor,
    t_normalised: ArrayLike | torch.Tensor,
    chunk: int = LMConfig.chunk,
) -> tuple[torch.Tensor, torch.Tensor, float]:
    """``JᵀJ``, ``Jᵀe`` and ``eᵀe`` (sums, not means) of the normalised residuals, chunked.

    ``J = d y_n / d w`` (:func:`output_jacobian`), ``e = t_n - y_n``.  The result does not
    depend on ``chunk`` beyond rounding.

    Returns
    -------
    jtj : Tensor (P, P)
    jte : Tensor (P,)
    sse : float
    """
    layout = _Layout.of(weights)
    x = _as_tensor(x_normalised)
    t = _as_tensor(t_normalised)
    if x.ndim != 2 or x.shape[1] != weights.n_inputs or t.shape != (x.shape[0],):
        raise LMError(
            f"x_normalised (n, {weights.n_inputs}) and t_normalised (n,) expected, got "
            f"{tuple(x.shape)} and {tuple(t.shape)}"
        )
    acc = _Accumulator(layout, chunk, x.shape[0])
    return acc.run(torch.as_tensor(weights.flat_params()), x, t)


# --------------------------------------------------------------------------------------------
# data division
# --------------------------------------------------------------------------------------------


def _round_half_away(value: float) -> int:
    return int(math.floor(value + 0.5))


def split_indices(
    n_samples: int, split: Sequence[float], rng: np.random.Generator
) -> dict[str, NDArray[np.int64]]:
    """MATLAB ``dividerand``: random train / validation / test indices (each sorted).

    ``n_val = round(r_val N)``, ``n_test = round(r_test N)`` with the ratios normalised by their
    sum and rounding half away from zero; ``n_train = N - n_val - n_test``.

    Examples
    --------
    >>> parts = split_indices(100, (0.85, 0.10, 0.05), np.random.default_rng(0))
    >>> [parts[k].size for k in ("train", "validation", "test")]
    [85, 10, 5]
    """
    total = float(sum(split))
    n_val = _round_half_away(split[1] / total * n_samples)
    n_test = _round_half_away(split[2] / total * n_samples)
    n_train = n_samples - n_val - n_test
    if n_train < 1:
        raise LMError(f"split {tuple(split)} of {n_samples} samples leaves no training sample")
    perm = rng.permutation(n_samples)
    return {
        "train": np.sort(perm[:n_train]),
        "validation": np.sort(perm[n_train:n_train + n_val]),
        "test": np.sort(perm[n_train + n_val:]),
    }


# --------------------------------------------------------------------------------------------
# training
# --------------------------------------------------------------------------------------------


def _sse(
    layout: _Layout, params: torch.Tensor, x: torch.Tensor, t: torch.Tensor, chunk: int
) -> float:
    """Sum of squared normalised errors, forward only, in chunks."""
    total = 0.0
    for start in range(0, x.shape[0], chunk):
        stop = min(start + chunk, x.shape[0])
        y = _forward_layers(layout, params, x[start:stop], keep=False)[0][:, 0]
        err = t[start:stop] - y
        total += float(err @ err)
    return total


def _mse(sse: float, n: int) -> float:
    return sse / n if n > 0 else math.nan


def _solve_damped(jj: torch.Tensor, je: torch.Tensor, mu: float) -> torch.Tensor | None:
    """``(jj + mu I)⁻¹ je``, or None if singular to working precision (MATLAB ``flag_inv``)."""
    a = jj.clone()
    a.diagonal().add_(mu)
    upper, info = torch.linalg.cholesky_ex(a, upper=True)
    if int(info) != 0:
        return None
    anorm = float(a.abs().sum(dim=0).max())
    rcond, info_con = scipy.linalg.lapack.dpocon(upper.numpy(), anorm, uplo="U")
    if info_con != 0 or not rcond >= RCOND_MIN:
        return None
    step = torch.cholesky_solve(je.unsqueeze(1), upper, upper=True)[:, 0]
    if not bool(torch.isfinite(step).all()):
        return None
    return step


def _check_data(x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    if xa.ndim != 2 or xa.shape[0] == 0 or xa.shape[1] == 0:
        raise LMError(f"X must have shape (N, n_in) with N, n_in > 0, got {xa.shape}")
    if ya.shape != (xa.shape[0],):
        raise LMError(f"y must have shape ({xa.shape[0]},) to match X {xa.shape}, got {ya.shape}")
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
        raise LMError("X and y must be finite")
    return xa, ya


def train_lm(
    X: ArrayLike,
    y: ArrayLike,
    hidden: Sequence[int],
    seed: int = 0,
    config: LMConfig = LMConfig(),
    progress: Callable[[EpochLog], None] | None = None,
) -> TrainResult:
    """Train a ``logsig``-hidden, linear-output MLP with ``trainlm`` semantics (module docstring).

    Kept as one function: it is one algorithm, MATLAB's ``trainlm`` loop (the damped Gauss-Newton
    step, the mu schedule, the validation, gradient, goal and epoch stops) read top to bottom. Every
    iteration shares the Jacobian, mu and the best weights so far; what stands alone (the Jacobian,
    the split, the epoch log) is its own function in this module.

    Parameters
    ----------
    X : array_like, shape (N, n_in)
        Raw regressors (one sample per row).
    y : array_like, shape (N,)
        Raw targets (V).
    hidden : sequence of int
        Hidden-layer sizes, e.g. ``ARCHITECTURES["C5"]``.
    seed : int
        Seed of the data division and the initial weights (``numpy.random.default_rng``).
    config : LMConfig
        Training parameters.
    progress : callable, optional
        Called with each :class:`EpochLog` as it is recorded.

    Returns
    -------
    TrainResult
        Best-validation weights, the training record and the per-split MSEs.

    Raises
    ------
    LMError
        On malformed data or a split that leaves no training sample.
    """
    t_start = time.perf_counter()
    xa, ya = _check_data(X, y)
    n_samples, n_in = xa.shape
    rng = np.random.default_rng(seed)
    parts = split_indices(n_samples, config.split, rng)
    ref_rows = parts["train"] if config.normalise_on == "train" else slice(None)
    try:
        in_lo, in_hi = mapminmax_ranges(xa[ref_rows])
        out_lo, out_hi = mapminmax_ranges(ya[ref_rows])
        weights = init_weights(
            n_in,
            hidden,
            rng,
            input_min=in_lo,
            input_max=in_hi,
            output_min=float(out_lo),
            output_max=float(out_hi),
        )
    except MlpError as exc:
        raise LMError(f"cannot set up the network: {exc}") from exc

    x_n = mapminmax(xa, weights.input_min, weights.input_max)
    t_n = mapminmax(ya, weights.output_min, weights.output_max)
    # performance scale: 1 (normalised) or ((out_hi - out_lo) / 2)² (raw, V²)
    half_range = 0.5 * (weights.output_max - weights.output_min)
    perf_scale = 1.0 if config.performance == "normalised" else half_range**2

    def split_tensors(name: str) -> tuple[torch.Tensor, torch.Tensor]:
        idx = parts[name]
        return torch.from_numpy(np.ascontiguousarray(x_n[idx])), torch.from_numpy(t_n[idx].copy())

    x_tr, t_tr = split_tensors("train")
    x_va, t_va = split_tensors("validation")
    x_te, t_te = split_tensors("test")
    n_tr, n_va, n_te = x_tr.shape[0], x_va.shape[0], x_te.shape[0]

    old_threads = torch.get_num_threads()
    if config.num_threads is not None:
        torch.set_num_threads(config.num_threads)
    try:
        layout = _Layout.of(weights)
        params = torch.as_tensor(weights.flat_params()).clone()
        acc = _Accumulator(layout, config.chunk, n_tr)
        chunk = acc.chunk

        def perfs_jejj(
            w: torch.Tensor,
        ) -> tuple[float, float, float, torch.Tensor, torch.Tensor, float]:
            jj_sum, je_sum, sse_tr = acc.run(w, x_tr, t_tr)
            jj = jj_sum * (perf_scale / n_tr)
            je = je_sum * (perf_scale / n_tr)
            perf = perf_scale * sse_tr / n_tr
            vperf = perf_scale * _mse(_sse(layout, w, x_va, t_va, chunk), n_va)
            tperf = perf_scale * _mse(_sse(layout, w, x_te, t_te, chunk), n_te)
            gradient = 2.0 * float(torch.linalg.vector_norm(je))
            return perf, vperf, tperf, jj, je, gradient

        perf, vperf, tperf, jj, je, gradient = perfs_jejj(params)
        best_params, best_perf, best_vperf, best_epoch = params.clone(), perf, vperf, 0
        val_fail = 0
        mu = config.mu
        log: list[EpochLog] = []
        stop_reason = ""
        epochs_run = 0
        for epoch in range(config.epochs + 1):
            elapsed = time.perf_counter() - t_start
            if perf <= config.goal:
                stop_reason = STOP_GOAL
            elif epoch == config.epochs:
                stop_reason = STOP_EPOCHS
            elif elapsed >= config.time_limit_s:
                stop_reason = STOP_TIME
            elif gradient <= config.min_grad:
                stop_reason = STOP_MIN_GRAD
            elif mu >= config.mu_max:
                stop_reason = STOP_MU_MAX
            elif val_fail >= config.max_fail:
                stop_reason = STOP_VALIDATION
            row = EpochLog(epoch, perf, vperf, tperf, mu, gradient, val_fail, elapsed)
            log.append(row)
            if progress is not None:
                progress(row)
            if stop_reason:
                epochs_run = epoch
                break

            moved = False
            while mu <= config.mu_max:
                step = _solve_damped(jj, je, mu)
                if step is not None:
                    trial = params + step
                    perf2 = perf_scale * _sse(layout, trial, x_tr, t_tr, chunk) / n_tr
                    if perf2 < perf:
                        params = trial
                        mu = max(mu * config.mu_dec, MU_FLOOR)
                        moved = True
                        break
                mu *= config.mu_inc

            if moved:
                perf, vperf, tperf, jj, je, gradient = perfs_jejj(params)
            # nntraining.validation
            if math.isfinite(vperf):
                if vperf < best_vperf:
                    best_params, best_vperf, best_epoch = params.clone(), vperf, epoch + 1
                    val_fail = 0
                elif vperf > best_vperf:
                    val_fail += 1
                best_perf = min(best_perf, perf)
            elif perf < best_perf:
                best_params, best_perf, best_epoch = params.clone(), perf, epoch + 1
    finally:
        if config.num_threads is not None:
            torch.set_num_threads(old_threads)

    best = weights.with_flat_params(best_params.numpy())
    y_n_all = best.forward_normalised(x_n)
    y_raw_all = mapminmax_reverse(y_n_all, best.output_min, best.output_max)
    mse_v2: dict[str, float] = {}
    mse_normalised: dict[str, float] = {}
    for name in _SPLIT_NAMES:
        idx = parts[name]
        if idx.size == 0:
            mse_v2[name] = math.nan
            mse_normalised[name] = math.nan
            continue
        mse_v2[name] = float(np.mean((y_raw_all[idx] - ya[idx]) ** 2))
        mse_normalised[name] = float(np.mean((y_n_all[idx] - t_n[idx]) ** 2))
    return TrainResult(
        weights=best,
        hidden=tuple(int(h) for h in hidden),
        seed=seed,
        config=config,
        best_epoch=best_epoch,
        epochs_run=epochs_run,
        stop_reason=stop_reason,
        log=tuple(log),
        mse_v2=mse_v2,
        mse_normalised=mse_normalised,
        split_indices=parts,
        seconds=time.perf_counter() - t_start,
    )
