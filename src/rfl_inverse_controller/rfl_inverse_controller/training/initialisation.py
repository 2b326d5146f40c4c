"""Initial weights of an MLP as MATLAB's ``feedforwardnet`` + ``initnw`` draw them (numpy only).

Hidden ``logsig`` layers use Nguyen-Widrow (``calcnw``), the linear output layer ``rands``;
:func:`init_weights` returns an :class:`~rfl_inverse_controller.policy.mlp.MlpWeights` that
:func:`~rfl_inverse_controller.training.lm.train_lm` starts from.

Examples
--------
>>> import numpy as np
>>> from rfl_inverse_controller.policy.mlp import ARCHITECTURES
>>> w = init_weights(11, ARCHITECTURES["C5"], np.random.default_rng(0))
>>> w.hidden, w.n_inputs, w.n_params
((12, 2), 11, 173)
>>> float(w.forward(np.zeros(11))) == float(w.forward(np.zeros((1, 11)))[0])
True
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rfl_inverse_controller.policy.mlp import (
    MAPMINMAX_YMAX,
    MAPMINMAX_YMIN,
    MlpError,
    MlpWeights,
)

__all__ = ["LOGSIG_ACTIVE_RANGE", "LOGSIG_OUTPUT_RANGE", "NGUYEN_WIDROW_FACTOR", "init_weights"]

FloatArray = NDArray[np.float64]

#: Active input interval of ``logsig`` used by Nguyen-Widrow (MATLAB ``logsig('active')``).
LOGSIG_ACTIVE_RANGE: tuple[float, float] = (-4.0, 4.0)

#: Output interval of ``logsig`` (MATLAB ``logsig('output')``): input range of a next layer.
LOGSIG_OUTPUT_RANGE: tuple[float, float] = (0.0, 1.0)

#: Nguyen-Widrow magnitude factor (MATLAB ``calcnw``: ``wMag = 0.7 s^(1/r)``).
NGUYEN_WIDROW_FACTOR: float = 0.7


def _nguyen_widrow(
    in_lo: FloatArray,
    in_hi: FloatArray,
    n_out: int,
    active: tuple[float, float],
    rng: np.random.Generator,
) -> tuple[FloatArray, FloatArray]:
    """MATLAB ``calcnw``: Nguyen-Widrow weights for inputs in [in_lo, in_hi] (constant -> 0)."""
    n_in = in_lo.size
    w = np.zeros((n_out, n_in))
    b = np.zeros(n_out)
    varying = np.flatnonzero(in_lo != in_hi)
    r = varying.size
    if r == 0:
        return w, b
    lo = in_lo[varying]
    hi = in_hi[varying]
    magnitude = NGUYEN_WIDROW_FACTOR * n_out ** (1.0 / r)
    direction = rng.standard_normal((n_out, r))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)  # MATLAB randnr
    wv = magnitude * direction
    bv = (
        np.zeros(n_out)
        if n_out == 1
        else magnitude * np.linspace(-1.0, 1.0, n_out) * np.sign(wv[:, 0])
    )
    # net inputs of [-1, 1] -> active region [nmin, nmax]
    half_span = 0.5 * (active[1] - active[0])
    centre = 0.5 * (active[1] + active[0])
    wv = half_span * wv
    bv = half_span * bv + centre
    # inputs of [lo, hi] -> [-1, 1]
    scale = 2.0 / (hi - lo)
    shift = 1.0 - hi * scale
    bv = wv @ shift + bv
    wv = wv * scale[None, :]
    w[:, varying] = wv
    return w, bv


def init_weights(
    n_in: int,
    hidden: Sequence[int],
    rng: np.random.Generator,
    *,
    input_min: ArrayLike | None = None,
    input_max: ArrayLike | None = None,
    output_min: float = MAPMINMAX_YMIN,
    output_max: float = MAPMINMAX_YMAX,
) -> MlpWeights:
    """Initial weights as MATLAB ``feedforwardnet`` + ``initnw`` would draw them.

    Kept as one function: most of its length is the statement of MATLAB's law; the code is the
    Nguyen-Widrow draw, one layer after the other.

    Hidden ``logsig`` layers use Nguyen-Widrow (``calcnw``: magnitude ``0.7 s^(1/r)``, random
    unit-norm row directions, biases spread by ``linspace(-1, 1, s)``, mapped onto the active
    region [-4, 4] of ``logsig``); the first layer sees inputs in [-1, 1] (after ``mapminmax``),
    later layers inputs in [0, 1] (``logsig`` output).  Inputs that are constant in the data
    (``input_min == input_max``) get zero weights, like ``calcnw``.  The linear output layer,
    whose active region is unbounded, gets ``rands`` weights and bias, uniform in [-1, 1].
    The random streams differ from MATLAB's, so the numbers are not MATLAB's, only their law.

    Parameters
    ----------
    n_in : int
        Number of raw inputs.
    hidden : sequence of int
        Hidden-layer sizes, e.g. ``ARCHITECTURES["C5"]``.
    rng : numpy.random.Generator
        Source of randomness.
    input_min, input_max : array_like, shape (n_in,), optional
        ``mapminmax`` ranges of the raw inputs (default [-1, 1]: identity normalisation).
    output_min, output_max : float
        ``mapminmax`` range of the raw output (default [-1, 1]).

    Returns
    -------
    MlpWeights

    Raises
    ------
    MlpError
        If ``n_in`` or a hidden size is not a positive integer.
    """
    if int(n_in) != n_in or n_in < 1:
        raise MlpError(f"n_in must be a positive integer, got {n_in!r}")
    sizes = tuple(int(h) for h in hidden)
    if any(h < 1 for h in sizes) or tuple(hidden) != sizes:
        raise MlpError(f"hidden sizes must be positive integers, got {tuple(hidden)!r}")
    lo = (
        np.full(n_in, MAPMINMAX_YMIN)
        if input_min is None
        else np.asarray(input_min, dtype=np.float64)
    )
    hi = (
        np.full(n_in, MAPMINMAX_YMAX)
        if input_max is None
        else np.asarray(input_max, dtype=np.float64)
    )
    if lo.shape != (n_in,) or hi.shape != (n_in,):
        raise MlpError(
            f"input_min/input_max have shapes {lo.shape}/{hi.shape}, expected ({n_in},)"
        )
    # processed (post-mapminmax) input range: [-1, 1], or [-1, -1] for a constant input
    constant = lo == hi
    proc_lo = np.full(n_in, MAPMINMAX_YMIN)
    proc_hi = np.where(constant, MAPMINMAX_YMIN, MAPMINMAX_YMAX)
    weights: list[FloatArray] = []
    biases: list[FloatArray] = []
    for size in sizes:
        w, b = _nguyen_widrow(proc_lo, proc_hi, size, LOGSIG_ACTIVE_RANGE, rng)
        weights.append(w)
        biases.append(b)
        proc_lo = np.full(size, LOGSIG_OUTPUT_RANGE[0])
        proc_hi = np.full(size, LOGSIG_OUTPUT_RANGE[1])
    fan_in = sizes[-1] if sizes else n_in
    weights.append(rng.uniform(-1.0, 1.0, size=(1, fan_in)))
    biases.append(rng.uniform(-1.0, 1.0, size=1))
    return MlpWeights(
        weights=tuple(weights),
        biases=tuple(biases),
        activations=("logsig",) * len(sizes) + ("linear",),
        input_min=lo,
        input_max=hi,
        output_min=output_min,
        output_max=output_max,
    )
