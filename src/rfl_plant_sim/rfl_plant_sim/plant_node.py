"""ROS 2 node simulating the rotary flexible link (hardware in the loop).

Publishes ``/rfl/joint_states`` (and ``/clock`` in lock-step), subscribes ``/rfl/voltage``.

Modes
-----
realtime
    A wall-clock timer at ``rate_hz`` advances the plant with the latest command held (zero-order
    hold). Late or missing commands are counted, never waited for.
lockstep
    The plant advances one sample only after the command for the current sample arrived, and
    publishes ``/clock`` before each sample; the run is deterministic.
"""

from __future__ import annotations

import math

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from rfl_plant_sim.model import load_model_file, paper_model_path
from rfl_plant_sim.plant import PlantSample, PlantSimulator
from rfl_plant_sim.ros_common import rfl_qos, run_node
from rfl_plant_sim.wire import (
    CLOCK_TOPIC,
    JOINT_NAMES,
    JOINT_STATES_TOPIC,
    VOLTAGE_TOPIC,
    deg_to_rad,
)

__all__ = ["PlantNode", "main"]

MODES = ("realtime", "lockstep")
#: How often (s) a lock-step plant checks whether its peers are connected before it starts.
START_POLL_S = 0.01


class PlantNode(Node):
    """The simulated RFL; see the module docstring for the two modes."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("rfl_plant", **kwargs)
        self.declare_parameter("model_file", "")
        self.declare_parameter("mode", "realtime")
        self.declare_parameter("rate_hz", 0.0)
        self.declare_parameter("initial_state", [0.0])
        self.declare_parameter("saturation_v", 10.0)
        self.declare_parameter("noise_std_deg", 0.0)
        self.declare_parameter("noise_seed", -1)
        self.declare_parameter("quantization_deg", 0.0)
        self.declare_parameter("integrator", "")
        self.declare_parameter("duration_s", 0.0)
        self.declare_parameter("autostart", True)
        self.declare_parameter("min_subscribers", 1)
        self.declare_parameter("shutdown_when_done", False)

        p = self.get_parameter
        model_file = p("model_file").value or str(paper_model_path())
        self.model = load_model_file(model_file)
        self.mode = str(p("mode").value)
        if self.mode not in MODES:
            raise ValueError(f"parameter mode must be one of {MODES}, got {self.mode!r}")
        x0 = list(p("initial_state").value)
        seed = int(p("noise_seed").value)
        self.sim = PlantSimulator(
            self.model,
            saturation_v=float(p("saturation_v").value),
            initial_state=np.array(x0) if len(x0) == self.model.order else None,
            noise_std_deg=float(p("noise_std_deg").value),
            noise_seed=seed if seed >= 0 else None,
            quantization_deg=float(p("quantization_deg").value),
            integrator=str(p("integrator").value) or None,
        )
        rate = float(p("rate_hz").value) or 1.0 / self.model.dt
        self.dt_ns = int(round(1e9 / rate))
        duration = float(p("duration_s").value)
        self.n_samples = int(round(duration * 1e9 / self.dt_ns)) if duration > 0 else 0
        self.min_subscribers = int(p("min_subscribers").value)
        self.shutdown_when_done = bool(p("shutdown_when_done").value)
        self.done = False

        lockstep = self.mode == "lockstep"
        qos = rfl_qos(lockstep)
        self.pub_state = self.create_publisher(JointState, JOINT_STATES_TOPIC, qos)
        self.pub_clock = self.create_publisher(Clock, CLOCK_TOPIC, qos) if lockstep else None
        self.create_subscription(Float64, VOLTAGE_TOPIC, self._on_voltage, qos)

        self.started = False
        self.finished = False
        self.latest_command_v = 0.0
        self.command_fresh = False
        self.commands_received = 0
        self.late_commands = 0
        self.ignored_commands = 0
        self._msg = JointState()
        self._msg.name = list(JOINT_NAMES)
        self._timer = None
        self._start_timer = None
        if bool(p("autostart").value):
            self._start_timer = self.create_timer(START_POLL_S, self._try_autostart)
        self.get_logger().info(
            f"plant '{self.model.name}' in {self.mode} mode, dt={self.dt_ns / 1e9:g} s, "
            f"integrator={self.sim.integrator}, "
            f"{self.n_samples or 'unlimited'} samples"
        )

    # -- start and stop ------------------------------------------------------------------
    def peers_ready(self) -> bool:
        """True when enough subscribers listen and a controller publishes commands."""
        return (
            self.pub_state.get_subscription_count() >= self.min_subscribers
            and self.count_publishers(VOLTAGE_TOPIC) >= 1
        )

    def _try_autostart(self) -> None:
        if self.peers_ready():
            self.start()

    def start(self) -> None:
        """Publish sample 0 and, in real time, start the wall-clock timer."""
        if self.started:
            return
        self.started = True
        if self._start_timer is not None:
            self._start_timer.cancel()
        self._publish(self.sim.measure())
        if self.mode == "realtime":
            self._timer = self.create_timer(self.dt_ns / 1e9, self._on_tick)

    def _finish(self) -> None:
        self.finished = True
        self.done = self.shutdown_when_done
        if self._timer is not None:
            self._timer.cancel()
        self.get_logger().info(
            f"finished after {self.sim.k} samples; late commands {self.late_commands}, "
            f"non-finite commands {self.sim.non_finite_commands}"
        )

    # -- stepping ------------------------------------------------------------------------
    def _publish(self, sample: PlantSample) -> None:
        t_ns = sample.k * self.dt_ns
        if self.pub_clock is not None:
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(t_ns, 1_000_000_000)
            self.pub_clock.publish(clock)
        msg = self._msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
        msg.position = [deg_to_rad(sample.theta_deg), deg_to_rad(sample.alpha_deg)]
        msg.velocity = [deg_to_rad(sample.theta_rate_deg_s), deg_to_rad(sample.alpha_rate_deg_s)]
        msg.effort = [sample.u_prev_v, 0.0]
        self.pub_state.publish(msg)

    def _advance(self, command_v: float) -> None:
        self.sim.step(command_v)
        if self.n_samples and self.sim.k >= self.n_samples:
            self._finish()
            return
        self._publish(self.sim.measure())

    def _on_voltage(self, msg: Float64) -> None:
        if not self.started or self.finished:
            self.ignored_commands += 1
            return
        self.commands_received += 1
        if self.mode == "lockstep":
            self._advance(float(msg.data))
        else:
            self.latest_command_v = float(msg.data)
            self.command_fresh = True

    def _on_tick(self) -> None:
        if self.finished:
            return
        if not self.command_fresh:
            self.late_commands += 1
        self.command_fresh = False
        command = self.latest_command_v
        if not math.isfinite(command):
            self.latest_command_v = 0.0
        self._advance(command)


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_plant_sim plant_node``."""
    run_node(PlantNode, args)


if __name__ == "__main__":
    main()
