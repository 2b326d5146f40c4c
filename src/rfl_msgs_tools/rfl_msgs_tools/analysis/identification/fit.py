"""Figures of merit of an identified model: the fit, the information criteria, order selection."""

from __future__ import annotations

import math

import numpy as np

from rfl_msgs_tools.analysis.identification.result import OrderResult
from rfl_msgs_tools.analysis.identification.shapes import OUTPUT_NAMES, FloatArray

__all__ = ["FIT_TOLERANCE_PCT", "fit_percent", "information_criteria", "select_order"]

#: Selection tolerance in percentage points of free-run validation fit, per output.
FIT_TOLERANCE_PCT = {"theta": 0.5, "alpha": 1.0}


def fit_percent(y: FloatArray, yhat: FloatArray) -> FloatArray:
    """Normalised fit per output, ``100 (1 - ||y - yhat|| / ||y - mean(y)||)``, in %.

    Parameters
    ----------
    y, yhat : ndarray, shape (N,) or (N, p)
        Measured and model outputs (same units).

    Returns
    -------
    ndarray, shape (p,)
        Fit per output column, %; 100 is perfect, 0 is as good as the mean, can be negative.
        ``nan`` for a constant measured output.
    """
    y = np.asarray(y, dtype=np.float64)
    yhat = np.asarray(yhat, dtype=np.float64)
    if y.ndim == 1:
        y = y[:, None]
        yhat = yhat.reshape(-1, 1)
    num = np.linalg.norm(y - yhat, axis=0)
    den = np.linalg.norm(y - y.mean(axis=0), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, 100.0 * (1.0 - num / den), np.nan)


def information_criteria(E: FloatArray, d: int) -> tuple[float, float, float, float]:
    """MSE, FPE, AIC and MDL of the free-run residual ``E`` (N, 2), deg, with ``d`` parameters.

    ``V = det(E^T E / N)`` (deg^4, floored at the smallest positive double),
    ``MSE = trace(E^T E) / N`` (deg^2), ``FPE = V (1 + d/N) / (1 - d/N)`` (inf for ``d >= N``),
    ``AIC = N log V + 2 d``, ``MDL = N log V + d log N``.
    """
    N = E.shape[0]
    cov = E.T @ E / N
    mse = float(np.trace(cov))
    V = max(float(np.linalg.det(cov)), np.finfo(float).tiny)
    fpe = V * (1 + d / N) / (1 - d / N) if d < N else math.inf
    aic = N * math.log(V) + 2 * d
    mdl = N * math.log(V) + d * math.log(N)
    return mse, fpe, aic, mdl


def select_order(results: list[OrderResult]) -> tuple[int, str]:
    """The selected order and the reason, with its numbers (rule in the package docstring).

    The smallest order whose validation free-run fit is within :data:`FIT_TOLERANCE_PCT` of the
    best order's, per output; if none is, the MDL minimum.
    """
    best = {
        name: max(results, key=lambda r, k=name: _nan_low(r.fit_free_run_pct[k]))
        for name in OUTPUT_NAMES
    }
    mdl_best = min(results, key=lambda r: r.mdl)
    ok = [
        r
        for r in results
        if all(
            _nan_low(r.fit_free_run_pct[k])
            >= best[k].fit_free_run_pct[k] - FIT_TOLERANCE_PCT[k]
            for k in OUTPUT_NAMES
        )
    ]
    bests = ", ".join(
        f"{k} {best[k].fit_free_run_pct[k]:.2f} % at n={best[k].n}" for k in OUTPUT_NAMES
    )
    if ok:
        chosen = min(ok, key=lambda r: r.n)
        fits = ", ".join(f"{k} {chosen.fit_free_run_pct[k]:.2f} %" for k in OUTPUT_NAMES)
        reason = (
            f"order {chosen.n}: the smallest order whose free-run validation fit ({fits}) is "
            f"within {FIT_TOLERANCE_PCT['theta']} (theta) / {FIT_TOLERANCE_PCT['alpha']} "
            f"(alpha) points of the best over orders {[r.n for r in results]} ({bests}); "
            f"the MDL minimum is at n={mdl_best.n}"
        )
        return chosen.n, reason
    reason = (
        f"order {mdl_best.n}: no order is within {FIT_TOLERANCE_PCT['theta']} (theta) / "
        f"{FIT_TOLERANCE_PCT['alpha']} (alpha) points of both best free-run fits ({bests}), "
        f"so the MDL minimum (MDL {mdl_best.mdl:.6g}) is taken"
    )
    return mdl_best.n, reason


def _nan_low(value: float) -> float:
    return -math.inf if math.isnan(value) else value
