"""What a record says about its actuator: input delay, deadzone and Coulomb friction.

Pure numerics (numpy/scipy) on an identified model (:mod:`.response`). Each estimate is a
linear least-squares fit of the measured outputs on the model's responses, with the initial
state free (its free-response columns), both outputs stacked and each weighted by its
residual's RMS. A fit's residual is not white (the model is not the plant), so every
likelihood-ratio statistic below is divided by the residual's long-run variance factor
``κ = LRV(e) / var(e)`` (Bartlett, :mod:`.covariance`), which is what a coloured residual
does to such a statistic: the confidence statements stay honest.

**Input delay** (:func:`input_delay`). For each candidate d the command ``u(k - d)``, through
the identified actuator (deadzone and friction, when known), drives the model (a free gain
``a`` on its response). The criterion is ``Σ_outputs N log SSE``;
``d̂`` is its minimum, and the confidence set holds every d whose statistic
``(crit(d) - crit(d̂)) / κ`` is within the χ²(1) quantile. The delay is the one from the
command the bag holds to the plant's response, over what the model already holds: the model
identified from the voltage the plant reports as applied holds none when the plant reports the
voltage it really applied, as the project's plant does. Without the actuator, an unmodelled
deadzone is a large coloured misfit of every candidate alike: κ grows with it and the set
widens to several delays that the data tell apart.

**Deadzone and Coulomb friction** (:func:`deadzone_friction`). The plant's law
``u_eff = v - clip(v, ±dz) - Fc tanh(r / w_s)`` (rfl_plant_sim.plant.batch), with r the
measured theta rate. For each dz of a grid, ``y ≈ a G[v - clip(v, dz)] + b G[tanh(r/w_s)] +
O x0`` is linear in ``(a, b, x0)``; ``Fc = -b / a``. dẑ minimises the criterion; its interval
is the set of grid values within the χ²(1) quantile, and Fc's standard deviation is the
sandwich one (:func:`~.covariance.sandwich_covariance`) at dẑ, through ``-b/a``.

The bag may not allow them, which is said, not guessed:

- the deadzone needs inputs of several amplitudes (a single one makes ``v - dz sign(v)`` a
  gain) and an interval that does not reach the grid's ends;
- the Coulomb friction needs theta rate reversals (the base turning round: sign changes
  between excursions beyond half the rate's 99th percentile) that the voltage's own sign
  does not follow (else ``tanh(r / w_s)`` is the input's sign and trades with the deadzone).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_msgs_tools.analysis.identification.covariance import (
    bartlett_long_run,
    newey_west_lag,
    sandwich_covariance,
)
from rfl_msgs_tools.analysis.identification.response import ModelResponse
from rfl_msgs_tools.analysis.identification.uncertainty import z_value
from rfl_plant_sim.plant.batch import FRICTION_SMOOTHING_DEG_S, MAX_DELAY_SAMPLES
from rfl_plant_sim.plant.model import PlantModel

__all__ = [
    "DEFAULT_MAX_DELAY",
    "DEFAULT_MAX_DEADZONE_V",
    "DeadzoneFrictionEstimate",
    "DelayEstimate",
    "deadzone_fit_at",
    "deadzone_friction",
    "deadzone_grid",
    "input_delay",
]

FloatArray = NDArray[np.float64]

#: Candidate delays 0 .. this, samples.
DEFAULT_MAX_DELAY = 10
#: The deadzone grid's upper end, V (steps of 1 % of it).
DEFAULT_MAX_DEADZONE_V = 0.5
_DZ_POINTS = 101
#: Most input amplitudes for which the deadzone grid shares one factorisation (:func:`_grid_fits`).
MAX_SHARED_LEVELS = 64
#: Fewest theta rate reversals for the Coulomb friction (:func:`_reversals`) ...
MIN_REVERSALS = 4
#: ... each between excursions beyond this share of the rate's 99th percentile.
REVERSAL_SHARE = 0.5
#: Largest |correlation| between the friction regressor and the input's sign.
MAX_SIGN_CORRELATION = 0.98


class _Fit:
    """Weighted least squares of y (N, 2) on columns X (N, 2, p), shared coefficients."""

    def __init__(self, y: FloatArray, X: FloatArray, w: FloatArray) -> None:
        N, _, p = X.shape
        A = (X * w[None, :, None]).transpose(1, 0, 2).reshape(2 * N, p)  # output-major
        b = (y * w[None, :]).T.reshape(2 * N)
        self.coef, *_ = np.linalg.lstsq(A, b, rcond=None)
        self.w = w
        self.A = A
        self.flat = b - A @ self.coef
        self.r = self.flat.reshape(2, N).T
        self.sse = np.sum(self.r ** 2, axis=0)

    @classmethod
    def weighted(cls, y: FloatArray, X: FloatArray) -> _Fit:
        """The fit weighted by the RMS residual per output of the unweighted one."""
        first = cls(y, X, np.ones(2))
        rms = np.sqrt(np.mean(first.r ** 2, axis=0))
        return cls(y, X, 1.0 / np.maximum(rms, 1e-12))

    def criterion(self) -> float:
        N = self.r.shape[0]
        return float(N * np.sum(np.log(self.sse / N)))


def _chi2_limit(confidence: float) -> float:
    """The ``confidence`` quantile of chi-squared with one degree of freedom."""
    from scipy.stats import chi2  # here: scipy.stats costs every ``rfl`` start a second

    return float(chi2.ppf(confidence, 1))


def _kappa(r: FloatArray) -> float:
    """Long-run over plain variance of the weighted residual, the larger output's."""
    lag, _, _ = newey_west_lag(r)
    out = 1.0
    for j in range(r.shape[1]):
        e = r[:, j:j + 1] - np.mean(r[:, j])
        out = max(out, float(bartlett_long_run(e, lag)[0, 0] / (e[:, 0] @ e[:, 0])))
    return out


@dataclass(frozen=True)
class DelayEstimate:
    """The input delay from the command to the response.

    Attributes
    ----------
    samples
        d̂, samples.
    confidence_set
        Every delay not rejected at ``confidence``, samples.
    confidence
        Of the set.
    statistic
        ``(crit(d) - crit(d̂)) / κ`` per candidate 0, 1, ...
    kappa
        The residual's long-run variance factor.
    """

    samples: int
    confidence_set: tuple[int, ...]
    confidence: float
    statistic: tuple[float, ...]
    kappa: float

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"samples": self.samples, "confidence_set": list(self.confidence_set),
                "confidence": self.confidence,
                "statistic": [round(s, 3) for s in self.statistic], "kappa": self.kappa}


def _shift(u: FloatArray, d: int) -> FloatArray:
    out = np.zeros_like(u)
    out[d:] = u[: u.size - d] if d else u
    return out


def input_delay(
    model: PlantModel, command_v: FloatArray, y: FloatArray, max_delay: int = DEFAULT_MAX_DELAY,
    confidence: float = 0.95, actuator: Callable[[FloatArray], FloatArray] | None = None,
) -> DelayEstimate:
    """The delay from ``command_v`` to the outputs, over the model's own (module docstring).

    Parameters
    ----------
    model
        The identified model.
    command_v
        (N,) the command per sample, V.
    y
        (N, 2) measured theta and alpha, deg.
    max_delay
        Largest candidate, samples.
    confidence
        In (0, 1): of the confidence set.
    actuator
        The input the plant's linear part sees for a (delayed) command, V -> V, e.g. the
        identified deadzone and friction; None: the command itself.

    Returns
    -------
    DelayEstimate
    """
    u = np.nan_to_num(np.asarray(command_v, dtype=np.float64))
    y = np.asarray(y, dtype=np.float64)
    resp = ModelResponse(model)
    free = resp.free_basis(u.size)
    max_delay = int(min(max_delay, MAX_DELAY_SAMPLES, u.size // 4))
    drive = actuator if actuator is not None else (lambda v: v)
    forced = [resp.forced(drive(_shift(u, d))) for d in range(max_delay + 1)]
    w = None
    crit, fits = [], []
    for g in forced:
        X = np.concatenate([g[:, :, None], free], axis=2)
        if w is None:  # one weighting for every candidate: their criteria compare
            w = _Fit.weighted(y, X).w
        fit = _Fit(y, X, w)
        fits.append(fit)
        crit.append(fit.criterion())
    best = int(np.argmin(crit))
    kappa = _kappa(fits[best].r)
    stat = tuple(float((c - crit[best]) / kappa) for c in crit)
    limit = _chi2_limit(confidence)
    inside = tuple(d for d, s in enumerate(stat) if s <= limit)
    return DelayEstimate(best, inside, float(confidence), stat, kappa)


@dataclass(frozen=True)
class DeadzoneFrictionEstimate:
    """The deadzone and the Coulomb friction, each with its interval or why there is none.

    Attributes
    ----------
    deadzone_identifiable, friction_identifiable
        Whether the record allows each.
    deadzone_v, deadzone_low_v, deadzone_high_v
        dẑ and its interval at ``confidence``, V (NaN when not identifiable).
    friction_v, friction_std_v
        F̂c and its standard deviation, V (NaN when not identifiable).
    deadzone_reason, friction_reason
        One line each: what allows it, or what is missing.
    confidence
        Of the intervals.
    """

    deadzone_identifiable: bool
    deadzone_v: float
    deadzone_low_v: float
    deadzone_high_v: float
    deadzone_reason: str
    friction_identifiable: bool
    friction_v: float
    friction_std_v: float
    friction_reason: str
    confidence: float

    def to_dict(self) -> dict[str, Any]:
        """JSON form (NaN as null)."""
        def num(x: float) -> float | None:
            return None if not np.isfinite(x) else float(x)

        return {
            "deadzone": {"identifiable": self.deadzone_identifiable,
                         "value_v": num(self.deadzone_v), "low_v": num(self.deadzone_low_v),
                         "high_v": num(self.deadzone_high_v), "reason": self.deadzone_reason},
            "coulomb_friction": {"identifiable": self.friction_identifiable,
                                 "value_v": num(self.friction_v),
                                 "std_v": num(self.friction_std_v),
                                 "reason": self.friction_reason},
            "confidence": self.confidence,
        }


def _grid_fits(
    resp: ModelResponse, v: FloatArray, y: FloatArray, others: FloatArray, grid: FloatArray,
    w: FloatArray, columns: Any, max_levels: int = MAX_SHARED_LEVELS,
    added: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """The criterion and the coefficients of :class:`_Fit` at every deadzone of ``grid``.

    For ``dz`` up to the grid's end ``D``, ``v - clip(v, ±dz) = (v - dz sign(v))`` where
    ``|v| > D``, and ``max(a_i - dz, 0) s_i`` summed over the input's amplitudes ``a_i <= D``
    (``s_i`` the input's sign where ``|v| = a_i``, 0 elsewhere). Its response is therefore a
    fixed combination of the responses to ``v [|v| > D]``, ``sign(v) [|v| > D]`` and the
    ``s_i``: every candidate's columns are one basis times a small matrix, and one QR
    factorisation of the weighted basis serves the whole grid. The same fits up to rounding,
    for a few responses and one factorisation instead of a response and a long least squares
    per candidate. An input with more than ``max_levels`` amplitudes up to ``D`` (or none
    non-zero) is fitted candidate by candidate (``columns(dz)``: its (N, 2, p) columns).
    ``added`` (N,), V, adds to every candidate's input (a friction of a fixed value); then
    ``columns`` must add it too.
    """
    high = np.abs(v) > grid[-1]
    low = np.unique(np.abs(v[(v != 0) & ~high]))
    if not np.any(v != 0) or low.size > max_levels:
        fits = [_Fit(y, columns(dz), w) for dz in grid]
        return np.array([f.criterion() for f in fits]), np.array([f.coef for f in fits])
    N, q = y.shape[0], others.shape[2]
    sign = np.sign(v)
    parts = [v * high, sign * high, *(np.where(np.abs(v) == a, sign, 0.0) for a in low)]
    if added is not None:
        parts.append(added)
    basis = np.concatenate([np.stack([resp.forced(p) for p in parts], axis=2), others], axis=2)
    Z = (basis * w[None, :, None]).transpose(1, 0, 2).reshape(2 * N, -1)  # output-major
    b = (y * w[None, :]).T.reshape(2 * N)
    Q, R = np.linalg.qr(Z)
    qb = Q.T @ b
    K = len(parts)
    T = np.zeros((K + q, 1 + q))
    T[0, 0] = 1.0
    T[K:, 1:] = np.eye(q)
    crit, coefs = np.empty(grid.size), np.empty((grid.size, 1 + q))
    for i, dz in enumerate(grid):
        T[1, 0] = -dz
        T[2 : 2 + low.size, 0] = np.maximum(low - dz, 0.0)
        if added is not None:
            T[K - 1, 0] = 1.0
        coef, *_ = np.linalg.lstsq(R @ T, qb, rcond=None)
        sse = np.sum((b - Z @ (T @ coef)).reshape(2, N) ** 2, axis=1)
        crit[i], coefs[i] = float(N * np.sum(np.log(sse / N))), coef
    return crit, coefs


def deadzone_grid(v: FloatArray, max_deadzone_v: float = DEFAULT_MAX_DEADZONE_V) -> FloatArray:
    """The deadzone values tried, V: 101 from 0 to ``max_deadzone_v`` or to 0.9 of the largest
    |v| if that is less; only 0 when no input is non-zero.
    """
    moving = np.abs(v) > 0
    top = float(min(max_deadzone_v, 0.9 * np.max(np.abs(v[moving])))) if moving.any() else 0.0
    return np.linspace(0.0, top, _DZ_POINTS) if top > 0 else np.zeros(1)


def deadzone_fit_at(
    model: PlantModel, v: FloatArray, y: FloatArray, added: FloatArray, grid: FloatArray,
    w: FloatArray,
) -> tuple[float, _Fit]:
    """The deadzone of ``grid`` whose fit of ``y`` on ``model``'s response to
    ``v - clip(v, ±dz) + added`` (a free gain, the initial state free, the output weights
    ``w``) has the lowest criterion, and that fit (V; ``added`` (N,), V: a friction of a fixed
    value, say).
    """
    resp = ModelResponse(model)
    free = resp.free_basis(v.size)

    def columns(dz: float) -> FloatArray:
        u = v - np.clip(v, -dz, dz) + added
        return np.concatenate([resp.forced(u)[:, :, None], free], axis=2)

    crit, _ = _grid_fits(resp, v, y, free, grid, w, columns, added=added)
    dz = float(grid[int(np.argmin(crit))])
    return dz, _Fit(y, columns(dz), w)


def _reversals(rate: FloatArray) -> int:
    """Sign changes of the rate between excursions beyond ``max(w_s, REVERSAL_SHARE x``
    the 99th percentile of ``|rate|)``: the base really turning round, not a wobble.
    """
    level = max(FRICTION_SMOOTHING_DEG_S, REVERSAL_SHARE * float(np.percentile(np.abs(rate), 99)))
    s = np.sign(rate[np.abs(rate) > level])
    return int(np.count_nonzero(np.diff(s)))


def deadzone_friction(
    model: PlantModel, applied_v: FloatArray, y: FloatArray, theta_rate_deg_s: FloatArray,
    max_deadzone_v: float = DEFAULT_MAX_DEADZONE_V, confidence: float = 0.95,
) -> DeadzoneFrictionEstimate:
    """The deadzone and the Coulomb friction of the record (module docstring).

    Kept as one function: one algorithm, a grid search of the deadzone width over fits of the
    identified model's forced response (with the Coulomb friction term when the rate reverses
    often enough) and the likelihood-ratio interval from the same fits; the identifiability checks
    read the same grid and fits.

    Parameters
    ----------
    model
        The identified model.
    applied_v
        (N,) the voltage applied per sample, V.
    y
        (N, 2) measured theta and alpha, deg.
    theta_rate_deg_s
        (N,) the measured theta rate, deg/s.
    max_deadzone_v
        The grid's upper end, V.
    confidence
        In (0, 1).

    Returns
    -------
    DeadzoneFrictionEstimate
    """
    v = np.nan_to_num(np.asarray(applied_v, dtype=np.float64))
    y = np.asarray(y, dtype=np.float64)
    rate = np.nan_to_num(np.asarray(theta_rate_deg_s, dtype=np.float64))
    resp = ModelResponse(model)
    free = resp.free_basis(v.size)
    fric = np.tanh(rate / FRICTION_SMOOTHING_DEG_S)
    g_fric = resp.forced(fric)
    moving = np.abs(v) > 0
    levels = np.unique(np.round(np.abs(v[moving]), 6))  # amplitudes, to the microvolt
    reversals = _reversals(rate)
    with np.errstate(invalid="ignore", divide="ignore"):  # a constant sign: no correlation
        corr = np.corrcoef(fric, np.sign(v))[0, 1] if moving.any() else np.nan
    sign_corr = float(abs(corr)) if np.isfinite(corr) else 1.0
    friction_ok = reversals >= MIN_REVERSALS and sign_corr <= MAX_SIGN_CORRELATION
    friction_why = (f"{reversals} theta rate reversals, correlation with the input's sign "
                    f"{sign_corr:.3f}")
    if reversals < MIN_REVERSALS:
        friction_why = (f"not identifiable from this bag: {reversals} theta rate reversals "
                        f"(at least {MIN_REVERSALS} needed)")
    elif sign_corr > MAX_SIGN_CORRELATION:
        friction_why = (f"not identifiable from this bag: the rate's sign follows the input's "
                        f"(correlation {sign_corr:.3f} > {MAX_SIGN_CORRELATION})")
    grid = deadzone_grid(v, max_deadzone_v)
    others = np.concatenate([g_fric[:, :, None], free] if friction_ok else [free], axis=2)

    def columns(dz: float) -> FloatArray:
        return np.concatenate([resp.forced(v - np.clip(v, -dz, dz))[:, :, None], others], axis=2)

    w = _Fit.weighted(y, columns(grid[0])).w  # one weighting for every candidate: they compare
    crit_a, coefs = _grid_fits(resp, v, y, others, grid, w, columns)
    best = int(np.argmin(crit_a))
    X = columns(grid[best])
    fit = _Fit(y, X, w)
    kappa = _kappa(fit.r)
    stat = (crit_a - crit_a[best]) / kappa
    inside = grid[stat <= _chi2_limit(confidence)]
    dz_ok = levels.size >= 2 and grid.size > 1
    if levels.size == 0 or grid.size == 1:
        dz_why = "not identifiable from this bag: no input is non-zero"
    elif levels.size < 2:
        dz_why = ("not identifiable from this bag: the input takes one amplitude, where a "
                  "deadzone is a gain")
    elif inside.size and inside[-1] >= grid[-1]:
        dz_ok = False
        dz_why = (f"not identifiable from this bag: the interval reaches the grid's end "
                  f"{grid[-1]:.3g} V")
    else:
        dz_why = (f"{levels.size} input amplitudes from {levels[0]:.3g} V; interval from the "
                  f"criterion over 0-{grid[-1]:.3g} V")
    fc, fc_std = float("nan"), float("nan")
    if friction_ok:
        a, b = fit.coef[0], fit.coef[1]
        cov = sandwich_covariance(fit.A, fit.flat).covariance
        grad = np.zeros(X.shape[2])
        grad[0], grad[1] = b / a ** 2, -1.0 / a
        fc = float(-b / a)
        fc_std = float(np.sqrt(max(grad @ cov @ grad, 0.0)))
        # the deadzone's interval adds to Fc's spread: the two trade
        if inside.size > 1:
            ends = [coefs[int(np.argmin(np.abs(grid - e)))] for e in (inside[0], inside[-1])]
            spread = max(abs(-c[1] / c[0] - fc) for c in ends) / z_value(confidence)
            fc_std = float(np.hypot(fc_std, spread))
    if dz_ok:
        return DeadzoneFrictionEstimate(True, float(grid[best]), float(inside[0]),
                                        float(inside[-1]), dz_why, friction_ok, fc, fc_std,
                                        friction_why, float(confidence))
    nan = float("nan")
    return DeadzoneFrictionEstimate(False, nan, nan, nan, dz_why, friction_ok, fc, fc_std,
                                    friction_why, float(confidence))
