"""The :func:`identify` entry point: checks the record, then runs every step per order."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_msgs_tools.analysis.identification.conversion import discrete_to_continuous
from rfl_msgs_tools.analysis.identification.covariance import sandwich_covariance
from rfl_msgs_tools.analysis.identification.errors import IdentificationError
from rfl_msgs_tools.analysis.identification.fit import (
    fit_percent,
    information_criteria,
    select_order,
)
from rfl_msgs_tools.analysis.identification.modal import Modal, estimate_x0, modal_from_subspace
from rfl_msgs_tools.analysis.identification.predictor import fit_gain, innovation_correction
from rfl_msgs_tools.analysis.identification.refine import (
    Fit,
    OEProblem,
    initial_B_x0,
    normalise_B,
    refine_best,
)
from rfl_msgs_tools.analysis.identification.result import (
    IdentificationResult,
    OrderResult,
    readonly,
)
from rfl_msgs_tools.analysis.identification.shapes import N_IN, N_OUT, OUTPUT_NAMES, FloatArray
from rfl_msgs_tools.analysis.identification.subspace import (
    DEFAULT_HORIZON,
    lq_factor,
    observability,
    subspace_AC,
)
from rfl_msgs_tools.analysis.identification.uncertainty import (
    DEFAULT_CONFIDENCE,
    ModelUncertainty,
    build_uncertainty,
    central_steps,
    fit_interval,
    z_value,
)
from rfl_plant_sim.common.numeric import positive_seconds
from rfl_plant_sim.plant.model import DISCRETIZATIONS, PlantModel

__all__ = [
    "DEFAULT_ORDERS",
    "DEFAULT_SPLIT",
    "PARAMETERS_PER_STATE",
    "VALIDATION_X0_S",
    "identify",
]

#: Model orders :func:`identify` estimates by default.
DEFAULT_ORDERS = range(2, 7)
#: Fraction of the record (from its start) that identifies by default; the rest validates.
DEFAULT_SPLIT = 0.7
#: Free parameters of the model per state: its pole and its two ``C`` entries (``d = 3 n``).
PARAMETERS_PER_STATE = 3
#: The validation part's initial state is estimated over its first this many seconds, s.
VALIDATION_X0_S = 1.0

_SAMPLES_PER_PARAMETER = 20  # identification samples needed per output-error parameter
_VALIDATION_SAMPLES_PER_STATE = 10  # validation samples needed per state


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
    if y.ndim != 2 or y.shape[1] != N_OUT or y.shape[0] != u.shape[0]:
        raise IdentificationError(
            f"y must have shape (N, 2) = ({u.shape[0]}, 2) [theta, alpha], got {y.shape}"
        )
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise IdentificationError("u and y must be finite (no NaN/inf samples)")
    positive_seconds("dt", dt, error=IdentificationError)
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
    rows = 2 * s * (N_IN + N_OUT)
    # a square LQ factor, and enough samples per parameter (the 4n of the output-error fit)
    need_id = max(rows + 2 * s - 1, _SAMPLES_PER_PARAMETER * 4 * n)
    need_val = max(2 * s, _VALIDATION_SAMPLES_PER_STATE * n)
    if (s - 1) * N_OUT < n:
        raise IdentificationError(
            f"order {n} needs horizon >= {math.ceil(n / N_OUT) + 1} block rows, got {s}"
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
    orders: Iterable[int] = DEFAULT_ORDERS,
    split: float = DEFAULT_SPLIT,
    discretization: str = "euler",
    horizon: int = DEFAULT_HORIZON,
    progress: Callable[[str], None] | None = None,
    confidence: float | None = DEFAULT_CONFIDENCE,
) -> IdentificationResult:
    """Identify continuous-time state-space models of several orders and select one.

    Kept as one function: most of its length is the statement of its parameters; the code is the
    loop over the orders (start, refinement, fit) and the choice of one, each step a function of the
    package.

    Parameters
    ----------
    u : ndarray, shape (N,)
        Input voltage per sample, V (the voltage applied over sample k).
    y : ndarray, shape (N, 2)
        Measured ``[theta, alpha]`` per sample, deg.
    dt : float
        Sample period, s.
    orders : iterable of int, default ``range(2, 7)`` (:data:`DEFAULT_ORDERS`)
        Model orders to estimate.
    split : float, default 0.7
        Fraction of the record (from its start) used for identification; the rest validates.
    discretization : {'euler', 'zoh'}, default 'euler'
        Integrator assumed between the discrete and the continuous model (the plant's).
    horizon : int, default 40
        Past and future block rows of the PO-MOESP step.
    progress : callable, optional
        Called with one line of text per finished order (order, fits, seconds).
    confidence : float or None, default 0.95
        Confidence of the intervals of the selected order's :class:`ModelUncertainty`
        (its ``uncertainty``); None skips the covariance.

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
    if confidence is not None and (isinstance(confidence, bool)
                                   or not isinstance(confidence, (int, float))
                                   or not 0.0 < confidence < 1.0):
        raise IdentificationError(f"confidence must be in (0, 1), got {confidence!r}")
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

    L = lq_factor(u_id / su, y_id / sy, s)
    Uobs, sv = observability(L, s, N_OUT, N_IN)
    data = _Parts(
        u_id=u_id, y_id=y_id, u_val=u_val, y_val=y_val, wy=1.0 / sy, sy=sy,
        t_val=(n_id + np.arange(n_val)) * dt, n_first=max(1, int(round(VALIDATION_X0_S / dt))),
    )

    results: list[OrderResult] = []
    fits: dict[int, Fit] = {}
    for n in order_list:
        res, fits[n] = _identify_order(n, Uobs, sv, data, dt, discretization)
        results.append(res)
        if progress is not None:
            free, one = res.fit_free_run_pct, res.fit_one_step_pct
            progress(
                f"order {n}: free-run fit theta {free['theta']:.2f} % alpha {free['alpha']:.2f} %, "
                f"one-step theta {one['theta']:.2f} % alpha {one['alpha']:.2f} %, "
                f"MDL {res.mdl:.6g}, {res.seconds:.1f} s"
            )

    selected, reason = select_order(results)
    if confidence is not None:
        results = [
            replace(r, uncertainty=_uncertainty(fits[r.n], data, dt, discretization, confidence))
            if r.n == selected else r
            for r in results
        ]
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
        singular_values=readonly(sv),
        seconds=time.perf_counter() - t_start,
    )


@dataclass(frozen=True)
class _Parts:
    """The record split in time, and the output scales of the subspace step."""

    u_id: FloatArray  # identification part: input (V) ...
    y_id: FloatArray  # ... and outputs (deg)
    u_val: FloatArray  # validation part
    y_val: FloatArray
    t_val: FloatArray  # time of the validation samples from the record start, s
    sy: FloatArray  # std of each output over the identification part, deg (1 if constant)
    wy: FloatArray  # 1 / sy
    n_first: int  # samples of the validation start over which its initial state is estimated


def _validation_free_run(
    modal: Modal, p: FloatArray, C: FloatArray, w: FloatArray, data: _Parts
) -> FloatArray:
    """The free run (Nv, 2) over the validation part from its initial state, estimated over
    its first second, deg.
    """
    n = modal.n
    m1 = min(data.n_first, data.y_val.shape[0])
    X_first, _ = modal.states(p, data.u_val[:m1], np.zeros(n))
    x0_val = estimate_x0(modal, p, C, data.y_val[:m1] - X_first @ C.T, w)
    X, _ = modal.states(p, data.u_val, x0_val)  # forced response plus the free one from x0
    return X @ C.T


def _uncertainty(fit: Fit, data: _Parts, dt: float, discretization: str,
                 confidence: float) -> ModelUncertainty:
    """The covariance of the refined model and its intervals (:mod:`.uncertainty`)."""
    modal = fit.modal
    n = modal.n
    theta = np.concatenate([fit.p, fit.C.ravel(), fit.x0])
    problem = OEProblem(modal, data.u_id, data.y_id, fit.w)
    est = sandwich_covariance(problem.jac(theta), problem.residual(theta))
    d = PARAMETERS_PER_STATE * n
    cov, naive = est.covariance[:d, :d], est.naive[:d, :d]
    values = theta[:d].copy()

    # the validation free run's Jacobian over the parameters, by central differences: the
    # parameters' share of the fit's variance, and the plot's band
    free = _validation_free_run(modal, fit.p, fit.C, fit.w, data)
    steps = central_steps(values, cov)
    G = np.empty((d, *free.shape))
    g_fit = np.empty((d, N_OUT))
    for j in range(d):
        runs = []
        for sign in (1.0, -1.0):
            v = values.copy()
            v[j] += sign * steps[j]
            runs.append(_validation_free_run(modal, v[:n], v[n:].reshape(N_OUT, n), fit.w, data))
        G[j] = (runs[0] - runs[1]) / (2 * steps[j])
        g_fit[j] = (fit_percent(data.y_val, runs[0]) - fit_percent(data.y_val, runs[1])) / (
            2 * steps[j])
    fit_param_var = np.einsum("jo,jk,ko->o", g_fit, cov, g_fit)
    band = np.sqrt(np.clip(np.sum(G * np.tensordot(cov, G, axes=(1, 0)), axis=0), 0.0, None))
    fit_ci = fit_interval(data.y_val, free, z_value(confidence), fit_param_var)
    structure = tuple("real" if k == "r" else "pair" for k in modal.kinds)
    return build_uncertainty(structure, values, cov, naive, est.lag, est.white_lag,
                             est.autocorrelation_lag1, dt, discretization, confidence, fit_ci,
                             readonly(band))


def _identify_order(
    n: int, Uobs: FloatArray, sv: FloatArray, data: _Parts, dt: float, discretization: str
) -> tuple[OrderResult, Fit]:
    """Steps 2-5 of the package docstring for order ``n``, and its validation."""
    t0 = time.perf_counter()
    A_s, C_s = subspace_AC(Uobs, sv, n, N_OUT)
    modal, p0, Cm = modal_from_subspace(A_s, data.sy[:, None] * C_s, dt, discretization)
    beta, x0m = initial_B_x0(modal, p0, Cm, data.u_id, data.y_id, data.wy)
    C0, x00 = normalise_B(modal, beta, Cm, x0m)
    fit = refine_best(modal, p0, C0, x00, data.u_id, data.y_id)
    modal, p, C, w = fit.modal, fit.p, fit.C, fit.w

    Ad, Bd = modal.discrete_AB(p)
    Ac, Bc = discrete_to_continuous(Ad, Bd, dt, discretization)
    model = PlantModel(
        A=Ac, B=Bc, C=C, D=np.zeros((N_OUT, 1)), dt=dt,
        discretization=discretization, name=f"identified_n{n}",
    )

    # identification residual, criteria, innovation gain
    E_id = fit.E
    d = PARAMETERS_PER_STATE * n
    mse, fpe, aic, mdl = information_criteria(E_id, d)
    K = fit_gain(Ad, C, E_id, w)

    # validation: x0 over the first second, free run, one-step predictor
    free = _validation_free_run(modal, p, C, w, data)
    corr = innovation_correction(Ad, C, K, data.y_val - free)
    one_step = free + (corr if corr is not None else 0.0)
    fit_fr = fit_percent(data.y_val, free)
    fit_os = fit_percent(data.y_val, one_step)

    poles = modal.poles(p)
    poles = poles[np.lexsort((poles.imag, poles.real))]
    try:
        dc = model.dc_gain()
    except np.linalg.LinAlgError:
        dc = np.full(N_OUT, np.inf)
    seconds = time.perf_counter() - t0
    result = OrderResult(
        n=n,
        fit_free_run_pct={k: float(v) for k, v in zip(OUTPUT_NAMES, fit_fr)},
        fit_one_step_pct={k: float(v) for k, v in zip(OUTPUT_NAMES, fit_os)},
        mse=mse,
        fpe=fpe,
        aic=aic,
        mdl=mdl,
        model=model,
        poles=readonly(poles),
        dc_gain=readonly(dc),
        t_val=readonly(data.t_val),
        y_val=readonly(data.y_val),
        y_val_free_run=readonly(free),
        y_val_one_step=readonly(one_step),
        n_params=d,
        predictor_gain=readonly(K),
        seconds=seconds,
    )
    return result, fit
