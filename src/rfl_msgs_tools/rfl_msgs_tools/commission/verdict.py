"""The verdict of a commissioning: the controller against the paper's criteria and the goals.

On the identified plant (the profile's mean model): the acceptance criteria (15)-(17) on every
scenario, every plateau within :data:`ROBUST_GOAL`'s settling time and overshoot, and the
slowest plateau within ``LP_MARGIN`` of the LP bound (the slowest plateau any controller with
|u| <= 10 V and this preview can reach on that plant). Over the profile (the Monte-Carlo): the
criteria on every plant and the robust goal's plant fraction. The predicted distribution of the
slowest plateau is summarised by its 1, 50 and 99 % quantiles, the range a rig's measured
slowest plateau is to be found in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from rfl_reference.tracking.criteria import ACCEPTANCE, ROBUST_GOAL

__all__ = ["LP_MARGIN", "VERDICT_GOAL", "nominal_verdict", "predicted_slowest", "verdict"]

#: The slowest plateau may be this fraction slower than the LP bound.
LP_MARGIN = 0.10
#: What :func:`nominal_verdict` asks of each scenario, in the terms of
#: :func:`~rfl_reference.tracking.criteria.goal_check` (the training scores its rounds with it):
#: every plateau within the robust goal's settling time and overshoot, |e_ss| and |alpha|peak
#: within the criteria. No IAE: the shipped LQR's IAE is that of the paper's plant, not the rig's.
VERDICT_GOAL: dict[str, float] = {
    "settling_time_s": ROBUST_GOAL["settling_time_s"],
    "overshoot_pct": ROBUST_GOAL["overshoot_pct"],
    "ess_deg": ACCEPTANCE["ess_deg"],
    "alpha_peak_deg": ACCEPTANCE["alpha_peak_deg"],
}


def nominal_verdict(runs: Mapping[str, Mapping[str, Any]],
                    bounds: Mapping[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Criteria, plateaus and the LP comparison of the runs on the identified plant.

    ``runs``: per scenario :meth:`RunMetrics.to_dict`; ``bounds``: per bounded scenario
    :func:`~rfl_inverse_controller.training.settling_bound.plateau_bounds`. The LP comparison
    is over the bounded scenarios' plateaus (all three by default); with none,
    ``within_lp_margin`` is None (not compared) and the verdict is not met.
    """
    criteria = {s: bool(m["meets_criteria"]["all"]) for s, m in runs.items()}
    slowest = bounded = 0.0
    in_goal = True
    for name, m in runs.items():
        for step in m["steps"]:
            ts = step["settling_time_s"]
            slowest = max(slowest, math.inf if ts is None else ts)
            if name in bounds:
                bounded = max(bounded, math.inf if ts is None else ts)
            in_goal &= ts is not None and ts <= ROBUST_GOAL["settling_time_s"] and \
                step["overshoot_pct"] <= ROBUST_GOAL["overshoot_pct"]
    lp = max((math.inf if b["lower_bound_s"] is None else b["lower_bound_s"]
              for rows in bounds.values() for b in rows), default=math.nan)
    return {
        "criteria": criteria,
        "criteria_all": all(criteria.values()),
        "plateaus_in_goal": bool(in_goal),
        "slowest_plateau_s": None if math.isinf(slowest) else slowest,
        "lp_scenarios": list(bounds),
        "slowest_bounded_plateau_s": None if math.isinf(bounded) else bounded,
        "lp_bound_slowest_s": None if not math.isfinite(lp) else lp,
        "within_lp_margin": None if not bounds else bool(
            math.isfinite(bounded) and math.isfinite(lp) and bounded <= (1.0 + LP_MARGIN) * lp),
    }


def predicted_slowest(monte_carlo: Mapping[str, Any]) -> dict[str, Any]:
    """The 1, 50, 99 % quantiles (s) of the slowest plateau per plant over every scenario of
    one controller's Monte-Carlo summary (``inf`` where a plateau never settles).
    """
    per_scenario = [np.array([np.inf if t is None else float(t)
                              for t in s["per_plant"]["settling_time_s"]])
                    for s in monte_carlo["scenarios"].values()]
    worst = np.max(np.vstack(per_scenario), axis=0)
    finite = bool(np.all(np.isfinite(worst)))
    q = {f"p{p:g}": float(np.quantile(worst, p / 100.0)) if finite else None
         for p in (1, 50, 99)}
    return {**q, "plants": int(worst.size), "unsettled": int(np.sum(~np.isfinite(worst)))}


def verdict(nominal: Mapping[str, Any], monte_carlo: Mapping[str, Any],
            certificate: Mapping[str, Any]) -> dict[str, Any]:
    """The whole verdict: nominal, over the profile, the certificate, and ``met`` (all)."""
    goal = monte_carlo["robust_goal"]
    over = {
        "criteria_on_every_plant": bool(goal["criteria_on_every_plant"]),
        "worst_scenario_goal_fraction": float(goal["worst_scenario_fraction"]),
        "robust_goal_met": bool(goal["met"]),
        "pass_rate": {s: float(v["criteria_pass_rate"])
                      for s, v in monte_carlo["scenarios"].items()},
    }
    stable = bool(certificate.get("stable"))
    met = bool(nominal["criteria_all"] and nominal["plateaus_in_goal"]
               and nominal["within_lp_margin"] is True and over["robust_goal_met"] and stable)
    return {"identified_plant": dict(nominal), "profile": over,
            "predicted_slowest_plateau_s": predicted_slowest(monte_carlo),
            "certificate_stable": stable, "met": met}
