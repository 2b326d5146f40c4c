"""ROS 2 node running an exported controller (``NAME.onnx`` + ``NAME.json``).

Subscribes ``/rfl/joint_states`` and ``/rfl/reference``, publishes one ``/rfl/voltage`` per state
sample. The regressor window is built from the sidecar, so one node runs any exported model.

Reference handling
------------------
The controller needs theta_ref(k .. k + h) for sample k, h being the sidecar's preview.
In lock-step it waits until those samples arrived (the reference node publishes ahead of the
plant's clock), so the run is deterministic. In real time it never waits: a missing sample is
replaced by the newest earlier one (zero-order hold). Before the first reference arrives the
controller publishes 0 V and keeps its window empty.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from rfl_inverse_controller.controller_core import ControllerCore
from rfl_inverse_controller.policy import load_policy
from rfl_plant_sim.ros_common import rfl_qos, run_node, stamp_to_ns
from rfl_plant_sim.wire import (
    JOINT_STATES_TOPIC,
    REFERENCE_TOPIC,
    VOLTAGE_TOPIC,
    rad_to_deg,
)

__all__ = ["ControllerNode", "main"]

#: Reference samples kept behind the current sample (older ones are dropped).
REFERENCE_KEEP_BEHIND = 4
#: Compute-time samples kept for statistics.
COMPUTE_HISTORY = 100_000


class ControllerNode(Node):
    """Closes the loop with one exported controller."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("rfl_controller", **kwargs)
        self.declare_parameter("controller", "lqr")
        self.declare_parameter("mode", "realtime")
        self.declare_parameter("dt_s", 0.002)
        p = self.get_parameter
        self.policy = load_policy(str(p("controller").value))
        self.dt_ns = int(round(float(p("dt_s").value) * 1e9))
        self.lockstep = str(p("mode").value) == "lockstep"
        self.core = ControllerCore(self.policy, self.policy.regressor, self.dt_ns / 1e9)
        self.lead = self.core.preview_samples
        qos = rfl_qos(self.lockstep)
        self.pub = self.create_publisher(Float64, VOLTAGE_TOPIC, qos)
        self.create_subscription(JointState, JOINT_STATES_TOPIC, self._on_state, qos)
        self.create_subscription(JointState, REFERENCE_TOPIC, self._on_reference, qos)
        self.reference: dict[int, float] = {}
        self.newest_reference = -1
        self.pending: deque[JointState] = deque()
        self.compute_times_s: deque[float] = deque(maxlen=COMPUTE_HISTORY)
        self.commands_sent = 0
        self._out = Float64()
        self.get_logger().info(
            f"controller '{self.policy.name}' ({self.policy.sidecar.kind}), "
            f"{len(self.policy.regressor)} regressor terms, preview {self.lead} samples"
        )

    def _on_reference(self, msg: JointState) -> None:
        index = stamp_to_ns(msg.header.stamp) // self.dt_ns
        self.reference[index] = rad_to_deg(float(msg.position[0]))
        self.newest_reference = max(self.newest_reference, index)
        while self.pending and self._reference_ready(self.pending[0]):
            self._control(self.pending.popleft())

    def _sample_index(self, msg: JointState) -> int:
        return stamp_to_ns(msg.header.stamp) // self.dt_ns

    def _reference_ready(self, msg: JointState) -> bool:
        return self.newest_reference >= self._sample_index(msg) + self.lead

    def _on_state(self, msg: JointState) -> None:
        if self.lockstep and (self.pending or not self._reference_ready(msg)):
            self.pending.append(msg)
            return
        self._control(msg)

    def _preview(self, k: int) -> np.ndarray | None:
        """theta_ref(k .. k + lead) in deg, holding the newest earlier sample where missing."""
        if not self.reference:
            return None
        values = np.empty(self.lead + 1)
        last = None
        for j in range(self.lead + 1):
            value = self.reference.get(k + j)
            if value is None:
                if last is None:
                    earlier = [i for i in self.reference if i <= k + j]
                    if not earlier:
                        return None
                    value = self.reference[max(earlier)]
                else:
                    value = last
            values[j] = value
            last = value
        return values

    def _control(self, msg: JointState) -> None:
        start = time.perf_counter()
        k = self._sample_index(msg)
        ref = self._preview(k)
        if ref is None:
            u = 0.0
        else:
            u = self.core.step(
                rad_to_deg(msg.position[0]),
                rad_to_deg(msg.position[1]),
                rad_to_deg(msg.velocity[0]),
                rad_to_deg(msg.velocity[1]),
                float(msg.effort[0]),
                ref,
            )
        self._out.data = u
        self.pub.publish(self._out)
        self.commands_sent += 1
        self.compute_times_s.append(time.perf_counter() - start)
        for old in [i for i in self.reference if i < k - REFERENCE_KEEP_BEHIND]:
            del self.reference[old]


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_inverse_controller controller_node``."""
    run_node(ControllerNode, args)


if __name__ == "__main__":
    main()
