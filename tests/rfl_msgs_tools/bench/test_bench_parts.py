"""The parts of `rfl bench` that need no graph: rendering, medians, variants, the ROS domain."""

from __future__ import annotations

import math

from rfl_msgs_tools.bench.goals import GOALS
from rfl_msgs_tools.bench.graph import realtime_row, realtime_variants
from rfl_msgs_tools.bench.medians import median, median_row
from rfl_msgs_tools.bench.offline import bench_platform, paper_period_s
from rfl_msgs_tools.bench.render import fmt, render_markdown, summary_line, verdict
from rfl_msgs_tools.hil.options import LAYOUT_MULTI


def _results() -> dict:
    rt = {"rate_hz": 500.01, "rate_error_pct": 0.3, "period_dev_p99_ms": 0.2,
          "round_trip_p99_ms": 0.6, "late_pct": 0.0, "compute_p50_us": 40.0}
    return {
        "machine": {"cpu": "cpu", "cores": 2, "python": "3.11", "platform": "linux",
                    "packages": {"numpy": "1"}, "load_average": [0.1, 0.1, 0.1],
                    "time": "now", "load_average_end": [0.2, 0.2, 0.2]},
        "settings": {"realtime_s": 1.0, "lockstep_s": 0.5, "rounds": 1, "rt_priority": 0,
                     "compare_s": 1.0},
        "realtime": rt,
        "compare": [median_row("v", [realtime_row("v", {"stats": {"plant": rt}})])],
        "platform": {"seconds": 1.0, "period_dev_ms": {"p50": 0.01, "p99": 0.1, "max": 1.0},
                     "periods_over_1ms_late": 0, "periods": 499},
        "lockstep": {"samples_per_s": 9000.0, "x_real_time": 18.0},
        "offline": [{"controller": "lqr", "scenario": "step", "x_real_time_numpy": 90.0,
                     "x_real_time_onnxruntime": 50.0, "max_abs_theta_diff_deg": 0.0}],
        "inference": [{"controller": "lqr", "kind": "lqr", "inputs": 6, "onnxruntime_us": 9.0,
                       "numpy_us": 3.0, "speedup": 3.0, "max_abs_diff_v": 0.0}],
    }


def test_markdown_holds_every_section_and_the_verdicts() -> None:
    text = render_markdown(_results())
    for heading in ("(a) Real time", "Loop variants", "Platform baseline", "(b) Lock-step",
                    "(c) Offline", "(d) Controller inference"):
        assert heading in text
    assert f"within {GOALS['rate_error_pct']:g} % | missed |" in text
    assert f"p99 ≤ {GOALS['period_dev_p99_ms']:g} ms | met |" in text
    assert f"p99 ≤ {GOALS['round_trip_p99_ms']:g} ms | missed |" in text
    assert f"≥ {GOALS['lockstep_x_real_time']:g}× | met |" in text
    assert f"≥ {GOALS['offline_x_real_time']:g}× missed |" in text
    line = summary_line(_results(), "out")
    assert line.startswith("real time: 500.01 Hz") and line.endswith("-> out/results.json")


def test_cells_and_verdicts() -> None:
    assert fmt(None) == fmt(math.nan) == "–" and fmt(1.23456) == "1.23" and fmt(12345.6) == "12346"
    assert verdict(0.1, 0.2) == "met" and verdict(0.3, 0.2) == "missed"
    assert verdict(11.0, 10.0, higher_better=True) == "met" and verdict(None, 1.0) == "–"


def test_medians_skip_missing_values() -> None:
    assert median([1.0, None, 3.0, math.nan]) == 2.0 and math.isnan(median([None]))
    rows = [{"variant": "v", "a": 1.0, "b": None}, {"variant": "v", "a": 3.0, "b": None}]
    assert median_row("v", rows) == {"variant": "v", "rounds": 2, "a": 2.0, "b": None}


def test_variants() -> None:
    plain = realtime_variants(0)
    assert plain[0][0] == "single/events/loop (default)" and len(plain) == 7
    assert any(opts.layout == LAYOUT_MULTI for _, opts in plain)
    assert len(realtime_variants(50)) == 9
    assert all(opts.rt_priority == 50 for _, opts in realtime_variants(50, all_fifo=True))


def test_platform_baseline() -> None:
    result = bench_platform(0.05)
    assert result["periods"] > 0 and result["period_dev_ms"]["n"] == result["periods"]
    assert paper_period_s() > 0
