"""The asymptotic covariance of the output-error estimate: a sandwich with a Newey-West middle.

The refinement minimises ``V(theta) = 1/2 sum_k r_k^T r_k`` with ``r_k = W (y_k - yhat_k(theta))``,
``W = diag(w)`` the output weights (1 / RMS residual per output). At the optimum
``theta_hat - theta_0 ~ -H^-1 g`` with ``H = J^T J`` (the Gauss-Newton Hessian) and
``g = sum_k g_k``, ``g_k = J_k^T r_k`` the score of sample k, so

    cov(theta_hat) = H^-1 S H^-1,    S = var(g) = sum_{|j| <= L} w_j Gamma_j,

with ``Gamma_j = sum_k g_{k+j} g_k^T`` and the Bartlett weights ``w_j = 1 - |j| / (L + 1)``
(Newey & West 1987). When the residuals are white with unit variance, ``S -> H`` and the
sandwich is the textbook ``sigma^2 (J^T J)^-1``; when they are coloured (a plant the model does
not describe, friction, process noise), the lagged terms are what keeps the intervals honest:
the textbook form then under-states the spread. ``S`` is computed in the frequency domain, as
``Re(F^H diag(K) F) / M`` with ``F`` the FFT of the scores padded to ``M >= N + L`` samples and
``K`` the FFT of the weights, so any lag costs the same.

The lag: ``L = max(floor(4 (N / 100)^(2/9)), 2 l_0)``, ``l_0`` the first lag at which the
autocorrelation of every output's weighted residual falls inside the white-noise band
``1.96 / sqrt(N)``; at most ``N / 4``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft

from rfl_msgs_tools.analysis.identification.shapes import N_OUT, FloatArray

__all__ = [
    "CovarianceEstimate",
    "bartlett_long_run",
    "newey_west_lag",
    "residual_autocorrelation",
    "sandwich_covariance",
]

_WHITE_BAND_Z = 1.96  # the white-noise band of an autocorrelation, in 1 / sqrt(N)
_MAX_LAG_FRACTION = 0.25  # the lag is at most this fraction of the samples
_PINV_RCOND = 1e-12  # relative cut-off of the Hessian's pseudo-inverse


@dataclass(frozen=True)
class CovarianceEstimate:
    """The covariance of the estimate and how it was obtained.

    Attributes
    ----------
    covariance
        (p, p) the sandwich ``H^-1 S H^-1`` over all refined parameters (model and initial
        state), in the parameters' units squared.
    naive
        (p, p) the textbook ``s^2 H^-1``, ``s^2 = r^T r / (2N - p)``, for comparison.
    lag
        The Newey-West lag L, samples.
    autocorrelation_lag1
        Per output, the autocorrelation of its residual at lag 1.
    white_lag
        ``l_0``: the first lag at which every output's residual autocorrelation is inside the
        white-noise band (1 for white residuals).
    """

    covariance: FloatArray
    naive: FloatArray
    lag: int
    autocorrelation_lag1: tuple[float, ...]
    white_lag: int


def residual_autocorrelation(e: FloatArray, max_lag: int) -> FloatArray:
    """Autocorrelation of each column of ``e`` (N, m) at lags ``0 .. max_lag``, shape
    ``(max_lag + 1, m)`` (1 at lag 0; 0 for a constant column).
    """
    N = e.shape[0]
    x = e - e.mean(axis=0)
    M = next_fast_len(N + max_lag + 1)
    F = rfft(x, n=M, axis=0)
    acov = irfft(np.abs(F) ** 2, n=M, axis=0)[: max_lag + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(acov[0] > 0, acov / acov[0], 0.0)


def newey_west_lag(e: FloatArray) -> tuple[int, int, FloatArray]:
    """The lag L of the module docstring for the residuals ``e`` (N, m).

    Returns
    -------
    lag, white_lag, rho1
        L, ``l_0``, and the lag-1 autocorrelation per column.
    """
    N = e.shape[0]
    cap = max(1, int(_MAX_LAG_FRACTION * N))
    rho = residual_autocorrelation(e, cap)
    band = _WHITE_BAND_Z / math.sqrt(N)
    inside = np.all(np.abs(rho[1:]) <= band, axis=1)
    white_lag = int(np.argmax(inside)) + 1 if inside.any() else cap
    rule = int(math.floor(4.0 * (N / 100.0) ** (2.0 / 9.0)))
    lag = int(min(cap, max(rule, 2 * white_lag)))
    return lag, white_lag, rho[1]


def bartlett_long_run(G: FloatArray, lag: int) -> FloatArray:
    """``sum_{|j| <= lag} (1 - |j| / (lag + 1)) Gamma_j`` of the rows of ``G`` (N, p), with
    ``Gamma_j = sum_k G[k + j] G[k]^T`` (no centring: scores sum to zero at an optimum).
    """
    N, _ = G.shape
    M = next_fast_len(N + lag + 1)
    w = np.zeros(M)
    j = np.arange(lag + 1)
    w[j] = 1.0 - j / (lag + 1.0)
    w[M - j[1:]] = w[j[1:]]
    K = np.fft.rfft(w).real  # real: the weights are symmetric
    F = rfft(G, n=M, axis=0)  # (M//2 + 1, p)
    # sum over the full spectrum from the half spectrum: bins 1 .. ceil(M/2) - 1 count twice
    c = np.full(F.shape[0], 2.0)
    c[0] = 1.0
    if M % 2 == 0:
        c[-1] = 1.0
    S = ((F.conj() * (K * c)[:, None]).T @ F).real / M
    return 0.5 * (S + S.T)


def sandwich_covariance(J: FloatArray, r: FloatArray) -> CovarianceEstimate:
    """The covariance of the module docstring from the Jacobian and residual at the optimum.

    Parameters
    ----------
    J : ndarray, shape (2N, p)
        Jacobian of the weighted residual, output-major (the theta rows, then the alpha rows).
    r : ndarray, shape (2N,)
        The weighted residual, output-major.

    Returns
    -------
    CovarianceEstimate
    """
    p = J.shape[1]
    N = r.size // N_OUT
    Jk = J.reshape(N_OUT, N, p)
    rk = r.reshape(N_OUT, N)
    G = np.einsum("onp,on->np", Jk, rk)  # per-sample scores (N, p)
    H = J.T @ J
    Hinv = np.linalg.pinv(H, rcond=_PINV_RCOND, hermitian=True)
    lag, white_lag, rho1 = newey_west_lag(rk.T)
    S = bartlett_long_run(G, lag)
    cov = Hinv @ S @ Hinv
    s2 = float(r @ r) / max(r.size - p, 1)
    return CovarianceEstimate(
        covariance=0.5 * (cov + cov.T), naive=s2 * Hinv, lag=lag,
        autocorrelation_lag1=tuple(float(v) for v in rho1), white_lag=white_lag,
    )
