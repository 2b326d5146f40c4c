"""``rfl bench``: the HIL loop measured side by side (issue 5).

One run measures

(a) real time: ``rfl hil --mode realtime`` for 30 s at 500 Hz through the graph: achieved rate,
    the plant's period deviation and deadline lateness, round trip plant -> controller -> plant
    (publishing sample k to receiving u(k)), late and missing commands, the controller's compute
    time, and the recorder's view (joint_states log times: rate, period deviation; voltages per
    sample). With ``--compare`` also the loop variants (layout, executor, tick source, QoS,
    SCHED_FIFO), interleaved round by round so that they see the same machine load;
(b) lock-step throughput through the whole graph (plant, reference, controller, recorder), in
    samples per second and x real time;
(c) offline simulation speed (``simulate_closed_loop``), x real time, numpy evaluator vs
    onnxruntime;
(d) controller inference per step: onnxruntime (``OnnxPolicy.__call__``) vs the numpy forward
    pass of the same ONNX weights (``NumpyOnnxPolicy``), interleaved.

It writes ``bench/results.json`` (with machine information and the load average at start and
end) and the Markdown table ``docs/benchmarks.md``. These are benchmarks, not tests: nothing
here asserts a time. Numbers taken on a loaded machine are only good for the side-by-side
ratios; re-run ``rfl bench`` on an idle machine for the absolute figures.
"""

from __future__ import annotations

import json
import math
import os
import platform
import random
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["GOALS", "add_bench_parser", "bag_loop_timing", "machine_info", "run_bench"]

#: Issue 5 goals (idle 2-core machine).
GOALS = {
    "rate_error_pct": 0.2,
    "period_dev_p99_ms": 0.25,
    "round_trip_p99_ms": 0.5,
    "late_pct": 0.1,
    "lockstep_x_real_time": 10.0,
    "compute_p50_us": 50.0,
    "offline_x_real_time": 100.0,
}
PACKAGES = ("ros-rclpy", "ros-rmw-fastrtps-cpp", "numpy", "onnxruntime", "onnx", "rosbags")


def _ensure_ros_env() -> None:
    """A random domain and host-local discovery unless the caller chose (SPEC §3)."""
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(20, 200)))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def machine_info() -> dict[str, Any]:
    """CPU model, cores, Python, package versions and the load average now."""
    from importlib import metadata

    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": versions,
        "load_average": [round(v, 2) for v in load],
        "ros_domain_id": os.environ.get("ROS_DOMAIN_ID"),
        "time": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def bag_loop_timing(bag: str | Path) -> dict[str, Any]:
    """The recorder's view of a real-time run: joint_states log times and voltages per sample.

    Log times are the recorder's receive times, as rosbag2 records them.
    """
    from rfl_msgs_tools.bag.io import open_reader
    from rfl_plant_sim.common.loop_stats import summarize
    from rfl_plant_sim.common.wire import JOINT_STATES_TOPIC, VOLTAGE_TOPIC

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
        span = (times[-1] - times[0]) / 1e9
        periods = [(b - a) / 1e9 for a, b in zip(times, times[1:])]
        nominal = statistics.median(periods)
        out["rate_hz"] = round((n - 1) / span, 4) if span > 0 else None
        out["period_dev_ms"] = summarize(abs(p - 0.002) for p in periods)
        out["median_period_ms"] = round(nominal * 1e3, 5)
    out["voltage_per_sample"] = round(out["voltage"] / n, 5) if n else None
    return out


def _median(values: list[float]) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.median(values) if values else math.nan


def _timeit(fn: Callable[[], Any], n: int) -> float:
    """Seconds per call of ``fn`` over ``n`` calls."""
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n


# -- platform baseline --------------------------------------------------------------------
def bench_platform(seconds: float, period_s: float = 0.002, busy_wait_s: float = 300e-6) -> dict:
    """A bare Python deadline loop, no ROS: what the machine itself allows (period deviation).

    Same absolute-deadline scheme as the plant (sleep until ``busy_wait_s`` before, then busy
    wait). Stalls here bound every real-time number of the graph.
    """
    from rfl_plant_sim.common.loop_stats import summarize

    clock = time.perf_counter
    stamps = []
    deadline = clock()
    end = deadline + seconds
    while deadline < end:
        deadline += period_s
        remaining = deadline - clock() - busy_wait_s
        if remaining > 0:
            time.sleep(remaining)
        while clock() < deadline:
            pass
        stamps.append(clock())
        if stamps[-1] - deadline > 50 * period_s:  # re-anchor like the plant
            deadline = stamps[-1]
    periods = [b - a for a, b in zip(stamps, stamps[1:])]
    return {
        "seconds": seconds,
        "period_dev_ms": summarize(abs(p - period_s) for p in periods),
        "periods_over_1ms_late": sum(1 for p in periods if p - period_s > 1e-3),
        "periods": len(periods),
    }


# -- (d) inference ------------------------------------------------------------------------
def bench_inference(controllers: list[str], calls: int, rounds: int) -> list[dict[str, Any]]:
    """Onnxruntime vs numpy per single-vector call, interleaved, per controller."""
    import numpy as np

    from rfl_inverse_controller.policy.exported import load_policy
    from rfl_inverse_controller.policy.numpy_eval import numpy_policy

    out = []
    for name in controllers:
        policy = load_policy(name)
        fast = numpy_policy(policy)
        rng = np.random.default_rng(0)
        X = rng.normal(0.0, 5.0, size=(256, len(policy.regressor)))
        diff = float(np.max(np.abs(np.array([policy(x) for x in X]) - np.array([fast(x) for x in X]))))
        phi = X[0]
        ort, npy = [], []
        for _ in range(rounds):
            ort.append(_timeit(lambda: policy(phi), calls))
            npy.append(_timeit(lambda: fast(phi), calls))
        o, f = _median(ort) * 1e6, _median(npy) * 1e6
        out.append({
            "controller": name, "kind": policy.sidecar.kind, "inputs": len(policy.regressor),
            "onnxruntime_us": round(o, 3), "numpy_us": round(f, 3),
            "speedup": round(o / f, 2) if f > 0 else None, "max_abs_diff_v": diff,
            "rounds": rounds, "calls_per_round": calls,
        })
    return out


# -- (c) offline --------------------------------------------------------------------------
def bench_offline(controllers: list[str], rounds: int, scenario: str = "step") -> list[dict]:
    """simulate_closed_loop speed (x real time), numpy evaluator vs onnxruntime, interleaved."""
    import numpy as np

    from rfl_inverse_controller.loop.simulate import simulate_closed_loop
    from rfl_inverse_controller.policy.exported import load_policy
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path
    from rfl_plant_sim.plant.simulator import PlantSimulator
    from rfl_reference.scenarios import load_scenario

    model = load_model_file(paper_model_path())
    scen = load_scenario(scenario)
    out = []
    for name in controllers:
        policy = load_policy(name)
        speeds: dict[bool, list[float]] = {True: [], False: []}
        records = {}
        for _ in range(rounds):
            for fast in (True, False):
                start = time.perf_counter()
                rec = simulate_closed_loop(PlantSimulator(model), policy, policy.regressor, scen,
                                           fast=fast)
                speeds[fast].append(rec.n_samples * model.dt / (time.perf_counter() - start))
                records[fast] = rec
        diff = float(np.max(np.abs(records[True].theta_deg - records[False].theta_deg)))
        out.append({
            "controller": name, "scenario": scen.name, "samples": records[True].n_samples,
            "x_real_time_numpy": round(_median(speeds[True]), 1),
            "x_real_time_onnxruntime": round(_median(speeds[False]), 1),
            "max_abs_theta_diff_deg": diff, "rounds": rounds,
        })
    return out


# -- (a)/(b) through the graph ------------------------------------------------------------
def _hil(mode: str, seconds: float, loop: Any, workdir: Path, tag: str) -> dict[str, Any]:
    from rfl_msgs_tools.hil.inprocess import run_hil

    bag = workdir / tag
    if bag.exists():
        shutil.rmtree(bag)
    summary = run_hil("lqr", "step", mode, bag, duration_s=seconds, loop=loop)
    result = {
        "samples": summary.samples, "wall_s": round(summary.wall_s, 4),
        "samples_per_s": round(summary.samples / summary.wall_s, 1) if summary.wall_s else None,
        "x_real_time": round(summary.real_time_factor, 3),
        "late_commands": summary.late_commands, "stats": summary.stats,
    }
    if mode == "realtime":
        result["bag"] = bag_loop_timing(bag)
    shutil.rmtree(bag, ignore_errors=True)
    return result


def _rt_row(name: str, r: dict[str, Any]) -> dict[str, Any]:
    plant = (r.get("stats") or {}).get("plant") or {}
    ctrl = (r.get("stats") or {}).get("controller") or {}
    bag = r.get("bag") or {}
    pd, rt = plant.get("period_dev_ms") or {}, plant.get("round_trip_ms") or {}
    return {
        "variant": name, "rate_hz": plant.get("rate_hz"), "rate_error_pct": plant.get(
            "rate_error_pct"),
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


def realtime_variants(rt_priority: int, all_fifo: bool = False) -> list[tuple[str, Any]]:
    """The loop variants ``--compare`` measures side by side (``all_fifo``: every variant with
    SCHED_FIFO, which shields them all alike from a background load).
    """
    from dataclasses import replace

    from rfl_msgs_tools.hil.processes import LoopOptions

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
        ("multi/events/loop", LoopOptions(layout="multi")),
    ]
    if rt_priority:
        variants += [
            ("single/events/loop + SCHED_FIFO", LoopOptions(rt_priority=rt_priority)),
            ("multi/events/loop + SCHED_FIFO", LoopOptions(layout="multi",
                                                           rt_priority=rt_priority)),
        ]
    return variants


def run_bench(
    out_dir: str | Path = "bench",
    docs: str | Path | None = "docs/benchmarks.md",
    realtime_s: float = 30.0,
    lockstep_s: float = 20.0,
    rounds: int = 3,
    compare: bool = False,
    compare_s: float = 10.0,
    compare_rounds: int = 2,
    rt_priority: int = 0,
    compare_all_fifo: bool = False,
    platform_s: float = 10.0,
    inference_calls: int = 20000,
    progress: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run (a)-(d) and write ``out_dir/results.json`` and ``docs``; returns the results."""
    _ensure_ros_env()
    from rfl_inverse_controller.policy.exported import models_dir
    from rfl_msgs_tools.hil.processes import LoopOptions

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    controllers = sorted(p.stem for p in models_dir().glob("*.json"))
    controllers = ["lqr"] + [c for c in controllers if c != "lqr"]
    results: dict[str, Any] = {"machine": machine_info(), "goals": GOALS, "settings": {
        "realtime_s": realtime_s, "lockstep_s": lockstep_s, "rounds": rounds,
        "compare": compare, "compare_s": compare_s, "rt_priority": rt_priority,
        "compare_all_fifo": compare_all_fifo,
    }}
    from rfl_plant_sim.common.realtime import (
        current_scheduling,
        restore_scheduling,
        try_realtime_priority,
    )

    saved_scheduling = current_scheduling()
    if rt_priority:  # the whole bench (and the graphs it runs in-process) under SCHED_FIFO
        results["settings"]["sched_fifo"] = try_realtime_priority(rt_priority, progress)
    work = Path(tempfile.mkdtemp(prefix="rfl_bench_"))
    try:
        progress(f"platform baseline: a bare Python 500 Hz deadline loop, no ROS, {platform_s:g} s")
        results["platform"] = bench_platform(platform_s)
        progress("(d) controller inference per step: onnxruntime vs numpy")
        results["inference"] = bench_inference(controllers, inference_calls, rounds)
        progress("(c) offline simulation speed")
        results["offline"] = bench_offline(controllers[:2], rounds)
        progress(f"(b) lock-step throughput through the graph, {lockstep_s:g} s x {rounds}")
        lock = [_hil("lockstep", lockstep_s, LoopOptions(), work, f"ls{i}") for i in range(rounds)]
        results["lockstep"] = {
            "runs": [{k: v for k, v in r.items() if k != "stats"} for r in lock],
            "samples_per_s": round(_median([r["samples_per_s"] for r in lock]), 1),
            "x_real_time": round(_median([r["x_real_time"] for r in lock]), 2),
        }
        progress(f"(a) real time, {realtime_s:g} s at 500 Hz")
        main = LoopOptions(rt_priority=rt_priority)
        rt = _hil("realtime", realtime_s, main, work, "rt")
        results["realtime"] = {"options": main.__dict__, **_rt_row("rfl hil defaults", rt),
                               "stats": rt["stats"], "bag": rt["bag"]}
        if compare:
            variants = realtime_variants(rt_priority or 50, compare_all_fifo)
            rows: dict[str, list[dict[str, Any]]] = {name: [] for name, _ in variants}
            for round_ in range(compare_rounds):
                for i, (name, opts) in enumerate(variants):
                    progress(f"(a) compare round {round_ + 1}/{compare_rounds}: {name}")
                    r = _hil("realtime", compare_s, opts, work, f"cmp{round_}_{i}")
                    rows[name].append(_rt_row(name, r))
            results["compare"] = [_median_row(name, rs) for name, rs in rows.items()]
    finally:
        shutil.rmtree(work, ignore_errors=True)
        restore_scheduling(saved_scheduling)
    results["machine"]["load_average_end"] = [round(v, 2) for v in os.getloadavg()]
    (out_dir / "results.json").write_text(json.dumps(results, indent=2, default=str) + "\n")
    if docs:
        Path(docs).parent.mkdir(parents=True, exist_ok=True)
        Path(docs).write_text(render_markdown(results))
    return results


def _median_row(name: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"variant": name, "rounds": len(rows)}
    for key in rows[0]:
        if key == "variant":
            continue
        vals = [r[key] for r in rows if isinstance(r.get(key), (int, float))]
        out[key] = round(_median(vals), 4) if vals else None
    return out


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) < 1e4 else f"{value:.0f}"
    return str(value)


def _verdict(value: Any, goal: float, higher_better: bool = False) -> str:
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return "–"
    ok = value >= goal if higher_better else value <= goal
    return "met" if ok else "missed"


def render_markdown(results: dict[str, Any]) -> str:
    """docs/benchmarks.md from :func:`run_bench` results."""
    m = results["machine"]
    rt = results.get("realtime", {})
    lines = [
        "# Benchmarks (`rfl bench`)",
        "",
        "Generated by `rfl bench` (src/rfl_msgs_tools/rfl_msgs_tools/bench/suite.py); raw data in "
        "`bench/results.json`. Re-run on an idle machine for absolute numbers: figures taken "
        "under load are only good for the side-by-side ratios.",
        "",
        f"- machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, {m['platform']}",
        "- packages: " + ", ".join(f"{k} {v}" for k, v in m["packages"].items()),
        f"- load average at start {m['load_average']}, at end {m.get('load_average_end')}"
        f" ({m['time']})",
        "",
        "## (a) Real time, 500 Hz through the graph",
        "",
        f"lqr/step, {results['settings']['realtime_s']:g} s, `rfl hil` defaults "
        f"(layout single, EventsExecutor, deadline loop, reliable QoS, backend auto"
        + (f", SCHED_FIFO {results['settings']['rt_priority']}"
           if results["settings"]["rt_priority"] else ", no SCHED_FIFO") + ").",
        "",
        "| metric | measured | goal | |",
        "| --- | --- | --- | --- |",
        f"| achieved rate (plant) | {_fmt(rt.get('rate_hz'), 6)} Hz "
        f"({_fmt(rt.get('rate_error_pct'))} %) | within 0.2 % | "
        f"{_verdict(abs(rt['rate_error_pct']) if rt.get('rate_error_pct') is not None else None, 0.2)} |",
        f"| plant period deviation p50 / p99 / max | {_fmt(rt.get('period_dev_p50_ms'))} / "
        f"{_fmt(rt.get('period_dev_p99_ms'))} / {_fmt(rt.get('period_dev_max_ms'))} ms | "
        f"p99 ≤ 0.25 ms | {_verdict(rt.get('period_dev_p99_ms'), 0.25)} |",
        f"| round trip p50 / p99 / max | {_fmt(rt.get('round_trip_p50_ms'))} / "
        f"{_fmt(rt.get('round_trip_p99_ms'))} / {_fmt(rt.get('round_trip_max_ms'))} ms | "
        f"p99 ≤ 0.5 ms | {_verdict(rt.get('round_trip_p99_ms'), 0.5)} |",
        f"| late commands | {_fmt(rt.get('late_pct'))} % (missing "
        f"{_fmt(rt.get('missing_commands'))}) | ≤ 0.1 % | {_verdict(rt.get('late_pct'), 0.1)} |",
        f"| controller compute p50 (callback / policy step) | {_fmt(rt.get('compute_p50_us'))}"
        f" / {_fmt(rt.get('policy_p50_us'))} µs | ≤ 50 µs | "
        f"{_verdict(rt.get('compute_p50_us'), 50)} |",
        f"| recorder log times: rate, period deviation p99 | {_fmt(rt.get('bag_rate_hz'), 6)} Hz,"
        f" {_fmt(rt.get('bag_period_dev_p99_ms'))} ms | 500 ± 5 Hz, ≤ 0.5 ms | |",
        f"| /rfl/voltage per sample (bag) | {_fmt(rt.get('voltage_per_sample'), 5)} | ≥ 0.98 | |",
        "",
    ]
    if results.get("compare"):
        lines += [
            "### Loop variants, side by side",
            "",
            f"{results['settings']['compare_s']:g} s each, interleaved round by round "
            "(medians over the rounds).",
            "",
            "| variant | rate Hz | period dev p99 / max ms | round trip p50 / p99 ms | late % |"
            " compute p50 µs | bag period dev p99 ms |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in results["compare"]:
            lines.append(
                f"| {r['variant']} | {_fmt(r.get('rate_hz'), 6)} | {_fmt(r.get('period_dev_p99_ms'))}"
                f" / {_fmt(r.get('period_dev_max_ms'))} | {_fmt(r.get('round_trip_p50_ms'))} / "
                f"{_fmt(r.get('round_trip_p99_ms'))} | {_fmt(r.get('late_pct'))} | "
                f"{_fmt(r.get('compute_p50_us'))} | {_fmt(r.get('bag_period_dev_p99_ms'))} |"
            )
        lines.append("")
    plat = results.get("platform")
    if plat:
        pd = plat["period_dev_ms"]
        lines += [
            "### Platform baseline",
            "",
            f"A bare Python 500 Hz deadline loop without ROS ({plat['seconds']:g} s, same "
            "sleep-then-busy-wait scheme as the plant): period deviation p50 / p99 / max "
            f"{_fmt(pd['p50'])} / {_fmt(pd['p99'])} / {_fmt(pd['max'])} ms, "
            f"{plat['periods_over_1ms_late']} of {plat['periods']} periods more than 1 ms late. "
            "The graph cannot be steadier than this.",
            "",
        ]
    ls = results.get("lockstep", {})
    lines += [
        "## (b) Lock-step throughput through the whole graph",
        "",
        "lqr/step, plant + reference + controller + recorder in one process (EventsExecutor), "
        f"{results['settings']['lockstep_s']:g} s of simulated time, median of "
        f"{results['settings']['rounds']} runs.",
        "",
        "| samples/s | × real time | goal | |",
        "| --- | --- | --- | --- |",
        f"| {_fmt(ls.get('samples_per_s'), 5)} | {_fmt(ls.get('x_real_time'))} | ≥ 10× | "
        f"{_verdict(ls.get('x_real_time'), 10, True)} |",
        "",
        "## (c) Offline simulation (`simulate_closed_loop`)",
        "",
        "| controller | scenario | × real time, numpy evaluator | × real time, onnxruntime |"
        " max θ difference (deg) | goal |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in results.get("offline", []):
        lines.append(
            f"| {r['controller']} | {r['scenario']} | {_fmt(r['x_real_time_numpy'])} | "
            f"{_fmt(r['x_real_time_onnxruntime'])} | {r['max_abs_theta_diff_deg']:.2g} | ≥ 100× "
            f"{_verdict(r['x_real_time_numpy'], 100, True)} |"
        )
    lines += [
        "",
        "## (d) Controller inference per step",
        "",
        "One regressor vector per call, interleaved rounds, medians.",
        "",
        "| controller | kind | inputs | onnxruntime µs | numpy µs | speed-up | max difference V |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in results.get("inference", []):
        lines.append(
            f"| {r['controller']} | {r['kind']} | {r['inputs']} | {_fmt(r['onnxruntime_us'])} | "
            f"{_fmt(r['numpy_us'])} | {_fmt(r['speedup'])}× | {r['max_abs_diff_v']:.2g} |"
        )
    lines.append("")
    return "\n".join(lines)


def add_bench_parser(sub: Any) -> None:
    """The ``rfl bench`` subcommand."""
    p = sub.add_parser("bench", help="real time, lock-step, offline and inference benchmarks")
    p.add_argument("--out", default="bench", help="folder for results.json")
    p.add_argument("--docs", default="docs/benchmarks.md", help="Markdown table ('' to skip)")
    p.add_argument("--realtime-seconds", type=float, default=30.0)
    p.add_argument("--lockstep-seconds", type=float, default=20.0)
    p.add_argument("--rounds", type=int, default=3, help="repetitions for the medians")
    p.add_argument("--compare", action="store_true",
                   help="also measure the real-time loop variants side by side")
    p.add_argument("--compare-seconds", type=float, default=10.0)
    p.add_argument("--compare-rounds", type=int, default=2)
    p.add_argument("--rt-priority", nargs="?", type=int, const=50, default=0, metavar="PRIO",
                   help="run the bench under SCHED_FIFO (default priority 50); the compare adds "
                   "SCHED_FIFO variants anyway")
    p.add_argument("--compare-all-fifo", action="store_true",
                   help="run every compared variant with SCHED_FIFO (shields them from load)")
    p.add_argument("--inference-calls", type=int, default=20000)
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args: Any) -> int:
    results = run_bench(
        out_dir=args.out, docs=args.docs or None, realtime_s=args.realtime_seconds,
        lockstep_s=args.lockstep_seconds, rounds=args.rounds, compare=args.compare,
        compare_s=args.compare_seconds, compare_rounds=args.compare_rounds,
        rt_priority=args.rt_priority, inference_calls=args.inference_calls,
        compare_all_fifo=args.compare_all_fifo,
        progress=lambda line: print(f"rfl bench: {line}", flush=True),
    )
    rt, ls = results["realtime"], results["lockstep"]
    print(
        f"real time: {rt['rate_hz']} Hz, period dev p99 {rt['period_dev_p99_ms']} ms, round trip "
        f"p99 {rt['round_trip_p99_ms']} ms, late {rt['late_pct']} %; lock-step "
        f"{ls['x_real_time']}x; offline {results['offline'][0]['x_real_time_numpy']}x; "
        f"-> {Path(args.out) / 'results.json'}"
    )
    return 0
