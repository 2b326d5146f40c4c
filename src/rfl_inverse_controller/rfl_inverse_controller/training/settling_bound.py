"""The lowest settling time any voltage-limited controller can reach on a step (an LP bound).

:func:`minimum_settling_time` answers, for the plant model and a step ``r_from -> r_to``: how
soon can theta enter the ±2 % band and stay there, whatever the controller, when the voltage is
limited to ``±saturation_v`` and may leave its holding value only ``preview_samples`` samples
before the step? Each candidate time is a linear-programming feasibility problem over the
voltage sequence (scipy HiGHS); bisection finds the smallest. :func:`settling_bounds` applies it
to the slowest step of every scenario a trained controller misses the settling goal on.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel
from rfl_reference.scenarios import load_scenario
from rfl_reference.tracking.criteria import GOAL
from rfl_reference.tracking.metrics import SETTLING_BAND

__all__ = ["T_MAX_S", "TAIL_S", "minimum_settling_time", "plateau_bounds", "settling_bounds",
           "step_bound"]

#: How long theta must stay in the band after settling, s.
TAIL_S = 1.5
#: Longest settling time searched, s (beyond it the bound is infinite).
T_MAX_S = 4.0
#: The band before the first step of a scenario: none (the samples before it are no plateau).
UNBOUNDED_BAND_DEG = 1e3


def minimum_settling_time(
    model: PlantModel,
    r_from_deg: float,
    r_to_deg: float,
    band_before_deg: float,
    preview_samples: int = 0,
    saturation_v: float = SATURATION_V,
    tail_s: float = TAIL_S,
    t_max_s: float = T_MAX_S,
) -> float:
    """Lower bound on the ±2 % settling time of a step for *any* controller with |u| <= limit.

    Kept as one function: most of its length is the statement of the bound and of its parameters;
    the code is one bisection over the settling time, each step one LP feasibility problem.

    The plant starts at rest at ``r_from_deg``; the voltage may leave its holding value
    ``preview_samples`` samples before the step (what a controller with that much preview can
    do) as long as theta stays within ``band_before_deg`` of ``r_from_deg`` until the step (the
    previous plateau's band, else that plateau would not settle). The smallest whole number of
    samples T after which theta can stay within ±2 % of ``r_to_deg`` for ``tail_s`` is found by
    bisection over linear-programming feasibility problems (scipy HiGHS).

    Parameters
    ----------
    model
        The plant (its own integrator and sample period).
    r_from_deg, r_to_deg
        The levels before and after the step, deg.
    band_before_deg
        How far theta may leave ``r_from_deg`` before the step, deg.
    preview_samples
        Samples before the step at which the voltage may start to move.
    saturation_v
        Voltage limit, V.
    tail_s
        How long theta must stay in the band, s.
    t_max_s
        Longest settling time searched, s.

    Returns
    -------
    float
        T in s (``inf`` if even ``t_max_s`` is not feasible).
    """
    from scipy.optimize import linprog

    Ad, Bd = model.discrete()
    c0 = model.C[0]
    dc = float(model.dc_gain()[0])
    u_eq = r_from_deg / dc
    x0 = -np.linalg.solve(model.A, model.B[:, 0] * u_eq)
    band = SETTLING_BAND * abs(r_to_deg - r_from_deg)
    pre = int(preview_samples)
    n_tail = int(round(tail_s / model.dt))

    def feasible(n_settle: int) -> bool:
        n_u = pre + n_settle + n_tail
        free = np.empty(n_u + 1)
        impulse = np.zeros(n_u + 1)
        xf = x0.copy()
        xi = Bd[:, 0].copy()
        for k in range(n_u + 1):
            free[k] = c0 @ xf
            xf = Ad @ xf
            if k < n_u:
                impulse[k + 1] = c0 @ xi
                xi = Ad @ xi
        rows, lo, hi = [], [], []
        for k in list(range(1, pre)) + list(range(pre + n_settle, n_u + 1)):
            row = np.zeros(n_u)
            row[:k] = impulse[k:0:-1]
            centre, width = (r_from_deg, band_before_deg) if k < pre else (r_to_deg, band)
            rows.append(row)
            lo.append(centre - width - free[k])
            hi.append(centre + width - free[k])
        G = np.array(rows)
        res = linprog(
            np.zeros(n_u), A_ub=np.vstack([G, -G]), b_ub=np.concatenate([hi, -np.array(lo)]),
            bounds=[(-saturation_v, saturation_v)] * n_u, method="highs",
        )
        return bool(res.status == 0)

    lo_n, hi_n = 0, int(round(t_max_s / model.dt))
    if not feasible(hi_n):
        return math.inf
    while hi_n - lo_n > 1:
        mid = (lo_n + hi_n) // 2
        if feasible(mid):
            hi_n = mid
        else:
            lo_n = mid
    return hi_n * model.dt


def settling_bounds(
    model: PlantModel, runs: Mapping[str, Mapping[str, Any]], preview: int
) -> dict[str, Any]:
    """:func:`minimum_settling_time` of the slowest step of each scenario missing the goal.

    Parameters
    ----------
    model
        The plant.
    runs
        :func:`~rfl_inverse_controller.loop.offline_metrics.closed_loop_metrics` of a controller.
    preview
        Samples of reference preview the controller has.

    Returns
    -------
    dict
        Per scenario that misses the settling goal: the step (deg), the achieved and the
        lowest possible settling time (s).
    """
    out: dict[str, Any] = {}
    for name, m in runs.items():
        ts = m["settling_time_s"]
        if ts is not None and ts <= GOAL["settling_time_s"]:
            continue
        levels = _step_levels(name, model.dt)
        times = [math.inf if t is None else t for t in m["step_settling_s"]]
        i = int(np.argmax(times))
        r_from, r_to = levels[i], levels[i + 1]
        bound = step_bound(model, levels, i, preview)
        out[name] = {
            "step": [r_from, r_to],
            "achieved_s": times[i],
            "lower_bound_s": bound,
            "note": f"no controller with |u| <= {SATURATION_V:g} V and this preview settles "
                    "this step faster",
        }
    return out


def step_bound(model: PlantModel, levels: list[float], i: int, preview: int) -> float:
    """:func:`minimum_settling_time` of step ``i`` of a scenario's ``levels``
    (``levels[i] -> levels[i + 1]``), s, with the previous plateau's band before it.

    The samples before the first step are no plateau (docs/metrics.md): no band there.
    """
    band_before = (SETTLING_BAND * abs(levels[i] - levels[i - 1]) if i >= 1
                   else UNBOUNDED_BAND_DEG)
    return minimum_settling_time(model, levels[i], levels[i + 1], band_before, preview)


def plateau_bounds(model: PlantModel, scenario: str, preview: int,
                   min_step_deg: float = 0.0) -> list[dict[str, Any]]:
    """The LP bound (:func:`step_bound`) of every plateau of ``scenario`` whose step is at
    least ``min_step_deg``, in order.

    Each entry: ``index`` (the plateau's, from 0), ``step`` ([from, to], deg) and
    ``lower_bound_s`` (s, ``inf`` beyond :data:`T_MAX_S`). Plateaus with the same step and the
    same band before it are solved once.
    """
    levels = _step_levels(scenario, model.dt)
    solved: dict[tuple[float, float, float], float] = {}
    out = []
    for i in range(len(levels) - 1):
        if abs(levels[i + 1] - levels[i]) < min_step_deg:
            continue
        key = (levels[i], levels[i + 1], levels[i - 1] if i >= 1 else math.nan)
        found = next((v for k, v in solved.items() if k[:2] == key[:2] and (
            k[2] == key[2] or (math.isnan(k[2]) and math.isnan(key[2])))), None)
        if found is None:
            found = solved[key] = step_bound(model, levels, i, preview)
        out.append({"index": i, "step": [levels[i], levels[i + 1]], "lower_bound_s": found})
    return out


def _step_levels(scenario: str, dt_s: float) -> list[float]:
    """The reference levels of a scenario in order (the level before each step, then after),
    sampled every ``dt_s`` s.
    """
    sc = load_scenario(scenario)
    r = sc.sample(int(round(sc.duration_s / dt_s)), dt_s)
    idx = np.flatnonzero(np.diff(r) != 0) + 1
    return [float(r[0])] + [float(r[i]) for i in idx]
