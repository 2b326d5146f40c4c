"""The real-time side of ``rfl hil`` (issue 5): loop options and the multi-process layout.

Layouts
-------
``single``
    Plant, reference, controller and recorder in the ``rfl hil`` process on one executor
    (rclpy's EventsExecutor by default). The plant's tick runs from the same loop that spins the
    executor (absolute ``perf_counter`` deadlines), so nothing competes for the GIL.
``multi``
    The plant and the controller run as their own processes (``python -m
    rfl_plant_sim.plant_node`` and ``python -m rfl_inverse_controller.controller_node``, the
    executables ``ros2 run`` starts); reference and recorder stay in the ``rfl hil`` process.
    Each process has its own interpreter and GIL, so the recorder's bag writes cannot delay
    the plant's tick. Lock-step works the same way (the handshake runs over DDS).

docs/realtime.md holds the measurements behind the defaults.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

__all__ = ["LAYOUTS", "LoopOptions", "run_hil_processes", "write_stats_json"]

LAYOUTS = ("single", "multi")
#: How long a child process gets to exit after SIGINT before it is killed, s.
CHILD_STOP_TIMEOUT_S = 10.0
#: Re-send the start request this often until the first sample arrives, s.
START_RETRY_S = 0.5


@dataclass(frozen=True)
class LoopOptions:
    """How ``rfl hil`` runs the loop. ``None`` leaves a node parameter to its params file or default.

    Attributes
    ----------
    layout
        ``single`` or ``multi`` (see the module docstring).
    executor
        ``events`` or ``single`` (rclpy SingleThreadedExecutor), for every executor of the run.
    tick_source
        ``loop`` (absolute perf_counter deadlines) or ``timer`` (an rclpy wall timer).
    reliability
        QoS reliability of joint_states/voltage in real time: ``reliable`` or ``best_effort``.
    rt_priority
        SCHED_FIFO priority (0: off) of the ``rfl hil`` process and, in ``multi``, of the plant
        and controller processes; falls back with one log line.
    backend
        Controller inference: ``onnxruntime`` or ``numpy`` (the same ONNX weights).
    """

    layout: str = "single"
    executor: str = "events"
    tick_source: str | None = None
    reliability: str | None = None
    rt_priority: int = 0
    backend: str | None = None

    def check(self) -> None:
        """Raise ValueError on an unknown choice."""
        from rfl_inverse_controller.policy.numpy_eval import BACKENDS
        from rfl_plant_sim.common.realtime import EXECUTORS, RELIABILITIES, TICK_SOURCES

        for name, value, allowed in (
            ("layout", self.layout, LAYOUTS),
            ("executor", self.executor, EXECUTORS),
            ("tick_source", self.tick_source, (None, *TICK_SOURCES)),
            ("reliability", self.reliability, (None, *RELIABILITIES)),
            ("backend", self.backend, (None, *BACKENDS)),
        ):
            if value not in allowed:
                raise ValueError(f"{name} must be one of {[a for a in allowed if a]}, got {value!r}")
        if not 0 <= int(self.rt_priority) <= 99:
            raise ValueError(f"rt_priority must be 0..99, got {self.rt_priority}")

    def apply(self, files: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        """``files`` (node -> parameters) with these options set on the nodes they concern."""
        out = {node: dict(params) for node, params in files.items()}

        def put(node: str, **params: Any) -> None:
            given = {k: v for k, v in params.items() if v is not None}
            if given:
                out.setdefault(node, {}).update(given)

        put("rfl_plant", executor=self.executor, tick_source=self.tick_source,
            reliability=self.reliability, rt_priority=self.rt_priority or None)
        put("rfl_controller", executor=self.executor, reliability=self.reliability,
            backend=self.backend, rt_priority=self.rt_priority or None)
        put("rfl_reference", reliability=self.reliability)
        put("rfl_recorder", reliability=self.reliability)
        return out


def _spawn(module: str, params: list[Path]) -> subprocess.Popen:
    args = [sys.executable, "-m", module, "--ros-args"]
    for path in params:
        args += ["--params-file", str(path)]
    return subprocess.Popen(args, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(CHILD_STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return int(proc.returncode)


def write_stats_json(path: str | Path | None, summary: Any) -> None:
    """``rfl hil --stats-json``: the loop statistics of a run, with the run's identity."""
    if path is None:
        return
    data = {
        "bag": summary.bag, "controller": summary.controller, "scenario": summary.scenario,
        "mode": summary.mode, "samples": summary.samples, "wall_s": summary.wall_s,
        "real_time_factor": summary.real_time_factor, **(summary.stats or {}),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2, default=str) + "\n")


def run_hil_processes(
    controller: str,
    scenario: str,
    mode: str,
    out: str | Path,
    duration_s: float | None = None,
    params_file: str | Path | None = None,
    scenarios_file: str | Path | None = None,
    model_file: str | Path | None = None,
    compression: str = "none",
    progress: Callable[[str], None] | None = None,
    alpha_limit_rad: float | None = None,
    on_start: Callable[[str], None] | None = None,
    loop: LoopOptions | None = None,
    stats_json: str | Path | None = None,
) -> Any:
    """:func:`rfl_msgs_tools.hil.inprocess.run_hil` with ``layout: multi`` (see the module docstring).

    Plant and controller run as processes (their parameters: the params file, then rfl hil's
    settings); the reference node and the recorder run here. Returns a ``HilSummary``.
    """
    import math

    import numpy as np
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from rfl_inverse_controller.policy.exported import OnnxPolicy, resolve_controller
    from rfl_msgs_tools.bag.io import read_run
    from rfl_msgs_tools.hil import inprocess as hil
    from rfl_msgs_tools.recorder_node import RecorderNode
    from rfl_plant_sim.common.node_main import init_rclpy
    from rfl_plant_sim.common.realtime import make_executor
    from rfl_plant_sim.common.wire import (
        CLOCK_TOPIC,
        CONTROLLER_STATS_TOPIC,
        JOINT_STATES_TOPIC,
        LOOP_STATS_TOPIC,
        PLANT_START_TOPIC,
        VOLTAGE_TOPIC,
    )
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path
    from rfl_reference.reference_node import ReferenceNode
    from rfl_reference.scenarios import load_scenario

    loop = loop or LoopOptions(layout="multi")
    loop.check()
    if mode not in hil.MODES:
        raise hil.HilError(f"mode must be one of {hil.MODES}, got {mode!r}")
    out = Path(out)
    if out.exists():
        raise hil.HilError(f"{out}: already exists; choose a new bag directory")
    sidecar_path = resolve_controller(controller)
    sidecar = OnnxPolicy(sidecar_path).sidecar
    scen = load_scenario(scenario, scenarios_file)
    model_path = str(model_file or paper_model_path())
    model = load_model_file(model_path)
    duration = scen.duration_s if duration_s is None else float(duration_s)
    if int(round(duration / model.dt)) < 1:
        raise hil.HilError(f"duration {duration} s holds no sample of {model.dt} s")
    files = loop.apply(hil.load_node_parameters(params_file))
    lockstep = mode == "lockstep"
    lead = sidecar.regressor.max_lead
    shared = files.get("**", {})
    plant_params = {**shared, **files.get("rfl_plant", {}), "model_file": model_path,
                    "mode": mode, "duration_s": duration, "autostart": False,
                    "shutdown_when_done": False, "min_subscribers": 2 if lockstep else 3}
    if alpha_limit_rad is not None:
        plant_params["alpha_limit_rad"] = alpha_limit_rad
    ctrl_params = {**shared, **files.get("rfl_controller", {}),
                   "controller": str(sidecar_path), "mode": mode, "dt_s": model.dt,
                   "min_command_subscribers": 2}  # plant and recorder (node docstring)

    context = rclpy.Context()
    init_rclpy(context=context)
    stop: dict[str, Any] = {"signal": None}

    def on_signal(signum: int, _frame: object) -> None:
        stop["signal"] = signum

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes: list[Any] = []
    recorder = None
    procs: list[subprocess.Popen] = []
    from rfl_plant_sim.common.realtime import (
        current_scheduling,
        restore_scheduling,
        try_realtime_priority,
    )

    saved_scheduling = current_scheduling()
    if loop.rt_priority:
        try_realtime_priority(loop.rt_priority, lambda line: print(f"rfl hil: {line}"))
    executor = make_executor(loop.executor, context)
    tmp = tempfile.TemporaryDirectory(prefix="rfl_hil_")
    latest: dict[str, Any] = {"plant": None, "controller": None, "final": None}
    try:
        recorder = RecorderNode(context=context, parameter_overrides=hil._overrides(
            "rfl_recorder",
            {"output": str(out), "lockstep": lockstep, "use_sim_time": False,
                 "clock_source": "clock_topic" if lockstep else "node",
             "compression": compression, "wait_for_commands": True},
            files,
        ))
        nodes.append(recorder)
        reference = ReferenceNode(context=context, parameter_overrides=hil._overrides(
            "rfl_reference",
            {"scenario": scenario, "scenarios_file": str(scenarios_file or ""),
             "preview_s": lead * model.dt, "dt_s": model.dt, "mode": mode},
            files,
        ))
        nodes.append(reference)
        monitor = Node("rfl_hil_monitor", context=context)
        nodes.append(monitor)
        stats_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                               reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)

        def on_plant(msg: String) -> None:
            data = json.loads(msg.data)
            latest["plant"] = data
            if data.get("final"):
                latest["final"] = data

        def on_controller(msg: String) -> None:
            latest["controller"] = json.loads(msg.data)

        monitor.create_subscription(String, LOOP_STATS_TOPIC, on_plant, stats_qos)
        monitor.create_subscription(String, CONTROLLER_STATS_TOPIC, on_controller, stats_qos)
        start_pub = monitor.create_publisher(String, PLANT_START_TOPIC, 10)
        for node in nodes:
            executor.add_node(node)

        ours = Path(tmp.name) / "params.yaml"
        ours.write_text(yaml.safe_dump({
            "rfl_plant": {"ros__parameters": plant_params},
            "rfl_controller": {"ros__parameters": ctrl_params},
        }))
        procs.append(_spawn("rfl_inverse_controller.controller_node", [ours]))
        procs.append(_spawn("rfl_plant_sim.plant_node", [ours]))
        expected = [
            (JOINT_STATES_TOPIC, 1, 2 if lockstep else 3),
            (VOLTAGE_TOPIC, 1, 2),
        ]
        if lockstep:
            expected.append((CLOCK_TOPIC, 1, 2))

        def connected() -> bool:
            return (
                reference.pub.get_subscription_count() >= 2
                and start_pub.get_subscription_count() >= 1
                and all(monitor.count_publishers(t) >= npub and monitor.count_subscribers(t) >= nsub
                        for t, npub, nsub in expected)
            )

        def check_children(when: str) -> None:
            for p in procs:
                if p.poll() is not None:
                    raise hil.HilError(f"a node process exited {when} with code {p.returncode}")

        deadline = time.monotonic() + hil.DISCOVERY_TIMEOUT_S
        while stop["signal"] is None and not connected():
            check_children("at start")
            if time.monotonic() > deadline:
                raise hil.HilError(
                    f"the graph did not connect within {hil.DISCOVERY_TIMEOUT_S:g} s"
                )
            executor.spin_once(timeout_sec=hil.SPIN_TIMEOUT_S)
        from rfl_plant_sim.common.realtime import freeze_gc

        freeze_gc()
        t_start = time.monotonic()
        t_end = t_start
        if stop["signal"] is None and on_start is not None:
            on_start(f"running {sidecar.name}/{scen.name} {mode} for {duration:g} s -> {out} "
                     "(plant and controller in their own processes)")
        last_request = -math.inf
        last_count, last_change = -1, t_start
        while stop["signal"] is None and latest["final"] is None:
            now = time.monotonic()
            count = recorder.counts.get(JOINT_STATES_TOPIC, 0)
            if count == 0 and now - last_request >= START_RETRY_S:
                start_pub.publish(String(data="start"))
                last_request = now
            executor.spin_once(timeout_sec=hil.SPIN_TIMEOUT_S)
            if count != last_count:
                last_count, last_change = count, now
            elif count > 0 and lockstep and now - last_change > hil.STALL_TIMEOUT_S:
                raise hil.HilError(
                    f"lock-step stalled after {count} samples: no progress for "
                    f"{hil.STALL_TIMEOUT_S:g} s (is the controller alive?)"
                )
            check_children("during the run")
        t_end = time.monotonic()
        final = latest["final"] or latest["plant"] or {}
        samples = int(final.get("samples", 0))
        drain_until = time.monotonic() + hil.DRAIN_TIMEOUT_S
        while time.monotonic() < drain_until and (
            recorder.counts.get(JOINT_STATES_TOPIC, 0) < samples
            or (lockstep and recorder.counts.get(VOLTAGE_TOPIC, 0) < samples)
        ):
            executor.spin_once(timeout_sec=hil.SPIN_TIMEOUT_S)
        # The controller reports once per stats period: wait briefly for its last report.
        wait_until = time.monotonic() + 1.5
        sent = (latest["controller"] or {}).get("commands_sent", 0)
        while time.monotonic() < wait_until and sent < samples and stop["signal"] is None:
            executor.spin_once(timeout_sec=hil.SPIN_TIMEOUT_S)
            sent = (latest["controller"] or {}).get("commands_sent", 0)
        stats = {"plant": final, "controller": latest["controller"], "layout": "multi"}
        faults = final.get("faults") or {}
        interrupted = stop["signal"] is not None
    finally:
        for p in reversed(procs):
            _stop(p)
        if recorder is not None:
            recorder.close()
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        for s, handler in previous.items():
            signal.signal(s, handler)
        tmp.cleanup()
        restore_scheduling(saved_scheduling)
    if faults.get("fault_kind") == "watchdog":
        raise hil.HilError(str(faults.get("fault")))
    record = read_run(out)
    err = record.ref_deg - record.theta_deg
    rmse = float(np.sqrt(np.nanmean(err**2))) if np.any(np.isfinite(err)) else float("nan")
    summary = hil.HilSummary(
        bag=str(out),
        controller=sidecar.name,
        scenario=scen.name,
        mode=mode,
        samples=record.n_samples,
        wall_s=t_end - t_start,
        sim_s=record.n_samples * model.dt,
        theta_rmse_deg=rmse,
        late_commands=int(final.get("late_commands", 0)),
        interrupted=interrupted,
        fault=faults.get("fault"),
        watchdog_trips=int(faults.get("watchdog_trips", 0)),
        non_finite_commands=int(faults.get("non_finite_commands", 0)),
        stats=stats,
    )
    write_stats_json(stats_json, summary)
    if progress:
        progress(summary.line())
    return summary


def add_loop_arguments(parser: Any) -> None:
    """The loop options of ``rfl hil`` (see :class:`LoopOptions` and docs/realtime.md)."""
    parser.add_argument("--layout", choices=LAYOUTS, default="single",
                        help="single: all nodes in this process; multi: plant and controller "
                        "in their own processes")
    parser.add_argument("--executor", choices=("events", "single"), default="events",
                        help="rclpy EventsExecutor (default) or SingleThreadedExecutor")
    parser.add_argument("--tick", dest="tick_source", choices=("loop", "timer"), default=None,
                        help="real-time tick: perf_counter deadline loop (default) or rclpy timer")
    parser.add_argument("--qos", dest="reliability", choices=("reliable", "best_effort"),
                        default=None, help="reliability of joint_states/voltage in real time")
    parser.add_argument("--backend", choices=("auto", "onnxruntime", "numpy"), default=None,
                        help="controller inference: numpy evaluation of the ONNX weights where "
                        "the graph allows, else onnxruntime (auto, default)")
    parser.add_argument("--rt-priority", nargs="?", type=int, const=50, default=0,
                        metavar="PRIO", help="try SCHED_FIFO (default priority 50) for the plant")
    parser.add_argument("--stats-json", default=None,
                        help="write the loop statistics (rate, period deviation, round trip, "
                        "late/missing commands, controller compute time) as JSON")


def loop_options(args: Any) -> LoopOptions:
    """:class:`LoopOptions` from parsed ``rfl hil`` arguments."""
    return LoopOptions(
        layout=args.layout, executor=args.executor, tick_source=args.tick_source,
        reliability=args.reliability, rt_priority=int(args.rt_priority or 0),
        backend=args.backend,
    )
