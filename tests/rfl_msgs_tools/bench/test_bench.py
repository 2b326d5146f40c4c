"""`rfl bench` runs end to end with tiny settings and writes its files (no timing asserted)."""

from __future__ import annotations

import json

import pytest

from rfl_msgs_tools.bench.render import render_markdown
from rfl_msgs_tools.bench.suite import run_bench

pytestmark = pytest.mark.graph


def test_bench_writes_results_and_table(tmp_path) -> None:
    docs = tmp_path / "benchmarks.md"
    results = run_bench(out_dir=tmp_path / "bench", docs=docs, realtime_s=1.0, lockstep_s=0.5,
                        rounds=1, inference_calls=50, platform_s=0.5, callback_s=0.5,
                        progress=lambda line: None)
    data = json.loads((tmp_path / "bench" / "results.json").read_text())
    assert data["machine"]["cores"] >= 1 and "load_average" in data["machine"]
    assert data["machine"]["packages"]["numpy"]
    assert data["realtime"]["bag"]["joint_states"] == 500
    assert data["lockstep"]["samples_per_s"] > 0
    assert {r["controller"] for r in data["inference"]} >= {"lqr"}
    assert all(r["max_abs_diff_v"] < 1e-9 for r in data["inference"])
    assert data["offline"][0]["x_real_time_numpy"] > 0
    assert data["platform"]["periods"] > 100
    # the floor ran the same 1 s: every sample answered, timed and received by the recorder
    floor = data["realtime_floor"]
    assert floor["samples"] == 500 and floor["round_trip_ms"]["n"] == 500
    assert floor["recorder_samples"] == 500 and floor["missing_commands"] == 0
    assert 0 < floor["round_trip_ms"]["p50"] <= floor["round_trip_ms"]["max"]
    # every shipped neural controller ran, its callback timed: no more than its policy
    callbacks = {r["controller"]: r for r in data["callbacks"]}
    assert {"S200", "R200", "C1"} <= set(callbacks) and "lqr" not in callbacks
    for r in callbacks.values():
        assert r["kind"].startswith("mlp")
        assert 0 < r["policy_p50_us"] <= r["callback_p50_us"] <= r["callback_p99_us"]
    text = docs.read_text()
    for heading in ("(a) Real time", "(b) Lock-step", "(c) Offline", "(d) Controller inference",
                    "(e) The controller's callback"):
        assert heading in text
    assert render_markdown(results) == text
