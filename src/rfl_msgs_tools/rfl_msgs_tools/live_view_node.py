"""ROS 2 node streaming a running bench to Foxglove: the live view (docs/live_view.md).

It subscribes to the bench's topics in its namespace (``rfl/joint_states``, ``rfl/reference``,
``rfl/voltage``, ``rfl/loop_stats``, ``/diagnostics``: relative names, so ``-r __ns:=/rig1``
views ``/rig1``) and serves them on a Foxglove WebSocket server as the JSON channels of
:mod:`rfl_msgs_tools.live.channels` (deg, deg/s, V, the loop statistics), logged on the
samples' time base (:mod:`rfl_msgs_tools.live.records`). Open ``ws://127.0.0.1:8765`` in the
Foxglove app and load ``config/foxglove_layout.json``.

A view never holds the loop back: its subscriptions are best effort (they match the bench's
reliable publishers, and the plant counts at least, not exactly, its subscribers), and a message
is converted only while a Foxglove client subscribes to its channel. Its clients are bounded
(:mod:`rfl_msgs_tools.live.guard`: handshake timeout, connection cap, a per-client queue that
drops and counts for a slow reader), and :meth:`LiveViewNode.close` takes at most about 2 s
whatever they do.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.node import Node

from rfl_msgs_tools.live.channels import (
    DIAGNOSTICS,
    JOINT_STATES,
    LIVE_CHANNELS,
    LOOP_STATS,
    REFERENCE,
    VOLTAGE,
)
from rfl_msgs_tools.live.guard import GuardLimits
from rfl_msgs_tools.live.records import (
    BenchTime,
    Record,
    diagnostics_record,
    joint_state_record,
    loop_stats_record,
    reference_record,
    stamp_ns,
    voltage_record,
)
from rfl_msgs_tools.live.server import DEFAULT_HOST, DEFAULT_PORT, LiveServer
from rfl_plant_sim.common.cdr import joint_state_callback
from rfl_plant_sim.common.node_main import destroyed_on_error, run_node
from rfl_plant_sim.common.parameters import ParameterSpec, declare_parameters
from rfl_plant_sim.common.qos import command_qos, diagnostics_qos, loop_qos, stats_qos
from rfl_plant_sim.common.sim_time import fix_use_sim_time
from rfl_plant_sim.common.wire import relative

__all__ = ["NODE_NAME", "PARAMETERS", "LiveViewNode", "main"]

NODE_NAME = "rfl_live_view"
#: Best effort: the view takes what arrives and never slows a reliable publisher down.
_RELIABILITY = "best_effort"
#: The largest TCP port.
_MAX_PORT = 65535
#: The default client bounds.
_LIMITS = GuardLimits()

#: The live view's ROS parameters (docs/conventions.md, Parameters).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "host", DEFAULT_HOST,
        "Address the Foxglove WebSocket server binds (127.0.0.1: this machine only; 0.0.0.0: "
        "every interface)",
    ),
    ParameterSpec(
        "port", DEFAULT_PORT,
        "TCP port of the Foxglove WebSocket server (0 = any free port, logged at start; rfl "
        "hil --live-port)",
        minimum=0, maximum=_MAX_PORT,
    ),
    ParameterSpec(
        "max_clients", _LIMITS.max_clients,
        "Connections served at once (handshaking or connected); one more is closed at once and "
        "counted as refused",
        minimum=1, maximum=1024,
    ),
    ParameterSpec(
        "handshake_timeout_s", _LIMITS.handshake_timeout_s,
        "Time a new connection has to send its complete WebSocket upgrade request, else it is "
        "closed and counted",
        unit="s", minimum=0.1, maximum=60.0,
    ),
    ParameterSpec(
        "client_queue_messages", _LIMITS.queue_messages,
        "Messages queued for one client; for a client that reads slower, the oldest message is "
        "dropped and counted",
        minimum=16, maximum=65536,
    ),
    ParameterSpec(
        "counts_file", "",
        "With a path: the clients' counts are written there as JSON when the view closes "
        "(rfl hil --layout multi puts them in its summary); empty: logged only",
    ),
)


class LiveViewNode(Node):
    """Serves the bench's topics to Foxglove clients; see the module docstring."""

    @destroyed_on_error
    def __init__(self, **kwargs: object) -> None:
        super().__init__(NODE_NAME, **kwargs)
        declare_parameters(self, PARAMETERS)
        fix_use_sim_time(self, owns_clock=False)
        p = self.get_parameter
        limits = GuardLimits(max_clients=int(p("max_clients").value),
                             handshake_timeout_s=float(p("handshake_timeout_s").value),
                             queue_messages=int(p("client_queue_messages").value))
        self.server = LiveServer(str(p("host").value), int(p("port").value), LIVE_CHANNELS,
                                 limits)
        self.now = BenchTime()
        self.sent = {c.topic: 0 for c in LIVE_CHANNELS}
        #: Whether the plant's final statistics (the last ``rfl/loop_stats``) came in.
        self.final_stats_seen = False
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, String

        samples = loop_qos(_RELIABILITY, False)
        self._subs = [
            self.create_subscription(
                JointState, relative(JOINT_STATES.topic),
                joint_state_callback(self._on_joint_state, JointState), samples, raw=True),
            self.create_subscription(
                JointState, relative(REFERENCE.topic),
                joint_state_callback(self._forward(REFERENCE.topic, reference_record),
                                     JointState), samples, raw=True),
            self.create_subscription(
                Float64, relative(VOLTAGE.topic),
                self._forward(VOLTAGE.topic, lambda m: voltage_record(m, self.now)),
                command_qos(_RELIABILITY, False)),
            self.create_subscription(
                String, relative(LOOP_STATS.topic), self._on_loop_stats, stats_qos()),
            self.create_subscription(
                DiagnosticArray, relative(DIAGNOSTICS.topic),
                self._forward(DIAGNOSTICS.topic, lambda m: diagnostics_record(m, self.now)),
                diagnostics_qos()),
        ]
        self.get_logger().info(
            f"live view on {self.server.url}: {', '.join(c.topic for c in LIVE_CHANNELS)}")

    def _send(self, topic: str, record: Record | None) -> None:
        if record is not None:
            self.server.log(topic, record[0], record[1])
            self.sent[topic] += 1

    def _forward(
        self, topic: str, convert: Callable[[Any], Record | None]
    ) -> Callable[[Any], None]:
        """A callback sending ``convert(msg)`` on ``topic`` while a client subscribes to it."""

        def on_message(msg: Any) -> None:
            if self.server.wanted(topic):
                self._send(topic, convert(msg))

        return on_message

    def _on_joint_state(self, msg: Any) -> None:
        # the bench's time advances with every sample, viewed or not
        self.now.sample(stamp_ns(msg.header.stamp))
        if self.server.wanted(JOINT_STATES.topic):
            self._send(JOINT_STATES.topic, joint_state_record(msg))

    def _on_loop_stats(self, msg: Any) -> None:
        record = loop_stats_record(msg, self.now)  # 1 Hz: parsed viewed or not, for its end
        if record is not None and record[0]["final"]:
            self.final_stats_seen = True
        if self.server.wanted(LOOP_STATS.topic):
            self._send(LOOP_STATS.topic, record)

    def client_counts(self) -> dict[str, Any]:
        """The clients' counts (:class:`~rfl_msgs_tools.live.guard.GuardCounts`), the messages
        sent per channel, whether the plant's final statistics came in (``final_stats``) and
        whether the server's stop outlasted its timeout.
        """
        return {**self.server.client_counts, "sent": dict(self.sent),
                "final_stats": self.final_stats_seen,
                "stop_timed_out": self.server.stop_timed_out}

    def close(self) -> None:
        """Abort the clients and stop the Foxglove server (idempotent; about 2 s at most)."""
        if self.server.is_open:
            self.server.close()
            counts = self.client_counts()
            self.get_logger().info(f"live view closed: {counts}")
            path = str(self.get_parameter("counts_file").value)
            if path:
                tmp = Path(f"{path}.tmp")
                tmp.write_text(json.dumps(counts) + "\n")
                tmp.replace(path)


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_msgs_tools live_view_node [--ros-args -p port:=8765]``."""
    run_node(LiveViewNode, args)


if __name__ == "__main__":
    main()
