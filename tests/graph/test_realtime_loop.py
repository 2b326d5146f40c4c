"""Real-time runs through the graph: bag structure and loop statistics, not timing.

These checks hold on a loaded machine too: they count messages and check stamps; the timing
numbers themselves are benchmarks (``rfl bench``, docs/benchmarks.md), never asserted here.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from rfl_msgs_tools.bag import bag_info, iter_messages, read_run
from rfl_msgs_tools.bench.graph import bag_loop_timing
from rfl_msgs_tools.cli.main import main as rfl
from rfl_msgs_tools.hil.options import LoopOptions
from rfl_msgs_tools.hil.request import HilRequest
from rfl_msgs_tools.hil.runner import run_hil
from rfl_plant_sim.common.diagnostics import CONTROLLER_CHECKS, PLANT_CHECKS, level_of

pytestmark = pytest.mark.graph
N = 1000  # 2 s at 500 Hz


def check_realtime_bag(bag, n: int = N) -> None:
    info = bag_info(bag)
    assert info.topics["/rfl/joint_states"]["count"] == n
    volts = info.topics["/rfl/voltage"]["count"]
    # at most one command per sample; how many a loaded host lets through in time (and, best
    # effort, at all) is a rate, so only the bound is asserted
    assert 0 < volts <= n
    run = read_run(bag)
    assert run.n_samples == n
    assert np.allclose(np.diff(run.t_s), 0.002, rtol=0, atol=1e-12)  # stamps: sample times
    assert np.isfinite(run.ref_deg[-100:]).all()
    timing = bag_loop_timing(bag)  # recorder receive times: structure only
    assert timing["joint_states"] == n and timing["voltage"] == volts
    assert timing["rate_hz"] > 0 and timing["period_dev_ms"]["n"] == n - 1


def check_stats(stats: dict, n: int = N) -> None:
    plant = stats["plant"]
    assert plant["samples"] == n and plant["ticks"] == n
    assert plant["final"] is True
    for key in ("period_dev_ms", "deadline_lateness_ms", "round_trip_ms"):
        assert {"n", "p50", "p99", "max", "mean"} <= set(plant[key])
    # every command is matched to a sample or counted unmatched; every sample is matched,
    # given up by the matcher (a steady lag it took for lost commands: a busy host), or
    # never answered, but for a few in flight at the end
    matched = plant["round_trip_ms"]["n"]
    assert plant["commands"] == matched + plant["unmatched_commands"]
    assert matched + plant["unmatched_samples"] + plant["missing_commands"] >= n - 5
    assert 0 <= plant["late_commands"] <= n
    ctrl = stats["controller"]
    assert ctrl["compute_us"]["n"] > 0 and ctrl["commands_sent"] > 0
    assert plant["commands"] <= ctrl["commands_sent"] <= n  # nothing received that was not sent


def check_diagnostics(bag) -> None:
    """The bag's /diagnostics: both nodes' statuses, every key, each level the one its values
    give under the thresholds (docs/diagnostics.md), whatever the machine's load made them.
    """
    checks = {"rfl_plant": PLANT_CHECKS, "rfl_controller": CONTROLLER_CHECKS}
    seen: set[str] = set()
    for _topic, _t, msg in iter_messages(bag, ["/diagnostics"]):
        assert msg.__msgtype__ == "diagnostic_msgs/msg/DiagnosticArray"
        assert msg.header.stamp.sec > 0  # ROS time
        for status in msg.status:
            node, _, part = status.name.partition(": ")
            mine = [c for c in checks[node] if c.status == part]
            values = {kv.key: kv.value for kv in status.values}
            assert {c.key for c in mine} <= set(values), (status.name, values)
            level = max(level_of(c, float(values[c.key]) if values[c.key] else None)
                        for c in mine)
            assert status.level == level, (status.name, status.message, values)
            assert values.get("mode", "realtime") == "realtime"
            seen.add(status.name)
    assert seen == {"rfl_plant: loop", "rfl_plant: faults", "rfl_controller: loop",
                    "rfl_controller: faults"}


def test_realtime_single_process_via_cli(tmp_path) -> None:
    bag, stats = tmp_path / "rt", tmp_path / "stats.json"
    policy_before = os.sched_getscheduler(0)
    code = rfl(["hil", "--controller", "lqr", "--scenario", "step", "--mode", "realtime",
                "--duration", "2", "--out", str(bag), "--stats-json", str(stats),
                "--rt-priority"])  # SCHED_FIFO if allowed, else one log line: either way runs
    assert code == 0
    assert os.sched_getscheduler(0) == policy_before  # SCHED_FIFO ends with the run
    check_realtime_bag(bag)
    check_diagnostics(bag)
    data = json.loads(stats.read_text())
    assert data["mode"] == "realtime" and data["samples"] == N
    check_stats(data)
    assert data["plant"]["tick_source"] == "loop" and data["plant"]["executor"] == "events"


@pytest.mark.parametrize("opts", [
    LoopOptions(tick_source="timer", executor="single"),
    LoopOptions(reliability="best_effort", backend="onnxruntime"),
])
def test_realtime_loop_variants_record_the_same_structure(tmp_path, opts) -> None:
    summary = run_hil(HilRequest("lqr", "step", "realtime", tmp_path / "rt", duration_s=2.0,
                                 loop=opts))
    check_realtime_bag(tmp_path / "rt")
    check_stats(summary.stats)


def test_bad_loop_option(tmp_path) -> None:
    with pytest.raises(ValueError, match="layout"):
        run_hil(HilRequest("lqr", "step", "realtime", tmp_path / "x",
                           loop=LoopOptions(layout="cluster")))
