"""The one-step-ahead predictor: the innovation form with a fitted Kalman-like gain ``K``.

``x(k+1) = Ad x + Bd u + K (y - Cd x)`` with the deterministic part fixed and ``K`` (n x 2)
fitted on the identification part by prediction-error minimisation (least squares on the
weighted one-step prediction error, analytic Jacobian, from ``K = 0``; ``K = 0`` is kept unless
a gain with a stable ``Ad - K Cd`` predicts better). For a plant with white measurement noise
only, ``K`` comes out near zero; an under-modelled order gets a large ``K``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from rfl_msgs_tools.analysis.identification.shapes import N_OUT, FloatArray

__all__ = ["fit_gain", "innovation_correction"]

_MAX_EIGVEC_COND = 1e10  # a predictor whose eigenvectors are worse conditioned is near-defective
_UNSTABLE_RESIDUAL_FACTOR = 1e3  # residual of an unstable predictor, times the free-run one
# K only shapes the one-step predictor: a loose tolerance is plenty
_GAIN_TOL = 1e-6
_GAIN_GTOL = 1e-10
_GAIN_MAX_NFEV = 100


def innovation_correction(
    Ad: FloatArray, C: FloatArray, K: FloatArray, e: FloatArray
) -> FloatArray | None:
    """``C delta`` with ``delta(k+1) = (Ad - K C) delta + K e(k)``, ``delta(0) = 0``.

    ``e`` (N, 2) is the free-run residual; the one-step prediction is the free run plus this
    correction (the innovation predictor started from the free run's initial state). Returns
    ``None`` when ``Ad - K C`` is not stable.
    """
    F = Ad - K @ C
    lam, V = np.linalg.eig(F)
    if np.max(np.abs(lam)) >= 1.0:
        return None
    N = e.shape[0]
    if np.linalg.cond(V) > _MAX_EIGVEC_COND:  # near-defective: plain recursion
        out = np.zeros((N, C.shape[0]))
        delta = np.zeros(F.shape[0])
        for k in range(N):
            out[k] = C @ delta
            delta = F @ delta + K @ e[k]
        return out
    lam = lam.astype(np.complex128)
    keep = np.flatnonzero(lam.imag >= 0)  # one of each conjugate pair
    drive = e @ np.linalg.solve(V, K.astype(np.complex128))[keep].T  # (N, len(keep))
    H = np.empty((N, keep.size), dtype=np.complex128)
    for col, i in enumerate(keep):
        H[:, col] = lfilter([0.0, 1.0], [1.0, -lam[i]], drive[:, col])
    coef = (C @ V)[:, keep] * np.where(lam[keep].imag > 0, 2.0, 1.0)
    return (H @ coef.T).real


class _PredictorProblem:
    """Weighted one-step prediction error as a function of the innovation gain K, with Jacobian.

    ``eps = e - C delta``, ``delta(k+1) = (Ad - K C) delta(k) + K e(k)``, ``delta(0) = 0``,
    ``e`` the free-run residual. With ``F = Ad - K C = V diag(lam) V^-1``,
    ``d eps / d K_ij = -C V diag(lfilter(lam, eps_j)) V^-1[:, i]``.
    """

    def __init__(self, Ad: FloatArray, C: FloatArray, e: FloatArray, w: FloatArray) -> None:
        self.Ad, self.C, self.e, self.w = Ad, C, e, w
        self.n = Ad.shape[0]
        # returned for an unstable or defective predictor
        self.big = (e * w).T.ravel() * _UNSTABLE_RESIDUAL_FACTOR
        self._key: bytes | None = None
        self._state: tuple[Any, ...] | None = None

    def evaluate(self, k_flat: FloatArray) -> tuple[Any, ...] | None:
        """``(lam, V^-1, C V, eps)`` for the gain ``k_flat``; None if its predictor is unstable."""
        key = k_flat.tobytes()
        if key == self._key:
            return self._state
        K = k_flat.reshape(self.n, N_OUT)
        lam, V = np.linalg.eig(self.Ad - K @ self.C)
        state: tuple[Any, ...] | None = None
        if np.max(np.abs(lam)) < 1.0 and np.linalg.cond(V) < _MAX_EIGVEC_COND:
            lam = lam.astype(np.complex128)
            V = V.astype(np.complex128)
            keep = np.flatnonzero(lam.imag >= 0)
            fac = np.where(lam[keep].imag > 0, 2.0, 1.0)
            Vinv = np.linalg.inv(V)[keep]  # (nk, n)
            CV = (self.C @ V)[:, keep] * fac  # (2, nk)
            drive = self.e @ (Vinv @ K).T  # (N, nk)
            H = np.empty_like(drive)
            for col in range(keep.size):
                H[:, col] = lfilter([0.0, 1.0], [1.0, -lam[keep[col]]], drive[:, col])
            eps = self.e - (H @ CV.T).real
            if np.all(np.isfinite(eps)):
                state = (lam[keep], Vinv, CV, eps)
        self._key, self._state = key, state
        return state

    def residual(self, k_flat: FloatArray) -> FloatArray:
        """The weighted one-step prediction error, output-major (2N,)."""
        state = self.evaluate(k_flat)
        if state is None:
            return self.big
        return (state[3] * self.w).T.ravel()

    def jac(self, k_flat: FloatArray) -> FloatArray:
        """Jacobian of :meth:`residual` (2N, 2n)."""
        state = self.evaluate(k_flat)
        N = self.e.shape[0]
        if state is None:
            return np.zeros((N_OUT * N, self.n * N_OUT))
        lam, Vinv, CV, eps = state
        M = CV[:, :, None] * Vinv[None, :, :]  # (2, nk, n): o, mode, i
        nk = lam.size
        J = np.empty((N_OUT, N, self.n, N_OUT))
        for j in range(N_OUT):
            phi = np.empty((N, nk), dtype=np.complex128)
            src = eps[:, j].astype(np.complex128)
            for m in range(nk):
                phi[:, m] = lfilter([0.0, 1.0], [1.0, -lam[m]], src)
            for o in range(N_OUT):
                J[o, :, :, j] = -self.w[o] * (phi @ M[o]).real
        return J.reshape(N_OUT * N, self.n * N_OUT)


def fit_gain(Ad: FloatArray, C: FloatArray, e: FloatArray, w: FloatArray) -> FloatArray:
    """Innovation gain K (n, 2) minimising the weighted one-step prediction error, from K = 0.

    Levenberg-Marquardt with the analytic Jacobian; the deterministic model stays fixed. Returns
    K = 0 if no stable gain predicts better.
    """
    n = Ad.shape[0]
    problem = _PredictorProblem(Ad, C, e, w)
    k0 = np.zeros(n * N_OUT)
    r0 = problem.residual(k0)
    if r0 is problem.big:
        return np.zeros((n, N_OUT))
    # K only shapes the one-step predictor: a loose tolerance is plenty
    sol = least_squares(
        problem.residual, k0, jac=problem.jac, method="lm", x_scale="jac", ftol=_GAIN_TOL,
        xtol=_GAIN_TOL, gtol=_GAIN_GTOL, max_nfev=_GAIN_MAX_NFEV,
    )
    if problem.evaluate(sol.x) is None or sol.cost >= 0.5 * float(r0 @ r0):
        return np.zeros((n, N_OUT))
    return sol.x.reshape(n, N_OUT)
