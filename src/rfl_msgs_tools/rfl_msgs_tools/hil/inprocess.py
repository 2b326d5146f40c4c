"""``rfl hil``: run plant, reference, controller and recorder as one ROS 2 graph into a bag.

The four nodes live in one process on one executor (rclpy's EventsExecutor, driven by
``spin_once`` loops as SPEC §3 requires) and talk over DDS like separate processes would; in
real time the plant's tick runs from the same loop on absolute deadlines. ``--layout multi``
runs plant and controller as their own processes instead, and ``--executor``, ``--tick``,
``--qos``, ``--backend`` and ``--rt-priority`` pick the loop's parts
(:mod:`rfl_msgs_tools.hil.processes`, docs/realtime.md). ``--stats-json`` writes the loop statistics.
SIGINT and SIGTERM end the run early; the bag is closed either way.

Faults (issue 6): after a signal the plant stops stepping and the recorder takes every sample
published before it, then the bag is closed (standard readers open it). In lock-step the
plant's controller-silence watchdog (``watchdog_s``, 1 s) ends a run whose controller went
silent: :class:`HilError` with the plant's message, the bag closed and readable up to that
sample. A run stopped by the plant's alpha limit returns a summary with ``fault`` set.
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rfl_inverse_controller.policy.exported import OnnxPolicy, resolve_controller
from rfl_msgs_tools.bag.io import read_run
from rfl_plant_sim.common.yaml_file import read_yaml_mapping
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_reference.scenarios import load_scenario

__all__ = ["HilError", "HilSummary", "load_node_parameters", "run_hil"]

#: Executor wait per loop iteration, s.
SPIN_TIMEOUT_S = 0.05
#: Give up when the graph does not connect within this time, s.
DISCOVERY_TIMEOUT_S = 20.0
#: In lock-step, give up when no sample advanced for this long, s. Only a backstop for a plant
#: whose watchdog is disabled (``watchdog_s < 0``): the plant's lock-step watchdog (1 s by
#: default) ends a stalled run first, with its own message.
STALL_TIMEOUT_S = 10.0
#: After the plant finished, wait at most this long for the recorder to drain, s.
DRAIN_TIMEOUT_S = 5.0
MODES = ("lockstep", "realtime")


class HilError(RuntimeError):
    """The graph could not be built, did not connect, or stalled."""


@dataclass(frozen=True)
class HilSummary:
    """What one ``rfl hil`` run did."""

    bag: str
    controller: str
    scenario: str
    mode: str
    samples: int
    wall_s: float
    sim_s: float
    theta_rmse_deg: float
    late_commands: int
    interrupted: bool
    fault: str | None = None
    watchdog_trips: int = 0
    non_finite_commands: int = 0
    stats: dict[str, Any] | None = None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")

    def line(self) -> str:
        """The one-line summary printed by ``rfl hil``."""
        return (
            f"{self.controller}/{self.scenario} {self.mode}: {self.samples} samples, "
            f"wall {self.wall_s:.2f} s, real-time factor {self.real_time_factor:.1f}x, "
            f"theta RMSE {self.theta_rmse_deg:.3f} deg, late commands {self.late_commands}"
            + (f", watchdog trips {self.watchdog_trips}" if self.watchdog_trips else "")
            + (f", non-finite commands {self.non_finite_commands}"
               if self.non_finite_commands else "")
            + (" (interrupted)" if self.interrupted else "")
            + (f" (stopped: {self.fault})" if self.fault else "")
            + f" -> {self.bag}"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {**self.__dict__, "real_time_factor": self.real_time_factor}


def load_node_parameters(path: str | Path | None) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file (``node: {ros__parameters: {...}}``, ``/**`` for all)."""
    if path is None:
        return {}
    path = Path(path)
    data = read_yaml_mapping(path, "parameter file", HilError)
    out: dict[str, dict[str, Any]] = {}
    for node, body in data.items():
        params = body.get("ros__parameters") if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise HilError(f"{path}: entry '{node}' lacks a ros__parameters mapping")
        out[str(node).lstrip("/")] = params
    return out


def _check_parameter_names(
    path: str | Path | None, files: dict[str, dict[str, Any]], nodes: list[Any]
) -> None:
    """A parameter file may only name the graph's nodes and parameters they declare (typos in a
    file would otherwise be ignored silently, as ROS 2 does).
    """
    by_name = {node.get_name(): node for node in nodes}
    for name, params in files.items():
        targets = list(by_name.values()) if name == "**" else [by_name.get(name)]
        if targets == [None]:
            raise HilError(f"{path}: unknown node '{name}'; the graph has {', '.join(by_name)}")
        for key in params:
            if not any(node.has_parameter(key) for node in targets):
                where = "any node" if name == "**" else f"node '{name}'"
                raise HilError(f"{path}: {where} has no parameter '{key}'")


def _overrides(node: str, defaults: dict[str, Any], files: dict[str, dict[str, Any]]) -> list:
    from rclpy.parameter import Parameter

    merged = {**files.get("**", {}), **files.get(node, {}), **defaults}
    return [Parameter(k, value=v) for k, v in merged.items()]


def run_hil(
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
    loop: Any = None,
    stats_json: str | Path | None = None,
) -> HilSummary:
    """Run the graph and record ``out``; see the module docstring.

    ``alpha_limit_rad`` overrides the plant's alpha safety limit (0 disables; None keeps the
    plant's parameter). ``on_start`` is called with one line when the plant starts stepping.

    Raises
    ------
    HilError, PolicyError, ScenarioError, ModelFileError, BagError
        Bad input (checked before the graph starts) or a graph that fails to connect or stalls.
    """
    import rclpy

    # Issue 5: executor, tick source, QoS, layout, SCHED_FIFO (rfl_msgs_tools.hil.processes).
    from rfl_msgs_tools.hil.processes import LoopOptions, run_hil_processes, write_stats_json
    from rfl_plant_sim.common.node_main import init_rclpy
    from rfl_plant_sim.common.realtime import (
        current_scheduling,
        drive_plant,
        freeze_gc,
        make_executor,
        restore_scheduling,
        try_realtime_priority,
    )

    loop = loop or LoopOptions()
    loop.check()
    if loop.layout == "multi":
        return run_hil_processes(
            controller, scenario, mode, out, duration_s=duration_s, params_file=params_file,
            scenarios_file=scenarios_file, model_file=model_file, compression=compression,
            progress=progress, alpha_limit_rad=alpha_limit_rad, on_start=on_start, loop=loop,
            stats_json=stats_json,
        )

    if mode not in MODES:
        raise HilError(f"mode must be one of {MODES}, got {mode!r}")
    out = Path(out)
    if out.exists():
        raise HilError(f"{out}: already exists; choose a new bag directory")
    sidecar_path = resolve_controller(controller)
    sidecar = OnnxPolicy(sidecar_path).sidecar  # checks the ONNX file against its sidecar
    scen = load_scenario(scenario, scenarios_file)
    model_path = str(model_file or paper_model_path())
    model = load_model_file(model_path)
    duration = scen.duration_s if duration_s is None else float(duration_s)
    n_samples = int(round(duration / model.dt))
    if n_samples < 1:
        raise HilError(f"duration {duration} s holds no sample of {model.dt} s")
    files = loop.apply(load_node_parameters(params_file))
    lockstep = mode == "lockstep"
    lead = sidecar.regressor.max_lead

    from rfl_inverse_controller.controller_node import ControllerNode
    from rfl_msgs_tools.recorder_node import RecorderNode
    from rfl_plant_sim.plant_node import PlantNode
    from rfl_reference.reference_node import ReferenceNode

    context = rclpy.Context()
    init_rclpy(context=context)
    stop = {"signal": None}

    def on_signal(signum: int, _frame: object) -> None:
        stop["signal"] = signum

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes: list[Any] = []
    recorder = None
    stats: dict[str, Any] = {}
    saved_scheduling = current_scheduling()  # restored at the end: rfl hil may run in-process
    if loop.rt_priority:
        try_realtime_priority(loop.rt_priority, lambda line: print(f"rfl hil: {line}"))
    executor = make_executor(loop.executor, context)
    try:
        recorder = RecorderNode(
            context=context,
            parameter_overrides=_overrides(
                "rfl_recorder",
                {"output": str(out), "lockstep": lockstep, "use_sim_time": False,
                 "clock_source": "clock_topic" if lockstep else "node",
                 "compression": compression},
                files,
            ),
        )
        reference = ReferenceNode(
            context=context,
            parameter_overrides=_overrides(
                "rfl_reference",
                {"scenario": scenario, "scenarios_file": str(scenarios_file or ""),
                 "preview_s": lead * model.dt, "dt_s": model.dt, "mode": mode},
                files,
            ),
        )
        ctrl = ControllerNode(
            context=context,
            parameter_overrides=_overrides(
                "rfl_controller",
                {"controller": str(sidecar_path), "mode": mode, "dt_s": model.dt},
                files,
            ),
        )
        plant = PlantNode(
            context=context,
            parameter_overrides=_overrides(
                "rfl_plant",
                {"model_file": model_path, "mode": mode, "duration_s": duration,
                 "autostart": False,
                 **({} if alpha_limit_rad is None else {"alpha_limit_rad": alpha_limit_rad})},
                files,
            ),
        )
        _check_parameter_names(params_file, files, [recorder, reference, ctrl, plant])
        nodes = [recorder, reference, ctrl, plant]
        for node in nodes:
            executor.add_node(node)

        expected = [
            (plant.pub_state, 2 if lockstep else 3),
            (reference.pub, 2),
            (ctrl.pub, 2),
        ]
        if plant.pub_clock is not None:
            expected.append((plant.pub_clock, 2))
        deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
        while not all(pub.get_subscription_count() >= n for pub, n in expected):
            if stop["signal"] is not None:
                break
            if time.monotonic() > deadline:
                raise HilError(f"the graph did not connect within {DISCOVERY_TIMEOUT_S:g} s")
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)

        freeze_gc()  # issue 5: no full collection of the start-up objects inside the loop
        t_start = time.monotonic()
        if stop["signal"] is None:
            plant.start()
            if on_start is not None:
                on_start(f"running {sidecar.name}/{scen.name} {mode} for {duration:g} s -> {out}")
        last_k, last_change = -1, t_start
        if not lockstep:  # real time: the plant's deadline loop (or its timer) drives the run
            drive_plant(executor, plant, lambda: stop["signal"] is not None,
                        busy_wait_s=plant.busy_wait_s)
        while stop["signal"] is None and not plant.finished:
            executor.spin_until_future_complete(plant.finished_future, timeout_sec=SPIN_TIMEOUT_S)
            now = time.monotonic()
            if plant.sim.k != last_k:
                last_k, last_change = plant.sim.k, now
            elif lockstep and not math.isfinite(plant.watchdog_s) and (
                now - last_change > STALL_TIMEOUT_S
            ):
                raise HilError(
                    f"lock-step stalled at sample {plant.sim.k}: no command for "
                    f"{STALL_TIMEOUT_S:g} s (is the controller alive?)"
                )
        wall = time.monotonic() - t_start
        if plant.fault_kind == "watchdog":
            raise HilError(plant.fault)  # the bag is closed below, readable up to the stall
        plant.halt()  # after a signal: no sample after it; the recorder takes all before it
        drain_until = time.monotonic() + DRAIN_TIMEOUT_S
        want_volts = plant.sim.k if lockstep else 0
        while time.monotonic() < drain_until and (
            recorder.counts.get("/rfl/joint_states", 0) < plant.samples_published
            or recorder.counts.get("/rfl/voltage", 0) < want_volts
        ):
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        late = plant.late_commands
        interrupted = stop["signal"] is not None
        faults = plant.fault_counts()
        stats = {"plant": plant.loop_summary(final=True), "controller": ctrl.compute_stats()}
    finally:
        if recorder is not None:
            recorder.close()
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
        for s, handler in previous.items():
            signal.signal(s, handler)
        restore_scheduling(saved_scheduling)

    record = read_run(out)
    err = record.ref_deg - record.theta_deg
    rmse = float(np.sqrt(np.nanmean(err**2))) if np.any(np.isfinite(err)) else float("nan")
    summary = HilSummary(
        bag=str(out),
        controller=sidecar.name,
        scenario=scen.name,
        mode=mode,
        samples=record.n_samples,
        wall_s=wall,
        sim_s=record.n_samples * model.dt,
        theta_rmse_deg=rmse,
        late_commands=late,
        interrupted=interrupted,
        fault=faults["fault"],
        watchdog_trips=faults["watchdog_trips"],
        non_finite_commands=faults["non_finite_commands"],
        stats=stats,
    )
    write_stats_json(stats_json, summary)
    if progress:
        progress(summary.line())
    return summary
