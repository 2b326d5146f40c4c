"""Sensors and actuator from a record: the estimates of :mod:`.sensors` and :mod:`.actuator`
on an identification, gathered for ``rfl identify``'s JSON, its summary and the profile.

:func:`bag_effects` takes the identification of the record and the record's signals. The
deadzone and the Coulomb friction bias the linear model identified with them present (it
absorbs part of them), so the first estimates, on that model, are followed by passes: in each,
the Coulomb friction is found by its profile likelihood (at every friction value tried the
model identified again and the deadzone chosen again, :mod:`.friction_profile`; the interval
then holds what the model, the deadzone and the friction trade), or, where the record does not
allow the friction, the model is identified again on the effective input of the deadzone alone;
the deadzone is then found again on that model. The passes stop when the deadzone stays on its
grid point, after at most :data:`MAX_PASSES` (the JSON says which). When the first estimate
puts both within :data:`NEGLIGIBLE_V` of 0 (their intervals included), there is nothing to
re-identify for and no pass runs. Passes that do not settle widen the deadzone's interval and the
friction's standard deviation to cover their last :data:`_SPAN` points: on an input whose sign
the rate follows, the deadzone and the friction trade along a valley that the passes crawl
down. When passes ran and the residual at their end is far from white (κ
above :data:`RESTART_KAPPA`), or their deadzone's interval reaches 0 while the deadzone itself
does not (:func:`_flat_to_zero`), they may have ended in another basin: the criterion is
searched over both effects with the model identified again at each point (a grid, then a
compass search), and the passes start again from its best point; the result that fits better
is kept. Where passes ran and the deadzone's interval excludes 0, both are then refined off
the deadzone's grid (:mod:`.actuator_refinement`), their intervals from the criterion's
curvature. The noise's noise-free response is that final model's, driven by the effective
input, with its initial state fitted.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_msgs_tools.analysis.identification.actuator import (
    DEFAULT_MAX_DEADZONE_V,
    DeadzoneFrictionEstimate,
    DelayEstimate,
    _Fit,
    _kappa,
    deadzone_friction,
    deadzone_grid,
    input_delay,
)
from rfl_msgs_tools.analysis.identification.actuator_refinement import (
    ActuatorRefinement,
    fit_at,
    refine_actuator,
)
from rfl_msgs_tools.analysis.identification.friction_profile import (
    FrictionProfile,
    effective_input,
    friction_profile,
)
from rfl_msgs_tools.analysis.identification.response import ModelResponse
from rfl_msgs_tools.analysis.identification.result import IdentificationResult
from rfl_msgs_tools.analysis.identification.sensors import (
    NoiseEstimate,
    QuantisationEstimate,
    noise_level,
    quantisation_step,
)
from rfl_msgs_tools.analysis.identification.uncertainty import z_value
from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.plant.model import PlantModel
from rfl_plant_sim.plant.profile_fields import Uniform

__all__ = ["MAX_PASSES", "NEGLIGIBLE_V", "BagEffects", "bag_effects", "record_effects"]

FloatArray = NDArray[np.float64]

#: Most deadzone/friction passes.
MAX_PASSES = 3
#: The passes stop when the deadzone moves by less than this, V (under its grid's step).
_DZ_SETTLED_V = 1e-9
#: No pass when both intervals lie within this of 0, V (the deadzone grid's step).
NEGLIGIBLE_V = 0.005
_CHANNELS = ("theta", "alpha")
#: Block rows of the passes' subspace step (a start for the refinement only).
_HORIZON = 20
#: Passes that do not settle widen the estimates over this many last points.
_SPAN = 4
#: A residual whose long-run variance factor at the passes' end exceeds this is far from
#: white: the passes may have ended in the wrong basin, and a search over both is tried.
RESTART_KAPPA = 30.0
#: The deadzones and frictions of that grid, V (each axis only where the effect is
#: identifiable), ...
RESTART_GRID_V = (0.0, 0.1, 0.2, 0.35)
#: ... the first step of the compass search from its best point, V, ...
RESTART_STEP_V = 0.04
#: ... and the points after which no new round of its moves starts, each one identification.
RESTART_EVALUATIONS = 48
#: The compass search's moves (deadzone, friction), in steps: along each axis, and along the
#: diagonals, where the two trade (``dz sign(v)`` and ``Fc sign(r)`` nearly one regressor).
_COMPASS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, -1), (-1, 1), (1, 1), (-1, -1))
#: The order the search identifies at (the selected one when lower): a start, not a result.
RESTART_ORDER = 4


@dataclass(frozen=True)
class BagEffects:
    """What a record says about its sensors and actuator (module docstring).

    Attributes
    ----------
    quantisation, noise
        Per channel (``'theta'``, ``'alpha'``).
    delay
        The input delay from the command, or None when the record has no command.
    delay_reason
        Why there is none, or where it comes from.
    actuator
        The deadzone and the Coulomb friction.
    passes, converged
        The deadzone/friction passes, and whether the deadzone settled.
    confidence
        Of every interval.
    history
        ``(deadzone, friction)`` of the first estimate and after each pass, V.
    friction_profile
        The friction's profile of the last pass, None where none ran.
    restart
        ``(deadzone, friction)`` the passes started from again, V (where the search over both
        ended), when the first passes ended far from white and the new ones fit better; None
        otherwise.
    refinement
        The refinement of both off the deadzone's grid (:mod:`.actuator_refinement`), None
        where it was not tried (no passes, or a deadzone whose interval holds 0).
    """

    quantisation: dict[str, QuantisationEstimate]
    noise: dict[str, NoiseEstimate]
    delay: DelayEstimate | None
    delay_reason: str
    actuator: DeadzoneFrictionEstimate
    passes: int
    converged: bool
    confidence: float
    history: list[tuple[float, float]] = field(default_factory=list)
    friction_profile: FrictionProfile | None = None
    restart: tuple[float, float] | None = None
    refinement: ActuatorRefinement | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "confidence": self.confidence,
            "sensors": {ch: {"quantisation": self.quantisation[ch].to_dict(),
                             "noise": self.noise[ch].to_dict()} for ch in _CHANNELS},
            "input_delay": (self.delay.to_dict() if self.delay is not None else None),
            "input_delay_reason": self.delay_reason,
            "actuator": self.actuator.to_dict(),
            "passes": {"count": self.passes, "converged": self.converged,
                       "deadzone_friction_v": [list(h) for h in self.history],
                       "restarted_from_v": (None if self.restart is None
                                            else list(self.restart)),
                       "refinement": (None if self.refinement is None
                                      else self.refinement.to_dict())},
            "friction_profile": (None if self.friction_profile is None else {
                "bounded": self.friction_profile.bounded, "kappa": self.friction_profile.kappa,
                "low_v": self.friction_profile.low_v, "high_v": self.friction_profile.high_v,
                "friction_statistic": [list(e) for e in self.friction_profile.evaluations]}),
        }

    def lines(self) -> list[str]:
        """The text summary, one line per estimate."""
        c = f"{100 * self.confidence:g} %"
        z = z_value(self.confidence)
        out = []
        for ch in _CHANNELS:
            q, n = self.quantisation[ch], self.noise[ch]
            qs = (f"step {q.step_deg:.6g} +- {z * q.std_deg:.2g} deg" if q.detected
                  else q.reason)
            out.append(f"{ch} sensor: quantisation {qs}; noise {n.std_deg:.3g} +- "
                       f"{z * n.std_std_deg:.2g} deg ({c}, upper {n.upper_deg:.3g})")
        if self.delay is None:
            out.append(f"input delay: {self.delay_reason}")
        else:
            d = self.delay
            out.append(f"input delay: {d.samples} samples ({c} set "
                       f"{{{', '.join(map(str, d.confidence_set))}}}; {self.delay_reason})")
        a = self.actuator
        if a.deadzone_identifiable:
            out.append(f"deadzone: {a.deadzone_v:.3g} V ({c} interval {a.deadzone_low_v:.3g}"
                       f" - {a.deadzone_high_v:.3g} V)")
        else:
            out.append(f"deadzone: {a.deadzone_reason}")
        if a.friction_identifiable:
            out.append(f"Coulomb friction: {a.friction_v:.3g} +- {z * a.friction_std_v:.2g} V"
                       f" ({c})")
        else:
            out.append(f"Coulomb friction: {a.friction_reason}")
        if not self.converged and (a.deadzone_identifiable or a.friction_identifiable):
            out.append(f"deadzone/friction passes stopped after {self.passes} without the "
                       "deadzone settling: treat both as rough")
        if self.refinement is not None and not self.refinement.settled:
            out.append(f"deadzone/friction off the deadzone's grid: not refined "
                       f"({self.refinement.reason}); the deadzone's interval is on its grid")
        return out

    def profile_sections(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """``(sensors, actuator)`` fields for :func:`~.profile.identified_profile`.

        The noise and the quantisation step are their estimates; the delay is its confidence
        set (a uniform over it when it holds more than one value); the deadzone its interval
        and the Coulomb friction its ``± z std`` interval (clipped at 0), as uniforms. What is
        not identifiable, or whose interval lies within :data:`NEGLIGIBLE_V` of 0, stays
        nominal (0).
        """
        sensors: dict[str, Any] = {}
        for ch in _CHANNELS:
            q = self.quantisation[ch]
            sensors[f"{ch}_quantization_deg"] = q.step_deg if q.detected else 0.0
            sensors[f"{ch}_noise_std_deg"] = self.noise[ch].std_deg
        actuator: dict[str, Any] = {}
        if self.delay is not None:
            lo, hi = min(self.delay.confidence_set), max(self.delay.confidence_set)
            actuator["input_delay_samples"] = (int(lo) if lo == hi
                                               else Uniform(int(lo), int(hi), whole=True))
        a = self.actuator
        if a.deadzone_identifiable and a.deadzone_high_v > NEGLIGIBLE_V:
            actuator["deadzone_v"] = _range(a.deadzone_low_v, a.deadzone_high_v)
        half = z_value(self.confidence) * a.friction_std_v
        if a.friction_identifiable and a.friction_v + half > NEGLIGIBLE_V:
            actuator["coulomb_friction_v"] = _range(max(a.friction_v - half, 0.0),
                                                    max(a.friction_v + half, 0.0))
        return sensors, actuator


def _range(low: float, high: float) -> float | Uniform:
    return float(low) if high <= low else Uniform(float(low), float(high))


def _estimate_point(est: DeadzoneFrictionEstimate) -> tuple[float, float]:
    return (est.deadzone_v if est.deadzone_identifiable else 0.0,
            est.friction_v if est.friction_identifiable else 0.0)


def _negligible(est: DeadzoneFrictionEstimate) -> bool:
    """Whether neither effect is there to re-identify for: each not identifiable, or its
    interval within :data:`NEGLIGIBLE_V` of 0.
    """
    z = z_value(est.confidence)
    dz = not est.deadzone_identifiable or est.deadzone_high_v <= NEGLIGIBLE_V
    fc = (not est.friction_identifiable
          or abs(est.friction_v) + z * est.friction_std_v <= NEGLIGIBLE_V)
    return dz and fc


def _with_profile(est: DeadzoneFrictionEstimate,
                  profile: FrictionProfile) -> DeadzoneFrictionEstimate:
    """``est`` with the friction of ``profile``: its minimum, and as standard deviation the
    larger half of its interval over z, never below the fixed-model one (which holds the
    deadzone's share).
    """
    half = max(profile.high_v - profile.friction_v, profile.friction_v - profile.low_v)
    std = max(half / z_value(profile.confidence), est.friction_std_v)
    return replace(est, friction_identifiable=True, friction_v=profile.friction_v,
                   friction_std_v=float(std))


def _widened(est: DeadzoneFrictionEstimate,
             last: list[tuple[float, float]]) -> DeadzoneFrictionEstimate:
    """The estimate of passes that did not settle: the deadzone's interval and the
    friction's standard deviation grown to cover the last points.
    """
    dzs = [h[0] for h in last]
    fcs = np.array([h[1] for h in last])
    changes: dict[str, Any] = {}
    if est.deadzone_identifiable:
        changes["deadzone_low_v"] = min(est.deadzone_low_v, *dzs)
        changes["deadzone_high_v"] = max(est.deadzone_high_v, *dzs)
    if est.friction_identifiable:
        spread = float(np.ptp(fcs)) / z_value(est.confidence)
        changes["friction_std_v"] = float(np.hypot(est.friction_std_v, spread))
    return replace(est, **changes)


@dataclass(frozen=True)
class _Passes:
    """What the deadzone/friction passes end on: the estimate, the model, the deadzone and the
    friction of its effective input, the points of every pass and the last friction profile.
    """

    estimate: DeadzoneFrictionEstimate
    model: PlantModel
    model_dz: float
    fc: float
    count: int
    converged: bool
    history: list[tuple[float, float]]
    profile: FrictionProfile | None


def _passes(est: DeadzoneFrictionEstimate, model: PlantModel,
            identify_at: Callable[[FloatArray], PlantModel], v: FloatArray, y: FloatArray,
            rate: FloatArray, confidence: float, max_passes: int) -> _Passes:
    """The passes of the module docstring from the first estimate ``est`` on ``model``."""
    history = [_estimate_point(est)]
    count, converged = 0, _negligible(est)
    profile: FrictionProfile | None = None
    dz, fc = history[-1]
    model_dz = dz  # the deadzone of the current model's effective input
    while not converged and count < max_passes:
        dz, fc = history[-1]
        if est.friction_identifiable:
            step = max(z_value(confidence) * est.friction_std_v, NEGLIGIBLE_V)
            grid = deadzone_grid(v) if est.deadzone_identifiable else None
            profile = friction_profile(identify_at, v, y, rate, dz, fc, step, confidence,
                                       deadzone_grid=grid)
            model, fc, model_dz = profile.model, profile.friction_v, profile.deadzone_v
        else:
            model, model_dz = identify_at(effective_input(v, rate, dz, 0.0)), dz
        est = deadzone_friction(model, v, y, rate, confidence=confidence)
        count += 1
        new_dz = _estimate_point(est)[0]
        history.append((new_dz, fc))
        converged = abs(new_dz - dz) < _DZ_SETTLED_V  # the same point of the deadzone grid
    if profile is not None:
        est = _with_profile(est, profile)
    if not converged and count:
        est = _widened(est, history[-_SPAN:])
    return _Passes(est, model, model_dz, fc, count, converged, history, profile)


def bag_effects(
    result: IdentificationResult,
    applied_v: FloatArray,
    y: FloatArray,
    theta_rate_deg_s: FloatArray | None = None,
    command_v: FloatArray | None = None,
    confidence: float = 0.95,
    max_passes: int = MAX_PASSES,
) -> BagEffects:
    """Sensors and actuator of the record ``result`` was identified from (module docstring).

    Parameters
    ----------
    result
        The identification of ``(applied_v, y)``.
    applied_v
        (N,) the voltage applied per sample, V (what ``result`` was identified from).
    y
        (N, 2) measured theta and alpha, deg.
    theta_rate_deg_s
        (N,) the measured theta rate, deg/s; None or non-finite: the central difference of
        theta.
    command_v
        (N,) the command per sample, V; None or all non-finite: no delay estimate.
    confidence
        In (0, 1): of every interval.
    max_passes
        Of the deadzone/friction passes (0: on the identified model only).

    Returns
    -------
    BagEffects
    """
    from rfl_msgs_tools.analysis.identification.identify import identify

    v = np.nan_to_num(np.asarray(applied_v, dtype=np.float64))
    y = np.asarray(y, dtype=np.float64)
    dt = result.dt
    if theta_rate_deg_s is None or not np.all(np.isfinite(theta_rate_deg_s)):
        rate = np.gradient(y[:, 0], dt)
    else:
        rate = np.asarray(theta_rate_deg_s, dtype=np.float64)
    est = deadzone_friction(result.selected.model, v, y, rate, confidence=confidence)

    def at_order(order: int) -> Callable[[FloatArray], PlantModel]:
        """Identifies the model of ``order`` from an effective input (N,), V."""
        return lambda u_eff: identify(u_eff, y, dt, orders=[order],
                                      discretization=result.discretization, horizon=_HORIZON,
                                      confidence=None).selected.model

    identify_at = at_order(result.selected_order)
    passes = _passes(est, result.selected.model, identify_at, v, y, rate, confidence,
                     max_passes)
    X = _end_columns(passes, v, rate)
    fit = _Fit.weighted(y, X)
    restart = None
    if passes.count and (_kappa(fit.r) > RESTART_KAPPA or _flat_to_zero(passes.estimate)):
        search_at = at_order(min(result.selected_order, RESTART_ORDER))
        again, restart = _restarted(est, identify_at, search_at, v, y, rate, confidence,
                                    max_passes, fit.w)
        X_again = None if again is None else _end_columns(again, v, rate)
        if X_again is not None and _Fit(y, X_again, fit.w).criterion() < fit.criterion():
            passes, X, fit = again, X_again, _Fit.weighted(y, X_again)
        else:
            restart = None
    refinement = None
    ended = passes.estimate
    if passes.count and ended.deadzone_identifiable and ended.deadzone_low_v > 0.0:
        refinement = _refinement(passes, identify_at, v, y, rate, fit.w)
        if refinement.settled:
            passes = _refined(passes, refinement)
            X = _end_columns(passes, v, rate)
            fit = _Fit.weighted(y, X)
    est = passes.estimate
    clean = X @ fit.coef
    quant = {ch: quantisation_step(y[:, j]) for j, ch in enumerate(_CHANNELS)}
    noise = {ch: noise_level(y[:, j], clean[:, j], quant[ch].step_deg, confidence)
             for j, ch in enumerate(_CHANNELS)}
    delay, why = None, "the record holds no command"
    if command_v is not None and np.any(np.isfinite(command_v)):
        delay = input_delay(passes.model, command_v, y, confidence=confidence,
                            actuator=lambda c: effective_input(c, rate, passes.model_dz,
                                                               passes.fc))
        why = ("from the command to the response, through the identified actuator, over the "
               "identified model's own")
    return BagEffects(quant, noise, delay, why, est, passes.count, passes.converged,
                      float(confidence), passes.history, passes.profile, restart, refinement)


def _flat_to_zero(est: DeadzoneFrictionEstimate) -> bool:
    """Whether the deadzone's interval reaches 0 V while its estimate lies more than two grid
    steps (:data:`NEGLIGIBLE_V`) above it: the criterion is flat along the valley down to no
    deadzone, where the friction takes the deadzone's part, and the passes may stand in the
    wrong basin with a white residual (κ of 6.7 and 28 on two 20 s bags of the ``realistic``
    plant that ended there).
    """
    return bool(est.deadzone_identifiable and est.deadzone_low_v <= 0.0
                and est.deadzone_v > 2.0 * NEGLIGIBLE_V)


def _refinement(passes: _Passes, identify_at: Callable[[FloatArray], PlantModel],
                v: FloatArray, y: FloatArray, rate: FloatArray,
                w: FloatArray) -> ActuatorRefinement:
    """The refinement off the grid from where the passes' model is, its first steps the
    passes' standard deviations (a deadzone's interval over 2 z; at least half a grid step).
    """
    est = passes.estimate
    z = z_value(est.confidence)
    steps = (max((est.deadzone_high_v - est.deadzone_low_v) / (2.0 * z), NEGLIGIBLE_V / 2),
             max(est.friction_std_v, NEGLIGIBLE_V / 2) if est.friction_identifiable else 0.0)
    return refine_actuator(identify_at, v, y, rate, (passes.model_dz, passes.fc), steps,
                           (True, est.friction_identifiable), w)


def _refined(passes: _Passes, refinement: ActuatorRefinement) -> _Passes:
    """The passes' end moved to where the refinement settled, with its intervals."""
    assert refinement.covariance is not None and refinement.model is not None
    est = passes.estimate
    z = z_value(est.confidence)
    dz, fc = refinement.point
    sd_dz, sd_fc = np.sqrt(np.diag(refinement.covariance))
    est = replace(est, deadzone_v=dz, deadzone_low_v=max(dz - z * sd_dz, 0.0),
                  deadzone_high_v=dz + z * sd_dz)
    if est.friction_identifiable:
        est = replace(est, friction_v=fc, friction_std_v=float(sd_fc))
    return replace(passes, estimate=est, model=refinement.model, model_dz=dz, fc=fc)


def _end_columns(passes: _Passes, v: FloatArray, rate: FloatArray) -> FloatArray:
    """The regression columns of the passes' model driven through their actuator."""
    return ModelResponse(passes.model).columns(
        effective_input(v, rate, passes.model_dz, passes.fc))


def _restarted(est: DeadzoneFrictionEstimate, identify_at: Callable[[FloatArray], PlantModel],
               search_at: Callable[[FloatArray], PlantModel], v: FloatArray, y: FloatArray,
               rate: FloatArray, confidence: float, max_passes: int,
               w: FloatArray) -> tuple[_Passes | None, tuple[float, float]]:
    """The passes again from the minimum of the criterion over ``(deadzone, friction)``, each
    point's model identified again (``search_at``) at its effective input: the best point of
    :data:`RESTART_GRID_V`, then a compass search from it (axes and diagonals, steps halved from
    :data:`RESTART_STEP_V` to :data:`NEGLIGIBLE_V`, no new round after
    :data:`RESTART_EVALUATIONS` points). Returns that point, and None for the passes when it
    is no deadzone and no friction.
    """
    seen: dict[tuple[float, float], float] = {}
    dz_ok, fc_ok = est.deadzone_identifiable, est.friction_identifiable

    def crit_at(point: tuple[float, float]) -> float:
        if point not in seen:
            seen[point] = fit_at(search_at, v, y, rate, point, w)[0].criterion()
        return seen[point]

    grid = [(dz, fc) for dz in (RESTART_GRID_V if dz_ok else (0.0,))
            for fc in (RESTART_GRID_V if fc_ok else (0.0,))]
    point = min(grid, key=crit_at)
    step = RESTART_STEP_V
    while step >= NEGLIGIBLE_V and len(seen) < RESTART_EVALUATIONS:
        moves = [(point[0] + a * step, point[1] + b * step) for a, b in _COMPASS
                 if (dz_ok or a == 0) and (fc_ok or b == 0)]
        moves = [(round(dz, 6), round(fc, 6)) for dz, fc in moves
                 if 0.0 <= dz <= DEFAULT_MAX_DEADZONE_V and fc >= 0.0]
        better = [m for m in moves if crit_at(m) < crit_at(point)]
        if better:
            point = min(better, key=crit_at)
        else:
            step /= 2.0
    if point == (0.0, 0.0):
        return None, point
    model = identify_at(effective_input(v, rate, *point))
    start = deadzone_friction(model, v, y, rate, confidence=confidence)
    return _passes(start, model, identify_at, v, y, rate, confidence, max_passes), point


def record_effects(
    result: IdentificationResult,
    record: RunRecord,
    confidence: float = 0.95,
    max_passes: int = MAX_PASSES,
) -> BagEffects:
    """:func:`bag_effects` of the record (e.g. ``rfl_msgs_tools.bag.read_run(bag)``) that
    ``result`` was identified from, as ``rfl identify`` takes it: the applied voltage, theta
    and alpha, the theta rate and the command, without the last sample (its applied voltage
    is not known).
    """
    y = np.column_stack([record.theta_deg, record.alpha_deg])[:-1]
    return bag_effects(result, record.applied_v[:-1], y, record.theta_rate_deg_s[:-1],
                       record.command_v[:-1], confidence=confidence,
                       max_passes=max_passes)
