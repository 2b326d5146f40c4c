"""What ``rfl bench`` compares its measurements with (an idle 2-core machine; docs/realtime.md).

Goals
-----
rate_error_pct
    Achieved real-time rate within this many percent of the model's rate.
period_dev_p99_ms
    99th percentile of the plant's period deviation, ms.
round_trip_p99_ms
    99th percentile of the round trip plant -> controller -> plant, ms.
late_pct
    Late commands, percent of samples.
recorder_period_dev_p99_ms
    99th percentile of the deviation of the recorder's log times from the period, ms.
lockstep_x_real_time
    Lock-step throughput through the whole graph in one process, times real time (at least;
    ``bench/lockstep_profile.py`` holds its runs to the same goal).
compute_p50_us
    Median controller compute time per sample, µs (the benchmark's LQR).
neural_callback_p50_us
    Median controller callback time per sample in real time, µs, of each shipped neural
    controller.
offline_x_real_time
    Offline closed-loop simulation speed, times real time (at least).
"""

from __future__ import annotations

__all__ = ["GOALS"]

GOALS: dict[str, float] = {
    "rate_error_pct": 0.2,
    "period_dev_p99_ms": 0.25,
    "round_trip_p99_ms": 0.5,
    "late_pct": 0.1,
    "recorder_period_dev_p99_ms": 0.3,
    "lockstep_x_real_time": 12.0,
    "compute_p50_us": 50.0,
    "neural_callback_p50_us": 30.0,
    "offline_x_real_time": 100.0,
}
