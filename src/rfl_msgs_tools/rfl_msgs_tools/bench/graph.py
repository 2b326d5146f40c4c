"""Measurements through the graph: lock-step and real-time ``rfl hil`` runs, the recorder's view
of a real-time bag, and the loop variants ``rfl bench --compare`` sets side by side.
"""

from __future__ import annotations

import shutil
import statistics
from dataclasses import replace
from pathlib import Path
from typing import Any

from rfl_msgs_tools.bench.offline import paper_period_s
from rfl_msgs_tools.hil.options import LAYOUT_MULTI, MODE_REALTIME, LoopOptions
from rfl_plant_sim.common.wire import NS_PER_S
from rfl_reference.scenarios import PAPER_SCENARIOS

__all__ = [
    "BENCH_CONTROLLER",
    "BENCH_SCENARIO",
    "bag_loop_timing",
    "measure_hil",
    "realtime_row",
    "realtime_variants",
]

#: The controller and scenario of every run through the graph.
BENCH_CONTROLLER = "lqr"
BENCH_SCENARIO = PAPER_SCENARIOS[0]
#: Milliseconds per second.
MS_PER_S = 1e3


def bag_loop_timing(bag: str | Path, period_s: float | None = None) -> dict[str, Any]:
    """The recorder's view of a real-time run: joint_states log times and voltages per sample.

    Log times are the recorder's receive times, as rosbag2 records them.

    Parameters
    ----------
    bag
        The bag directory.
    period_s
        The nominal sample period, s (default: the paper model's).
    """
    from rfl_msgs_tools.bag import open_reader
    from rfl_plant_sim.common.loop_stats import summarize
    from rfl_plant_sim.common.wire import JOINT_STATES_TOPIC, VOLTAGE_TOPIC

    period_s = paper_period_s() if period_s is None else period_s
    reader = open_reader(Path(bag))
    try:
        conns = [c for c in reader.connections if c.topic == JOINT_STATES_TOPIC]
        times = [t for _c, t, _raw in reader.messages(connections=conns)]
        counts = {c.topic: int(c.msgcount) for c in reader.connections}
    finally:
        reader.close()
    times.sort()
    n = len(times)
    out: dict[str, Any] = {"joint_states": n, "voltage": counts.get(VOLTAGE_TOPIC, 0)}
    if n >= 2:
        span = (times[-1] - times[0]) / NS_PER_S
        periods = [(b - a) / NS_PER_S for a, b in zip(times, times[1:])]
        nominal = statistics.median(periods)
        out["rate_hz"] = round((n - 1) / span, 4) if span > 0 else None
        out["period_dev_ms"] = summarize(abs(p - period_s) for p in periods)
        out["median_period_ms"] = round(nominal * MS_PER_S, 5)
    out["voltage_per_sample"] = round(out["voltage"] / n, 5) if n else None
    return out


def measure_hil(
    mode: str, seconds: float, loop: LoopOptions, workdir: Path, tag: str,
    controller: str = BENCH_CONTROLLER,
) -> dict[str, Any]:
    """One ``rfl hil`` run of ``controller`` on the benchmark's scenario; the bag is deleted.

    Parameters
    ----------
    mode
        ``lockstep`` or ``realtime``.
    seconds
        Simulated length, s.
    loop
        The loop options.
    workdir
        Folder for the bag ``workdir/tag``.
    tag
        The bag's name.
    controller
        A shipped controller's name (the benchmark's LQR unless given).
    """
    from rfl_msgs_tools.hil.request import HilRequest
    from rfl_msgs_tools.hil.runner import run_hil

    bag = workdir / tag
    if bag.exists():
        shutil.rmtree(bag)
    summary = run_hil(HilRequest(controller, BENCH_SCENARIO, mode, bag, duration_s=seconds,
                                 loop=loop))
    result = {
        "samples": summary.samples, "wall_s": round(summary.wall_s, 4),
        "samples_per_s": round(summary.samples / summary.wall_s, 1) if summary.wall_s else None,
        "x_real_time": round(summary.real_time_factor, 3),
        "late_commands": summary.late_commands, "stats": summary.stats,
    }
    if mode == MODE_REALTIME:
        result["bag"] = bag_loop_timing(bag)
    shutil.rmtree(bag, ignore_errors=True)
    return result


def realtime_row(name: str, r: dict[str, Any]) -> dict[str, Any]:
    """The table row of a real-time run: the plant's, the controller's and the bag's figures."""
    plant = (r.get("stats") or {}).get("plant") or {}
    ctrl = (r.get("stats") or {}).get("controller") or {}
    bag = r.get("bag") or {}
    pd, rt = plant.get("period_dev_ms") or {}, plant.get("round_trip_ms") or {}
    return {
        "variant": name, "rate_hz": plant.get("rate_hz"),
        "rate_error_pct": plant.get("rate_error_pct"),
        "period_dev_p50_ms": pd.get("p50"), "period_dev_p99_ms": pd.get("p99"),
        "period_dev_max_ms": pd.get("max"),
        "lateness_p99_ms": (plant.get("deadline_lateness_ms") or {}).get("p99"),
        "round_trip_p50_ms": rt.get("p50"), "round_trip_p99_ms": rt.get("p99"),
        "round_trip_max_ms": rt.get("max"),
        "late_pct": plant.get("late_pct"), "missing_commands": plant.get("missing_commands"),
        "compute_p50_us": (ctrl.get("compute_us") or {}).get("p50"),
        "policy_p50_us": (ctrl.get("policy_us") or {}).get("p50"),
        "bag_rate_hz": bag.get("rate_hz"),
        "bag_period_dev_p99_ms": (bag.get("period_dev_ms") or {}).get("p99"),
        "voltage_per_sample": bag.get("voltage_per_sample"),
    }


def realtime_variants(rt_priority: int, all_fifo: bool = False) -> list[tuple[str, LoopOptions]]:
    """The loop variants ``--compare`` measures side by side (``all_fifo``: every variant with
    SCHED_FIFO, which shields them all alike from a background load).
    """
    if all_fifo:
        return [(f"{name} + SCHED_FIFO", replace(opts, rt_priority=rt_priority))
                for name, opts in realtime_variants(0)]

    variants = [
        ("single/events/loop (default)", LoopOptions()),
        ("single/events/timer", LoopOptions(tick_source="timer")),
        ("single/single-threaded/loop", LoopOptions(executor="single")),
        ("single/single-threaded/timer", LoopOptions(executor="single", tick_source="timer")),
        ("single/events/loop/best_effort", LoopOptions(reliability="best_effort")),
        ("single/events/loop/onnxruntime", LoopOptions(backend="onnxruntime")),
        ("multi/events/loop", LoopOptions(layout=LAYOUT_MULTI)),
    ]
    if rt_priority:
        variants += [
            ("single/events/loop + SCHED_FIFO", LoopOptions(rt_priority=rt_priority)),
            ("multi/events/loop + SCHED_FIFO", LoopOptions(layout=LAYOUT_MULTI,
                                                           rt_priority=rt_priority)),
        ]
    return variants
