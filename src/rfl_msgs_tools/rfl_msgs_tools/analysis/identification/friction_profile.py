"""The Coulomb friction by profile likelihood: the linear model identified again at each value.

At a fixed linear model (:func:`.actuator.deadzone_friction`) the friction's coefficient is a
linear least-squares one, and its standard deviation is that of a fit in which the model does
not move. But the model was identified from the same record, and it trades with the friction:
identified again on the effective input of another friction value, it takes up part of the
difference. That trade is what the fixed-model interval does not see, and on a quantised
encoder it is most of the friction's uncertainty (a 2048-count encoder on a friction-free plant
with a 0.15 V deadzone: 0.0064 +- 0.0034 V at the fixed model, which excludes the truth, 0).

The profile criterion of a friction value ``Fc`` is therefore that of the model identified
again for it: the model of the selected order is identified on the effective input
``u_eff = v - clip(v, ±dz) - Fc tanh(r / w_s)``, and ``crit(Fc) = N Σ_outputs log SSE`` of
the fit of the outputs on that model's response to the effective input (a free gain, the
initial state free, one output weighting for every value, as in :mod:`.actuator`). Where the
record allows a deadzone, the fit takes the best deadzone of the grid at that model and that
friction: the deadzone and the friction trade as well (on an input whose sign the rate follows,
``dz sign(v)`` and ``Fc sign(r)`` are nearly one regressor), and a deadzone held at one value
would leave that trade out of the interval; when that deadzone is not the one the model was
identified at, the model is identified again at it. ``F̂c`` is its minimum;
the interval holds every ``Fc`` whose statistic ``(crit(Fc) - crit(F̂c)) / κ`` is within the
χ²(1) quantile, κ the residual's long-run variance factor at ``F̂c`` (a coloured residual
inflates the statistic by κ).

The search evaluates ``start`` and ``start ± step``, widens on a side (doubling the step) until
the statistic there exceeds the quantile, takes the vertex of the parabola through the lowest
point and its neighbours, and reads each end of the interval off between the last point inside
and the first outside, interpolating ``sqrt(statistic)`` (linear in ``Fc`` for a quadratic
criterion). It stops after :data:`MAX_EVALUATIONS` identifications; an end not found by then is
the outermost value tried, and the profile says so (``bounded``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from rfl_msgs_tools.analysis.identification.actuator import (
    _chi2_limit,
    _Fit,
    _kappa,
    deadzone_fit_at,
)
from rfl_msgs_tools.analysis.identification.response import ModelResponse
from rfl_msgs_tools.analysis.identification.shapes import FloatArray
from rfl_plant_sim.plant.batch import FRICTION_SMOOTHING_DEG_S
from rfl_plant_sim.plant.model import PlantModel

__all__ = ["MAX_EVALUATIONS", "FrictionProfile", "effective_input", "friction_profile"]

#: Most friction values of one profile.
MAX_EVALUATIONS = 14
#: Identifications per friction value at most: the model, and again at the deadzone it wants.
_DEADZONE_STEPS = 2


def effective_input(v: FloatArray, rate: FloatArray, dz: float, fc: float) -> FloatArray:
    """The plant's ``u_eff = v - clip(v, ±dz) - Fc tanh(r / w_s)``, V (rate in deg/s)."""
    return v - np.clip(v, -dz, dz) - fc * np.tanh(rate / FRICTION_SMOOTHING_DEG_S)


@dataclass(frozen=True)
class FrictionProfile:
    """The profile of the Coulomb friction (module docstring).

    Attributes
    ----------
    friction_v, low_v, high_v
        F̂c and its interval at ``confidence``, V.
    deadzone_v
        The deadzone of the best fit at F̂c, V.
    confidence
        Of the interval.
    bounded
        Whether both ends of the interval were found within the search.
    kappa
        The residual's long-run variance factor at F̂c.
    model
        The model identified at F̂c.
    evaluations
        ``(Fc, statistic)`` of every value tried, by Fc.
    """

    friction_v: float
    low_v: float
    high_v: float
    deadzone_v: float
    confidence: float
    bounded: bool
    kappa: float
    model: PlantModel
    evaluations: tuple[tuple[float, float], ...]


def friction_profile(
    identify_at: Callable[[FloatArray], PlantModel],
    v: FloatArray,
    y: FloatArray,
    rate: FloatArray,
    dz: float,
    start: float,
    step: float,
    confidence: float = 0.95,
    max_evaluations: int = MAX_EVALUATIONS,
    deadzone_grid: FloatArray | None = None,
) -> FrictionProfile:
    """The profile of the Coulomb friction, the models identified at the deadzone ``dz`` first
    (module docstring).

    Parameters
    ----------
    identify_at
        Identifies the model of the selected order from an effective input (N,), V.
    v
        (N,) the voltage applied per sample, V.
    y
        (N, 2) measured theta and alpha, deg.
    rate
        (N,) the measured theta rate, deg/s.
    dz
        The deadzone of the effective input the models are identified on, V.
    start, step
        The first value tried and the first distance to its neighbours, V (step > 0).
    confidence
        In (0, 1).
    max_evaluations
        Most identifications (at least 3).
    deadzone_grid
        The deadzones the fits choose from, V; None: ``dz`` only.
    """
    if not step > 0:
        raise ValueError(f"step must be positive, got {step!r}")
    fits: dict[float, tuple[_Fit, PlantModel, float]] = {}
    weights: list[FloatArray] = []
    friction_input = np.tanh(rate / FRICTION_SMOOTHING_DEG_S)

    def evaluate(fc: float) -> None:
        at = dz
        for _ in range(_DEADZONE_STEPS):
            u_eff = effective_input(v, rate, at, fc)
            model = identify_at(u_eff)
            if deadzone_grid is None or not weights:  # the fit at ``at`` is needed
                X = ModelResponse(model).columns(u_eff)
                if not weights:  # one weighting for every value: their criteria compare
                    weights.append(_Fit.weighted(y, X).w)
                if deadzone_grid is None:
                    fits[fc] = (_Fit(y, X, weights[0]), model, at)
                    return
            best, fit = deadzone_fit_at(model, v, y, -fc * friction_input, deadzone_grid,
                                        weights[0])
            if fc not in fits or fit.criterion() < fits[fc][0].criterion():
                fits[fc] = (fit, model, best)
            if best == at:
                return
            at = best  # the model again, at the deadzone this friction wants

    limit = _chi2_limit(confidence)
    _search(fits, evaluate, start, step, limit, max_evaluations)
    points, stat, kappa = _statistic(fits)
    best = int(np.argmin(stat))
    low, low_found = _end(points, stat, best, -1, limit)
    high, high_found = _end(points, stat, best, 1, limit)
    fc_hat = float(points[best])
    _, model, dz_hat = fits[fc_hat]
    return FrictionProfile(fc_hat, low, high, float(dz_hat), float(confidence),
                           low_found and high_found, kappa, model,
                           tuple((float(p), float(s)) for p, s in zip(points, stat)))


def _search(fits: dict[float, Any], evaluate: Callable[[float], None], start: float,
            step: float, limit: float, max_evaluations: int) -> None:
    """The search of the module docstring: ``start`` and its neighbours, each side widened
    (its step doubled) until its statistic exceeds ``limit``, then the parabola's vertex.
    """
    for fc in (start, start - step, start + step):
        evaluate(float(fc))
    widen = {-1: 2.0 * step, 1: 2.0 * step}
    while len(fits) < max_evaluations:
        points, stat, _ = _statistic(fits)
        best = int(np.argmin(stat))
        if best == 0:  # the minimum at an end: go on past it
            side = -1
        elif best == len(points) - 1:
            side = 1
        elif stat[0] <= limit:
            side = -1
        elif stat[-1] <= limit:
            side = 1
        else:
            break
        end = points[0] if side < 0 else points[-1]
        evaluate(float(end + side * widen[side]))
        widen[side] *= 2.0
    points, stat, _ = _statistic(fits)
    best = int(np.argmin(stat))
    if 0 < best < len(points) - 1 and len(fits) < max_evaluations:
        vertex = _vertex(points[best - 1 : best + 2], stat[best - 1 : best + 2])
        if vertex is not None and vertex not in fits:
            evaluate(vertex)


def _statistic(
    fits: dict[float, tuple[_Fit, PlantModel, float]],
) -> tuple[FloatArray, FloatArray, float]:
    """The values tried (sorted), their statistic and κ at the lowest criterion."""
    points = np.array(sorted(fits))
    crit = np.array([fits[p][0].criterion() for p in points])
    best = int(np.argmin(crit))
    kappa = _kappa(fits[float(points[best])][0].r)
    return points, (crit - crit[best]) / kappa, kappa


def _vertex(x: FloatArray, s: FloatArray) -> float | None:
    """The minimum of the parabola through three points, if it has one between the outer two."""
    a, b, _ = np.polyfit(x, s, 2)
    if not a > 0:
        return None
    top = float(-b / (2.0 * a))
    return top if x[0] < top < x[-1] else None


def _end(points: FloatArray, stat: FloatArray, best: int, side: int,
         limit: float) -> tuple[float, bool]:
    """The interval's end on ``side`` (-1 low, 1 high) and whether it was found."""
    i = best
    while 0 <= i + side < len(points):
        j = i + side
        if stat[j] > limit:
            r0, r1 = np.sqrt(max(stat[i], 0.0)), np.sqrt(stat[j])
            share = (np.sqrt(limit) - r0) / (r1 - r0)
            return float(points[i] + share * (points[j] - points[i])), True
        i = j
    return float(points[i]), False
