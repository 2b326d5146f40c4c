"""``rfl bench``: the HIL loop measured side by side.

One run measures

(a) real time: ``rfl hil --mode realtime`` for 60 s at 500 Hz through the graph: achieved rate,
    the plant's period deviation and deadline lateness, round trip plant -> controller -> plant
    (publishing sample k to receiving u(k)), late and missing commands, the controller's compute
    time, and the recorder's view (joint_states log times: rate, period deviation; voltages per
    sample). With ``--compare`` also the loop variants (layout, executor, tick source, QoS,
    SCHED_FIFO), interleaved round by round so that they see the same machine load; and, in
    the same run, the floor of these numbers: the graph's shape with callbacks that only
    answer (:mod:`rfl_msgs_tools.bench.echo_floor`);
(b) lock-step throughput through the whole graph (plant, reference, controller, recorder), in
    samples per second and x real time;
(c) offline simulation speed (``simulate_closed_loop``), x real time, numpy evaluator vs
    onnxruntime;
(d) controller inference per step: onnxruntime (``OnnxPolicy.__call__``) vs the numpy forward
    pass of the same ONNX weights (``NumpyOnnxPolicy``), interleaved.

The measurements live in :mod:`rfl_msgs_tools.bench.graph` and :mod:`rfl_msgs_tools.bench.offline`,
the Markdown in :mod:`rfl_msgs_tools.bench.render`. It writes ``bench/results.json`` (with
machine information and the load average at start and end) and the Markdown table
``docs/benchmarks.md``. These are benchmarks, not tests: nothing here asserts a time. Numbers
taken on a loaded machine are only good for the side-by-side ratios; re-run ``rfl bench`` on an
idle machine for the absolute figures.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rfl_msgs_tools.bench.defaults import (
    DEFAULT_CALLBACK_S,
    DEFAULT_COMPARE_ROUNDS,
    DEFAULT_COMPARE_S,
    DEFAULT_DOCS,
    DEFAULT_INFERENCE_CALLS,
    DEFAULT_LOCKSTEP_S,
    DEFAULT_OUT_DIR,
    DEFAULT_PLATFORM_S,
    DEFAULT_REALTIME_S,
    DEFAULT_ROUNDS,
)
from rfl_msgs_tools.bench.echo_floor import bench_echo_floor
from rfl_msgs_tools.bench.goals import GOALS
from rfl_msgs_tools.bench.graph import (
    BENCH_CONTROLLER,
    measure_hil,
    realtime_row,
    realtime_variants,
)
from rfl_msgs_tools.bench.machine import load_average, machine_info
from rfl_msgs_tools.bench.medians import median, median_row
from rfl_msgs_tools.bench.offline import bench_inference, bench_offline, bench_platform
from rfl_msgs_tools.bench.render import render_markdown
from rfl_msgs_tools.hil.options import MODE_LOCKSTEP, MODE_REALTIME, LoopOptions
from rfl_plant_sim.common.realtime import DEFAULT_RT_PRIORITY
from rfl_plant_sim.common.ros_env import claim_process_environment

__all__ = ["run_bench"]

#: The sidecar kinds of the neural controllers start so (``mlp_inverse``, ``mlp_preview`` ...).
NEURAL_KIND_PREFIX = "mlp"
#: Controllers whose offline simulation is timed (the first ones: ``lqr`` first).
OFFLINE_CONTROLLERS = 2
#: Decimals of the lock-step medians.
LOCKSTEP_SAMPLES_DIGITS = 1
LOCKSTEP_FACTOR_DIGITS = 2


def _controllers() -> list[str]:
    """Every shipped controller, the benchmark's own (``lqr``) first."""
    from rfl_inverse_controller.policy.exported import models_dir

    controllers = sorted(p.stem for p in models_dir().glob("*.json"))
    return [BENCH_CONTROLLER] + [c for c in controllers if c != BENCH_CONTROLLER]


def _callbacks(inference: list[dict[str, Any]], seconds: float, work: Path,
               progress: Callable[[str], None]) -> list[dict[str, Any]]:
    """(e): a real-time run of ``seconds`` of each shipped neural controller (by the kinds
    (d) read, ``inference``); the controller node's callback (regressor, policy, publish) and
    policy times per sample.
    """
    rows = []
    for name, kind in ((r["controller"], r["kind"]) for r in inference):
        if not kind.startswith(NEURAL_KIND_PREFIX):
            continue
        progress(f"(e) controller callback in real time: {name}, {seconds:g} s")
        r = measure_hil(MODE_REALTIME, seconds, LoopOptions(), work, f"cb_{name}", name)
        row = realtime_row(name, r)
        ctrl = (r.get("stats") or {}).get("controller") or {}
        rows.append({"controller": name, "kind": kind,
                     "callback_p50_us": row["compute_p50_us"],
                     "callback_p99_us": (ctrl.get("compute_us") or {}).get("p99"),
                     "policy_p50_us": row["policy_p50_us"],
                     "round_trip_p99_ms": row["round_trip_p99_ms"],
                     "late_pct": row["late_pct"]})
    return rows


def _lockstep(seconds: float, rounds: int, work: Path) -> dict[str, Any]:
    """(b): ``rounds`` lock-step runs of ``seconds`` each, and their medians."""
    lock = [measure_hil(MODE_LOCKSTEP, seconds, LoopOptions(), work, f"ls{i}")
            for i in range(rounds)]
    return {
        "runs": [{k: v for k, v in r.items() if k != "stats"} for r in lock],
        "samples_per_s": round(median([r["samples_per_s"] for r in lock]),
                               LOCKSTEP_SAMPLES_DIGITS),
        "x_real_time": round(median([r["x_real_time"] for r in lock]), LOCKSTEP_FACTOR_DIGITS),
    }


def _compare(variants: Any, seconds: float, rounds: int, work: Path,
             progress: Callable[[str], None]) -> list[dict[str, Any]]:
    """(a), side by side: every real-time variant once a round, interleaved; the medians."""
    rows: dict[str, list[dict[str, Any]]] = {name: [] for name, _ in variants}
    for round_ in range(rounds):
        for i, (name, opts) in enumerate(variants):
            progress(f"(a) compare round {round_ + 1}/{rounds}: {name}")
            r = measure_hil(MODE_REALTIME, seconds, opts, work, f"cmp{round_}_{i}")
            rows[name].append(realtime_row(name, r))
    return [median_row(name, rs) for name, rs in rows.items()]


def _write(results: dict[str, Any], out_dir: str | Path, docs: str | Path | None) -> None:
    """``out_dir/results.json`` and, unless ``docs`` is None, the Markdown page."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.json").write_text(json.dumps(results, indent=2, default=str) + "\n")
    if docs:
        Path(docs).parent.mkdir(parents=True, exist_ok=True)
        Path(docs).write_text(render_markdown(results))


def run_bench(
    out_dir: str | Path = DEFAULT_OUT_DIR,
    docs: str | Path | None = DEFAULT_DOCS,
    realtime_s: float = DEFAULT_REALTIME_S,
    lockstep_s: float = DEFAULT_LOCKSTEP_S,
    rounds: int = DEFAULT_ROUNDS,
    compare: bool = False,
    compare_s: float = DEFAULT_COMPARE_S,
    compare_rounds: int = DEFAULT_COMPARE_ROUNDS,
    rt_priority: int = 0,
    compare_all_fifo: bool = False,
    platform_s: float = DEFAULT_PLATFORM_S,
    inference_calls: int = DEFAULT_INFERENCE_CALLS,
    callback_s: float = DEFAULT_CALLBACK_S,
    progress: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run (a)-(e) and write ``out_dir/results.json`` and ``docs``; returns the results.

    Parameters
    ----------
    out_dir
        Folder for ``results.json``.
    docs
        The Markdown file to write, or None.
    realtime_s, lockstep_s, compare_s, platform_s
        Lengths of the real-time run, of each lock-step run, of each compared variant's run
        and of the platform baseline, s.
    rounds, compare_rounds
        Repetitions for the medians, and of the compared variants.
    compare
        Also measure the real-time loop variants side by side.
    rt_priority
        SCHED_FIFO priority of the whole bench (0: off).
    compare_all_fifo
        Run every compared variant with SCHED_FIFO.
    inference_calls
        Calls per inference round.
    callback_s
        Length of each neural controller's real-time run for (e), s.
    progress
        Called with a line per step.
    """
    claim_process_environment()  # a free domain of this host, held until the process ends
    from rfl_plant_sim.common.realtime import (
        current_scheduling,
        restore_scheduling,
        try_realtime_priority,
    )

    controllers, saved_scheduling = _controllers(), current_scheduling()
    results: dict[str, Any] = {"machine": machine_info(), "goals": GOALS, "settings": {
        "realtime_s": realtime_s, "lockstep_s": lockstep_s, "rounds": rounds,
        "compare": compare, "compare_s": compare_s, "rt_priority": rt_priority,
        "compare_all_fifo": compare_all_fifo, "callback_s": callback_s,
    }}
    if rt_priority:  # the whole bench (and the graphs it runs in-process) under SCHED_FIFO
        results["settings"]["sched_fifo"] = try_realtime_priority(rt_priority, progress)
    work = Path(tempfile.mkdtemp(prefix="rfl_bench_"))
    try:
        progress(f"platform baseline: a bare Python 500 Hz deadline loop, no ROS, {platform_s:g} s")
        results["platform"] = bench_platform(platform_s)
        progress("(d) controller inference per step: onnxruntime vs numpy")
        results["inference"] = bench_inference(controllers, inference_calls, rounds)
        progress("(c) offline simulation speed")
        results["offline"] = bench_offline(controllers[:OFFLINE_CONTROLLERS], rounds)
        progress(f"(b) lock-step throughput through the graph, {lockstep_s:g} s x {rounds}")
        results["lockstep"] = _lockstep(lockstep_s, rounds, work)
        progress(f"(a) real time, {realtime_s:g} s at 500 Hz")
        main = LoopOptions(rt_priority=rt_priority)
        rt = measure_hil(MODE_REALTIME, realtime_s, main, work, "rt")
        results["realtime"] = {"options": main.__dict__, **realtime_row("rfl hil defaults", rt),
                               "stats": rt["stats"], "bag": rt["bag"]}
        progress(f"(a) the floor: the graph with callbacks that only answer, {realtime_s:g} s")
        results["realtime_floor"] = bench_echo_floor(realtime_s)
        results["callbacks"] = _callbacks(results["inference"], callback_s, work, progress)
        if compare:
            variants = realtime_variants(rt_priority or DEFAULT_RT_PRIORITY, compare_all_fifo)
            results["compare"] = _compare(variants, compare_s, compare_rounds, work, progress)
    finally:
        shutil.rmtree(work, ignore_errors=True)
        restore_scheduling(saved_scheduling)
    results["machine"]["load_average_end"] = load_average()
    _write(results, out_dir, docs)
    return results
