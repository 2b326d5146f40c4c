r"""Indirect discrete-time BIBO certification of a closed loop (paper section 3.8).

From a closed-loop record of the reference ``r`` (theta_ref) and the output
``y`` (theta), both sampled at ``dt``, :func:`fit_bibo` identifies the
discrete transfer function

.. math::

    G(z) = \frac{b_1 z^{-d} + b_2 z^{-d-1} + \dots + b_{n_b} z^{-d-n_b+1}}
                {1 + a_1 z^{-1} + \dots + a_{n_a} z^{-n_a}}

(``na`` poles, ``nb`` numerator coefficients, ``d = delay`` samples of
input delay; the default ``na=2, nb=1, delay=1`` is the paper's eq. (20),
``G(z) = b1 z^-1 / (1 + a1 z^-1 + a2 z^-2)``) and reports its poles, the pole
magnitudes and the verdict of eq. (19): BIBO stable iff every pole satisfies
``|p| < 1``. Pure numerics (numpy, scipy).

Estimation
----------
1. Operating point: the record is taken to start at rest. With ``k1`` the
   first sample where ``r`` changes, ``r0 = r[0]`` and ``y0 = mean(y[:k1])``
   (the mean over the rest segment, so one noisy sample does not set it); the
   model acts on deviations, ``y_hat = y0 + G(z) (r - r0)``, with zero initial
   conditions of the deviation filter (the loop is in steady state at
   ``(r0, y0)`` before the record). For a step bag that starts at 0, this is
   the plain zero-initial-condition model.
2. ARX start: linear least squares of the equation error
   ``y(k) + sum a_i y(k-i) - sum b_j r(k-d-j+1)`` (columns scaled to unit norm).
   If that model's free-run simulation diverges numerically, its poles outside
   the unit circle are reflected to ``1/conj(p)`` and ``b`` is refitted.
3. Output-error refinement: :func:`scipy.optimize.least_squares` (trust
   region, analytic Jacobian by filtering the sensitivity signals) of the
   simulation error ``y_hat - y`` over ``(a_1..a_na, b_1..b_nb)``. This removes
   the bias that output noise causes in ARX at a fast sampling rate.

Reported quantities (``N`` samples, ``p = na + nb`` estimated parameters,
``eps = y - y_hat`` the free-run simulation error, ``V = sum eps**2 / N``):

* ``fit_pct = 100 (1 - ||y - y_hat|| / ||y - mean(y)||)`` in %, free run;
* ``FPE = V (1 + p/N) / (1 - p/N)`` in the squared unit of ``y``;
* ``AIC = N ln V + 2 p + N (ln(2 pi) + 1)`` (dimensionless; MATLAB's "raw AIC"
  for one output). ``V`` is floored at the smallest positive double so a
  noise-free record still gives a finite AIC.

The order table repeats the estimate for each ``na`` in ``table_orders`` with
the ``nb`` and ``delay`` of the main fit (``nb = 1`` by default: the family of
eq. (20) with more poles), so only the pole count changes from row to row.

The verdict is local: ``G(z)`` is a linear approximation of the closed loop
around the recorded operating point (paper section 3.8.1).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.signal import lfilter

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.numeric import as_finite_1d, positive_seconds

__all__ = [
    'DEFAULT_DELAY',
    'DEFAULT_NA',
    'DEFAULT_NB',
    'DEFAULT_TABLE_ORDERS',
    'BiboError',
    'BiboOrderRow',
    'BiboResult',
    'fit_bibo',
]

#: The model structure of the paper's eq. (20): poles, numerator coefficients, delay (samples).
DEFAULT_NA = 2
DEFAULT_NB = 1
DEFAULT_DELAY = 1
#: Numbers of poles of the default order table.
DEFAULT_TABLE_ORDERS = (1, 2, 3, 4)

FloatArray = NDArray[np.float64]

# simulations beyond this magnitude are treated as diverged
_DIVERGED = 1e150
# change of r that counts as excitation
_R_TOL = 1e-12
# a reflected ARX pole still on the unit circle is pulled inside by this factor
_POLE_SHRINK = 0.999
# output-error least squares: tolerances and evaluations per estimated parameter
_OE_TOL = 1e-12
_OE_NFEV_PER_PARAM = 200


class BiboError(RflError):
    """Invalid input to :func:`fit_bibo` (lengths, orders, data length, excitation, values)."""


@dataclass(frozen=True)
class BiboOrderRow:
    """One row of the model-order table.

    Attributes
    ----------
    na : int
        Number of poles (denominator order).
    nb : int
        Number of numerator coefficients.
    delay : int
        Input delay, samples.
    fit_pct : float
        Free-run fit ``100 (1 - ||y - y_hat|| / ||y - mean(y)||)``, %.
    fpe : float
        Akaike's final prediction error ``V (1 + p/N) / (1 - p/N)``, unit of y squared.
    aic : float
        ``N ln V + 2 p + N (ln(2 pi) + 1)``, dimensionless.
    """

    na: int
    nb: int
    delay: int
    fit_pct: float
    fpe: float
    aic: float

    def to_dict(self) -> dict[str, Any]:
        """Return the row as a JSON-ready dict."""
        return {'na': int(self.na), 'nb': int(self.nb), 'delay': int(self.delay),
                'fit_pct': float(self.fit_pct), 'fpe': float(self.fpe), 'aic': float(self.aic)}


@dataclass(frozen=True, eq=False)
class BiboResult:
    """Identified closed-loop model and its BIBO verdict.

    Arrays are read-only. Equality is identity (the fields hold arrays).

    Attributes
    ----------
    b : ndarray, shape (nb,)
        Numerator ``b_1..b_nb``; ``b[j]`` multiplies ``z^-(delay + j)``.
    a : ndarray, shape (na + 1,)
        Denominator ``[1, a_1, ..., a_na]`` in powers of ``z^-1``.
    poles : ndarray of complex, shape (na,)
        Roots of ``z^na + a_1 z^(na-1) + ... + a_na``, sorted by decreasing
        magnitude, then decreasing imaginary part.
    pole_magnitudes : ndarray, shape (na,)
        ``|p_i|``, same order.
    fit_pct : float
        Free-run fit of the model to ``y``, %.
    bibo_stable : bool
        ``True`` iff every ``|p_i| < 1`` (paper eq. 19).
    na, nb, delay : int
        Model structure (delay in samples).
    dt : float
        Sample period, s.
    order_table : tuple of BiboOrderRow
        Fit, FPE and AIC per tried number of poles.
    simulated : ndarray, shape (N,)
        Free-run model output ``y_hat`` in the unit of ``y`` (for plots; not in
        :meth:`to_dict`).
    """

    b: NDArray[np.float64]
    a: NDArray[np.float64]
    poles: NDArray[np.complex128]
    pole_magnitudes: NDArray[np.float64]
    fit_pct: float
    bibo_stable: bool
    na: int
    nb: int
    delay: int
    dt: float
    order_table: tuple[BiboOrderRow, ...]
    simulated: NDArray[np.float64]

    def to_dict(self) -> dict[str, Any]:
        """Return the result as a JSON-ready dict.

        Returns
        -------
        dict
            Keys ``b, a, b1, a1, a2, poles, pole_magnitudes, fit_pct,
            bibo_stable, na, nb, delay, dt, order_table``. ``b1``, ``a1`` and
            ``a2`` are the coefficients of eq. (20) (``None`` where the model
            order lacks them); ``poles`` is a list of ``[re, im]`` pairs;
            ``simulated`` is left out.
        """
        return {
            'b': [float(v) for v in self.b],
            'a': [float(v) for v in self.a],
            'b1': float(self.b[0]) if self.b.size >= 1 else None,
            'a1': float(self.a[1]) if self.a.size >= 2 else None,
            'a2': float(self.a[2]) if self.a.size >= 3 else None,
            'poles': [[float(p.real), float(p.imag)] for p in self.poles],
            'pole_magnitudes': [float(m) for m in self.pole_magnitudes],
            'fit_pct': float(self.fit_pct),
            'bibo_stable': bool(self.bibo_stable),
            'na': int(self.na),
            'nb': int(self.nb),
            'delay': int(self.delay),
            'dt': float(self.dt),
            'order_table': [row.to_dict() for row in self.order_table],
        }


# --------------------------------------------------------------------------- helpers

def _as_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise BiboError(f'{name} must be an integer >= {minimum}, got {value!r}')
    if int(value) < minimum:
        raise BiboError(f'{name} must be an integer >= {minimum}, got {value!r}')
    return int(value)


def _n_lag(na: int, nb: int, delay: int) -> int:
    """Largest lag in the ARX regression."""
    return max(na, delay + nb - 1)


def _min_samples(na: int, nb: int, delay: int) -> int:
    """Samples after the excitation start an order needs: twice as many equations as unknowns."""
    return _n_lag(na, nb, delay) + 2 * (na + nb)


def _split(theta: FloatArray, na: int) -> tuple[FloatArray, FloatArray]:
    return np.concatenate(([1.0], theta[:na])), theta[na:]


def _simulate(theta: FloatArray, u: FloatArray, na: int, delay: int) -> FloatArray:
    """Free-run deviation output of the model ``theta`` driven by ``u`` (zero initial state)."""
    den, b = _split(theta, na)
    num = np.concatenate((np.zeros(delay), b))
    with np.errstate(all='ignore'):
        return lfilter(num, den, u)


def _diverged(yh: FloatArray) -> bool:
    return not np.all(np.isfinite(yh)) or float(np.max(np.abs(yh), initial=0.0)) > _DIVERGED


def _shift(x: FloatArray, s: int) -> FloatArray:
    """``x(k - s)`` with zeros before the start."""
    out = np.zeros_like(x)
    if s < x.size:
        out[s:] = x[:x.size - s]
    return out


def _arx(u: FloatArray, y: FloatArray, na: int, nb: int, delay: int) -> FloatArray:
    """Equation-error least squares estimate ``[a_1..a_na, b_1..b_nb]``."""
    lag = _n_lag(na, nb, delay)
    n = y.size
    cols = [-y[lag - i:n - i] for i in range(1, na + 1)]
    cols += [u[lag - delay - j:n - delay - j] for j in range(nb)]
    phi = np.column_stack(cols)
    scale = np.linalg.norm(phi, axis=0)
    scale[scale == 0.0] = 1.0
    sol, *_ = np.linalg.lstsq(phi / scale, y[lag:], rcond=None)
    return sol / scale


def _refit_b(den: FloatArray, u: FloatArray, y: FloatArray,
             nb: int, delay: int) -> FloatArray:
    """Least-squares numerator for a fixed denominator (the output error is linear in b)."""
    w = lfilter([1.0], den, u)
    phi = np.column_stack([_shift(w, delay + j) for j in range(nb)])
    b, *_ = np.linalg.lstsq(phi, y, rcond=None)
    return b


def _initial(u: FloatArray, y: FloatArray, na: int, nb: int, delay: int) -> FloatArray:
    """ARX start, stabilised if its simulation diverges."""
    theta = _arx(u, y, na, nb, delay)
    if not _diverged(_simulate(theta, u, na, delay)):
        return theta
    poles = np.roots(np.concatenate(([1.0], theta[:na])))
    outside = np.abs(poles) >= 1.0
    poles[outside] = 1.0 / np.conj(poles[outside])
    poles[np.abs(poles) >= 1.0] *= _POLE_SHRINK
    den = np.real(np.poly(poles))
    b = _refit_b(den, u, y, nb, delay)
    return np.concatenate((den[1:], b))


def _output_error(u: FloatArray, y: FloatArray, na: int, nb: int,
                  delay: int) -> tuple[FloatArray, FloatArray]:
    """OE estimate ``[a, b]`` and its deviation-output simulation."""
    theta0 = _initial(u, y, na, nb, delay)
    yh0 = _simulate(theta0, u, na, delay)
    if _diverged(yh0):
        raise BiboError(f'no stable start for the output-error fit of na={na}, nb={nb}, '
                        f'delay={delay}: the simulated model diverges')
    n = y.size
    nan = np.full(n, np.nan)

    def residual(theta: FloatArray) -> FloatArray:
        yh = _simulate(theta, u, na, delay)
        return nan if _diverged(yh) else yh - y

    def jacobian(theta: FloatArray) -> FloatArray:
        den, _ = _split(theta, na)
        yh = _simulate(theta, u, na, delay)
        with np.errstate(all='ignore'):
            w = lfilter([1.0], den, u)      # d yh / d b_j = w(k - delay - j + 1)
            v = lfilter([1.0], den, yh)     # d yh / d a_i = -v(k - i)
        jac = np.empty((n, na + nb))
        for i in range(1, na + 1):
            jac[:, i - 1] = -_shift(v, i)
        for j in range(nb):
            jac[:, na + j] = _shift(w, delay + j)
        if not np.all(np.isfinite(jac)):
            jac = np.nan_to_num(jac, nan=0.0, posinf=_DIVERGED, neginf=-_DIVERGED)
        return jac

    with np.errstate(all='ignore'):
        sol = least_squares(residual, theta0, jac=jacobian, method='trf', x_scale='jac',
                            ftol=_OE_TOL, xtol=_OE_TOL, gtol=_OE_TOL,
                            max_nfev=_OE_NFEV_PER_PARAM * (na + nb))
    theta = sol.x
    yh = _simulate(theta, u, na, delay)
    if _diverged(yh) or np.sum((yh - y) ** 2) > np.sum((yh0 - y) ** 2):
        theta, yh = theta0, yh0
    return theta, yh


def _sorted_poles(den: FloatArray) -> NDArray[np.complex128]:
    poles = np.roots(den).astype(complex)
    order = np.lexsort((-poles.imag, -np.abs(poles)))
    return poles[order]


def _scores(y: FloatArray, y_hat: FloatArray, n_par: int) -> tuple[float, float, float]:
    """Fit %, FPE and AIC of a free-run simulation."""
    n = y.size
    err = y - y_hat
    fit = 100.0 * (1.0 - float(np.linalg.norm(err)) / float(np.linalg.norm(y - np.mean(y))))
    v = max(float(np.mean(err ** 2)), np.finfo(float).tiny)
    fpe = v * (1.0 + n_par / n) / (1.0 - n_par / n)
    aic = n * math.log(v) + 2.0 * n_par + n * (math.log(2.0 * math.pi) + 1.0)
    return fit, fpe, aic


# --------------------------------------------------------------------------- public API

def fit_bibo(r: ArrayLike, y: ArrayLike, dt: float, na: int = DEFAULT_NA, nb: int = DEFAULT_NB,
             delay: int = DEFAULT_DELAY,
             table_orders: Iterable[int] = DEFAULT_TABLE_ORDERS) -> BiboResult:
    """Identify ``G(z)`` from ``r`` to ``y`` and certify BIBO stability from its poles.

    Kept as one function: most of its length is the statement of its parameters and result; the code
    is the least-squares fit (with the order and delay search when they are not given) and the check
    of its poles.

    Parameters
    ----------
    r : array_like, shape (N,)
        Closed-loop reference theta_ref, any unit (deg in the bench reports).
    y : array_like, shape (N,)
        Closed-loop output theta, same unit as ``r``.
    dt : float
        Sample period, s (recorded in the result; the model is discrete).
    na : int, optional
        Number of poles, >= 1 (default 2, eq. 20).
    nb : int, optional
        Number of numerator coefficients, >= 1 (default 1).
    delay : int, optional
        Input delay in samples, >= 0 (default 1).
    table_orders : iterable of int, optional
        Numbers of poles for the order table (default 1..4), each fitted with
        this ``nb`` and ``delay``; may be empty.

    Returns
    -------
    BiboResult
        Coefficients, poles sorted by decreasing magnitude, magnitudes, free-run
        fit %, ``bibo_stable = all(|p| < 1)``, the order table and the
        simulated output (definitions in the module docstring).

    Raises
    ------
    BiboError
        If ``r`` and ``y`` differ in length, hold non-finite values, the
        reference is flat (no excitation), the output is constant (fit %
        undefined), ``dt`` is not positive and finite, an order is invalid, or
        there are fewer samples after the first reference change than
        ``max(na, delay + nb - 1) + 2 (na + nb)`` for the model or any table
        order.
    """
    rr = as_finite_1d('r', r, error=BiboError)
    yy = as_finite_1d('y', y, error=BiboError)
    if rr.size != yy.size:
        raise BiboError(f'r and y must have equal lengths, got r={rr.size}, y={yy.size}')
    ts = positive_seconds('dt', dt, error=BiboError)
    na = _as_int('na', na, 1)
    nb = _as_int('nb', nb, 1)
    delay = _as_int('delay', delay, 0)
    try:
        orders = tuple(table_orders)
    except TypeError:
        raise BiboError(
            f'table_orders must be an iterable of integers, got {table_orders!r}') from None
    orders = tuple(_as_int('table_orders entry', o, 1) for o in orders)

    n = rr.size
    if n < 2:
        raise BiboError(f'need at least 2 samples, got {n}')
    moved = np.flatnonzero(np.abs(rr - rr[0]) > _R_TOL)
    if moved.size == 0:
        raise BiboError(f'flat reference: r stays at {rr[0]!r} over all {n} samples, '
                        'nothing excites the loop')
    k1 = int(moved[0])
    if float(np.ptp(yy)) == 0.0:
        raise BiboError(f'constant output: y stays at {yy[0]!r} over all {n} samples, '
                        'fit % is undefined')
    n_exc = n - k1
    for order in (na, *orders):
        need = _min_samples(order, nb, delay)
        if n_exc < need:
            raise BiboError(f'too little data: {n_exc} samples after the first reference change '
                            f'at index {k1}, '
                            f'na={order}, nb={nb}, delay={delay} needs at least {need}')

    r0 = float(rr[0])
    y0 = float(np.mean(yy[:k1]))
    u = rr - r0
    yd = yy - y0

    fits: dict[int, tuple[FloatArray, FloatArray]] = {}
    for order in dict.fromkeys((na, *orders)):
        fits[order] = _output_error(u, yd, order, nb, delay)

    table = []
    for order in orders:
        _theta, yh = fits[order]
        fit, fpe, aic = _scores(yy, yh + y0, order + nb)
        table.append(BiboOrderRow(na=order, nb=nb, delay=delay, fit_pct=fit, fpe=fpe, aic=aic))

    theta, yh = fits[na]
    den, b = _split(theta, na)
    poles = _sorted_poles(den)
    mags = np.abs(poles)
    simulated = yh + y0
    fit, _fpe, _aic = _scores(yy, simulated, na + nb)
    for arr in (b, den, poles, mags, simulated):
        arr.setflags(write=False)
    return BiboResult(b=b, a=den, poles=poles, pole_magnitudes=mags, fit_pct=fit,
                      bibo_stable=bool(np.all(mags < 1.0)), na=na, nb=nb, delay=delay, dt=ts,
                      order_table=tuple(table), simulated=simulated)
