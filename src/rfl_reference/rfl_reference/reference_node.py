"""ROS 2 node publishing the theta reference of a scenario on ``/rfl/reference``.

The node is driven by the plant's sample clock: ``/clock`` in lock-step, the stamps of
``/rfl/joint_states`` in real time. When sample k is announced it publishes every sample up to
``k + preview + 1`` not yet sent, one JointState per sample, stamped with the time it applies
(``position[0]`` = theta_ref in rad). A controller with a preview of h samples therefore always
finds theta_ref(k .. k + h) when it handles sample k, provided ``preview_s >= h * dt``.
"""

from __future__ import annotations

from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from rfl_plant_sim.common.node_main import run_node, stamp_to_ns
from rfl_plant_sim.common.parameters import ParameterSpec, declare_parameters
from rfl_plant_sim.common.qos import RELIABILITIES, loop_qos, rfl_qos
from rfl_plant_sim.common.wire import (
    CLOCK_TOPIC,
    JOINT_STATES_TOPIC,
    NS_PER_S,
    REFERENCE_JOINT,
    REFERENCE_TOPIC,
    deg_to_rad,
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
)


class ReferenceNode(Node):
    """Publishes a scenario's samples ahead of the plant's clock."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("rfl_reference", **kwargs)
        declare_parameters(self, PARAMETERS)
        p = self.get_parameter
        self.scenario = load_scenario(
            str(p("scenario").value), str(p("scenarios_file").value) or None
        )
        self.dt_ns = seconds_to_ns(float(p("dt_s").value))
        self.lead = int(round(seconds_to_ns(float(p("preview_s").value)) / self.dt_ns))
        lockstep = str(p("mode").value) == LOCKSTEP
        qos = rfl_qos(lockstep)
        self.pub = self.create_publisher(JointState, REFERENCE_TOPIC, qos)
        if lockstep:
            self.create_subscription(Clock, CLOCK_TOPIC, self._on_clock, qos)
        else:
            self.create_subscription(
                JointState, JOINT_STATES_TOPIC, self._on_state,
                loop_qos(str(p("reliability").value), lockstep),
            )
        self.next_index = 0
        self._msg = JointState()
        self._msg.name = [REFERENCE_JOINT]
        self.get_logger().info(
            f"scenario '{self.scenario.name}' ({self.scenario.duration_s:g} s), "
            f"preview {self.lead} samples"
        )

    def _on_clock(self, msg: Clock) -> None:
        self.publish_through(stamp_to_ns(msg.clock) // self.dt_ns)

    def _on_state(self, msg: JointState) -> None:
        self.publish_through(stamp_to_ns(msg.header.stamp) // self.dt_ns)

    def publish_through(self, k: int) -> None:
        """Publish all samples up to ``k + lead + 1`` that were not sent yet."""
        last = k + self.lead + 1
        msg = self._msg
        while self.next_index <= last:
            t_ns = self.next_index * self.dt_ns
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, NS_PER_S)
            msg.position = [deg_to_rad(self.scenario.value_at_ns(t_ns))]
            self.pub.publish(msg)
            self.next_index += 1


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_reference reference_node``."""
    run_node(ReferenceNode, args)


if __name__ == "__main__":
    main()
