"""ROS 2 node running an exported controller (``NAME.onnx`` + ``NAME.json``).

Subscribes ``/rfl/joint_states`` and ``/rfl/reference``, publishes one ``/rfl/voltage`` per state
sample (relative names: the node's namespace applies, rfl_plant_sim.common.wire). The regressor
window is built from the sidecar, so one node runs any exported model.

Reference handling
------------------
The controller needs theta_ref(k .. k + h) for sample k, h being the sidecar's preview.
In lock-step it waits until those samples arrived (the reference node publishes ahead of the
plant's clock), so the run is deterministic. In real time it never waits: a missing sample is
replaced by the newest earlier one (zero-order hold).

Start-up handshake
    The controller subscribes to ``/rfl/joint_states`` only once ``/rfl/voltage`` has
    ``min_command_subscribers`` matched subscribers (default 1: the plant). The plant waits for
    its ``min_subscribers`` on joint_states, so with 2 (plant and recorder) a real-time run does
    not start before the recorder would receive the commands: DDS discovery between node
    processes can take a few hundred ms (docs/discovery.md), and commands sent before it are
    gone (``/rfl/voltage`` is volatile in both modes: rfl_plant_sim.common.qos.command_qos).

Before the first reference
    In real time the controller answers every state sample with ``safe_voltage_v`` (0 V) and
    keeps its regressor window empty (it neither waits nor guesses a reference); the window
    fills from the first sample that has a reference. In lock-step it publishes nothing and
    keeps the samples pending until their reference preview arrived, so a missing reference
    node stalls the run and the plant's lock-step watchdog ends it with a clear error.

Faults
    - A sidecar that does not match its ONNX file (or a missing model) fails at start-up: the
      process logs one line and exits 2 (:class:`rfl_plant_sim.common.node_main.NodeLifecycle`).
    - A non-finite measurement, reference or policy output makes the controller hold its last
      good output (0 V before the first) without letting the bad sample into its window
      (:class:`ControllerCore`). The first event is logged, all are counted
      (:attr:`ControllerNode.non_finite_inputs`) and the total is logged at shutdown.
    - A bad message is ignored: it gets no command, enters neither the window nor the
      reference queue, and cannot stall the lock-step queue. Bad are a stamp
      :class:`~rfl_plant_sim.common.stamp_guard.StampGuard` refuses (negative, not after the
      stream's newest sample, or jumping further ahead than the bound), a joint state that is not
      a plant sample's shape and a reference without a position
      (:mod:`rfl_plant_sim.common.message_checks`). The first is logged, all are counted per
      topic (:attr:`ControllerNode.bad`), published in the statistics (``bad_messages``) and
      logged at shutdown.

Lifecycle (:class:`~rfl_plant_sim.common.managed_node.ManagedNode`; docs/conventions.md)
    configure loads the controller and creates the topics; activate runs the start-up
    handshake and takes the samples; deactivate stops taking them and stops commanding, as an
    inactive ROS 2 node does (in real time it sends ``safe_voltage_v`` once first; the plant's
    watchdog covers the silence that follows, docs/faults.md); a new activate starts with an
    empty window. ``managed: false`` (default): the node activates itself at start.
    ``safe_voltage_v`` applies at run time (``ros2 param set``; while active only toward 0 V),
    every other parameter is read-only. An inactive (or shut down) controller ignores a sample
    still delivered after its transition: it commands nothing. ``/diagnostics`` carries the
    compute time and the fault counts with their levels (docs/diagnostics.md).
"""

from __future__ import annotations

import json
import math
import time
from collections import deque

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from rfl_inverse_controller.policy.controller_core import ControllerCore
from rfl_inverse_controller.policy.exported import load_policy
from rfl_inverse_controller.policy.numpy_eval import BACKENDS, make_policy
from rfl_inverse_controller.policy.reference_window import ReferenceWindow
from rfl_plant_sim.common.bad_messages import BadMessages
from rfl_plant_sim.common.bounds import check_dt_s
from rfl_plant_sim.common.cdr import joint_state_callback
from rfl_plant_sim.common.diagnostics import (
    CONTROLLER_CHECKS,
    DiagnosticsSchedule,
    controller_values,
    evaluate,
    to_message,
)
from rfl_plant_sim.common.loop_stats import Histogram
from rfl_plant_sim.common.managed_node import MANAGED_PARAMETER, ManagedNode
from rfl_plant_sim.common.message_checks import joint_state_problem, reference_problem
from rfl_plant_sim.common.node_main import (
    EXECUTOR_PARAMETER,
    RT_PRIORITY_PARAMETER,
    call_when_ready,
    destroyed_on_error,
    run_node,
    stamp_to_ns,
)
from rfl_plant_sim.common.parameters import RUNNING_TOWARD_ZERO, ParameterError, ParameterSpec
from rfl_plant_sim.common.publisher_binding import (
    PublisherBinding,
    bound_callback,
    owner_lookup,
    refused_summary,
)
from rfl_plant_sim.common.qos import (
    RELIABILITIES,
    command_qos,
    diagnostics_qos,
    loop_qos,
    stats_qos,
)
from rfl_plant_sim.common.sim_time import fix_use_sim_time
from rfl_plant_sim.common.stamp_guard import StampGuard
from rfl_plant_sim.common.wire import (
    CONTROLLER_STATS_TOPIC,
    DIAGNOSTICS_TOPIC,
    JOINT_STATES_TOPIC,
    NS_PER_S,
    REFERENCE_TOPIC,
    VOLTAGE_TOPIC,
    rad_to_deg,
    relative,
)
from rfl_plant_sim.plant.limits import NOMINAL_DT_S, SATURATION_V
from rfl_plant_sim.plant.supervisor import LOCKSTEP, MODES, REALTIME

__all__ = ["PARAMETERS", "ControllerNode", "main"]

#: Compute-time samples kept for statistics.
COMPUTE_HISTORY = 100_000

#: The controller node's ROS parameters (docs/conventions.md, Parameters).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "controller", "lqr",
        "A shipped controller name (a NAME.json in share/rfl_inverse_controller/models, e.g. "
        "lqr) or a path to a sidecar .json, its .onnx, or their common stem",
    ),
    ParameterSpec(
        "mode", REALTIME,
        "realtime: never wait, hold the newest earlier reference sample when one is missing; "
        "lockstep: wait for theta_ref(k .. k + preview) before answering sample k. Must match "
        "the plant's mode",
        choices=MODES,
    ),
    ParameterSpec(
        "dt_s", NOMINAL_DT_S,
        "Sample period; must equal the plant model's dt (0.002 s for the paper model)",
        unit="s",
    ),
    ParameterSpec(
        "min_command_subscribers", 1,
        "Subscribe to /rfl/joint_states only once /rfl/voltage has this many subscribers (1: "
        "the plant; 2 with a recorder, so a real-time run cannot start before the recorder gets "
        "the commands). The plant waits for its min_subscribers, so it waits for this too",
        minimum=0,
    ),
    ParameterSpec(
        "backend", BACKENDS[0],
        "Inference: auto (numpy evaluation of the ONNX weights where the graph allows, checked "
        "against onnxruntime at start; else onnxruntime) | onnxruntime | numpy",
        choices=BACKENDS,
    ),
    EXECUTOR_PARAMETER,
    ParameterSpec(
        "reliability", RELIABILITIES[0],
        "Reliability of /rfl/joint_states and /rfl/voltage in real time",
        choices=RELIABILITIES,
    ),
    RT_PRIORITY_PARAMETER,
    ParameterSpec(
        "stats_period_s", 1.0,
        "Period of the JSON compute-time statistics on /rfl/controller_stats and of "
        "/diagnostics (0 = none)",
        unit="s", minimum=0.0,
    ),
    ParameterSpec(
        "safe_voltage_v", 0.0,
        "Real time: the command sent before the first reference, and once on deactivate "
        "(lock-step sends neither: one command per sample)",
        unit="V", minimum=-SATURATION_V, maximum=SATURATION_V, read_only=False,
        while_running=RUNNING_TOWARD_ZERO,
    ),
    MANAGED_PARAMETER,
)


class ControllerNode(ManagedNode):
    """Closes the loop with one exported controller (lifecycle: see the module docstring)."""

    @destroyed_on_error
    def __init__(self, **kwargs: object) -> None:
        self._state_sub = None
        self._handshake = None
        self._was_active = False
        super().__init__("rfl_controller", PARAMETERS, **kwargs)
        fix_use_sim_time(self, owns_clock=False)
        self.safe_voltage_v = float(self.get_parameter("safe_voltage_v").value)
        self.start_unless_managed()

    def configure(self) -> None:
        """Load the controller and create the command, reference and statistics topics."""
        p = self.get_parameter
        self.policy = load_policy(str(p("controller").value))
        dt_s = check_dt_s("parameter dt_s", p("dt_s").value, ParameterError)
        self.dt_ns = int(round(dt_s * NS_PER_S))
        self.lockstep = str(p("mode").value) == LOCKSTEP
        # Real time: the plant stamps with ROS time, so a stream's first stamp sets its base.
        self.state_stamps = StampGuard(self.dt_ns, first_anywhere=not self.lockstep)
        self.reference_stamps = StampGuard(self.dt_ns, first_anywhere=not self.lockstep)
        self.bad = BadMessages(self.get_logger().warning)
        # One publisher each: the plant's samples, the reference node's references.
        # A publisher back with a new GID (a plant configured again) is a new run of it.
        self.sources = {
            JOINT_STATES_TOPIC: PublisherBinding(
                JOINT_STATES_TOPIC, self.get_logger().warning,
                owner_lookup(self, relative(JOINT_STATES_TOPIC)), on_rebind=self._start_afresh),
            REFERENCE_TOPIC: PublisherBinding(
                REFERENCE_TOPIC, self.get_logger().warning,
                owner_lookup(self, relative(REFERENCE_TOPIC)),
                on_rebind=self.reference_stamps.reset),
        }
        qos = self._init_realtime()
        self.core = ControllerCore(self.evaluate, self.policy.regressor, self.dt_ns / 1e9)
        self.lead = self.core.preview_samples
        self.pub = self.own(self.create_publisher(
            Float64, relative(VOLTAGE_TOPIC),
            command_qos(str(p("reliability").value), self.lockstep),
        ))
        self.own(self.create_subscription(
            JointState, relative(REFERENCE_TOPIC),
            bound_callback(self.sources[REFERENCE_TOPIC],
                           joint_state_callback(self._on_reference, JointState)),
            qos, raw=True))
        self._qos = qos
        self.min_command_subscribers = int(p("min_command_subscribers").value)
        self._state_sub = None
        self._handshake = None
        self._was_active = False
        self.references = ReferenceWindow(self.lead)
        self.pending: deque[JointState] = deque()
        self.compute_times_s: deque[float] = deque(maxlen=COMPUTE_HISTORY)
        self.commands_sent = 0
        self._out = Float64()
        self.get_logger().info(
            f"controller '{self.policy.name}' ({self.policy.sidecar.kind}), "
            f"{len(self.policy.regressor)} regressor terms, preview {self.lead} samples"
        )

    def activate(self) -> None:
        """Take the plant's samples (after the start-up handshake) and answer them.

        Activated again after a deactivate, it starts afresh: an empty regressor window and a
        new time base for the samples (the plant ran on without it).
        """
        if self._was_active:
            self._start_afresh()
            self.state_stamps.first_anywhere = True  # the plant ran on without it
        self._was_active = True
        self._handshake = self.own(
            call_when_ready(self, self._command_subscribers_ready, self._subscribe_states))

    def _start_afresh(self) -> None:
        """An empty regressor window and a new time base for the plant's samples."""
        self.core.reset()
        self.pending.clear()
        self.state_stamps.reset()

    def deactivate(self) -> None:
        """Stop taking samples and commanding. In real time it first sends ``safe_voltage_v``
        once, so the plant holds it at once instead of the last command until its watchdog
        trips; in lock-step it sends nothing (the plant takes every command as a sample's).
        """
        for entity in (self._handshake, self._state_sub):
            if entity is not None:
                self.release(entity)
        self._handshake = self._state_sub = None
        self.pending.clear()
        if not self.lockstep and self.commands_sent:
            self._out.data = self.safe_voltage_v
            self.pub.publish(self._out)
            self.get_logger().info(
                f"deactivated: sent the safe voltage {self.safe_voltage_v:g} V once; no more "
                "commands")

    def cleanup(self) -> None:
        """Forget the run; the topics go with the owned entities."""
        self._handshake = self._state_sub = None

    def apply_live_parameters(self, values: dict[str, object]) -> None:
        """``safe_voltage_v`` applies from the next command that uses it."""
        if "safe_voltage_v" in values:
            self.safe_voltage_v = float(values["safe_voltage_v"])  # type: ignore[arg-type]
            self.get_logger().info(f"parameter safe_voltage_v = {self.safe_voltage_v:g} V")

    # -- start-up handshake ----------------------------------------------------------------
    def _command_subscribers_ready(self) -> bool:
        return self.pub.get_subscription_count() >= self.min_command_subscribers

    def _subscribe_states(self) -> None:
        """Subscribe to the plant's samples: from now on the plant counts this controller
        among its ``min_subscribers``, so with ``min_command_subscribers`` 2 (plant and
        recorder) a real-time run cannot start before the recorder receives the commands.
        """
        # raw=True + rfl_plant_sim.common.cdr: the same fields without rclpy's message objects
        # (docs/realtime.md).
        self._handshake = None  # done (its timer cancelled itself)
        self._state_sub = self.own(self.create_subscription(
            JointState, relative(JOINT_STATES_TOPIC),
            bound_callback(self.sources[JOINT_STATES_TOPIC],
                           joint_state_callback(self._on_state, JointState)),
            self._qos, raw=True,
        ))
        if self.min_command_subscribers > 1:
            self.get_logger().info(
                f"{self.pub.get_subscription_count()} subscribers on {VOLTAGE_TOPIC}: "
                f"taking {JOINT_STATES_TOPIC}"
            )

    def _on_reference(self, msg: JointState) -> None:
        problem = reference_problem(msg)
        if problem is not None:
            self.bad.add(REFERENCE_TOPIC, problem)
            return
        stamp = msg.header.stamp
        index = self.reference_stamps.accept(stamp.sec, stamp.nanosec)
        if index is None:
            self.bad.add(REFERENCE_TOPIC, self.reference_stamps.refusal)
            return
        self.references.put(index, rad_to_deg(float(msg.position[0])))  # NaN: held, counted
        while self.active and self.pending and self._reference_ready(self.pending[0]):
            self._control(self.pending.popleft())

    def _sample_index(self, msg: JointState) -> int:
        return stamp_to_ns(msg.header.stamp) // self.dt_ns

    def _reference_ready(self, msg: JointState) -> bool:
        return self.references.ready(self._sample_index(msg))

    def _on_state(self, msg: JointState) -> None:
        if not self.active:  # delivered after a deactivate or shutdown: not answered
            return
        problem = joint_state_problem(msg)
        if problem is not None:
            self.bad.add(JOINT_STATES_TOPIC, problem)
            return
        stamp = msg.header.stamp
        if self.state_stamps.accept(stamp.sec, stamp.nanosec) is None:
            self.bad.add(JOINT_STATES_TOPIC, self.state_stamps.refusal)
            return
        if self.lockstep and (self.pending or not self._reference_ready(msg)):
            self.pending.append(msg)
            return
        self._control(msg)

    def _control(self, msg: JointState) -> None:
        start = time.perf_counter()
        k = self._sample_index(msg)
        ref = self.references.preview(k)
        if ref is None:
            u = self.safe_voltage_v
        else:
            u = self.core.step(*self._measurement(msg), ref)
            if self.core.non_finite_events and not self._non_finite_logged:
                self._log_non_finite(k)
        self._out.data = u
        self.pub.publish(self._out)
        self.commands_sent += 1
        end = time.perf_counter()
        self.compute_times_s.append(end - start)
        self.compute_hist.add(end - start)
        self.policy_hist.add(self.core.last_compute_s)
        self.references.drop_before(k)
        if end >= self._stats_due:
            self.publish_stats()


    # -- real time and statistics (docs/realtime.md) ----------------------------------------
    def _init_realtime(self) -> object:
        """Read the backend/statistics parameters; returns the loop topics' QoS."""
        p = self.get_parameter
        self.backend = str(p("backend").value)
        self.evaluate = make_policy(self.policy, self.backend)
        self.compute_hist = Histogram()
        self.policy_hist = Histogram()
        self.stats_period_s = float(p("stats_period_s").value)
        self._stats_due = (
            time.perf_counter() + self.stats_period_s if self.stats_period_s > 0 else float("inf")
        )
        self.pub_stats = self.own(self.create_publisher(
            String, relative(CONTROLLER_STATS_TOPIC), stats_qos()))
        self.pub_diagnostics = self.own(self.create_publisher(
            DiagnosticArray, relative(DIAGNOSTICS_TOPIC), diagnostics_qos()))
        self.diagnostics = DiagnosticsSchedule(self.stats_period_s or 1.0)
        if self.stats_period_s > 0:
            self.own(self.create_timer(self.stats_period_s, self._on_diagnostics_timer,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME)))
        return loop_qos(str(p("reliability").value), self.lockstep)

    def compute_stats(self) -> dict:
        """Compute times so far: per command (callback) and of the policy step alone, in us."""
        return {
            "node": "rfl_controller",
            "controller": self.policy.name,
            "backend": self.backend,
            "evaluator": type(self.evaluate).__name__,
            "commands_sent": self.commands_sent,
            "bad_messages": self.bad.to_dict(),
            "publishers": {topic: b.to_dict() for topic, b in self.sources.items()},
            "compute_us": self.compute_hist.to_dict(scale=1e6),
            "policy_us": self.policy_hist.to_dict(scale=1e6),
        }

    def publish_stats(self) -> None:
        """Publish :meth:`compute_stats` as JSON on ``/rfl/controller_stats``."""
        self._stats_due = time.perf_counter() + self.stats_period_s
        stats = self.compute_stats()
        out = String()
        out.data = json.dumps(stats)
        self.pub_stats.publish(out)
        self.publish_diagnostics(stats)

    def publish_diagnostics(self, stats: dict | None = None) -> None:
        """Publish the controller's statuses on ``/diagnostics`` (docs/diagnostics.md)."""
        stats = stats or self.compute_stats()
        if self._state_sub is not None:
            state = f"commanding, {self.commands_sent} commands sent"
        else:
            state = "waiting for its command subscribers" if self.active else "inactive"
        context = {"mode": LOCKSTEP if self.lockstep else REALTIME,
                   "controller": self.policy.name, "safe_voltage_v": self.safe_voltage_v,
                   **self.change_context()}
        values = {**controller_values(stats, self.non_finite_inputs), **self.change_values()}
        statuses = evaluate(self.get_name(), CONTROLLER_CHECKS, values, not self.lockstep,
                            context, state)
        self.pub_diagnostics.publish(
            to_message(statuses, self.get_clock().now().nanoseconds, self.policy.name))
        self.diagnostics.published()

    def _on_diagnostics_timer(self) -> None:
        """While no statistics go out with the commands (no samples, or inactive)."""
        if self.diagnostics.idle_due():
            self.publish_diagnostics()


    # -- faults ------------------------------------------------------------------------------
    _non_finite_logged = False

    @staticmethod
    def _measurement(msg: JointState) -> tuple[float, float, float, float, float]:
        """theta, alpha (deg), their rates (deg/s) and u(k-1) (V); NaN where a field is missing."""
        pos, vel, eff = msg.position, msg.velocity, msg.effort
        if len(pos) < 2 or len(vel) < 2 or len(eff) < 1:
            return (math.nan,) * 5
        return (rad_to_deg(pos[0]), rad_to_deg(pos[1]), rad_to_deg(vel[0]),
                rad_to_deg(vel[1]), float(eff[0]))

    @property
    def non_finite_inputs(self) -> int:
        """Samples answered with the held output: non-finite input or policy output."""
        return int(self.core.non_finite_events)

    def _log_non_finite(self, k: int) -> None:
        self._non_finite_logged = True
        self.get_logger().warning(
            f"non-finite input or output at sample {k}: holding the last good output "
            f"{self.core.last_output_v:g} V (further events are counted, not logged)"
        )

    def close(self) -> None:
        """Log the fault counts at shutdown (the node's main calls this)."""
        if not self.configured:
            return
        for line in (self.bad.summary(), refused_summary(self.sources.values())):
            if line is not None:
                self.get_logger().warning(line)
        if self.non_finite_inputs:
            self.get_logger().warning(
                f"{self.non_finite_inputs} of {self.commands_sent} commands held the last good "
                f"output (non-finite input or output)"
            )


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_inverse_controller controller_node``."""
    run_node(ControllerNode, args)


if __name__ == "__main__":
    main()
