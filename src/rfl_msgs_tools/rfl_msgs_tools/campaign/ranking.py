"""Which controller a campaign names best: the nominal goal from the bags, ``best_neural``
and, over a plant profile, ``robust_best_neural``. Pure functions of the campaign's records
(no ROS, no files).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from rfl_reference.scenarios import PAPER_SCENARIOS
from rfl_reference.tracking.criteria import GOAL, LQR_IAE_REFERENCE, goal_check

__all__ = [
    "BASELINE_CONTROLLER",
    "NEURAL_KINDS",
    "STEP_SCENARIO",
    "best_neural",
    "goal_checks",
    "is_neural",
    "robust_best_neural",
    "step_rank",
]

#: Sidecar kinds that count as neural controllers when choosing ``best_neural``.
NEURAL_KINDS = ("mlp_inverse", "mlp_preview", "mlp_specialized")
#: The single step: its runs get the BIBO fit and the certificate, and rank neural controllers
#: when none meets the goal.
STEP_SCENARIO = PAPER_SCENARIOS[0]
#: The baseline whose IAE the goal compares with.
BASELINE_CONTROLLER = "lqr"


def is_neural(kind: str) -> bool:
    """Whether a sidecar ``kind`` is one of :data:`NEURAL_KINDS`."""
    return kind in NEURAL_KINDS


def step_rank(metrics: dict[str, Any]) -> tuple[int, float]:
    """Sort key of a step run: meeting all criteria first, then the lower IAE."""
    return (0 if metrics["meets_criteria"]["all"] else 1, float(metrics["iae"]))


def goal_checks(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The nominal goal (rfl_reference.tracking.criteria.GOAL) for every neural controller,
    from its runs' bag metrics.

    The IAE limit is 1.3x the IAE of this campaign's ``lqr`` run on the same scenario when
    there is one, else the shipped LQR's offline IAE.
    """
    lqr_iae = dict(LQR_IAE_REFERENCE)
    lqr_iae.update({r["scenario"]: float(r["metrics"]["iae"]) for r in runs
                    if r["controller"] == BASELINE_CONTROLLER})
    by_controller: dict[str, dict[str, Any]] = {}
    for r in runs:
        if is_neural(r["kind"]):
            by_controller.setdefault(r["controller"], {})[r["scenario"]] = r["metrics"]
    checks = {c: goal_check(m, lqr_iae) for c, m in by_controller.items()}
    return {"goal": dict(GOAL), "lqr_iae": lqr_iae, "checks": checks,
            "met": sorted(c for c, v in checks.items() if all(x["all"] for x in v.values()))}


def best_neural(runs: Sequence[dict[str, Any]], goal: dict[str, Any]) -> tuple[str | None, str]:
    """``best_neural`` and the rule that chose it, from a campaign's ``runs`` and their
    :func:`goal_checks`: among the neural controllers meeting the goal on every scenario, the
    lowest mean IAE relative to the LQR; when none does, the step run that meets criteria
    (15)-(17) with the lowest IAE.
    """
    if goal["met"]:
        ratio = {c: np.mean([r["metrics"]["iae"] / goal["lqr_iae"][r["scenario"]]
                             for r in runs if r["controller"] == c]) for c in goal["met"]}
        return min(goal["met"], key=lambda c: ratio[c]), (
            "among neural controllers meeting the nominal goal on every scenario (from their "
            "bags), the lowest mean IAE relative to the LQR")
    neural_steps = [r for r in runs if r["scenario"] == STEP_SCENARIO and is_neural(r["kind"])]
    best = min(neural_steps, key=lambda r: step_rank(r["metrics"]))["controller"] \
        if neural_steps else None
    return best, ("no neural controller meets the nominal goal on every scenario: among neural "
                  "controllers, the step run meeting criteria (15)-(17) with the lowest IAE")


def robust_best_neural(record: Mapping[str, Any],
                        kinds: Mapping[str, str]) -> tuple[str | None, str]:
    """``robust_best_neural`` and the rule that chose it, from a robust evaluation."""
    neural = {c: s for c, s in record["controllers"].items() if is_neural(kinds.get(c, ""))}
    if not neural:
        return None, "no neural controller was evaluated over the profile"
    met = [c for c, s in neural.items() if s["robust_goal"]["met"]]
    if met:
        best = min(met, key=lambda c: np.mean([d["iae"]["median"] for d in
                                               neural[c]["scenarios"].values()]))
        return best, ("among neural controllers meeting the robust goal over the profile, the "
                      "lowest median IAE")

    def rank(c: str) -> tuple[float, float, float]:
        scen = neural[c]["scenarios"].values()
        worst = (neural[c].get("worst_plant") or {}).get("slowest_plateau_s")
        return (min(d["criteria_pass_rate"] for d in scen),
                neural[c]["robust_goal"]["worst_scenario_fraction"],
                -math.inf if worst is None else -float(worst))  # None: a plateau never settles

    best = max(neural, key=rank)
    return best, ("no neural controller meets the robust goal over the profile: the highest "
                  "worst-scenario criteria pass rate, then the most plants within the robust "
                  "goal, then the fastest worst plant")
