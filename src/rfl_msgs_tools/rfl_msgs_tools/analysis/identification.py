"""State-space identification of the rotary flexible link from an input/output record (SPEC §7).

Pure numerics (numpy/scipy): no ROS, no plotting. The caller extracts ``u`` (V) and
``y = [theta, alpha]`` (deg) sampled every ``dt`` seconds, e.g. from a bag, and calls
:func:`identify`.

Method, per model order ``n``
-----------------------------
1. **Split in time**: the first ``split`` fraction of the samples identifies, the rest validates.
2. **PO-MOESP subspace step** (Verhaegen & Dewilde 1992) on the identification part, with
   ``horizon`` past and future block rows. The lower-triangular factor L of the LQ
   decomposition of the stacked block-Hankel matrix ``[U_f; U_p; Y_p; Y_f]`` is computed in
   covariance form, ``L = chol(H H^T)``, with the small product (240 x 240 at horizon 40)
   accumulated over chunks of Hankel columns: memory stays at a few MB whatever the record
   length, and no SVD of an N-column matrix is taken. The SVD of the small block ``L32`` gives
   the extended observability matrix, hence ``(Ad, Cd)`` by shift invariance; ``Bd`` and the
   initial state follow by linear least squares with ``D = 0``. The factor is computed once
   and shared by all orders. Inputs and outputs are scaled to unit standard deviation for this
   step only.
3. **Output-error refinement**: the subspace model is brought to real modal form (1x1 blocks for
   real poles, 2x2 blocks ``[[sigma, omega], [-omega, sigma]]`` for complex pairs). The free
   parameters are the continuous-time poles (n numbers), ``C`` (2n numbers) and the initial
   state (n numbers, a nuisance parameter estimated jointly over the whole identification
   part; its starting value is the subspace step's); ``B`` is normalised to ``dt`` (first
   entry of each 2x2 block), which removes the modal similarity freedom, so the model itself
   has ``d = 3n`` free parameters,
   the dimension of the set of n-th order 1-input 2-output models with ``D = 0``. The free-run
   simulation error over the whole identification part is minimised with
   :func:`scipy.optimize.least_squares` (Levenberg-Marquardt, analytic Jacobian). Each output's
   residual is divided by its RMS (from the starting model, then once more from the refined
   one), an iteratively re-weighted approximation of the determinant criterion.
   Simulation runs one first-order recursion per mode through :func:`scipy.signal.lfilter`.
   The pole pattern (how many real poles, how many pairs) is fixed during one refinement; if
   the result sits on the real/complex boundary (a nearly real pair, or two real poles within a
   factor 1.5), the other pattern is refined as well and the lower ``det(E^T E)`` wins.
4. **Continuous time** follows the plant's integrator (:func:`discrete_to_continuous`): Euler,
   ``A_c = (A_d - I)/dt``, ``B_c = B_d/dt``; zero-order hold, ``A_c = logm(A_d)/dt``. So
   ``PlantModel.discrete()`` of the result gives back the identified discrete model exactly, and a
   model identified from the simulated plant has the plant's own poles.
5. **One-step-ahead predictor**: the innovation form ``x(k+1) = Ad x + Bd u + K (y - Cd x)``
   with the deterministic part fixed and the gain ``K`` (n x 2) fitted on the identification
   part by prediction-error minimisation (least squares on the weighted one-step prediction
   error, analytic Jacobian, from ``K = 0``; ``K = 0`` is kept unless a gain with a stable
   ``Ad - K Cd`` predicts better). For a plant with white measurement
   noise only, ``K`` comes out near zero and the one-step fit equals the free-run fit; an
   under-modelled order gets a large ``K``.

Validation (fits)
-----------------
On the validation part, the initial state is the least-squares estimate over its **first second**
(``round(1/dt)`` samples) given the model; the free run is simulated from it, and the one-step
predictor starts from it. ``fit = 100 (1 - ||y - yhat|| / ||y - mean(y)||)`` per output over the
whole validation part.

Criteria
--------
From the free-run residual ``E`` (N x 2, deg) of the refined model on the **identification**
part, ``N`` its number of samples, ``d = 3 n``:
``V = det(E^T E / N)`` (deg^4, the determinant, not the mean), ``MSE = trace(E^T E) / N``
(deg^2, squared error summed over both outputs, averaged over samples),
``FPE = V (1 + d/N) / (1 - d/N)``, ``AIC = N log V + 2 d``, ``MDL = N log V + d log N``.

Order selection
---------------
The smallest order whose validation free-run fit is within ``0.5`` percentage point of the best
order's for theta and within ``1`` point of the best for alpha (bests taken separately over the
orders tried). If no order meets both, the MDL minimum. The reason string says which rule
decided and names the numbers; it also names the MDL minimum for comparison.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray
from scipy.linalg import expm, logm
from scipy.optimize import least_squares
from scipy.signal import lfilter

from rfl_plant_sim.plant.model import DISCRETIZATIONS, PlantModel

__all__ = [
    "FIT_TOLERANCE_PCT",
    "IdentificationError",
    "IdentificationResult",
    "OUTPUT_NAMES",
    "OrderResult",
    "discrete_to_continuous",
    "fit_percent",
    "identify",
]

OUTPUT_NAMES = ("theta", "alpha")
#: Selection tolerance in percentage points of free-run validation fit, per output.
FIT_TOLERANCE_PCT = {"theta": 0.5, "alpha": 1.0}

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_N_IN = 1
_N_OUT = 2
_CHUNK = 8192  # Hankel columns per chunk of the data product (16 MB at horizon 40)
_BIG_RESIDUAL = 1e100  # returned for a simulation that overflowed (the step is then rejected)


class IdentificationError(ValueError):
    """The data cannot support the requested identification (too short, malformed, singular)."""


# ---------------------------------------------------------------------------------------------
# Public helpers
# ---------------------------------------------------------------------------------------------


def discrete_to_continuous(
    Ad: FloatArray, Bd: FloatArray, dt: float, method: str = "euler"
) -> tuple[FloatArray, FloatArray]:
    """Convert a discrete model ``(Ad, Bd)`` to continuous time, inverting :func:`discretize`.

    Parameters
    ----------
    Ad : ndarray, shape (n, n)
        Discrete state matrix (per sample).
    Bd : ndarray, shape (n,) or (n, m)
        Discrete input matrix (per sample and per V).
    dt : float
        Sample period, s.
    method : {'euler', 'zoh'}
        ``'euler'``: ``Ac = (Ad - I)/dt``, ``Bc = Bd/dt`` (forward Euler, the plant default).
        ``'zoh'``: ``Ac = logm(Ad)/dt`` (principal logarithm) and ``Bc`` solves
        ``Bd = (int_0^dt expm(Ac t) dt) Bc``.

    Returns
    -------
    Ac : ndarray, shape (n, n)
        Continuous state matrix, 1/s.
    Bc : ndarray, shape (n, m)
        Continuous input matrix.

    Raises
    ------
    IdentificationError
        ``zoh`` and ``Ad`` has no real logarithm (an eigenvalue on the closed negative real axis),
        or the input integral is singular.
    """
    Ad = np.asarray(Ad, dtype=np.float64)
    n = Ad.shape[0]
    Bd = np.asarray(Bd, dtype=np.float64).reshape(n, -1)
    if not (np.isfinite(dt) and dt > 0):
        raise IdentificationError(f"dt must be a positive number of seconds, got {dt!r}")
    if method == "euler":
        return (Ad - np.eye(n)) / dt, Bd / dt
    if method != "zoh":
        raise IdentificationError(
            f"unknown discretization {method!r}; use one of {DISCRETIZATIONS}"
        )
    eig = np.linalg.eigvals(Ad)
    bad = eig[(np.abs(eig.imag) <= 1e-12 * np.maximum(1.0, np.abs(eig))) & (eig.real <= 0)]
    if bad.size:
        raise IdentificationError(
            f"zoh: Ad has eigenvalue(s) {np.round(bad.real, 6).tolist()} on the negative real "
            "axis, which no real continuous-time model produces"
        )
    Ac = logm(Ad)
    if np.iscomplexobj(Ac):
        if np.max(np.abs(Ac.imag)) > 1e-8 * max(1.0, float(np.max(np.abs(Ac.real)))):
            raise IdentificationError("zoh: the matrix logarithm of Ad is not real")
        Ac = Ac.real
    Ac = np.asarray(Ac, dtype=np.float64) / dt
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = Ac
    block[:n, n:] = np.eye(n)
    psi = expm(block * dt)[:n, n:]  # int_0^dt expm(Ac t) dt
    try:
        Bc = np.linalg.solve(psi, Bd)
    except np.linalg.LinAlgError as exc:
        raise IdentificationError("zoh: the input integral of Ad is singular") from exc
    return Ac, Bc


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


# ---------------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------------


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class OrderResult:
    """The identified model of one order and its figures of merit.

    Attributes
    ----------
    n : int
        Model order (state dimension).
    fit_free_run_pct, fit_one_step_pct : dict
        ``{'theta': %, 'alpha': %}`` validation fits of the free-run simulation and of the
        one-step-ahead innovation predictor.
    mse : float
        ``trace(E^T E)/N`` of the free-run residual on the identification part, deg^2.
    fpe, aic, mdl : float
        Akaike's final prediction error (deg^4), AIC and MDL (dimensionless), from
        ``V = det(E^T E / N)`` on the identification part with ``d = n_params``.
    model : PlantModel
        Continuous-time model in real modal form (outputs deg, input V), with the record's ``dt``
        and discretisation.
    poles : ndarray of complex, shape (n,)
        Continuous-time poles, rad/s, sorted by real then imaginary part.
    dc_gain : ndarray, shape (2,)
        Steady-state output per volt ``-C A^-1 B``, deg/V (inf for a pole at 0).
    t_val : ndarray, shape (Nv,)
        Time of the validation samples from the record start, s.
    y_val, y_val_free_run, y_val_one_step : ndarray, shape (Nv, 2)
        Measured validation outputs, free-run simulation and one-step-ahead prediction, deg.
    n_params : int
        ``d``, free parameters of the model (``3 n``; the initial state is not counted).
    predictor_gain : ndarray, shape (n, 2)
        Innovation gain ``K`` of the one-step predictor, in the model's (modal, discrete) basis.
    seconds : float
        Wall time spent on this order, s.
    """

    n: int
    fit_free_run_pct: dict[str, float]
    fit_one_step_pct: dict[str, float]
    mse: float
    fpe: float
    aic: float
    mdl: float
    model: PlantModel
    poles: ComplexArray
    dc_gain: FloatArray
    t_val: FloatArray = field(repr=False)
    y_val: FloatArray = field(repr=False)
    y_val_free_run: FloatArray = field(repr=False)
    y_val_one_step: FloatArray = field(repr=False)
    n_params: int = 0
    predictor_gain: FloatArray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no time series).

        Returns
        -------
        dict
            Keys ``n, fit_free_run_pct, fit_one_step_pct, mse, fpe, aic, mdl, model`` (``A, B, C,
            D, dt`` as nested lists), ``poles`` (``[[re, im], ...]``, rad/s) and ``dc_gain``
            (deg/V). Non-finite numbers become ``None``.
        """
        return {
            "n": int(self.n),
            "fit_free_run_pct": {k: _finite_or_none(v) for k, v in self.fit_free_run_pct.items()},
            "fit_one_step_pct": {k: _finite_or_none(v) for k, v in self.fit_one_step_pct.items()},
            "mse": _finite_or_none(self.mse),
            "fpe": _finite_or_none(self.fpe),
            "aic": _finite_or_none(self.aic),
            "mdl": _finite_or_none(self.mdl),
            "model": {
                "A": self.model.A.tolist(),
                "B": self.model.B.tolist(),
                "C": self.model.C.tolist(),
                "D": self.model.D.tolist(),
                "dt": float(self.model.dt),
            },
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "dc_gain": [_finite_or_none(g) for g in self.dc_gain],
        }


@dataclass(frozen=True)
class IdentificationResult:
    """Models of every order tried and the selected one.

    Attributes
    ----------
    orders : list of OrderResult
        One per order, in the order tried.
    selected_order : int
        The chosen order (see the module docstring for the rule).
    selection_reason : str
        Human-readable justification with the numbers.
    split : float
        Fraction of the samples used for identification (the first part).
    n_samples : int
        Samples in the record.
    dt : float
        Sample period, s.
    discretization : str
        ``'euler'`` or ``'zoh'``, the integrator the models assume.
    horizon : int
        Block rows (past and future) of the subspace step.
    n_identification, n_validation : int
        Samples in each part.
    singular_values : ndarray
        Singular values of the PO-MOESP block ``L32`` (scaled data), largest first: a gap after
        the n-th hints at order n.
    seconds : float
        Wall time of the whole identification, s.
    """

    orders: list[OrderResult]
    selected_order: int
    selection_reason: str
    split: float
    n_samples: int
    dt: float
    discretization: str
    horizon: int = 40
    n_identification: int = 0
    n_validation: int = 0
    singular_values: FloatArray = field(default_factory=lambda: np.zeros(0), repr=False)
    seconds: float = 0.0

    @property
    def selected(self) -> OrderResult:
        """The :class:`OrderResult` of the selected order."""
        return self.order(self.selected_order)

    def order(self, n: int) -> OrderResult:
        """The :class:`OrderResult` of order ``n`` (``KeyError`` if it was not tried)."""
        for res in self.orders:
            if res.n == n:
                return res
        raise KeyError(f"order {n} was not identified; tried {[r.n for r in self.orders]}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary without time series.

        Returns
        -------
        dict
            ``orders`` (each :meth:`OrderResult.to_dict`), ``selected_order``,
            ``selection_reason``, ``split``, ``n_samples``, ``dt``, ``discretization``,
            ``horizon``, ``n_identification``, ``n_validation``, ``singular_values`` and
            ``seconds``.
        """
        return {
            "orders": [res.to_dict() for res in self.orders],
            "selected_order": int(self.selected_order),
            "selection_reason": self.selection_reason,
            "split": float(self.split),
            "n_samples": int(self.n_samples),
            "dt": float(self.dt),
            "discretization": self.discretization,
            "horizon": int(self.horizon),
            "n_identification": int(self.n_identification),
            "n_validation": int(self.n_validation),
            "singular_values": [float(v) for v in self.singular_values],
            "seconds": float(self.seconds),
        }


# ---------------------------------------------------------------------------------------------
# Subspace step (PO-MOESP)
# ---------------------------------------------------------------------------------------------


def _lq_factor(u: FloatArray, y: FloatArray, s: int) -> FloatArray:
    """Lower-triangular L with ``[U_f; U_p; Y_p; Y_f] = L Q`` (Q with orthonormal rows).

    Covariance (normal-equation) form: ``L = chol(H H^T)`` with the 240 x 240 product (at
    ``s = 40``) accumulated over chunks of Hankel columns, so only one chunk of the Hankel
    matrix exists at a time. ``u`` (N,), ``y`` (N, l) already scaled; ``s`` block rows past and
    future. Hankel column ``j`` holds samples ``j .. j + 2s - 1``; output block rows are
    ordered sample-major. Noise-free data make ``H H^T`` singular: a jitter of 1e-12 (then
    1e-10, 1e-8) of its mean diagonal is then added, far below anything a noisy record holds.
    """
    l = y.shape[1]
    n_cols = u.shape[0] - 2 * s + 1
    uw = sliding_window_view(u, 2 * s)  # (M, 2s), view
    yw = sliding_window_view(y, 2 * s, axis=0)  # (M, l, 2s), view
    rows = 2 * s * (1 + l)
    G = np.zeros((rows, rows))
    for j0 in range(0, n_cols, _CHUNK):
        j1 = min(n_cols, j0 + _CHUNK)
        ych = np.ascontiguousarray(yw[j0:j1].transpose(0, 2, 1)).reshape(j1 - j0, 2 * s * l)
        chunk = np.hstack([uw[j0:j1, s:], uw[j0:j1, :s], ych[:, : s * l], ych[:, s * l :]])
        G += chunk.T @ chunk
    scale = float(np.trace(G)) / rows
    for jitter in (0.0, 1e-12, 1e-10, 1e-8):
        try:
            return np.linalg.cholesky(G + (jitter * scale) * np.eye(rows))
        except np.linalg.LinAlgError:
            continue
    raise IdentificationError("the data matrix of the subspace step is numerically singular")


def _observability(L: FloatArray, s: int, l: int, m: int) -> tuple[FloatArray, FloatArray]:
    """Left singular vectors and singular values of L32 (the PO-MOESP weighted projection)."""
    a = s * m
    b = a + s * (m + l)
    L32 = L[b : b + s * l, a:b]
    U, sv, _ = np.linalg.svd(L32, full_matrices=False)
    return U, sv


def _subspace_AC(U: FloatArray, sv: FloatArray, n: int, l: int) -> tuple[FloatArray, FloatArray]:
    gamma = U[:, :n] * np.sqrt(sv[:n])
    C = gamma[:l, :]
    A = np.linalg.lstsq(gamma[:-l, :], gamma[l:, :], rcond=None)[0]
    return A, C


# ---------------------------------------------------------------------------------------------
# Real modal structure: simulation, Jacobian
# ---------------------------------------------------------------------------------------------


class _Modal:
    """Real modal form with B normalised to ``dt`` (first state of each block).

    Pole parameters share the state offsets: a real mode ``i`` has the continuous pole ``s``;
    a complex block at ``i, i+1`` has ``sigma, omega`` (poles ``sigma +- j omega``, A-block
    ``[[sigma, omega], [-omega, sigma]]``). In discrete time the block's complex state
    ``z = x_i + j x_{i+1}`` obeys ``z(k+1) = mu z(k) + dt u(k)`` with ``mu = phi(sigma - j omega)``,
    ``phi(s) = 1 + dt s`` (Euler) or ``exp(dt s)`` (ZOH).
    """

    def __init__(self, kinds: tuple[str, ...], dt: float, method: str) -> None:
        self.kinds = kinds
        self.dt = dt
        self.method = method
        self.offsets: list[int] = []
        i = 0
        for kind in kinds:
            self.offsets.append(i)
            i += 1 if kind == "r" else 2
        self.n = i

    # pole maps --------------------------------------------------------------------------
    def phi(self, s: complex) -> complex:
        return np.exp(self.dt * s) if self.method == "zoh" else 1.0 + self.dt * s

    def dphi(self, s: complex) -> complex:
        return self.dt * np.exp(self.dt * s) if self.method == "zoh" else self.dt

    def phi_inv(self, lam: complex) -> complex:
        if self.method == "zoh":
            if abs(lam.imag) == 0.0 and lam.real <= 1e-3:
                lam = 1e-3  # a non-positive real discrete pole has no real ZOH equivalent
            return complex(np.log(complex(lam))) / self.dt
        return (lam - 1.0) / self.dt

    def discrete_eigs(self, p: FloatArray) -> list[complex]:
        """Per mode: real ``lambda`` or the block's ``mu`` (complex)."""
        out: list[complex] = []
        for kind, i in zip(self.kinds, self.offsets):
            if kind == "r":
                out.append(float(np.real(self.phi(p[i]))))
            else:
                out.append(complex(self.phi(complex(p[i], -p[i + 1]))))
        return out

    def poles(self, p: FloatArray) -> ComplexArray:
        out: list[complex] = []
        for kind, i in zip(self.kinds, self.offsets):
            if kind == "r":
                out.append(complex(p[i]))
            else:
                out += [complex(p[i], p[i + 1]), complex(p[i], -p[i + 1])]
        return np.array(out, dtype=np.complex128)

    def continuous_A(self, p: FloatArray) -> FloatArray:
        A = np.zeros((self.n, self.n))
        for kind, i in zip(self.kinds, self.offsets):
            if kind == "r":
                A[i, i] = p[i]
            else:
                A[i : i + 2, i : i + 2] = [[p[i], p[i + 1]], [-p[i + 1], p[i]]]
        return A

    def discrete_AB(self, p: FloatArray) -> tuple[FloatArray, FloatArray]:
        Ad = np.zeros((self.n, self.n))
        Bd = np.zeros((self.n, 1))
        for kind, i, lam in zip(self.kinds, self.offsets, self.discrete_eigs(p)):
            Bd[i, 0] = self.dt
            if kind == "r":
                Ad[i, i] = float(np.real(lam))
            else:
                a, b = lam.real, -lam.imag  # lam = mu = a - j b
                Ad[i : i + 2, i : i + 2] = [[a, b], [-b, a]]
        return Ad, Bd

    # simulation ---------------------------------------------------------------------------
    def states(
        self, p: FloatArray, u: FloatArray, x0: FloatArray
    ) -> tuple[FloatArray, list[NDArray[Any]]]:
        """State trajectory (N, n) and the per-mode raw trajectories (real or complex)."""
        N = u.shape[0]
        X = np.empty((N, self.n))
        raw: list[NDArray[Any]] = []
        dt = self.dt
        with np.errstate(over="ignore", invalid="ignore"):
            for kind, i, lam in zip(self.kinds, self.offsets, self.discrete_eigs(p)):
                if kind == "r":
                    x = lfilter([0.0, dt], [1.0, -lam], u, zi=[x0[i]])[0]
                    X[:, i] = x
                else:
                    x = lfilter(
                        [0.0, dt], [1.0, -lam], u.astype(np.complex128),
                        zi=[complex(x0[i], x0[i + 1])],
                    )[0]
                    X[:, i] = x.real
                    X[:, i + 1] = x.imag
                raw.append(x)
        return X, raw

    def free_basis(self, p: FloatArray, N: int) -> FloatArray:
        """Free responses: ``F[j]`` (N, n) is the state trajectory from ``x0 = e_j``, u = 0."""
        F = np.zeros((self.n, N, self.n))
        k = np.arange(N)
        for kind, i, lam in zip(self.kinds, self.offsets, self.discrete_eigs(p)):
            pw = np.power(lam, k)
            if kind == "r":
                F[i, :, i] = pw
            else:
                F[i, :, i], F[i, :, i + 1] = pw.real, pw.imag  # z0 = 1
                F[i + 1, :, i], F[i + 1, :, i + 1] = -pw.imag, pw.real  # z0 = j
        return F

    def jacobian(
        self,
        p: FloatArray,
        C: FloatArray,
        X: FloatArray,
        raw: list[NDArray[Any]],
        w: FloatArray,
    ) -> FloatArray:
        """Jacobian (2N, 4n) of the weighted residual ``w_l (y_l - (X C^T)_l)``.

        Built column by column in a (4n, 2, N) array, returned as its (Fortran-ordered)
        transposed view.
        """
        N, n = X.shape
        JT = np.zeros((4 * n, _N_OUT, N))
        k = np.arange(N)
        for kind, i, lam, x in zip(self.kinds, self.offsets, self.discrete_eigs(p), raw):
            pw = np.power(lam, k)
            if kind == "r":
                dx = lfilter([0.0, 1.0], [1.0, -lam], x) * self.dphi(p[i])
                for o in range(_N_OUT):
                    JT[i, o] = (-w[o] * C[o, i]) * dx
                    JT[3 * n + i, o] = (-w[o] * C[o, i]) * pw
            else:
                q = complex(p[i], -p[i + 1])
                dz = lfilter([0.0, 1.0], [1.0, -lam], x) * self.dphi(q)
                # d/dsigma = dz, d/domega = -j dz, d/dx0_re = pw, d/dx0_im = j pw, as (Re, Im)
                parts = (
                    (i, dz.real, dz.imag),
                    (i + 1, dz.imag, -dz.real),
                    (3 * n + i, pw.real, pw.imag),
                    (3 * n + i + 1, -pw.imag, pw.real),
                )
                for col, re, im in parts:
                    for o in range(_N_OUT):
                        JT[col, o] = -w[o] * (C[o, i] * re + C[o, i + 1] * im)
        for o in range(_N_OUT):
            JT[n + o * n : n + (o + 1) * n, o] = (-w[o]) * X.T
        return JT.reshape(4 * n, _N_OUT * N).T


def _modal_from_subspace(
    A: FloatArray, C: FloatArray, dt: float, method: str
) -> tuple[_Modal, FloatArray, FloatArray]:
    """Real modal structure, continuous pole parameters and ``C T`` in the modal basis ``T``.

    Unstable discrete eigenvalues are reflected into the unit disc (``1 / conj(lambda)``).
    """
    eig, V = np.linalg.eig(A)
    modes: list[tuple[str, complex, NDArray[Any]]] = []
    for lam, v in zip(eig, V.T):
        if lam.imag < 0:
            continue
        if abs(lam) > 1.0:
            lam = lam / abs(lam) ** 2
        modes.append(("r" if lam.imag == 0 else "c", complex(lam), v))
    structure_probe = _Modal(tuple(m[0] for m in modes), dt, method)
    keyed = []
    for kind, lam, v in modes:
        s = structure_probe.phi_inv(lam)
        keyed.append((abs(s), kind, s, v))
    keyed.sort(key=lambda item: (item[0], item[1]))
    kinds = tuple(item[1] for item in keyed)
    modal = _Modal(kinds, dt, method)
    n = A.shape[0]
    p = np.zeros(n)
    T = np.zeros((n, n))
    for (_, kind, s, v), i in zip(keyed, modal.offsets):
        if kind == "r":
            p[i] = s.real
            T[:, i] = v.real
        else:
            p[i], p[i + 1] = s.real, abs(s.imag)
            T[:, i], T[:, i + 1] = v.real, v.imag
    return modal, p, C @ T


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


def _initial_B_x0(
    modal: _Modal, p: FloatArray, Cm: FloatArray, u: FloatArray, y: FloatArray, wy: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Least-squares ``B`` (general) and ``x0`` given poles and ``C`` (modal basis), D = 0."""
    N = u.shape[0]
    k = np.arange(N)
    cols_b: list[FloatArray] = []
    cols_x: list[FloatArray] = []
    for kind, i, lam in zip(modal.kinds, modal.offsets, modal.discrete_eigs(p)):
        g = lfilter([0.0, modal.dt], [1.0, -lam], u.astype(np.complex128 if kind == "c" else float))
        cols_b += _output_regressors(Cm, g, kind, i)
        cols_x += _output_regressors(Cm, np.power(lam, k), kind, i)
    regs = cols_b + cols_x
    G = np.stack([(r * wy).T.ravel() for r in regs], axis=1)
    coef = np.linalg.lstsq(G, (y * wy).T.ravel(), rcond=None)[0]
    return coef[: modal.n], coef[modal.n :]


def _normalise_B(
    modal: _Modal, beta: FloatArray, Cm: FloatArray, x0: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Change the modal basis so B becomes the normalised ``dt`` pattern; returns (C, x0)."""
    C = Cm.copy()
    x = x0.copy()
    scale = max(float(np.max(np.abs(beta))), 1e-300)
    for kind, i in zip(modal.kinds, modal.offsets):
        if kind == "r":
            b = beta[i]
            if abs(b) < 1e-9 * scale:
                b = 1e-9 * scale
            C[:, i] = Cm[:, i] * b
            x[i] = x0[i] / b
        else:
            b = complex(beta[i], beta[i + 1])
            if abs(b) < 1e-9 * scale:
                b = complex(1e-9 * scale)
            c1, c2 = Cm[:, i], Cm[:, i + 1]
            C[:, i] = c1 * b.real + c2 * b.imag
            C[:, i + 1] = -c1 * b.imag + c2 * b.real
            z0 = complex(x0[i], x0[i + 1]) / b
            x[i], x[i + 1] = z0.real, z0.imag
    return C, x


class _OEProblem:
    """Weighted free-run (output-error) residual and its Jacobian, with a one-entry cache."""

    def __init__(self, modal: _Modal, u: FloatArray, y: FloatArray, w: FloatArray) -> None:
        self.modal = modal
        self.u = u
        self.y = y
        self.w = w
        self._key: bytes | None = None
        self._X: FloatArray | None = None
        self._raw: list[NDArray[Any]] = []

    def unpack(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        n = self.modal.n
        return theta[:n], theta[n : 3 * n].reshape(_N_OUT, n), theta[3 * n :]

    def _states(self, theta: FloatArray) -> tuple[FloatArray, list[NDArray[Any]]]:
        key = theta.tobytes()
        if key != self._key:
            p, _, x0 = self.unpack(theta)
            self._X, self._raw = self.modal.states(p, self.u, x0)
            self._key = key
        assert self._X is not None
        return self._X, self._raw

    def output(self, theta: FloatArray) -> FloatArray:
        X, _ = self._states(theta)
        return X @ self.unpack(theta)[1].T

    def residual(self, theta: FloatArray) -> FloatArray:
        with np.errstate(over="ignore", invalid="ignore"):
            r = ((self.y - self.output(theta)) * self.w).T.ravel()
        if not np.all(np.isfinite(r)) or np.max(np.abs(r)) > _BIG_RESIDUAL:
            return np.full(r.shape, _BIG_RESIDUAL)
        return r

    def jac(self, theta: FloatArray) -> FloatArray:
        X, raw = self._states(theta)
        p, C, _ = self.unpack(theta)
        return self.modal.jacobian(p, C, X, raw, self.w)


def _weights(E: FloatArray, y: FloatArray) -> FloatArray:
    """1 / RMS residual per output, floored so an exact fit does not blow up."""
    rms = np.sqrt(np.mean(E**2, axis=0))
    floor = 1e-9 * np.maximum(np.std(y, axis=0), 1e-12)
    return 1.0 / np.maximum(rms, floor)


@dataclass
class _Fit:
    """A refined model in the normalised modal form and its free-run residual."""

    modal: _Modal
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
    modal: _Modal,
    p0: FloatArray,
    C0: FloatArray,
    x00: FloatArray,
    u: FloatArray,
    y: FloatArray,
) -> _Fit:
    """Output-error refinement from ``(p0, C0, x00)`` with re-weighting of the outputs.

    The tolerances (1e-8 relative on cost and step) are far below what the data resolve: a
    relative cost change of 1e-8 is 1e-3 of one sample's noise variance over 1e5 residuals.
    """
    theta = np.concatenate([p0, C0.ravel(), x00])
    problem = _OEProblem(modal, u, y, np.ones(_N_OUT))
    w = _weights(y - problem.output(theta), y)
    for max_nfev in (150, 60):
        problem = _OEProblem(modal, u, y, w)
        sol = least_squares(
            problem.residual,
            theta,
            jac=problem.jac,
            method="lm",
            x_scale="jac",
            ftol=1e-8,
            xtol=1e-8,
            gtol=1e-10,
            max_nfev=max_nfev,
        )
        if sol.cost <= 0.5 * np.sum(problem.residual(theta) ** 2):
            theta = sol.x
        w_new = _weights(y - problem.output(theta), y)
        converged = np.max(np.abs(np.log(w_new / w))) < np.log(1.25)
        w = w_new
        if converged:
            break
    p, C, x0 = (a.copy() for a in problem.unpack(theta))
    return _Fit(modal, p, C, x0, w, y - problem.output(theta))


def _initial_C_x0(
    modal: _Modal, p: FloatArray, u: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``C`` by least squares on the forced response, then ``x0`` given ``C``."""
    X, _ = modal.states(p, u, np.zeros(modal.n))
    C = np.linalg.lstsq(X, y, rcond=None)[0].T
    x0 = _estimate_x0(modal, p, C, y - X @ C.T, 1.0 / np.maximum(np.std(y, axis=0), 1e-12))
    return C, x0


def _alternative_structure(fit: _Fit) -> tuple[_Modal, FloatArray] | None:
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
        if kind == "c" and abs(s.imag) < 0.2 * abs(s.real):
            new = poles[:j] + [complex(0.5 * s.real), complex(5.0 * s.real)] + poles[j + 1 :]
            break
    if new is None:
        reals = sorted((abs(s.real), j) for j, (k, s) in enumerate(zip(modal.kinds, poles))
                       if k == "r")
        for (m1, j1), (m2, j2) in zip(reals, reals[1:]):
            if m1 > 0 and m2 / m1 < 1.5:
                sigma = 0.5 * (poles[j1].real + poles[j2].real)
                new = [s for j, s in enumerate(poles) if j not in (j1, j2)]
                new.append(complex(sigma, 0.5 * abs(sigma)))
                break
    if new is None:
        return None
    return _modal_from_poles(new, modal.dt, modal.method)


def _modal_from_poles(poles: list[complex], dt: float, method: str) -> tuple[_Modal, FloatArray]:
    """Structure and parameters from continuous poles (one entry per real pole or pair)."""
    ordered = sorted(poles, key=lambda s: (abs(s), s.imag != 0))
    modal = _Modal(tuple("r" if s.imag == 0 else "c" for s in ordered), dt, method)
    p = np.zeros(modal.n)
    for s, kind, i in zip(ordered, modal.kinds, modal.offsets):
        if kind == "r":
            p[i] = s.real
        else:
            p[i], p[i + 1] = s.real, abs(s.imag)
    return modal, p


def _refine_best(
    modal: _Modal,
    p0: FloatArray,
    C0: FloatArray,
    x00: FloatArray,
    u: FloatArray,
    y: FloatArray,
) -> _Fit:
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


# ---------------------------------------------------------------------------------------------
# Innovation predictor
# ---------------------------------------------------------------------------------------------


def _innovation_correction(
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
    if np.linalg.cond(V) > 1e10:  # near-defective: plain recursion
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
        self.big = (e * w).T.ravel() * 1e3  # returned for an unstable or defective predictor
        self._key: bytes | None = None
        self._state: tuple[Any, ...] | None = None

    def _eval(self, k_flat: FloatArray) -> tuple[Any, ...] | None:
        key = k_flat.tobytes()
        if key == self._key:
            return self._state
        K = k_flat.reshape(self.n, _N_OUT)
        lam, V = np.linalg.eig(self.Ad - K @ self.C)
        state: tuple[Any, ...] | None = None
        if np.max(np.abs(lam)) < 1.0 and np.linalg.cond(V) < 1e10:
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
        state = self._eval(k_flat)
        if state is None:
            return self.big
        return (state[3] * self.w).T.ravel()

    def jac(self, k_flat: FloatArray) -> FloatArray:
        state = self._eval(k_flat)
        N = self.e.shape[0]
        if state is None:
            return np.zeros((_N_OUT * N, self.n * _N_OUT))
        lam, Vinv, CV, eps = state
        M = CV[:, :, None] * Vinv[None, :, :]  # (2, nk, n): o, mode, i
        nk = lam.size
        J = np.empty((_N_OUT, N, self.n, _N_OUT))
        for j in range(_N_OUT):
            phi = np.empty((N, nk), dtype=np.complex128)
            src = eps[:, j].astype(np.complex128)
            for m in range(nk):
                phi[:, m] = lfilter([0.0, 1.0], [1.0, -lam[m]], src)
            for o in range(_N_OUT):
                J[o, :, :, j] = -self.w[o] * (phi @ M[o]).real
        return J.reshape(_N_OUT * N, self.n * _N_OUT)


def _fit_gain(Ad: FloatArray, C: FloatArray, e: FloatArray, w: FloatArray) -> FloatArray:
    """Innovation gain K (n, 2) minimising the weighted one-step prediction error, from K = 0.

    Levenberg-Marquardt with the analytic Jacobian; the deterministic model stays fixed. Returns
    K = 0 if no stable gain predicts better.
    """
    n = Ad.shape[0]
    problem = _PredictorProblem(Ad, C, e, w)
    k0 = np.zeros(n * _N_OUT)
    r0 = problem.residual(k0)
    if r0 is problem.big:
        return np.zeros((n, _N_OUT))
    # K only shapes the one-step predictor: a loose tolerance is plenty
    sol = least_squares(
        problem.residual, k0, jac=problem.jac, method="lm", x_scale="jac", ftol=1e-6,
        xtol=1e-6, gtol=1e-10, max_nfev=100,
    )
    if problem._eval(sol.x) is None or sol.cost >= 0.5 * float(r0 @ r0):
        return np.zeros((n, _N_OUT))
    return sol.x.reshape(n, _N_OUT)


# ---------------------------------------------------------------------------------------------
# Validation and criteria
# ---------------------------------------------------------------------------------------------


def _estimate_x0(
    modal: _Modal, p: FloatArray, C: FloatArray, resid: FloatArray, w: FloatArray
) -> FloatArray:
    """Least-squares initial state explaining ``resid`` (output minus forced response)."""
    F = modal.free_basis(p, resid.shape[0])
    G = np.stack([((Fj @ C.T) * w).T.ravel() for Fj in F], axis=1)
    return np.linalg.lstsq(G, (resid * w).T.ravel(), rcond=None)[0]


def _criteria(E: FloatArray, d: int) -> tuple[float, float, float, float]:
    """MSE, FPE, AIC, MDL from the residual ``E`` (N, 2) and ``d`` parameters."""
    N = E.shape[0]
    cov = E.T @ E / N
    mse = float(np.trace(cov))
    V = max(float(np.linalg.det(cov)), np.finfo(float).tiny)
    fpe = V * (1 + d / N) / (1 - d / N) if d < N else math.inf
    aic = N * math.log(V) + 2 * d
    mdl = N * math.log(V) + d * math.log(N)
    return mse, fpe, aic, mdl


def _select(results: list[OrderResult]) -> tuple[int, str]:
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


# ---------------------------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------------------------


def _check_inputs(
    u: Any, y: Any, dt: float, orders: Iterable[int], split: float, discretization: str,
    horizon: int,
) -> tuple[FloatArray, FloatArray, list[int]]:
    u = np.asarray(u, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if u.ndim == 2 and u.shape[1] == 1:
        u = u[:, 0]
    if u.ndim != 1:
        raise IdentificationError(f"u must have shape (N,), got {u.shape}")
    if y.ndim != 2 or y.shape[1] != _N_OUT or y.shape[0] != u.shape[0]:
        raise IdentificationError(
            f"y must have shape (N, 2) = ({u.shape[0]}, 2) [theta, alpha], got {y.shape}"
        )
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise IdentificationError("u and y must be finite (no NaN/inf samples)")
    try:
        dt_ok = not isinstance(dt, bool) and math.isfinite(float(dt)) and float(dt) > 0
    except (TypeError, ValueError):
        dt_ok = False
    if not dt_ok:
        raise IdentificationError(f"dt must be a positive number of seconds, got {dt!r}")
    if isinstance(split, bool) or not isinstance(split, (int, float)) or not 0.0 < split < 1.0:
        raise IdentificationError(f"split must be in (0, 1), got {split!r}")
    if discretization not in DISCRETIZATIONS:
        raise IdentificationError(
            f"discretization must be one of {DISCRETIZATIONS}, got {discretization!r}"
        )
    if int(horizon) != horizon or horizon < 2:
        raise IdentificationError(f"horizon must be an integer >= 2, got {horizon!r}")
    raw_orders = list(orders)
    if not raw_orders or any(
        isinstance(o, bool) or not isinstance(o, (int, np.integer)) or o < 1 for o in raw_orders
    ):
        raise IdentificationError(f"orders must be positive integers, got {raw_orders!r}")
    order_list = [int(o) for o in raw_orders]
    if len(set(order_list)) != len(order_list):
        raise IdentificationError(f"orders must be distinct, got {order_list}")
    return u, y, order_list


def _check_sizes(N: int, n_id: int, n_val: int, n: int, s: int, split: float) -> None:
    """Raise :class:`IdentificationError` when the record is too short for order ``n``."""
    rows = 2 * s * (_N_IN + _N_OUT)
    need_id = max(rows + 2 * s - 1, 20 * 4 * n)  # square LQ factor; >= 20 samples per parameter
    need_val = max(2 * s, 10 * n)
    if (s - 1) * _N_OUT < n:
        raise IdentificationError(
            f"order {n} needs horizon >= {math.ceil(n / _N_OUT) + 1} block rows, got {s}"
        )
    if n_id < need_id or n_val < need_val:
        need_total = max(math.ceil(need_id / split), math.ceil(need_val / (1 - split)))
        raise IdentificationError(
            f"too little data for order {n} with horizon {s}: {N} samples give {n_id} for "
            f"identification and {n_val} for validation (split {split}); need at least "
            f"{need_id} and {need_val}, i.e. about {need_total} samples"
        )


def identify(
    u: NDArray[np.float64],
    y: NDArray[np.float64],
    dt: float,
    orders: Iterable[int] = range(2, 7),
    split: float = 0.7,
    discretization: str = "euler",
    horizon: int = 40,
    progress: Callable[[str], None] | None = None,
) -> IdentificationResult:
    """Identify continuous-time state-space models of several orders and select one.

    Parameters
    ----------
    u : ndarray, shape (N,)
        Input voltage per sample, V (the voltage applied over sample k).
    y : ndarray, shape (N, 2)
        Measured ``[theta, alpha]`` per sample, deg.
    dt : float
        Sample period, s.
    orders : iterable of int, default ``range(2, 7)``
        Model orders to estimate.
    split : float, default 0.7
        Fraction of the record (from its start) used for identification; the rest validates.
    discretization : {'euler', 'zoh'}, default 'euler'
        Integrator assumed between the discrete and the continuous model (the plant's).
    horizon : int, default 40
        Past and future block rows of the PO-MOESP step.
    progress : callable, optional
        Called with one line of text per finished order (order, fits, seconds).

    Returns
    -------
    IdentificationResult
        One :class:`OrderResult` per order and the selected order with its reason.

    Raises
    ------
    IdentificationError
        Malformed arguments, or too little data for an order at this horizon (the message names
        the sample counts and the order), or a constant input.
    """
    t_start = time.perf_counter()
    u, y, order_list = _check_inputs(u, y, dt, orders, split, discretization, horizon)
    dt = float(dt)
    s = int(horizon)
    N = u.shape[0]
    n_id = int(math.floor(split * N))
    n_val = N - n_id
    for n in order_list:
        _check_sizes(N, n_id, n_val, n, s, split)
    u_id, y_id = u[:n_id], y[:n_id]
    u_val, y_val = u[n_id:], y[n_id:]
    su = float(np.std(u_id))
    if su == 0.0:
        raise IdentificationError("the input is constant over the identification part")
    sy = np.std(y_id, axis=0)
    sy = np.where(sy > 0, sy, 1.0)
    wy = 1.0 / sy

    L = _lq_factor(u_id / su, y_id / sy, s)
    Uobs, sv = _observability(L, s, _N_OUT, _N_IN)
    n_first = max(1, int(round(1.0 / dt)))
    t_val = (n_id + np.arange(n_val)) * dt

    results: list[OrderResult] = []
    for n in order_list:
        t0 = time.perf_counter()
        A_s, C_s = _subspace_AC(Uobs, sv, n, _N_OUT)
        modal, p0, Cm = _modal_from_subspace(A_s, sy[:, None] * C_s, dt, discretization)
        beta, x0m = _initial_B_x0(modal, p0, Cm, u_id, y_id, wy)
        C0, x00 = _normalise_B(modal, beta, Cm, x0m)
        fit = _refine_best(modal, p0, C0, x00, u_id, y_id)
        modal, p, C, x0, w = fit.modal, fit.p, fit.C, fit.x0, fit.w

        Ad, Bd = modal.discrete_AB(p)
        Ac, Bc = discrete_to_continuous(Ad, Bd, dt, discretization)
        model = PlantModel(
            A=Ac, B=Bc, C=C, D=np.zeros((_N_OUT, 1)), dt=dt,
            discretization=discretization, name=f"identified_n{n}",
        )

        # identification residual, criteria, innovation gain
        E_id = fit.E
        d = 3 * n
        mse, fpe, aic, mdl = _criteria(E_id, d)
        K = _fit_gain(Ad, C, E_id, w)

        # validation: x0 over the first second, free run, one-step predictor
        X_forced, _ = modal.states(p, u_val, np.zeros(n))
        forced = X_forced @ C.T
        m1 = min(n_first, n_val)
        x0_val = _estimate_x0(modal, p, C, (y_val - forced)[:m1], w)
        F = modal.free_basis(p, n_val)
        free = forced + np.tensordot(x0_val, F, axes=1) @ C.T
        corr = _innovation_correction(Ad, C, K, y_val - free)
        one_step = free + (corr if corr is not None else 0.0)
        fit_fr = fit_percent(y_val, free)
        fit_os = fit_percent(y_val, one_step)

        poles = modal.poles(p)
        poles = poles[np.lexsort((poles.imag, poles.real))]
        try:
            dc = model.dc_gain()
        except np.linalg.LinAlgError:
            dc = np.full(_N_OUT, np.inf)
        seconds = time.perf_counter() - t0
        res = OrderResult(
            n=n,
            fit_free_run_pct={k: float(v) for k, v in zip(OUTPUT_NAMES, fit_fr)},
            fit_one_step_pct={k: float(v) for k, v in zip(OUTPUT_NAMES, fit_os)},
            mse=mse,
            fpe=fpe,
            aic=aic,
            mdl=mdl,
            model=model,
            poles=_readonly(poles),
            dc_gain=_readonly(dc),
            t_val=_readonly(t_val),
            y_val=_readonly(y_val),
            y_val_free_run=_readonly(free),
            y_val_one_step=_readonly(one_step),
            n_params=d,
            predictor_gain=_readonly(K),
            seconds=seconds,
        )
        results.append(res)
        if progress is not None:
            progress(
                f"order {n}: free-run fit theta {fit_fr[0]:.2f} % alpha {fit_fr[1]:.2f} %, "
                f"one-step theta {fit_os[0]:.2f} % alpha {fit_os[1]:.2f} %, "
                f"MDL {mdl:.6g}, {seconds:.1f} s"
            )

    selected, reason = _select(results)
    return IdentificationResult(
        orders=results,
        selected_order=selected,
        selection_reason=reason,
        split=float(split),
        n_samples=N,
        dt=dt,
        discretization=discretization,
        horizon=s,
        n_identification=n_id,
        n_validation=n_val,
        singular_values=_readonly(sv),
        seconds=time.perf_counter() - t_start,
    )
