"""What a run must reach: the paper's acceptance criteria and the bench's nominal goal.

Both are defined once here, with :func:`goal_check`, the one check of a run's metrics against
the goal, and read by the metrics, training, the designs, the campaign, robustness and the
reports. docs/metrics.md defines every quantity.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["ACCEPTANCE", "GOAL", "LQR_IAE_REFERENCE", "MARGIN_GOAL", "ROBUST_GOAL",
           "goal_check"]

#: Acceptance thresholds of the paper, eq. (15)-(17), all strict: ``|e_ss| < 2 deg``,
#: ``t_s(+-2 %) < 6 s``, ``|alpha|peak < 0.15 rad ~ 8.6 deg``.
ACCEPTANCE: dict[str, float] = {"ess_deg": 2.0, "settling_time_s": 6.0, "alpha_peak_deg": 8.6}

#: The goal of the best neural controller on every plateau of every scenario: settling (+-2 %)
#: within ``settling_time_s``, overshoot at most ``overshoot_pct``, ``|e_ss|`` at most
#: ``ess_deg``, ``|alpha|peak`` below ``alpha_peak_deg``, and IAE at most ``iae_ratio_to_lqr``
#: times the shipped LQR's on the same scenario.
GOAL: dict[str, float] = {
    "settling_time_s": 2.0,
    "overshoot_pct": 2.0,
    "ess_deg": 0.2,
    "alpha_peak_deg": 8.6,
    "iae_ratio_to_lqr": 1.3,
}

#: The goal over the uncertainty set of the robust controller: every plateau settles (+-2 %)
#: within ``settling_time_s`` with overshoot at most ``overshoot_pct`` on at least
#: ``plant_fraction`` of the sampled plants, and the acceptance criteria hold on every plant.
ROBUST_GOAL: dict[str, float] = {
    "settling_time_s": 2.5,
    "overshoot_pct": 5.0,
    "plant_fraction": 0.99,
}

#: Nominal stability margins of the loop broken at the plant input: at least these.
MARGIN_GOAL: dict[str, float] = {"gain_margin_db": 6.0, "phase_margin_deg": 45.0}

#: IAE of the shipped LQR (load_policy('lqr')) on the default scenarios, deg*s (measured).
LQR_IAE_REFERENCE: dict[str, float] = {
    "step": 15.04,
    "variable_periodic_step": 117.28,
    "constant_periodic_step": 172.94,
}


def goal_check(
    metrics: Mapping[str, Mapping[str, Any]],
    lqr_iae: Mapping[str, float] | None = None,
    goal: Mapping[str, float] = GOAL,
) -> dict[str, dict[str, bool]]:
    """Per scenario, which points of the goal hold (``all`` = every one).

    Parameters
    ----------
    metrics
        Per scenario, a run's ``settling_time_s`` (s, None if a plateau never settles),
        ``overshoot_pct``, ``ess_deg``, ``alpha_peak_deg`` and ``iae`` (docs/metrics.md):
        an offline run's (``rfl_inverse_controller.loop.offline_metrics``) or a bag's.
    lqr_iae
        The LQR's IAE per scenario, deg s (default :data:`LQR_IAE_REFERENCE`); a scenario
        without one gets no ``iae`` point.
    goal
        The thresholds (:data:`GOAL`).
    """
    lqr_iae = LQR_IAE_REFERENCE if lqr_iae is None else lqr_iae
    out: dict[str, dict[str, bool]] = {}
    for name, m in metrics.items():
        ts = m["settling_time_s"]
        checks = {
            "settling": ts is not None and ts <= goal["settling_time_s"],
            "overshoot": m["overshoot_pct"] <= goal["overshoot_pct"],
            "ess": abs(m["ess_deg"]) <= goal["ess_deg"],
            "alpha": m["alpha_peak_deg"] < goal["alpha_peak_deg"],
        }
        if name in lqr_iae:
            checks["iae"] = m["iae"] <= goal["iae_ratio_to_lqr"] * lqr_iae[name]
        checks["all"] = all(checks.values())
        out[name] = checks
    return out
