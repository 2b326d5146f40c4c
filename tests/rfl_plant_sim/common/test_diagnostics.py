"""The diagnostics' values, thresholds and levels (rfl_plant_sim.common.diagnostics), no ROS
except the message conversion; and the documented table equals the code's.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rfl_plant_sim.common.diagnostics import (
    CONTROLLER_CHECKS,
    ERROR,
    OK,
    PLANT_CHECKS,
    WARN,
    Check,
    DiagnosticsSchedule,
    SaturationWindow,
    controller_values,
    evaluate,
    level_of,
    plant_values,
    render_table,
    to_message,
)
from rfl_plant_sim.common.loop_stats import LoopStats

DOCS = Path(__file__).resolve().parents[3] / "docs" / "diagnostics.md"
CHECK = Check("loop", "x_ms", "x", warn_above=0.5, error_above=2.0, realtime_only=True)
FAULTS = {"fault": None, "non_finite_commands": 0, "watchdog_trips": 0}


def test_level_of_follows_the_thresholds() -> None:
    assert [level_of(CHECK, v) for v in (0.5, 0.51, 2.0, 2.01)] == [OK, WARN, WARN, ERROR]
    assert level_of(CHECK, None) == OK and level_of(CHECK, float("nan")) == OK
    assert level_of(CHECK, 5.0, realtime=False) == OK  # real-time only: no level in lock-step
    held = Check("faults", "held", "1 while held", error_above=0.0)
    assert (level_of(held, 0.0), level_of(held, 1.0, realtime=False)) == (OK, ERROR)


def test_a_status_takes_its_worst_check_and_names_it() -> None:
    checks = (CHECK, Check("loop", "y_pct", "y", warn_above=1.0),
              Check("faults", "n", "count", warn_above=0.0))
    loop, faults = evaluate("rfl_plant", checks, {"x_ms": 3.0, "y_pct": 2.0, "n": 0}, True,
                            {"mode": "realtime"}, "running")
    assert (loop.name, loop.level) == ("rfl_plant: loop", ERROR)
    assert loop.message == "running; ERROR: x_ms 3 > 2"
    assert loop.values == (("x_ms", "3"), ("y_pct", "2"), ("mode", "realtime"))
    assert (faults.name, faults.level, faults.message) == ("rfl_plant: faults", OK, "running; OK")
    assert faults.values == (("n", "0"),)  # the context goes with the loop status only


def _stats(late_every: int = 0) -> dict:
    """500 samples answered after 0.3 ms; every ``late_every``-th one after its tick instead."""
    stats = LoopStats(0.002)
    for k in range(500):
        t = k * 0.002
        stats.published(k, t)
        late = bool(late_every) and k % late_every == 0
        if not late:
            stats.command(t + 0.0003)
        stats.tick(k)
        if late:
            stats.command(t + 0.0015)
    return stats.snapshot()


def test_plant_values_of_a_healthy_and_of_a_late_loop() -> None:
    saturation = SaturationWindow().update(0, 500)
    values = plant_values(_stats(), FAULTS, saturation, 0, False)
    assert values["rate_hz"] == pytest.approx(500.0) and values["rate_error_pct"] < 1e-6
    assert values["round_trip_p99_ms"] == pytest.approx(0.3, abs=0.002)
    assert values["late_commands_pct"] == 0.0 and values["saturated_pct"] == 0.0
    statuses = evaluate("rfl_plant", PLANT_CHECKS, values, True, {}, "running")
    assert [s.level for s in statuses] == [OK, OK]
    late = plant_values(_stats(late_every=10), {**FAULTS, "watchdog_trips": 2}, saturation, 3,
                        True)
    assert late["late_commands_pct"] == pytest.approx(10.0, abs=0.3)  # 50 of 500 ticks
    assert late["bad_messages"] == 3 and late["safe_voltage_held"] == 1.0
    loop, faults = evaluate("rfl_plant", PLANT_CHECKS, late, True, {}, "running")
    assert loop.level == ERROR and "late_commands_pct" in loop.message
    assert faults.level == ERROR and "safe_voltage_held" in faults.message
    assert [s.level for s in evaluate("rfl_plant", PLANT_CHECKS, late, False, {}, "x")] == [
        OK, ERROR]  # lock-step: the timing sets no level, the faults do


def test_saturation_is_counted_per_window() -> None:
    window = SaturationWindow()
    assert window.update(0, 0).window_pct is None
    assert window.update(400, 500).window_pct == 80.0  # a large step: at the limit
    assert window.update(410, 1000).window_pct == 2.0
    assert window.total == 410


def test_controller_values() -> None:
    stats = {"commands_sent": 7, "compute_us": {"p99": 1200.0},
             "bad_messages": {"/rfl/reference": 2, "/rfl/joint_states": 1},
             "publishers": {"/rfl/reference": {"foreign_messages": 4},
                            "/rfl/joint_states": {"foreign_messages": 0}}}
    values = controller_values(stats, non_finite_inputs=0)
    assert values == {"commands_sent": 7, "compute_p99_us": 1200.0, "non_finite_inputs": 0,
                      "bad_messages": 3, "foreign_messages": 4}
    loop, faults = evaluate("rfl_controller", CONTROLLER_CHECKS, values, True, {}, "commanding")
    assert (loop.level, faults.level) == (ERROR, WARN)


def test_the_timer_publishes_only_when_the_statistics_did_not() -> None:
    schedule = DiagnosticsSchedule(1.0)
    assert schedule.idle_due(now=0.0)
    schedule.published(now=10.0)
    assert not schedule.idle_due(now=11.0) and not schedule.idle_due(now=11.49)
    assert schedule.idle_due(now=11.5)


def test_to_message() -> None:
    (status,) = evaluate("rfl_plant", (CHECK,), {"x_ms": 1.0}, True, {}, "running")
    msg = to_message([status], 3_500_000_000, "paper_rfl")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 500_000_000)
    (out,) = msg.status
    assert out.level == bytes([WARN]) and out.name == "rfl_plant: loop"
    assert out.hardware_id == "paper_rfl"
    assert [(kv.key, kv.value) for kv in out.values] == [("x_ms", "1")]


def test_the_documented_table_is_the_code_table() -> None:
    text = DOCS.read_text(encoding="utf-8")
    found = re.search(r"<!-- diagnostics table begin -->\n(.*?)<!-- diagnostics table end -->",
                      text, re.S)
    assert found is not None, "docs/diagnostics.md lacks the table markers"
    assert found.group(1) == render_table()
