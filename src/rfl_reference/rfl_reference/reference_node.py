"""ROS 2 node publishing the theta reference of a scenario on ``/rfl/reference``.

The node is driven by the plant's sample clock: ``/clock`` in lock-step, the stamps of
``/rfl/joint_states`` in real time. When sample k is announced it publishes every sample up to
``k + preview + 1`` not yet sent, one JointState per sample, stamped with the time it applies
(``position[0]`` = theta_ref in rad). A controller with a preview of h samples therefore always
finds theta_ref(k .. k + h) when it handles sample k, provided ``preview_s >= h * dt``. Topic
names are relative: the node's namespace applies.

Bad messages
    A clock message or joint state whose stamp is refused by
    :class:`~rfl_plant_sim.common.stamp_guard.StampGuard` (negative, not after the newest
    sample, or jumping further ahead than the bound), and a joint state that is not a plant
    sample's shape (:func:`~rfl_plant_sim.common.message_checks.joint_state_problem`), drive
    nothing: the first is logged, all are counted and the count is logged at shutdown
    (:class:`~rfl_plant_sim.common.bad_messages.BadMessages`). So one message stamped 1e6 s
    cannot make the node publish 5e8 samples. ``dt_s`` and ``preview_s`` are checked at start
    against the bounds of :mod:`rfl_plant_sim.common.bounds`.
"""

from __future__ import annotations

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from rfl_plant_sim.common.bad_messages import BadMessages
from rfl_plant_sim.common.bounds import MAX_PREVIEW_SAMPLES, check_dt_s
from rfl_plant_sim.common.cdr import JointStateEncoder
from rfl_plant_sim.common.message_checks import joint_state_problem
from rfl_plant_sim.common.node_main import EXECUTOR_PARAMETER, destroyed_on_error, run_node
from rfl_plant_sim.common.parameters import ParameterError, ParameterSpec, declare_parameters
from rfl_plant_sim.common.publisher_binding import (
    PublisherBinding,
    bound_callback,
    owner_lookup,
    refused_summary,
)
from rfl_plant_sim.common.qos import RELIABILITIES, loop_qos, rfl_qos
from rfl_plant_sim.common.sim_time import fix_use_sim_time
from rfl_plant_sim.common.stamp_guard import StampGuard
from rfl_plant_sim.common.wire import (
    CLOCK_TOPIC,
    JOINT_STATES_TOPIC,
    NS_PER_S,
    REFERENCE_JOINT,
    REFERENCE_TOPIC,
    deg_to_rad,
    relative,
)
from rfl_plant_sim.plant.limits import NOMINAL_DT_S
from rfl_plant_sim.plant.supervisor import LOCKSTEP, MODES, REALTIME
from rfl_reference.scenarios import PAPER_SCENARIOS, load_scenario, seconds_to_ns

__all__ = ["PARAMETERS", "ReferenceNode", "main"]

#: The reference node's ROS parameters (docs/conventions.md, Parameters).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "scenario", PAPER_SCENARIOS[0],
        f"Scenario name in scenarios_file: {' | '.join(PAPER_SCENARIOS)} (the shipped ones) or "
        "any name defined in your own file",
    ),
    ParameterSpec(
        "scenarios_file", "",
        "Scenario YAML (path). \"\" = the shipped share/rfl_reference/config/scenarios.yaml",
    ),
    ParameterSpec(
        "preview_s", 0.0,
        "Reference preview sent ahead of the plant's current sample (rounded to whole samples "
        "of dt_s). It must be >= the controller's preview (its sidecar's max_lead samples * "
        "dt_s); the shipped lqr controller needs 0.0",
        unit="s", minimum=0.0,
    ),
    ParameterSpec(
        "dt_s", NOMINAL_DT_S,
        "Sample period; must equal the plant model's dt (0.002 s for the paper model)",
        unit="s",
    ),
    ParameterSpec(
        "mode", REALTIME,
        "realtime: follow the stamps of /rfl/joint_states; lockstep: follow /clock "
        "(transient-local QoS). Must match the plant's mode",
        choices=MODES,
    ),
    ParameterSpec(
        "reliability", RELIABILITIES[0],
        "Reliability of the /rfl/joint_states subscription in real time (must accept the "
        "plant's publisher: best_effort accepts both)",
        choices=RELIABILITIES,
    ),
    EXECUTOR_PARAMETER,
)


class ReferenceNode(Node):
    """Publishes a scenario's samples ahead of the plant's clock."""

    @destroyed_on_error
    def __init__(self, **kwargs: object) -> None:
        super().__init__("rfl_reference", **kwargs)
        declare_parameters(self, PARAMETERS)
        fix_use_sim_time(self, owns_clock=False)
        p = self.get_parameter
        self.scenario = load_scenario(
            str(p("scenario").value), str(p("scenarios_file").value) or None
        )
        self.dt_ns = seconds_to_ns(check_dt_s("parameter dt_s", p("dt_s").value, ParameterError))
        self.lead = int(round(seconds_to_ns(float(p("preview_s").value)) / self.dt_ns))
        if self.lead > MAX_PREVIEW_SAMPLES:
            raise ParameterError(
                f"parameter preview_s {float(p('preview_s').value):g} s is {self.lead} samples "
                f"of {self.dt_ns / NS_PER_S:g} s, beyond the limit of {MAX_PREVIEW_SAMPLES} "
                "samples (half the reference queue; docs/conventions.md, Limits)"
            )
        lockstep = str(p("mode").value) == LOCKSTEP
        self.guard = StampGuard(self.dt_ns, first_anywhere=not lockstep)
        self.bad = BadMessages(self.get_logger().warning)
        self._tick_topic = CLOCK_TOPIC if lockstep else JOINT_STATES_TOPIC
        qos = rfl_qos(lockstep)
        self.pub = self.create_publisher(JointState, relative(REFERENCE_TOPIC), qos)
        # One publisher of the samples' time: the plant's (a second one is refused, counted);
        # the plant back with a new GID (configured again) is a new run, from sample 0.
        self.tick_source = PublisherBinding(self._tick_topic, self.get_logger().warning,
                                            owner_lookup(self, relative(self._tick_topic)),
                                            on_rebind=self._start_afresh)
        if lockstep:
            self.create_subscription(Clock, relative(CLOCK_TOPIC),
                                     bound_callback(self.tick_source, self._on_clock), qos)
        else:
            self.create_subscription(
                JointState, relative(JOINT_STATES_TOPIC),
                bound_callback(self.tick_source, self._on_state),
                loop_qos(str(p("reliability").value), lockstep),
            )
        self._lockstep = lockstep
        self._start_afresh()
        self._encoder = JointStateEncoder((REFERENCE_JOINT,), 1, 0, 0)
        self.get_logger().info(
            f"scenario '{self.scenario.name}' ({self.scenario.duration_s:g} s), "
            f"preview {self.lead} samples"
        )

    def _start_afresh(self) -> None:
        """The scenario from its first sample, on the time base of the next tick."""
        self.guard.reset()
        self.next_index = 0
        # Sample index of the plant's stamp origin: 0 in lock-step; in real time the stamps are
        # ROS time, and the first joint state (sample 0) gives it.
        self.origin_index: int | None = 0 if self._lockstep else None

    def _on_clock(self, msg: Clock) -> None:
        index = self._accept(msg.clock)
        if index is not None:
            self.publish_through(index)

    def _on_state(self, msg: JointState) -> None:
        problem = joint_state_problem(msg)
        if problem is not None:
            self.bad.add(JOINT_STATES_TOPIC, problem)
            return
        index = self._accept(msg.header.stamp)
        if index is None:
            return
        if self.origin_index is None:
            self.origin_index = index
        self.publish_through(index - self.origin_index)

    def _accept(self, stamp: object) -> int | None:
        """The sample index of a tick's stamp, or None (counted) when the guard refuses it."""
        resyncs = self.guard.resyncs
        index = self.guard.accept(stamp.sec, stamp.nanosec)  # type: ignore[attr-defined]
        if index is None:
            self.bad.add(self._tick_topic, self.guard.refusal)
        elif self.guard.resyncs != resyncs:  # a new time base: start from its sample, not 0
            self.get_logger().warning(
                f"{self._tick_topic}: following a new time base from sample {index}"
            )
            self.next_index = max(self.next_index, index - (self.origin_index or 0))
        return index

    def close(self) -> None:
        """Log the bad and refused message counts at shutdown (the node's main calls this)."""
        for line in (self.bad.summary(), refused_summary([self.tick_source])):
            if line is not None:
                self.get_logger().warning(line)

    def publish_through(self, k: int) -> None:
        """Publish all samples up to ``k + lead + 1`` that were not sent yet."""
        last = k + self.lead + 1
        encode, publish = self._encoder.encode, self.pub.publish
        while self.next_index <= last:
            t_ns = self.next_index * self.dt_ns
            sec, nanosec = divmod(t_ns + (self.origin_index or 0) * self.dt_ns, NS_PER_S)
            # CDR bytes: rclpy publishes them as they are (rfl_plant_sim.common.cdr)
            publish(encode(sec, nanosec, (deg_to_rad(self.scenario.value_at_ns(t_ns)),)))
            self.next_index += 1


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_reference reference_node``."""
    run_node(ReferenceNode, args)


if __name__ == "__main__":
    main()
