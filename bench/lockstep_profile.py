#!/usr/bin/env python3
"""Where the microseconds of a lock-step sample go, and the floor rclpy sets here.

Three measurements, side by side in one run (one process, rclpy's EventsExecutor, as
``rfl hil`` runs lock-step by default):

1. **The graph**: ``rfl hil`` lock-step runs of the LQR on the step scenario (plant,
   reference, controller and recorder), µs per sample from the run's wall time, median of
   ``--rounds``.
2. **The same run under cProfile**, from the plant's start to the end of the recorder's drain
   (not the start-up, not the summary): the time of each part of a sample, by where it is spent:
   the rclpy executor's own C++ (taking messages, waking, dispatching), publishing
   (serialisation and the DDS write), and the Python of each node (plant stepping and
   supervision, controller regressor and policy, reference, recorder and its MCAP writer,
   the wire checks, rclpy's Python). The profiler slows Python down, so the shares are quoted
   against the unprofiled time per sample.
3. **The floor**: a graph of the same shape whose callbacks do nothing but answer, with the
   same message types, raw subscriptions where the real graph has them and the same QoS:
   per sample 4 publishes of CDR bytes serialised once and 8 deliveries (joint states to the
   controller and the recorder, /clock to the reference node and the recorder, the reference
   to the controller and the recorder, the command to the plant and the recorder). No Python
   work can make the real graph faster than this; a two-node ping-pong gives the cost of one
   publish and delivery.

Writes ``bench/results/lockstep_profile.json``; ``docs/benchmarks_lockstep.md`` quotes it.
``python bench/lockstep_profile.py [--seconds 20] [--rounds 3]`` from the repo root with the
virtual environment active.
"""

from __future__ import annotations

import argparse
import cProfile
import datetime as dt
import json
import os
import platform
import pstats
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from rfl_msgs_tools.bench.goals import GOALS
from rfl_plant_sim.common.markdown import markdown_grid

ROOT = Path(__file__).resolve().parent.parent
#: The real-time factor goal of a lock-step run in one process (``rfl bench``'s).
GOAL_X_REAL_TIME = GOALS["lockstep_x_real_time"]
#: The sample period, s.
DT_S = 0.002
#: Where a profiled function's own time goes, by the first matching part of its file path
#: (the rest is "other Python").
PARTS = (
    # plant/ and plant_node/
    ("plant (stepping, supervision, publishing)", ("rfl_plant_sim/plant",)),
    ("controller (regressor, policy, publishing)", ("rfl_inverse_controller/",)),
    ("reference node", ("rfl_reference/",)),
    ("recorder and its MCAP writer", ("recorder_node.py", "rfl_msgs_tools/bag/", "mcap/")),
    ("wire checks and shared helpers", ("rfl_plant_sim/common/",)),
    ("rclpy's Python", ("rclpy/",)),
    ("launcher (rfl hil)", ("rfl_msgs_tools/hil/",)),
)

#: The parts that are rclpy's own: its executor's C++, publishing, its Python.
RCLPY_PARTS = ("rclpy executor C++ (take, wake, dispatch)", "publish (serialise, DDS write)",
               "rclpy's Python")


def run_graph(seconds: float, work: Path, tag: str, profile: cProfile.Profile | None = None,
              layout: str = "single") -> dict:
    """One ``rfl hil`` lock-step run in ``layout``; its samples and wall time (optionally
    profiled, in the single layout).
    """
    import rfl_msgs_tools.hil.inprocess as inprocess
    from rfl_msgs_tools.hil.options import LoopOptions
    from rfl_msgs_tools.hil.request import HilRequest
    from rfl_msgs_tools.hil.runner import run_hil

    bag = work / tag
    request = HilRequest("lqr", "step", "lockstep", bag, duration_s=seconds,
                         loop=LoopOptions(layout=layout))
    if profile is None:
        summary = run_hil(request)
    else:  # the samples only: from the plant's start to the end of the drain
        summarize = inprocess.summarize_run

        def stop_profile(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            profile.disable()
            return summarize(*args, **kwargs)

        inprocess.summarize_run = stop_profile
        try:
            summary = run_hil(request, on_start=lambda line: line.startswith("running ")
                              and profile.enable())
        finally:
            inprocess.summarize_run = summarize
    shutil.rmtree(bag, ignore_errors=True)
    return {"samples": summary.samples, "wall_s": summary.wall_s,
            "us_per_sample": summary.wall_s / summary.samples * 1e6,
            "x_real_time": summary.real_time_factor}


def attribute(profile: cProfile.Profile, samples: int) -> dict[str, float]:
    """Own time per sample (µs) of each part, from a profile of ``samples`` samples."""
    stats = pstats.Stats(profile)
    parts: dict[str, float] = {name: 0.0 for name, _ in PARTS}
    parts.update({name: 0.0 for name in RCLPY_PARTS[:2]})
    parts.update({"other Python": 0.0, "other C (numpy, onnx, builtins)": 0.0})
    for (path, _line, func), (_cc, _nc, tottime, _ct, _callers) in stats.stats.items():
        us = tottime / samples * 1e6
        if path == "~":  # a builtin: C code called from Python
            if "spin" in func:
                parts[RCLPY_PARTS[0]] += us
            elif "publish" in func:
                parts[RCLPY_PARTS[1]] += us
            else:
                parts["other C (numpy, onnx, builtins)"] += us
            continue
        for name, needles in PARTS:
            if any(n in path for n in needles):
                parts[name] += us
                break
        else:
            parts["other Python"] += us
    return parts


def floor_graph(samples: int) -> dict:
    """The graph's shape with callbacks that only answer: µs per sample."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from rfl_plant_sim.common.qos import command_qos, loop_qos

    context = rclpy.Context()
    rclpy.init(context=context)
    qos, cmd_qos = loop_qos("reliable", True), command_qos("reliable", True)
    make = lambda name: rclpy.create_node(name, context=context)  # noqa: E731
    plant, ref, ctrl, rec = (make(n) for n in ("fl_plant", "fl_ref", "fl_ctrl", "fl_rec"))
    state_pub = plant.create_publisher(JointState, "/fl/joint_states", qos)
    clock_pub = plant.create_publisher(Clock, "/fl/clock", qos)
    ref_pub = ref.create_publisher(JointState, "/fl/reference", qos)
    volt_pub = ctrl.create_publisher(Float64, "/fl/voltage", cmd_qos)
    # the messages as CDR bytes, serialised once: publishing them costs rclpy's publish alone
    state, reference = JointState(), JointState()
    state.position = [0.0, 0.0]
    state.velocity = [0.0, 0.0]
    state.effort = [0.0, 0.0]
    reference.position = [0.0]
    state, clock, reference, volt = (serialize_message(m)
                                     for m in (state, Clock(), reference, Float64()))
    count = {"k": 0, "state": False, "ref": False}
    done = rclpy.task.Future()

    def step() -> None:
        count["k"] += 1
        if count["k"] >= samples:
            done.set_result(True)
            return
        clock_pub.publish(clock)
        state_pub.publish(state)

    def on_volt(_raw: bytes) -> None:
        step()

    def answer() -> None:
        if count["state"] and count["ref"]:
            count["state"] = count["ref"] = False
            volt_pub.publish(volt)

    def on_state(_raw: bytes) -> None:
        count["state"] = True
        answer()

    def on_ref(_raw: bytes) -> None:
        count["ref"] = True
        answer()

    plant.create_subscription(Float64, "/fl/voltage", on_volt, cmd_qos, raw=True)
    ref.create_subscription(Clock, "/fl/clock", lambda _m: ref_pub.publish(reference), qos)
    ctrl.create_subscription(JointState, "/fl/joint_states", on_state, qos, raw=True)
    ctrl.create_subscription(JointState, "/fl/reference", on_ref, qos, raw=True)
    for topic, kind, q in (("/fl/joint_states", JointState, qos), ("/fl/clock", Clock, qos),
                           ("/fl/reference", JointState, qos), ("/fl/voltage", Float64, cmd_qos)):
        rec.create_subscription(kind, topic, lambda _raw: None, q, raw=True)
    executor = EventsExecutor(context=context)
    for node in (plant, ref, ctrl, rec):
        executor.add_node(node)
    deadline = time.monotonic() + 10.0
    while state_pub.get_subscription_count() < 2 or volt_pub.get_subscription_count() < 2 or \
            clock_pub.get_subscription_count() < 2 or ref_pub.get_subscription_count() < 2:
        executor.spin_once(timeout_sec=0.01)
        if time.monotonic() > deadline:
            raise RuntimeError("the floor graph did not connect")
    t0 = time.perf_counter()
    step()
    executor.spin_until_future_complete(done, timeout_sec=600.0)
    wall = time.perf_counter() - t0
    executor.shutdown()
    rclpy.try_shutdown(context=context)
    return {"samples": count["k"], "us_per_sample": wall / count["k"] * 1e6}


def ping_pong(messages: int) -> dict:
    """Two nodes bouncing one Float64: µs per publish and delivery."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64

    from rfl_plant_sim.common.qos import command_qos

    context = rclpy.Context()
    rclpy.init(context=context)
    qos = command_qos("reliable", True)
    a, b = (rclpy.create_node(n, context=context) for n in ("pp_a", "pp_b"))
    pub_a = a.create_publisher(Float64, "/pp/ab", qos)
    pub_b = b.create_publisher(Float64, "/pp/ba", qos)
    msg = Float64()
    count = {"n": 0}
    done = rclpy.task.Future()

    def bounce(pub):  # noqa: ANN001, ANN202
        def on(_raw: bytes) -> None:
            count["n"] += 1
            if count["n"] >= messages:
                if not done.done():
                    done.set_result(True)
                return
            pub.publish(msg)
        return on

    b.create_subscription(Float64, "/pp/ab", bounce(pub_b), qos, raw=True)
    a.create_subscription(Float64, "/pp/ba", bounce(pub_a), qos, raw=True)
    executor = EventsExecutor(context=context)
    executor.add_node(a)
    executor.add_node(b)
    while pub_a.get_subscription_count() < 1 or pub_b.get_subscription_count() < 1:
        executor.spin_once(timeout_sec=0.01)
    t0 = time.perf_counter()
    pub_a.publish(msg)
    executor.spin_until_future_complete(done, timeout_sec=600.0)
    wall = time.perf_counter() - t0
    executor.shutdown()
    rclpy.try_shutdown(context=context)
    return {"messages": count["n"], "us_per_message": wall / count["n"] * 1e6}


def render_doc(result: dict, out: Path) -> str:
    """docs/benchmarks_lockstep.md from a result."""
    m = result["machine"]
    source = out.relative_to(ROOT) if out.is_relative_to(ROOT) else out
    goal_us = result["goal_us_per_sample"]
    floor_us = result["floor_us_per_sample"]
    rows = sorted(result["parts_us_per_sample_scaled"].items(), key=lambda kv: -kv[1])
    scaled = result["parts_us_per_sample_scaled"]
    rclpy_us = sum(scaled[name] for name in RCLPY_PARTS)
    ours = [(name, us) for name, us in rows if name not in RCLPY_PARTS and us >= 0.5]
    ours_us = sum(scaled.values()) - rclpy_us
    met = result["graph_us_per_sample"] <= goal_us
    goal_line = (
        f"Even with no work of ours in the callbacks, a sample of this graph costs "
        f"{floor_us:.0f} µs here, {floor_us / goal_us:.2f}× the {goal_us:.0f} µs that "
        f"{result['goal_x_real_time']:g}× real time allows: the goal is beyond rclpy on this host."
        if floor_us > goal_us else
        f"The floor leaves {goal_us - floor_us:.0f} µs of the goal's {goal_us:.0f} µs per "
        f"sample to the nodes' own work; they take {result['graph_us_per_sample'] - floor_us:.0f}"
        f" µs: the goal is {'met' if met else 'missed'}.")
    lines = [
        "# Lock-step profile (`bench/lockstep_profile.py`)",
        "",
        f"Generated by `bench/lockstep_profile.py --seconds {result['seconds']:g} --rounds "
        f"{result['rounds']}`; raw data in `{source}`. rclpy's EventsExecutor, "
        f"{m['cpus']} cores ({m['matmul_gflops']:.0f} GFLOP/s in a float64 matmul), Python "
        f"{m['python']}, load average {m['load_avg_start'][0]:.2f} at start and "
        f"{m['load_avg_end'][0]:.2f} at the end. The four measurements alternate, round by "
        "round, and the medians are quoted.",
        "",
        *markdown_grid(("measurement", "µs per sample", "× real time"), [
            ("`rfl hil` lock-step, LQR on the step (plant, reference, controller, recorder in "
             "one process)",
             f"{result['graph_us_per_sample']:.1f}", f"{result['graph_x_real_time']:.1f}"),
            ("the same with `--layout multi` (each node a process of its own)",
             f"{result['multi_us_per_sample']:.1f}", f"{result['multi_x_real_time']:.1f}"),
            ("the floor: the single layout's graph, callbacks that only answer (4 publishes, "
             "8 deliveries)", f"{floor_us:.1f}", f"{result['floor_x_real_time']:.1f}"),
            (f"the goal, ≥ {result['goal_x_real_time']:g}× real time in one process",
             f"{goal_us:.0f}", f"{result['goal_x_real_time']:g}"),
        ], "lrr"),
        "",
        f"One publish and its delivery between two nodes (a Float64 ping-pong): "
        f"{result['ping_pong_us_per_message']:.1f} µs.",
        "",
        "## Where a sample's time goes",
        "",
        "Own time per sample under cProfile, scaled to the unprofiled time per sample (the "
        f"profiler's slow-down spread evenly; profiled {result['profiled_us_per_sample']:.0f} "
        "µs per sample). cProfile slows a Python call more than C work, so the shares of the "
        "Python parts read high and those of rclpy's C++ low.",
        "",
        *markdown_grid(("part", "µs per sample"),
                       [*((name, f"{us:.1f}") for name, us in rows),
                        ("**total**", f"**{sum(v for _, v in rows):.1f}**")], "lr"),
        "",
        "## What it shows",
        "",
        f"- rclpy's own part of a sample (its executor, publishing and Python) is "
        f"{rclpy_us:.0f} µs; the floor graph, measured on its own, {floor_us:.0f} µs. "
        + goal_line,
        f"- The bench's own code (its Python and the numpy it calls) is the other "
        f"{ours_us:.0f} µs: " + ", ".join(f"{name} {us:.0f}" for name, us in ours) + ".",
        "- Cuts made: in lock-step the recorder hands each chunk's messages to the MCAP "
        "writer together when it finishes the chunk, where its per-message Python runs warm; "
        "the plant and the reference node publish their JointStates as CDR bytes "
        "(`rfl_plant_sim.common.cdr.JointStateEncoder`: rclpy's message conversion cost 10 µs "
        "a message); the controller reads a preview of consecutive reference samples as a view "
        "of one array instead of a list built from a dict; the publisher binding compares the "
        "bound GID as rclpy hands it before anything else, so the common case is one "
        "dictionary lookup and one comparison.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated time per run")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", default=str(ROOT / "bench" / "results" /
                                              "lockstep_profile.json"))
    parser.add_argument("--doc", default=str(ROOT / "docs" / "benchmarks_lockstep.md"))
    args = parser.parse_args(argv)
    from rfl_msgs_tools.bench.machine import matmul_gflops
    from rfl_plant_sim.common.ros_env import claim_process_environment

    claim_process_environment()  # a free domain of this host unless ROS_DOMAIN_ID is set
    samples = int(round(args.seconds / DT_S))
    work = Path(tempfile.mkdtemp(prefix="rfl_lockstep_profile_"))
    load_start = os.getloadavg()
    graph, multi, floor, pong = [], [], [], []
    for i in range(args.rounds):  # interleaved, so a load change hits all three alike
        print(f"round {i + 1}/{args.rounds}: graph, multi, floor, ping-pong", flush=True)
        graph.append(run_graph(args.seconds, work, f"g{i}"))
        multi.append(run_graph(args.seconds, work, f"m{i}", layout="multi"))
        floor.append(floor_graph(samples))
        pong.append(ping_pong(2 * samples))
    profile = cProfile.Profile()
    print("profiled graph run", flush=True)
    profiled = run_graph(args.seconds, work, "profiled", profile)
    shutil.rmtree(work, ignore_errors=True)
    parts = attribute(profile, profiled["samples"])
    graph_us = statistics.median(r["us_per_sample"] for r in graph)
    multi_us = statistics.median(r["us_per_sample"] for r in multi)
    floor_us = statistics.median(r["us_per_sample"] for r in floor)
    pong_us = statistics.median(r["us_per_message"] for r in pong)
    profiled_total = sum(parts.values())
    scale = graph_us / profiled_total  # the profiler's slow-down, spread evenly
    result = {
        "benchmark": "lockstep_profile",
        "utc": dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ"),
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "cpus": os.cpu_count(), "load_avg_start": load_start,
                    "load_avg_end": os.getloadavg(), "matmul_gflops": matmul_gflops()},
        "seconds": args.seconds, "rounds": args.rounds,
        "graph_us_per_sample": graph_us,
        "graph_x_real_time": DT_S * 1e6 / graph_us,
        "multi_us_per_sample": multi_us,
        "multi_x_real_time": DT_S * 1e6 / multi_us,
        "floor_us_per_sample": floor_us,
        "floor_x_real_time": DT_S * 1e6 / floor_us,
        "ping_pong_us_per_message": pong_us,
        "goal_x_real_time": GOAL_X_REAL_TIME,
        "goal_us_per_sample": DT_S * 1e6 / GOAL_X_REAL_TIME,
        "profiled_us_per_sample": profiled["us_per_sample"],
        "parts_us_per_sample_profiled": parts,
        "parts_us_per_sample_scaled": {k: v * scale for k, v in parts.items()},
        "runs": {"graph": graph, "multi": multi, "floor": floor, "ping_pong": pong},
    }
    out = Path(args.out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    Path(args.doc).write_text(render_doc(result, out), encoding="utf-8")
    print(f"graph {graph_us:.1f} µs/sample ({result['graph_x_real_time']:.1f}× real time); "
          f"multi {multi_us:.1f} µs/sample; floor {floor_us:.1f} µs/sample "
          f"({result['floor_x_real_time']:.1f}×); one publish + "
          f"delivery {pong_us:.1f} µs; goal {result['goal_us_per_sample']:.0f} µs/sample")
    for name, us in sorted(result["parts_us_per_sample_scaled"].items(), key=lambda kv: -kv[1]):
        print(f"  {us:7.1f} µs  {name}")
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
