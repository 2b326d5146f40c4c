"""Offline closed-loop metrics of an exported controller, as its sidecar records them.

:func:`closed_loop_metrics` runs a controller offline on the paper's scenarios with
:func:`~rfl_inverse_controller.loop.simulate.simulate_closed_loop` (the same trajectories as the
lock-step graph) and reports the tracking metrics of docs/metrics.md;
:func:`goal_metrics_record` is the form a controller's sidecar stores as ``metrics``, with the
check against the nominal goal (:func:`rfl_reference.tracking.criteria.goal_check`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import PAPER_SCENARIOS, load_scenario
from rfl_reference.tracking.criteria import GOAL, LQR_IAE_REFERENCE, goal_check
from rfl_reference.tracking.metrics import RunMetrics, compute_metrics

__all__ = [
    "OFFLINE_SOURCE",
    "closed_loop_metrics",
    "closed_loop_runs",
    "goal_metrics_record",
]

FloatArray = NDArray[np.float64]

#: Where the metrics of :func:`closed_loop_metrics` come from (recorded in sidecars).
OFFLINE_SOURCE = (
    f"offline closed loop (simulate_closed_loop == lock-step graph), Euler, {SATURATION_V:g} V"
)


def closed_loop_runs(
    policy: Callable[[FloatArray], float],
    spec: RegressorSpec,
    model: PlantModel,
    scenarios: Sequence[str] = PAPER_SCENARIOS,
    saturation_v: float = SATURATION_V,
) -> dict[str, tuple[Any, RunMetrics]]:
    """Offline closed-loop runs of ``policy`` on ``model``, per scenario: the run's record
    (:func:`simulate_closed_loop`) and its tracking metrics (docs/metrics.md).
    """
    out: dict[str, tuple[Any, RunMetrics]] = {}
    for name in scenarios:
        rec = simulate_closed_loop(
            PlantSimulator(model, saturation_v=saturation_v), policy, spec, load_scenario(name)
        )
        out[name] = (rec, compute_metrics(rec.t_s, rec.theta_deg, rec.alpha_deg, rec.ref_deg,
                                          model.dt))
    return out


def closed_loop_metrics(
    policy: Callable[[FloatArray], float],
    spec: RegressorSpec,
    model: PlantModel,
    scenarios: Sequence[str] = PAPER_SCENARIOS,
    saturation_v: float = SATURATION_V,
) -> dict[str, dict[str, Any]]:
    """Tracking metrics (docs/metrics.md) of offline closed-loop runs, per scenario.

    Parameters
    ----------
    policy
        Maps one regressor vector to a voltage, V.
    spec
        The policy's regressor.
    model
        The plant.
    scenarios
        Names of the shipped scenarios to run.
    saturation_v
        Amplifier limit, V.

    Returns
    -------
    dict
        Per scenario: ``settling_time_s`` (s, worst plateau, None if one never settles),
        ``overshoot_pct`` (%), ``ess_deg``, ``alpha_peak_deg``, ``alpha_range_deg`` (deg),
        ``iae`` (deg s), ``rmse_deg`` (deg), ``itae`` (deg s^2), ``u_max_v`` (largest |command|,
        V) and ``step_settling_s`` (the per-step settling times, s).
    """
    out: dict[str, dict[str, Any]] = {}
    for name, (rec, m) in closed_loop_runs(policy, spec, model, scenarios,
                                           saturation_v).items():
        d = m.to_dict()
        out[name] = {
            "settling_time_s": d["settling_time_s"],
            "overshoot_pct": d["overshoot_pct"],
            "ess_deg": d["ess_deg"],
            "alpha_peak_deg": d["alpha_peak_deg"],
            "alpha_range_deg": [d["alpha_min_deg"], d["alpha_max_deg"]],
            "iae": d["iae"],
            "rmse_deg": d["rmse_deg"],
            "itae": d["itae"],
            "u_max_v": float(np.max(np.abs(rec.command_v))),
            "step_settling_s": [s["settling_time_s"] for s in d["steps"]],
        }
    return out


def goal_metrics_record(
    runs: Mapping[str, Mapping[str, Any]],
    goal: Mapping[str, float] = GOAL,
    lqr_iae: Mapping[str, float] = LQR_IAE_REFERENCE,
) -> dict[str, Any]:
    """The sidecar's ``metrics``: the offline runs of :func:`closed_loop_metrics` and their check
    against ``goal`` (IAE points against ``lqr_iae``, deg s, for the scenarios it names).
    """
    return {
        "source": OFFLINE_SOURCE,
        "scenarios": dict(runs),
        "lqr_iae": dict(lqr_iae),
        "goal": dict(goal),
        "goal_check": goal_check(runs, lqr_iae, goal),
    }
