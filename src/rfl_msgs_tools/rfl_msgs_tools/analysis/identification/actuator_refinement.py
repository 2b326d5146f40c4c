"""The deadzone and the Coulomb friction refined together, off the deadzone's grid.

The passes of :mod:`.effects` end with the deadzone on its grid (:func:`.actuator.deadzone_grid`,
steps of 5 mV) and the friction at its profile's minimum for that grid point. On an input whose
sign the rate follows, ``dz sign(v)`` and ``Fc sign(r)`` are nearly one regressor, and the two
trade along a valley that is narrow across and long along: on a rig with a 0.13 V deadzone and
0.07 V of friction the friction's best value at the grid point 0.135 V is 0.057 V, and its
interval there, read at that deadzone, is as narrow as the valley is across (±2 mV) rather than
as long as it is. The truth lies off the grid, in the valley, outside that interval.

Here the criterion of the restart search, ``crit(dz, Fc) = N Σ_outputs log SSE`` of the outputs
fitted on the response of the model identified again on the effective input of ``(dz, Fc)``
(free gain and initial state, one output weighting for every point), is modelled as a quadratic
over a stencil around the current point: 3 points per identifiable effect (3 × 3 for both),
steps ``h`` per effect. A Newton step (at most :data:`MAX_MOVE` steps long) moves the stencil to
the quadratic's minimum, and the steps become the quadratic's standard deviations (within
:data:`MIN_STEP_V` - :data:`MAX_STEP_V`), until the move is below :data:`TOLERANCE` of those
standard deviations, for at most :data:`MAX_ROUNDS` stencils. At the end the covariance of
``(dz, Fc)`` is ``2 κ H⁻¹``, H the criterion's Hessian and κ the residual's long-run variance
factor at the best point: each interval ``± z σ`` is then the χ²(1) profile interval of the
quadratic criterion, the model and the other effect free.

The refinement gives up (and the passes' result stands) when the quadratic has no minimum, when
the deadzone's stencil would reach below 0 (a deadzone whose interval holds 0 stays on its grid,
where 0 is a point), when the rounds end before the move settles, or when the point it ends at
fits worse than where it started.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rfl_msgs_tools.analysis.identification.actuator import _Fit, _kappa
from rfl_msgs_tools.analysis.identification.friction_profile import effective_input
from rfl_msgs_tools.analysis.identification.response import ModelResponse
from rfl_msgs_tools.analysis.identification.shapes import FloatArray
from rfl_plant_sim.plant.model import PlantModel

__all__ = ["MAX_ROUNDS", "ActuatorRefinement", "fit_at", "refine_actuator"]

#: Most stencils.
MAX_ROUNDS = 6
#: The move after which the refinement has settled, in the quadratic's standard deviations.
TOLERANCE = 0.1
#: The longest move of one round, in the stencil's steps (a trust region).
MAX_MOVE = 4.0
#: The stencil's steps, V: at least (below, the criterion's roughness, each point's model its
#: own optimum, is not small beside the quadratic) ...
MIN_STEP_V = 0.001
#: ... and at most.
MAX_STEP_V = 0.02


@dataclass(frozen=True)
class ActuatorRefinement:
    """Where the refinement of the module docstring ended, or why it gave up.

    Attributes
    ----------
    point
        ``(dz, Fc)`` at its end, V (the start where it gave up).
    covariance
        (2, 2) of ``(dz, Fc)``, V² (zeros for an effect held fixed); None where it gave up.
    model
        The model identified at ``point``; None where it gave up.
    kappa
        The residual's long-run variance factor at the best point of the last stencil.
    rounds, evaluations
        Stencils used and identifications made.
    reason
        Empty when it settled, else why it gave up.
    """

    point: tuple[float, float]
    covariance: FloatArray | None
    model: PlantModel | None
    kappa: float
    rounds: int
    evaluations: int
    reason: str

    @property
    def settled(self) -> bool:
        """Whether the refinement settled (its point and covariance stand)."""
        return not self.reason

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {"settled": self.settled, "deadzone_friction_v": list(self.point),
                "covariance_v2": (None if self.covariance is None
                                  else self.covariance.tolist()),
                "kappa": self.kappa, "rounds": self.rounds,
                "evaluations": self.evaluations, "reason": self.reason}


def fit_at(identify_at: Callable[[FloatArray], PlantModel], v: FloatArray, y: FloatArray,
           rate: FloatArray, point: tuple[float, float], w: FloatArray) -> tuple[_Fit, PlantModel]:
    """The fit of ``y`` on the response of the model identified again on the effective input
    of ``point = (dz, Fc)`` (V), weighted by ``w``, and that model: one point of the criterion.
    """
    u_eff = effective_input(v, rate, *point)
    model = identify_at(u_eff)
    return _Fit(y, ModelResponse(model).columns(u_eff), w), model


def _features(x: FloatArray) -> FloatArray:
    """Columns of a quadratic in the rows of ``x`` (n, d): 1, x_i, x_i x_j (i <= j)."""
    n, d = x.shape
    cols = [np.ones(n), *x.T]
    cols += [x[:, i] * x[:, j] for i in range(d) for j in range(i, d)]
    return np.column_stack(cols)


def _gradient_hessian(x: FloatArray, s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Gradient and Hessian at 0 of the least-squares quadratic through ``(x, s)``."""
    d = x.shape[1]
    c, *_ = np.linalg.lstsq(_features(x), s, rcond=None)
    g = c[1:1 + d]
    H = np.zeros((d, d))
    k = 1 + d
    for i in range(d):
        for j in range(i, d):
            H[i, j] = H[j, i] = c[k] * (2.0 if i == j else 1.0)
            k += 1
    return g, H


def refine_actuator(
    identify_at: Callable[[FloatArray], PlantModel],
    v: FloatArray,
    y: FloatArray,
    rate: FloatArray,
    start: tuple[float, float],
    steps: tuple[float, float],
    free: tuple[bool, bool],
    w: FloatArray,
) -> ActuatorRefinement:
    """The deadzone and the friction refined together (module docstring).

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
    start
        ``(dz, Fc)`` to start from, V.
    steps
        The first stencil's steps ``(h_dz, h_Fc)``, V (clipped to the steps' range).
    free
        Which of ``(dz, Fc)`` are refined (at least one); the others stay at ``start``.
    w
        The output weighting of every fit (2,).
    """
    axes = [i for i in range(2) if free[i]]
    if not axes:
        raise ValueError("refine_actuator needs at least one free effect")
    fits: dict[tuple[float, float], tuple[_Fit, PlantModel]] = {}

    def at(point: tuple[float, float]) -> tuple[_Fit, PlantModel]:
        key = (round(point[0], 7), round(point[1], 7))
        if key not in fits:
            fits[key] = fit_at(identify_at, v, y, rate, key, w)
        return fits[key]

    center = np.array(start, dtype=np.float64)
    h = np.clip(np.asarray(steps, dtype=np.float64), MIN_STEP_V, MAX_STEP_V)
    start_crit = at(start)[0].criterion()
    offsets = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=len(axes))))
    kappa, cov = 1.0, np.zeros((2, 2))

    def gave_up(reason: str, rounds: int) -> ActuatorRefinement:
        return ActuatorRefinement((float(start[0]), float(start[1])), None, None, kappa,
                                  rounds, len(fits), reason)

    for rounds in range(1, MAX_ROUNDS + 1):
        if free[0] and center[0] - h[0] < 0.0:
            return gave_up("the deadzone's stencil reaches below 0 V", rounds)
        points = []
        for off in offsets:
            p = center.copy()
            p[axes] += off * h[axes]
            points.append((float(p[0]), float(p[1])))
        crit = np.array([at(p)[0].criterion() for p in points])
        kappa = _kappa(at(points[int(np.argmin(crit))])[0].r)
        g, H = _gradient_hessian(offsets, (crit - crit.min()) / kappa)
        if not np.all(np.linalg.eigvalsh(H) > 0):
            return gave_up("the criterion has no minimum near the passes' end", rounds)
        move = -np.linalg.solve(H, g)  # in steps
        sigma_steps = np.sqrt(np.diag(2.0 * np.linalg.inv(H)))
        cov = np.zeros((2, 2))
        hs = h[axes]
        cov[np.ix_(axes, axes)] = 2.0 * np.linalg.inv(H) * np.outer(hs, hs)
        settled = bool(np.all(np.abs(move) <= TOLERANCE * sigma_steps))
        longest = float(np.max(np.abs(move)))
        if longest > MAX_MOVE:
            move *= MAX_MOVE / longest
        center[axes] += move * hs
        if settled:
            break
        h[axes] = np.clip(sigma_steps * hs, MIN_STEP_V, MAX_STEP_V)
    else:
        return gave_up(f"the move had not settled after {MAX_ROUNDS} stencils", MAX_ROUNDS)
    if free[0] and center[0] < 0.0:
        return gave_up("the deadzone's minimum lies below 0 V", rounds)
    point = (float(center[0]), float(center[1]))
    fit, model = at(point)
    if fit.criterion() > start_crit:
        return gave_up("its end fits worse than the passes' end", rounds)
    return ActuatorRefinement(point, cov, model, float(kappa), rounds, len(fits), "")
