"""Loop statistics (docs/realtime.md): pure math on synthetic event sequences, no ROS, no timing."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from rfl_plant_sim.common.loop_stats import Histogram, LoopStats, summarize
from rfl_plant_sim.common.realtime import spin_until_deadline, try_realtime_priority

T = 0.002


def run_loop(stats: LoopStats, n: int, reply_s: float, t0: float = 10.0,
             jitter: dict[int, float] | None = None, silent: set[int] = frozenset()) -> None:
    """Publish n samples at t0 + k T (+ jitter); answer each after reply_s; tick before k+1."""
    jitter = jitter or {}
    events = []
    for k in range(n):
        t_pub = t0 + k * T + jitter.get(k, 0.0)
        events.append((t_pub, 0, k))
        if k not in silent:
            events.append((t_pub + reply_s, 1, k))
        events.append((t0 + (k + 1) * T + jitter.get(k + 1, 0.0) - 1e-9, 2, k))
    for t, kind, k in sorted(events):
        if kind == 0:
            stats.published(k, t)
        elif kind == 1:
            stats.command(t)
        else:
            stats.tick(k, t)


def test_histogram_percentiles_match_exact_summary_to_the_bin() -> None:
    rng = np.random.default_rng(0)
    values = rng.exponential(2e-4, 5000)
    h = Histogram()
    h.extend(values)
    exact = summarize(values)
    got = h.to_dict()
    assert got["n"] == exact["n"] == 5000
    for key in ("p50", "p99"):
        assert abs(got[key] - exact[key]) <= 1e-3 + 1e-9  # 1 us bins, in ms
    assert got["max"] == pytest.approx(exact["max"], abs=1e-4)
    assert got["mean"] == pytest.approx(exact["mean"], abs=1e-4)


def test_histogram_edge_cases() -> None:
    h = Histogram(resolution_s=1e-6, range_s=1e-3)
    assert math.isnan(h.percentile(50)) and h.to_dict()["max"] is None
    h.add(-1.0)  # counts as 0
    h.add(float("nan"))  # ignored
    h.add(5.0)  # beyond the range: last bin, exact max
    assert h.count == 2 and h.max == 5.0 and h.percentile(100) == 5.0
    assert summarize([]) == {"n": 0, "p50": None, "p99": None, "max": None, "mean": None}


def test_perfect_loop() -> None:
    s = LoopStats(T)
    run_loop(s, 1000, reply_s=3e-4)
    out = s.summary(final=True)
    assert out["samples"] == 1000 and out["ticks"] == 1000
    assert out["rate_hz"] == pytest.approx(500.0, rel=1e-9)
    assert out["rate_error_pct"] == pytest.approx(0.0, abs=1e-6)
    assert out["period_dev_ms"]["max"] == pytest.approx(0.0, abs=1e-6)
    assert out["round_trip_ms"]["p50"] == pytest.approx(0.3, abs=1e-3)
    assert out["late_commands"] == 0 and out["missing_commands"] == 0
    assert out["unmatched_commands"] == 0


def _replay(s: LoopStats, timeline: list[tuple[float, str, int]]) -> None:
    for t, kind, k in sorted(timeline):
        if kind == "pub":
            s.published(k, t)
        elif kind == "cmd":
            s.command(t)
        else:
            s.tick(k, t)


def test_late_commands_are_counted_and_still_matched() -> None:
    # The controller stalls on sample 10: u(10) and u(11) arrive together, 3 ms after sample 10.
    s = LoopStats(T)
    timeline = []
    for k in range(20):
        reply = {10: 3e-3, 11: 3e-3 - T + 5e-5}.get(k, 2e-4)
        timeline += [(k * T, "pub", k), (k * T + reply, "cmd", k), ((k + 1) * T - 1e-7, "tick", k)]
    _replay(s, timeline)
    out = s.summary(final=True)
    assert out["late_commands"] == 1  # the tick for sample 11 found no u(10)
    assert out["missing_commands"] == 0 and out["unmatched_commands"] == 0
    assert out["round_trip_ms"]["max"] == pytest.approx(3.0, abs=1e-3)
    assert out["round_trip_ms"]["n"] == 20


@pytest.mark.parametrize("max_backlog", [5, 50])
def test_missing_commands_and_matching_recovery(max_backlog: int) -> None:
    s = LoopStats(T, max_backlog=max_backlog, resync_after=10)
    run_loop(s, 200, reply_s=2e-4, silent=set(range(40, 60)))
    out = s.summary(final=True)
    # 20 samples never answered: late at their tick, missing in the end; matching recovers.
    assert out["missing_commands"] == 20
    assert out["late_commands"] >= 20
    assert out["commands"] == 180 and out["unmatched_commands"] == 0
    assert out["round_trip_ms"]["p50"] == pytest.approx(0.2, abs=1e-3)
    late_window = LoopStats(T)
    run_loop(late_window, 50, reply_s=2e-4)
    assert late_window.summary()["round_trip_ms"]["max"] == pytest.approx(0.2, abs=1e-3)


def test_dead_controller_keeps_memory_bounded() -> None:
    s = LoopStats(T, max_backlog=50)
    run_loop(s, 5000, reply_s=2e-4, silent=set(range(100, 5000)))
    assert len(s._pending) <= 50
    assert s.summary(final=True)["missing_commands"] == 4900


def test_jitter_shows_in_period_deviation_and_lateness() -> None:
    s = LoopStats(T)
    run_loop(s, 500, reply_s=2e-4, jitter={100: 4e-4})
    out = s.summary()
    assert out["period_dev_ms"]["max"] == pytest.approx(0.4, abs=1e-3)
    assert out["deadline_lateness_ms"]["max"] == pytest.approx(0.4, abs=1e-3)
    assert out["period_dev_ms"]["p50"] == pytest.approx(0.0, abs=2e-3)


def test_snapshot_window_resets() -> None:
    s = LoopStats(T)
    run_loop(s, 500, reply_s=2e-4)
    first = s.snapshot()
    assert first["window"]["samples"] == 500 and first["samples"] == 500
    run_loop(s, 10, reply_s=2e-4, t0=10.0 + 500 * T)
    second = s.snapshot()
    assert second["window"]["samples"] == 10 and second["samples"] == 510


def test_reanchor_moves_the_deadline_reference() -> None:
    s = LoopStats(T)
    s.published(0, 0.0)
    s.published(1, 0.05)  # 48 ms late
    s.reanchor(0.048)
    s.published(2, 0.052)
    assert s.lateness.max == pytest.approx(0.048, abs=1e-6)
    assert s.lateness.percentile(50) <= 0.048 + 1e-6


def test_bad_arguments() -> None:
    with pytest.raises(ValueError):
        LoopStats(0.0)
    with pytest.raises(ValueError):
        LoopStats(T, max_backlog=0)


def test_rt_priority_falls_back_with_one_line(monkeypatch) -> None:
    def refuse(*_args: object) -> None:
        raise PermissionError("Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    lines: list[str] = []
    assert try_realtime_priority(50, lines.append) is False
    assert len(lines) == 1 and "SCHED_FIFO" in lines[0]


def test_spin_until_deadline_spins_then_returns_at_the_deadline() -> None:
    import time

    class FakeExecutor:
        def __init__(self) -> None:
            self.calls = 0

        def spin_once(self, timeout_sec: float) -> None:
            self.calls += 1
            time.sleep(min(timeout_sec, 0.001))

    ex = FakeExecutor()
    deadline = time.perf_counter() + 0.01
    spin_until_deadline(ex, deadline, busy_wait_s=0.002)
    assert time.perf_counter() >= deadline and ex.calls >= 1


def test_scheduling_is_restored() -> None:
    from rfl_plant_sim.common.realtime import current_scheduling, restore_scheduling

    before = current_scheduling()
    try_realtime_priority(10)  # may or may not be allowed here
    restore_scheduling(before)
    assert current_scheduling()[0] == before[0]
