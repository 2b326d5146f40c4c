"""campaign.json's ``best_neural``: the nominal goal on every scenario first, from bag metrics."""

from __future__ import annotations

from typing import Any

from rfl_msgs_tools.campaign.ranking import best_neural, goal_checks


def _run(controller: str, kind: str, scenario: str, ts: float | None, iae: float,
         overshoot: float = 0.5) -> dict[str, Any]:
    return {"controller": controller, "kind": kind, "scenario": scenario, "metrics": {
        "settling_time_s": ts, "overshoot_pct": overshoot, "ess_deg": 0.01,
        "alpha_peak_deg": 1.0, "iae": iae, "meets_criteria": {"all": True}}}


SCENARIOS = ("step", "variable_periodic_step")


def _campaign(slow_ts: float | None) -> list[dict[str, Any]]:
    runs = [_run("lqr", "lqr", s, 2.1, 100.0) for s in SCENARIOS]
    # "fast" has the lower step IAE but misses the settling goal on one scenario
    runs += [_run("fast", "mlp_preview", "step", 1.4, 90.0),
             _run("fast", "mlp_preview", "variable_periodic_step", slow_ts, 95.0)]
    runs += [_run("good", "mlp_specialized", s, 1.9, 110.0) for s in SCENARIOS]
    return runs


def test_goal_is_checked_per_scenario_against_this_campaigns_lqr() -> None:
    goal = goal_checks(_campaign(2.05))
    assert goal["lqr_iae"]["step"] == 100.0
    assert goal["checks"]["fast"]["variable_periodic_step"]["settling"] is False
    assert goal["checks"]["good"]["step"]["iae"] is True  # 110 <= 1.3 x 100
    assert goal["met"] == ["good"]
    assert "lqr" not in goal["checks"]


def test_a_controller_meeting_the_goal_wins_over_a_lower_step_iae() -> None:
    runs = _campaign(2.05)
    best, rule = best_neural(runs, goal_checks(runs))
    assert best == "good" and "nominal goal" in rule


def test_when_none_meets_the_goal_the_step_rule_decides() -> None:
    runs = _campaign(None)
    runs = [r for r in runs if r["controller"] != "good"]
    best, rule = best_neural(runs, goal_checks(runs))
    assert best == "fast" and rule.startswith("no neural controller meets")
