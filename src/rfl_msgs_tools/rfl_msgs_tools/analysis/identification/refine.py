"""Output-error refinement of the modal model: the free-run simulation error is minimised.

The free parameters are the continuous-time poles (n numbers), ``C`` (2n numbers) and the
initial state (n numbers, a nuisance parameter); with ``B`` normalised the model itself has
``d = 3n`` free parameters. :func:`scipy.optimize.least_squares` (Levenberg-Marquardt, analytic
Jacobian) minimises the residual over the whole identification part, each output divided by its
RMS (an iteratively re-weighted approximation of the determinant criterion). The pole pattern is
fixed during one refinement; on the real/complex boundary the other pattern is refined as well
and the lower ``det(E^T E)`` wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.signal import lfilter

from rfl_msgs_tools.analysis.identification.modal import (
    Modal,
    estimate_x0,
    modal_from_poles,
    powers,
)
from rfl_msgs_tools.analysis.identification.shapes import N_OUT, FloatArray

__all__ = ["Fit", "OEProblem", "initial_B_x0", "normalise_B", "refine_best"]

_BIG_RESIDUAL = 1e100  # returned for a simulation that overflowed (the step is then rejected)
_TINY_SCALE = 1e-300  # floor of the input-weight scale (an all-zero B)
_MIN_INPUT_WEIGHT = 1e-9  # smallest |B| of a mode relative to the largest, before normalising
_RMS_FLOOR = 1e-9  # smallest residual RMS per output, relative to the output's std
_STD_FLOOR = 1e-12  # smallest std of an output, deg
_OE_TOL = 1e-8  # relative cost and step tolerance of the refinement
_OE_GTOL = 1e-10
_OE_MAX_NFEV = (150, 60)  # evaluations of the first and the re-weighted refinement
_WEIGHT_CONVERGED_RATIO = 1.25  # re-weighting stops when no weight changes by more
_NEARLY_REAL_PAIR = 0.2  # a pair with omega below this times |sigma| may be two real poles
_SPLIT_SLOW, _SPLIT_FAST = 0.5, 5.0  # ... tried as the real poles 0.5 sigma and 5 sigma
_CLOSE_REAL_POLES = 1.5  # two real poles within this factor may be a pair ...
_MERGED_PAIR_OMEGA = 0.5  # ... tried as sigma +- j 0.5 |sigma|


def _output_regressors(C: FloatArray, h: NDArray[Any], kind: str, i: int) -> list[FloatArray]:
    """Output contributions (N, 2) of a mode's unit responses.

    Real mode: one regressor ``C[:, i] h``. Complex block (``z = beta h``, ``beta = b1 + j b2``):
    the regressors of ``b1`` and ``b2``.
    """
    if kind == "r":
        return [np.outer(h.real, C[:, i])]
    c1, c2 = C[:, i], C[:, i + 1]
    return [
        np.outer(h.real, c1) + np.outer(h.imag, c2),
        -np.outer(h.imag, c1) + np.outer(h.real, c2),
    ]


def initial_B_x0(
    modal: Modal, p: FloatArray, Cm: FloatArray, u: FloatArray, y: FloatArray, wy: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Least-squares ``B`` (general) and ``x0`` given poles and ``C`` (modal basis), D = 0."""
    N = u.shape[0]
    cols_b: list[FloatArray] = []
    cols_x: list[FloatArray] = []
    for kind, i, lam in zip(modal.kinds, modal.offsets, modal.discrete_eigs(p)):
        g = lfilter([0.0, modal.dt], [1.0, -lam], u.astype(np.complex128 if kind == "c" else float))
        cols_b += _output_regressors(Cm, g, kind, i)
        cols_x += _output_regressors(Cm, powers(lam, N), kind, i)
    regs = cols_b + cols_x
    G = np.stack([(r * wy).T.ravel() for r in regs], axis=1)
    coef = np.linalg.lstsq(G, (y * wy).T.ravel(), rcond=None)[0]
    return coef[: modal.n], coef[modal.n :]


def normalise_B(
    modal: Modal, beta: FloatArray, Cm: FloatArray, x0: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Change the modal basis so B becomes the normalised ``dt`` pattern; returns (C, x0)."""
    C = Cm.copy()
    x = x0.copy()
    scale = max(float(np.max(np.abs(beta))), _TINY_SCALE)
    for kind, i in zip(modal.kinds, modal.offsets):
        if kind == "r":
            b = beta[i]
            if abs(b) < _MIN_INPUT_WEIGHT * scale:
                b = _MIN_INPUT_WEIGHT * scale
            C[:, i] = Cm[:, i] * b
            x[i] = x0[i] / b
        else:
            b = complex(beta[i], beta[i + 1])
            if abs(b) < _MIN_INPUT_WEIGHT * scale:
                b = complex(_MIN_INPUT_WEIGHT * scale)
            c1, c2 = Cm[:, i], Cm[:, i + 1]
            C[:, i] = c1 * b.real + c2 * b.imag
            C[:, i + 1] = -c1 * b.imag + c2 * b.real
            z0 = complex(x0[i], x0[i + 1]) / b
            x[i], x[i + 1] = z0.real, z0.imag
    return C, x


class OEProblem:
    """Weighted free-run (output-error) residual and its Jacobian, with a one-entry cache."""

    def __init__(self, modal: Modal, u: FloatArray, y: FloatArray, w: FloatArray) -> None:
        self.modal = modal
        self.u = u
        self.y = y
        self.w = w
        self._cache: tuple[bytes, FloatArray, list[NDArray[Any]]] | None = None

    def unpack(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(poles p, C, x0)`` from the parameter vector."""
        n = self.modal.n
        return theta[:n], theta[n : 3 * n].reshape(N_OUT, n), theta[3 * n :]

    def _states(self, theta: FloatArray) -> tuple[FloatArray, list[NDArray[Any]]]:
        key = theta.tobytes()
        if self._cache is None or self._cache[0] != key:
            p, _, x0 = self.unpack(theta)
            X, raw = self.modal.states(p, self.u, x0)
            self._cache = (key, X, raw)
        return self._cache[1], self._cache[2]

    def output(self, theta: FloatArray) -> FloatArray:
        """Free-run model output (N, 2), deg."""
        X, _ = self._states(theta)
        return X @ self.unpack(theta)[1].T

    def residual(self, theta: FloatArray) -> FloatArray:
        """The weighted residual, output-major (2N,)."""
        with np.errstate(over="ignore", invalid="ignore"):
            r = ((self.y - self.output(theta)) * self.w).T.ravel()
        if not np.all(np.isfinite(r)) or np.max(np.abs(r)) > _BIG_RESIDUAL:
            return np.full(r.shape, _BIG_RESIDUAL)
        return r

    def jac(self, theta: FloatArray) -> FloatArray:
        """Jacobian of :meth:`residual` (2N, 4n)."""
        X, raw = self._states(theta)
        p, C, _ = self.unpack(theta)
        return self.modal.jacobian(p, C, X, raw, self.w)


def _weights(E: FloatArray, y: FloatArray) -> FloatArray:
    """1 / RMS residual per output, floored so an exact fit does not blow up."""
    rms = np.sqrt(np.mean(E**2, axis=0))
    floor = _RMS_FLOOR * np.maximum(np.std(y, axis=0), _STD_FLOOR)
    return 1.0 / np.maximum(rms, floor)


@dataclass
class Fit:
    """A refined model in the normalised modal form and its free-run residual."""

    modal: Modal
    p: FloatArray
    C: FloatArray
    x0: FloatArray
    w: FloatArray
    E: FloatArray  # free-run residual on the identification data (N, 2), deg

    @property
    def log_v(self) -> float:
        """Log det(E^T E / N), the criterion used to compare fits."""
        sign, logdet = np.linalg.slogdet(self.E.T @ self.E / self.E.shape[0])
        return float(logdet) if sign > 0 else -math.inf


def _refine(
    modal: Modal,
    p0: FloatArray,
    C0: FloatArray,
    x00: FloatArray,
    u: FloatArray,
    y: FloatArray,
) -> Fit:
    """Output-error refinement from ``(p0, C0, x00)`` with re-weighting of the outputs.

    The tolerances (1e-8 relative on cost and step) are far below what the data resolve: a
    relative cost change of 1e-8 is 1e-3 of one sample's noise variance over 1e5 residuals.
    """
    theta = np.concatenate([p0, C0.ravel(), x00])
    problem = OEProblem(modal, u, y, np.ones(N_OUT))
    w = _weights(y - problem.output(theta), y)
    for max_nfev in _OE_MAX_NFEV:
        problem = OEProblem(modal, u, y, w)
        sol = least_squares(
            problem.residual,
            theta,
            jac=problem.jac,
            method="lm",
            x_scale="jac",
            ftol=_OE_TOL,
            xtol=_OE_TOL,
            gtol=_OE_GTOL,
            max_nfev=max_nfev,
        )
        if sol.cost <= 0.5 * np.sum(problem.residual(theta) ** 2):
            theta = sol.x
        w_new = _weights(y - problem.output(theta), y)
        converged = np.max(np.abs(np.log(w_new / w))) < np.log(_WEIGHT_CONVERGED_RATIO)
        w = w_new
        if converged:
            break
    p, C, x0 = (a.copy() for a in problem.unpack(theta))
    return Fit(modal, p, C, x0, w, y - problem.output(theta))


def _initial_C_x0(
    modal: Modal, p: FloatArray, u: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``C`` by least squares on the forced response, then ``x0`` given ``C``."""
    X, _ = modal.states(p, u, np.zeros(modal.n))
    C = np.linalg.lstsq(X, y, rcond=None)[0].T
    x0 = estimate_x0(modal, p, C, y - X @ C.T, 1.0 / np.maximum(np.std(y, axis=0), _STD_FLOOR))
    return C, x0


def _alternative_structure(fit: Fit) -> tuple[Modal, FloatArray] | None:
    """Another pole pattern to try when the fit sits on the real/complex boundary.

    The modal parameterisation keeps the pattern found by the subspace step, so the optimiser
    cannot turn a complex pair into two distinct real poles (or back). A nearly real pair
    (``omega < 0.2 |sigma|``) is split into the real poles ``0.5 sigma`` and ``5 sigma``; two
    real poles within a factor 1.5 become a pair. Returns ``None`` if neither applies.
    """
    modal, p = fit.modal, fit.p
    poles = [complex(p[i]) if k == "r" else complex(p[i], p[i + 1])
             for k, i in zip(modal.kinds, modal.offsets)]
    new: list[complex] | None = None
    for j, (kind, s) in enumerate(zip(modal.kinds, poles)):
        if kind == "c" and abs(s.imag) < _NEARLY_REAL_PAIR * abs(s.real):
            split = [complex(_SPLIT_SLOW * s.real), complex(_SPLIT_FAST * s.real)]
            new = poles[:j] + split + poles[j + 1 :]
            break
    if new is None:
        reals = sorted((abs(s.real), j) for j, (k, s) in enumerate(zip(modal.kinds, poles))
                       if k == "r")
        for (m1, j1), (m2, j2) in zip(reals, reals[1:]):
            if m1 > 0 and m2 / m1 < _CLOSE_REAL_POLES:
                sigma = 0.5 * (poles[j1].real + poles[j2].real)
                new = [s for j, s in enumerate(poles) if j not in (j1, j2)]
                new.append(complex(sigma, _MERGED_PAIR_OMEGA * abs(sigma)))
                break
    if new is None:
        return None
    return modal_from_poles(new, modal.dt, modal.method)


def refine_best(
    modal: Modal,
    p0: FloatArray,
    C0: FloatArray,
    x00: FloatArray,
    u: FloatArray,
    y: FloatArray,
) -> Fit:
    """:func:`_refine`, then one alternative pole pattern if warranted; the lower det wins."""
    fit = _refine(modal, p0, C0, x00, u, y)
    alt = _alternative_structure(fit)
    if alt is None:
        return fit
    modal2, p2 = alt
    X2, _ = modal2.states(p2, u, np.zeros(modal2.n))
    if not np.all(np.isfinite(X2)):
        return fit  # the alternative pattern is unstable under this integrator
    C2, x02 = _initial_C_x0(modal2, p2, u, y)
    fit2 = _refine(modal2, p2, C2, x02, u, y)
    return fit2 if fit2.log_v < fit.log_v else fit
