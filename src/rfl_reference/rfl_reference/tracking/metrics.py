"""Closed-loop tracking metrics for one RFL run (docs/metrics.md; paper section 3.4-3.5).

Pure numerics (numpy only): the caller hands over the sampled signals of one
run, already in degrees and on one common time base, and gets back a frozen
:class:`RunMetrics` whose :meth:`RunMetrics.to_dict` is valid JSON (no NaN, no
infinity).

Conventions
-----------
All angles are in degrees, times in seconds. The run is sampled at the period
``Ts = dt_s`` (2 ms on the bench); sample ``k`` holds ``t_k``, the reference
``r(k)``, the base angle ``theta(k)`` and the tip deflection ``alpha(k)``. The
tracking error is ``e(k) = r(k) - theta(k)``.

Run-level error integrals (over every sample of the run, including the part
before the first step):

* ``RMSE = sqrt(mean_k e(k)**2)`` in deg.
* ``IAE = sum_k |e(k)| Ts`` in deg*s.
* ``ITAE = sum_k (t_k - t_0) |e(k)| Ts`` in deg*s**2, time measured from the
  first sample, which is taken as the scenario start.

Step segments. The reference is piecewise constant. A *step* is a sample
``k >= 1`` with ``|r(k) - r(k-1)| > tol_deg`` (see :func:`find_steps`); its
*step instant* is ``t_k``. The *plateau* of a step is the run of samples from
its step instant up to, not including, the next step instant (or to the last
sample of the run). Samples before the first step belong to no plateau. With
``r_f`` the plateau level (the reference after the step) and
``S = r_f - r(k-1)`` the signed step size, each plateau gets:

* overshoot in % ``= 100 * max_plateau sign(S) (theta - r_f) / |S|``, clamped
  at 0 when theta never passes ``r_f`` in the direction of the step (so
  undershoot of a non-minimum-phase start is *not* overshoot);
* settling time (+-2 %) in s: ``t_ks - t_step`` where ``ks`` is the first
  sample of the plateau from which ``|theta - r_f| <= 0.02 |S|`` holds for
  every sample up to the end of the plateau. It is 0 when the band holds on the
  whole plateau, and ``None`` (not settled) when the last sample of the plateau
  is outside the band;
* steady-state error ``e_ss`` in deg: the mean of ``e(k)`` over the last 1 s
  of the plateau, i.e. over the plateau samples with
  ``t_k >= t_last + Ts - 1 s`` (up to half a sample of timing tolerance), which
  is ``round(1 s / Ts)`` samples at uniform sampling. A plateau shorter than
  1 s uses all its samples.

Run-level step metrics are the worst case over the plateaus: the largest
overshoot, the largest settling time (``None`` as soon as one plateau does not
settle) and the signed ``e_ss`` of largest magnitude (the first one on a tie).

Tip deflection: ``alpha_min``, ``alpha_max`` (the range) and
``|alpha|peak = max_k |alpha(k)|``, all in deg, over the whole run.

Acceptance (paper eq. 15-17, :data:`ACCEPTANCE`): ``|e_ss| < 2 deg``,
``t_s < 6 s`` (a defined settling time is required) and
``|alpha|peak < 8.6 deg``; all comparisons are strict.

A run whose reference never steps has no step metrics: :func:`compute_metrics`
raises :class:`MetricsError` with a message that starts with
``'flat reference with no step'``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.numeric import as_finite_1d, positive_seconds
from rfl_reference.tracking.criteria import ACCEPTANCE

__all__ = [
    'ESS_WINDOW_S',
    'SETTLING_BAND',
    'STEP_TOL_DEG',
    'MetricsError',
    'RunMetrics',
    'Step',
    'StepSegment',
    'compute_metrics',
    'find_steps',
]


#: Settling band as a fraction of the step size (+-2 %).
SETTLING_BAND: float = 0.02

#: Length of the window at the end of each plateau over which e_ss is averaged, s.
ESS_WINDOW_S: float = 1.0

#: Default step detection threshold, deg: ignores the round-off of a rad -> deg conversion.
STEP_TOL_DEG: float = 1e-9

# Timing tolerance of the e_ss window, in sample periods (half a sample).
_ESS_WINDOW_SLACK = 0.5

# Tolerated relative mismatch between dt_s and the median spacing of t_s. Catches unit
# mistakes (ms vs s) and wrong rates while accepting the jitter of a real-time bag.
_DT_REL_TOL = 0.25


class MetricsError(RflError):
    """Invalid input to the metrics functions (bad shapes, values or a flat reference)."""


class Step(NamedTuple):
    """One step of a piecewise-constant reference, as returned by :func:`find_steps`.

    Attributes
    ----------
    index : int
        Sample index ``k`` of the step instant: the first sample at the new level.
    r_from_deg : float
        Reference level before the step, ``r(k-1)``, deg.
    r_to_deg : float
        Reference level from the step on, ``r(k)``, deg.
    """

    index: int
    r_from_deg: float
    r_to_deg: float


@dataclass(frozen=True)
class StepSegment:
    """Metrics of one reference step and its plateau.

    Attributes
    ----------
    index : int
        Sample index of the step instant (first sample at the new level).
    t_start_s : float
        Time of the step instant, s.
    t_end_s : float
        Time of the last sample of the plateau (inclusive), s.
    r_from_deg : float
        Reference level before the step, deg.
    r_to_deg : float
        Reference level on the plateau (final value ``r_f``), deg.
    step_deg : float
        Signed step size ``S = r_to_deg - r_from_deg``, deg.
    overshoot_pct : float
        ``100 max sign(S) (theta - r_f) / |S|`` over the plateau, clamped at 0, %.
    settling_time_s : float or None
        Time from the step instant until theta stays within ``+-0.02 |S|`` of
        ``r_f`` to the end of the plateau, s; ``None`` if the last plateau sample
        is outside the band (not settled).
    ess_deg : float
        Mean tracking error ``r - theta`` over the last 1 s of the plateau (the
        whole plateau if shorter), deg.
    """

    index: int
    t_start_s: float
    t_end_s: float
    r_from_deg: float
    r_to_deg: float
    step_deg: float
    overshoot_pct: float
    settling_time_s: float | None
    ess_deg: float

    def to_dict(self) -> dict[str, Any]:
        """Return the segment as a JSON-ready dict (plain Python numbers, ``None`` if unsettled)."""
        return {
            'index': int(self.index),
            't_start_s': float(self.t_start_s),
            't_end_s': float(self.t_end_s),
            'r_from_deg': float(self.r_from_deg),
            'r_to_deg': float(self.r_to_deg),
            'step_deg': float(self.step_deg),
            'overshoot_pct': float(self.overshoot_pct),
            'settling_time_s': (
                None if self.settling_time_s is None else float(self.settling_time_s)),
            'ess_deg': float(self.ess_deg),
        }


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one closed-loop run (see the module docstring for the exact definitions).

    Attributes
    ----------
    rmse_deg : float
        ``sqrt(mean e**2)`` over the whole run, deg.
    iae : float
        ``sum |e| Ts``, deg*s.
    itae : float
        ``sum (t_k - t_0) |e| Ts``, deg*s**2.
    overshoot_pct : float
        Largest per-step overshoot, %.
    settling_time_s : float or None
        Largest per-step settling time (+-2 %), s; ``None`` if any step does not settle.
    ess_deg : float
        Per-step steady-state error of largest magnitude, signed, deg.
    alpha_min_deg, alpha_max_deg : float
        Range of the tip deflection alpha over the run, deg.
    alpha_peak_deg : float
        ``max |alpha|`` over the run, deg.
    meets_criteria : dict of str to bool
        ``'ess'``: ``|ess_deg| < 2``; ``'settling'``: ``settling_time_s`` defined and
        ``< 6``; ``'alpha'``: ``alpha_peak_deg < 8.6``; ``'all'``: all three
        (thresholds from :data:`ACCEPTANCE` unless overridden).
    steps : tuple of StepSegment
        One entry per reference step, in time order.
    duration_s : float
        ``t_last - t_first``, s.
    n_samples : int
        Number of samples in the run.
    """

    rmse_deg: float
    iae: float
    itae: float
    overshoot_pct: float
    settling_time_s: float | None
    ess_deg: float
    alpha_min_deg: float
    alpha_max_deg: float
    alpha_peak_deg: float
    meets_criteria: dict[str, bool]
    steps: tuple[StepSegment, ...]
    duration_s: float
    n_samples: int

    def to_dict(self) -> dict[str, Any]:
        """Return the metrics as a JSON-ready dict.

        Returns
        -------
        dict
            Keys ``rmse_deg, iae, itae, overshoot_pct, settling_time_s, ess_deg,
            alpha_min_deg, alpha_max_deg, alpha_peak_deg, meets_criteria, steps,
            duration_s, n_samples``; ``steps`` is a list of
            :meth:`StepSegment.to_dict`; an unsettled run has
            ``settling_time_s = None``. Every number is finite, so
            ``json.dumps(..., allow_nan=False)`` succeeds.
        """
        return {
            'rmse_deg': float(self.rmse_deg),
            'iae': float(self.iae),
            'itae': float(self.itae),
            'overshoot_pct': float(self.overshoot_pct),
            'settling_time_s': (
                None if self.settling_time_s is None else float(self.settling_time_s)),
            'ess_deg': float(self.ess_deg),
            'alpha_min_deg': float(self.alpha_min_deg),
            'alpha_max_deg': float(self.alpha_max_deg),
            'alpha_peak_deg': float(self.alpha_peak_deg),
            'meets_criteria': {k: bool(v) for k, v in self.meets_criteria.items()},
            'steps': [s.to_dict() for s in self.steps],
            'duration_s': float(self.duration_s),
            'n_samples': int(self.n_samples),
        }


# --------------------------------------------------------------------------- validation

def _check_lengths(arrays: Sequence[tuple[str, NDArray[np.float64]]]) -> int:
    """Return the common length of ``arrays`` (>= 2) or raise MetricsError naming the sizes."""
    sizes = [a.size for _, a in arrays]
    if len(set(sizes)) != 1:
        listing = ', '.join(f'{n}={s}' for (n, _), s in zip(arrays, sizes))
        raise MetricsError(f'signals must have equal lengths, got {listing}')
    n = sizes[0]
    if n < 2:
        raise MetricsError(f'a run needs at least 2 samples, got {n}')
    return n


def _check_time(t: NDArray[np.float64]) -> None:
    """Raise MetricsError unless ``t`` is strictly increasing."""
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise MetricsError(
            f't_s must be strictly increasing, got t_s[{k}]={t[k]!r} '
            f'after t_s[{k - 1}]={t[k - 1]!r}')


def _check_tol(tol_deg: float) -> float:
    tol = float(tol_deg)
    if not (math.isfinite(tol) and tol >= 0.0):
        raise MetricsError(f'tol_deg must be a finite number >= 0, got {tol_deg!r}')
    return tol


# --------------------------------------------------------------------------- steps

def find_steps(
    t_s: ArrayLike, ref_deg: ArrayLike, tol_deg: float = STEP_TOL_DEG
) -> list[Step]:
    """Find the instants where a piecewise-constant reference changes level.

    Parameters
    ----------
    t_s : array_like, shape (n,)
        Sample times, s (validated for length, finiteness and monotonicity only).
    ref_deg : array_like, shape (n,)
        Reference ``r(k)``, deg.
    tol_deg : float, optional
        A sample ``k >= 1`` is a step when ``|r(k) - r(k-1)| > tol_deg`` (deg);
        the default ignores round-off of a rad -> deg conversion.

    Returns
    -------
    list of Step
        ``(index, r_from_deg, r_to_deg)`` per step in time order, ``index`` being
        the first sample at the new level. A level at sample 0 is not a step
        (nothing is known before the first sample). Empty for a flat reference.

    Raises
    ------
    MetricsError
        On unequal lengths, fewer than 2 samples, non-finite values, a
        non-increasing time vector or a negative ``tol_deg``.
    """
    t = as_finite_1d('t_s', t_s, error=MetricsError)
    r = as_finite_1d('ref_deg', ref_deg, error=MetricsError)
    _check_lengths([('t_s', t), ('ref_deg', r)])
    _check_time(t)
    tol = _check_tol(tol_deg)
    idx = np.flatnonzero(np.abs(np.diff(r)) > tol) + 1
    return [Step(int(k), float(r[k - 1]), float(r[k])) for k in idx]


def _segment(t: NDArray[np.float64], theta: NDArray[np.float64], ref: NDArray[np.float64],
             dt: float, step: Step, end: int) -> StepSegment:
    """Metrics of the plateau ``[step.index, end)`` (``end`` exclusive)."""
    i0 = step.index
    r_f = step.r_to_deg
    s = r_f - step.r_from_deg
    mag = abs(s)
    th = theta[i0:end]
    tt = t[i0:end]

    over = 100.0 * float(np.max(math.copysign(1.0, s) * (th - r_f))) / mag
    over = max(over, 0.0)

    outside = np.flatnonzero(np.abs(th - r_f) > SETTLING_BAND * mag)
    if outside.size == 0:
        settling: float | None = 0.0
    elif outside[-1] == th.size - 1:
        settling = None
    else:
        settling = float(tt[outside[-1] + 1] - tt[0])

    # hold intervals [t_k, t_k + Ts) inside the last ESS_WINDOW_S of the plateau
    t_from = tt[-1] + dt - ESS_WINDOW_S - _ESS_WINDOW_SLACK * dt
    win = tt >= t_from
    ess = float(np.mean(ref[i0:end][win] - th[win]))

    return StepSegment(
        index=i0, t_start_s=float(tt[0]), t_end_s=float(tt[-1]),
        r_from_deg=float(step.r_from_deg), r_to_deg=float(r_f), step_deg=float(s),
        overshoot_pct=over, settling_time_s=settling, ess_deg=ess)


# --------------------------------------------------------------------------- run metrics

def compute_metrics(t_s: ArrayLike, theta_deg: ArrayLike, alpha_deg: ArrayLike,
                    ref_deg: ArrayLike, dt_s: float, *,
                    tol_deg: float = STEP_TOL_DEG,
                    acceptance: Mapping[str, float] | None = None) -> RunMetrics:
    """Compute the tracking metrics of one closed-loop run (docs/metrics.md).

    Kept as one function: most of its length is the statement of its inputs and of what it measures;
    the code is one pass over the plateaus of docs/metrics.md and the run-wide integrals.

    Parameters
    ----------
    t_s : array_like, shape (n,)
        Sample times, s, strictly increasing; ``t_s[0]`` is the scenario start
        (the time origin of ITAE).
    theta_deg : array_like, shape (n,)
        Base angle theta, deg.
    alpha_deg : array_like, shape (n,)
        Tip deflection alpha, deg.
    ref_deg : array_like, shape (n,)
        Piecewise-constant reference theta_ref, deg, aligned sample by sample
        with ``theta_deg`` (the value that applies at ``t_s[k]``).
    dt_s : float
        Sample period Ts, s, used as the integration weight of IAE and ITAE and
        in the e_ss window. It must agree with the median spacing of ``t_s``
        within 25 % (a unit or rate mistake otherwise).
    tol_deg : float, optional, keyword-only
        Step detection threshold of :func:`find_steps`, deg.
    acceptance : mapping, optional, keyword-only
        Overrides of :data:`ACCEPTANCE` (same keys).

    Returns
    -------
    RunMetrics
        Definitions in the module docstring; units deg, deg*s, deg*s**2, %, s.

    Raises
    ------
    MetricsError
        On unequal lengths, fewer than 2 samples, non-finite values, a
        non-increasing ``t_s``, a bad ``dt_s``, unknown acceptance keys, or a
        reference without any step (message starting
        ``'flat reference with no step'``).

    Notes
    -----
    The sums assume uniform sampling at ``dt_s``; dropped samples of a
    real-time bag are simply missing from them.
    """
    t = as_finite_1d('t_s', t_s, error=MetricsError)
    theta = as_finite_1d('theta_deg', theta_deg, error=MetricsError)
    alpha = as_finite_1d('alpha_deg', alpha_deg, error=MetricsError)
    ref = as_finite_1d('ref_deg', ref_deg, error=MetricsError)
    n = _check_lengths([('t_s', t), ('theta_deg', theta), ('alpha_deg', alpha), ('ref_deg', ref)])
    _check_time(t)
    dt = positive_seconds('dt_s', dt_s, error=MetricsError)
    spacing = float(np.median(np.diff(t)))
    if abs(spacing - dt) > _DT_REL_TOL * dt:
        raise MetricsError(f'dt_s={dt!r} s disagrees with the median spacing {spacing!r} s of t_s')
    crit = dict(ACCEPTANCE)
    if acceptance is not None:
        unknown = sorted(set(acceptance) - set(ACCEPTANCE))
        if unknown:
            raise MetricsError(
                f'unknown acceptance key(s) {unknown}, expected {sorted(ACCEPTANCE)}')
        crit.update({k: float(v) for k, v in acceptance.items()})

    steps = find_steps(t, ref, tol_deg)
    if not steps:
        raise MetricsError(
            f'flat reference with no step: ref_deg stays at {ref[0]!r} deg '
            f'(within {tol_deg!r} deg) over all {n} samples')

    e = ref - theta
    abs_e = np.abs(e)
    rmse = float(np.sqrt(np.mean(e * e)))
    iae = float(np.sum(abs_e) * dt)
    itae = float(np.sum((t - t[0]) * abs_e) * dt)

    ends = [s.index for s in steps[1:]] + [n]
    segs = tuple(_segment(t, theta, ref, dt, s, end) for s, end in zip(steps, ends))

    overshoot = max(s.overshoot_pct for s in segs)
    if any(s.settling_time_s is None for s in segs):
        settling: float | None = None
    else:
        settling = max(float(s.settling_time_s) for s in segs)  # type: ignore[arg-type]
    ess = max((s.ess_deg for s in segs), key=abs)

    a_min = float(np.min(alpha))
    a_max = float(np.max(alpha))
    a_peak = float(np.max(np.abs(alpha)))

    ok_ess = abs(ess) < crit['ess_deg']
    ok_settling = settling is not None and settling < crit['settling_time_s']
    ok_alpha = a_peak < crit['alpha_peak_deg']
    meets = {'ess': bool(ok_ess), 'settling': bool(ok_settling), 'alpha': bool(ok_alpha),
             'all': bool(ok_ess and ok_settling and ok_alpha)}

    return RunMetrics(
        rmse_deg=rmse, iae=iae, itae=itae, overshoot_pct=overshoot,
        settling_time_s=settling, ess_deg=ess, alpha_min_deg=a_min,
        alpha_max_deg=a_max, alpha_peak_deg=a_peak, meets_criteria=meets,
        steps=segs, duration_s=float(t[-1] - t[0]), n_samples=n)
