"""Sensors and actuator from a record: the estimates of :mod:`.sensors` and :mod:`.actuator`
on an identification, gathered for ``rfl identify``'s JSON, its summary and the profile.

:func:`bag_effects` takes the identification of the record and the record's signals. The
deadzone and the Coulomb friction bias the linear model identified with them present (it
absorbs part of them), so they are estimated by alternation: the model of the selected order
is identified again on the effective input ``v - clip(v, ±dz) - Fc tanh(r / w_s)`` of the
current estimate, the two are estimated again on that model, and so on, until both move by
less than :data:`TOLERANCE_STD` of their standard deviations or :data:`MAX_ITERATIONS` is
reached (the JSON says which). When the first estimate puts both within
:data:`NEGLIGIBLE_V` of 0 (their intervals included), there is nothing to re-identify for and
no alternation runs. An alternation that does not settle widens the deadzone's
interval and the friction's standard deviation to cover its last :data:`_SPAN` iterates: on an
input whose sign the rate follows, the deadzone and the friction trade along a valley the
alternation crawls down, and the intervals at a fixed model do not see that valley. The noise's
noise-free response is that final model's, driven by the effective input, with its initial
state fitted.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_msgs_tools.analysis.identification.actuator import (
    DeadzoneFrictionEstimate,
    DelayEstimate,
    _Fit,
    deadzone_friction,
    input_delay,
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
from rfl_plant_sim.plant.batch import FRICTION_SMOOTHING_DEG_S
from rfl_plant_sim.plant.model import PlantModel
from rfl_plant_sim.plant.profile_fields import Uniform

__all__ = ["MAX_ITERATIONS", "NEGLIGIBLE_V", "TOLERANCE_STD", "BagEffects", "bag_effects",
           "record_effects"]

FloatArray = NDArray[np.float64]

#: Largest number of re-identifications of the deadzone/friction alternation.
MAX_ITERATIONS = 6
#: The alternation stops when both estimates move by less than this many standard deviations.
TOLERANCE_STD = 0.2
#: No alternation when both intervals lie within this of 0, V (the deadzone grid's step).
NEGLIGIBLE_V = 0.005
_CHANNELS = ("theta", "alpha")
#: Block rows of the re-identifications' subspace step (a start for the refinement only).
_HORIZON = 20
#: An alternation that does not settle widens its estimates over this many last iterates.
_SPAN = 4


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
    iterations, converged
        Of the alternation.
    confidence
        Of every interval.
    """

    quantisation: dict[str, QuantisationEstimate]
    noise: dict[str, NoiseEstimate]
    delay: DelayEstimate | None
    delay_reason: str
    actuator: DeadzoneFrictionEstimate
    iterations: int
    converged: bool
    confidence: float
    history: list[tuple[float, float]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "confidence": self.confidence,
            "sensors": {ch: {"quantisation": self.quantisation[ch].to_dict(),
                             "noise": self.noise[ch].to_dict()} for ch in _CHANNELS},
            "input_delay": (self.delay.to_dict() if self.delay is not None else None),
            "input_delay_reason": self.delay_reason,
            "actuator": self.actuator.to_dict(),
            "alternation": {"iterations": self.iterations, "converged": self.converged,
                            "deadzone_friction_v": [list(h) for h in self.history]},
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
            out.append(f"deadzone/friction alternation stopped after {self.iterations} "
                       "re-identifications without settling: treat both as rough")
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


def _effective(v: FloatArray, rate: FloatArray, dz: float, fc: float) -> FloatArray:
    return v - np.clip(v, -dz, dz) - fc * np.tanh(rate / FRICTION_SMOOTHING_DEG_S)


def _estimate_point(est: DeadzoneFrictionEstimate) -> tuple[float, float]:
    return (est.deadzone_v if est.deadzone_identifiable else 0.0,
            est.friction_v if est.friction_identifiable else 0.0)


def _stds(est: DeadzoneFrictionEstimate) -> tuple[float, float]:
    z = z_value(est.confidence)
    dz = ((est.deadzone_high_v - est.deadzone_low_v) / (2 * z)
          if est.deadzone_identifiable else np.inf)
    fc = est.friction_std_v if est.friction_identifiable else np.inf
    return max(dz, 5e-3 / z), max(fc, 1e-6)  # the grid's resolution bounds dz's


def _negligible(est: DeadzoneFrictionEstimate) -> bool:
    """Whether neither effect is there to re-identify for: each not identifiable, or its
    interval within :data:`NEGLIGIBLE_V` of 0.
    """
    z = z_value(est.confidence)
    dz = not est.deadzone_identifiable or est.deadzone_high_v <= NEGLIGIBLE_V
    fc = (not est.friction_identifiable
          or abs(est.friction_v) + z * est.friction_std_v <= NEGLIGIBLE_V)
    return dz and fc


def _widened(est: DeadzoneFrictionEstimate,
             last: list[tuple[float, float]]) -> DeadzoneFrictionEstimate:
    """The estimate of an alternation that did not settle: the deadzone's interval and the
    friction's standard deviation grown to cover the last iterates.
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


def bag_effects(
    result: IdentificationResult,
    applied_v: FloatArray,
    y: FloatArray,
    theta_rate_deg_s: FloatArray | None = None,
    command_v: FloatArray | None = None,
    confidence: float = 0.95,
    max_iterations: int = MAX_ITERATIONS,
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
    max_iterations
        Of the deadzone/friction alternation (0: on the identified model only).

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
    model: PlantModel = result.selected.model
    est = deadzone_friction(model, v, y, rate, confidence=confidence)
    history = [_estimate_point(est)]
    iterations, converged = 0, _negligible(est)
    while not converged and iterations < max_iterations:
        dz, fc = history[-1]
        model = identify(_effective(v, rate, dz, fc), y, dt, orders=[result.selected_order],
                         discretization=result.discretization, horizon=_HORIZON,
                         confidence=None).selected.model
        est = deadzone_friction(model, v, y, rate, confidence=confidence)
        iterations += 1
        new = _estimate_point(est)
        std = _stds(est)
        converged = all(abs(a - b) < TOLERANCE_STD * s
                        for a, b, s in zip(new, history[-1], std, strict=True))
        history.append(new)
    if not converged:
        est = _widened(est, history[-_SPAN:])
    dz, fc = history[-1]
    resp = ModelResponse(model)
    X = np.concatenate([resp.forced(_effective(v, rate, dz, fc))[:, :, None],
                        resp.free_basis(v.size)], axis=2)
    clean = X @ _Fit.weighted(y, X).coef
    quant = {ch: quantisation_step(y[:, j]) for j, ch in enumerate(_CHANNELS)}
    noise = {ch: noise_level(y[:, j], clean[:, j], quant[ch].step_deg, confidence)
             for j, ch in enumerate(_CHANNELS)}
    delay, why = None, "the record holds no command"
    if command_v is not None and np.any(np.isfinite(command_v)):
        delay = input_delay(result.selected.model, command_v, y, confidence=confidence)
        why = "from the command to the response, over the identified model's own"
    return BagEffects(quant, noise, delay, why, est, iterations, converged, float(confidence),
                      history)


def record_effects(
    result: IdentificationResult,
    record: RunRecord,
    confidence: float = 0.95,
    max_iterations: int = MAX_ITERATIONS,
) -> BagEffects:
    """:func:`bag_effects` of the record (e.g. ``rfl_msgs_tools.bag.read_run(bag)``) that
    ``result`` was identified from, as ``rfl identify`` takes it: the applied voltage, theta
    and alpha, the theta rate and the command, without the last sample (its applied voltage
    is not known).
    """
    y = np.column_stack([record.theta_deg, record.alpha_deg])[:-1]
    return bag_effects(result, record.applied_v[:-1], y, record.theta_rate_deg_s[:-1],
                       record.command_v[:-1], confidence=confidence,
                       max_iterations=max_iterations)
