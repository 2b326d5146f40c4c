"""ROS 2 node replaying a bag's RFL topics with their recorded timing (or as fast as possible).

Messages are republished as their recorded CDR bytes. ``rate`` scales the recorded log-time
gaps (2.0 plays twice as fast); ``rate`` 0 plays as fast as possible. The node exits when the
bag is done and every subscriber acknowledged every message (reliable QoS: a message a
subscriber has not yet taken is resent until then, at most ``wait_for_acked_s``), so a player
that ends right after its last message does not take the unacknowledged ones with it.
"""

from __future__ import annotations

import time

from rclpy.duration import Duration
from rclpy.node import Node

from rfl_msgs_tools.bag import RFL_TOPIC_TYPES, BagError, open_reader
from rfl_msgs_tools.recorder_node import _message_class
from rfl_plant_sim.common.node_main import run_node
from rfl_plant_sim.common.parameters import ParameterSpec, declare_parameters
from rfl_plant_sim.common.qos import rfl_qos

__all__ = ["PARAMETERS", "PlayerNode", "main"]

#: Default of ``wait_for_subscribers_s``: how long the player waits for a subscriber on each
#: topic before it starts anyway, s.
WAIT_FOR_SUBSCRIBERS_S = 2.0
#: Default of ``wait_for_acked_s``: how long the player waits, after its last message, for the
#: subscribers to acknowledge every message, s.
WAIT_FOR_ACKED_S = 5.0

#: The player's ROS parameters (docs/conventions.md, Parameters).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "bag", "",
        "Bag folder to replay (path). Required: the default \"\" names no bag and the node "
        "exits with an error, so set it, e.g. -p bag:=bags/run1",
    ),
    ParameterSpec(
        "rate", 1.0,
        "Playback speed factor (no unit): 1.0 = recorded timing, 2.0 = twice as fast, 0.0 = as "
        "fast as possible",
        minimum=0.0,
    ),
    ParameterSpec(
        "topics", list(RFL_TOPIC_TYPES), "Topics to replay (names) when the bag holds them",
    ),
    ParameterSpec(
        "wait_for_subscribers_s", WAIT_FOR_SUBSCRIBERS_S,
        "Wait at most this long for a subscriber on each topic before playing anyway",
        unit="s",
    ),
    ParameterSpec(
        "wait_for_acked_s", WAIT_FOR_ACKED_S,
        "After the last message, wait at most this long for every subscriber to acknowledge "
        "every message (reliable QoS) before the node exits",
        unit="s",
    ),
)


class PlayerNode(Node):
    """Replays ``bag``; :attr:`done` turns True after the last message."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("rfl_player", **kwargs)
        declare_parameters(self, PARAMETERS)
        p = self.get_parameter
        from pathlib import Path

        self.bag = Path(str(p("bag").value))
        self.rate = float(p("rate").value)
        self.wait_for_subscribers_s = float(p("wait_for_subscribers_s").value)
        self.wait_for_acked_s = float(p("wait_for_acked_s").value)
        wanted = [str(t) for t in p("topics").value]
        reader = open_reader(self.bag)
        conns = [c for c in reader.connections if c.topic in wanted]
        if not conns:
            reader.close()
            raise BagError(f"{self.bag}: none of the topics {', '.join(wanted)}")
        qos = rfl_qos(False)
        self.pubs = {
            c.topic: self.create_publisher(_message_class(c.msgtype), c.topic, qos)
            for c in conns
        }
        self._iter = iter(reader.messages(connections=conns))
        self._reader = reader
        self._t0_log: int | None = None
        self._t0_wall = 0.0
        self._next = None
        self.published = 0
        self.done = False
        self._created = time.monotonic()
        self._timer = self.create_timer(0.0005, self._on_timer)

    def _on_timer(self) -> None:
        if self.done:
            return
        if self._t0_log is None:
            waiting = any(pub.get_subscription_count() == 0 for pub in self.pubs.values())
            if waiting and time.monotonic() - self._created < self.wait_for_subscribers_s:
                return
        while True:
            if self._next is None:
                self._next = next(self._iter, None)
                if self._next is None:
                    self._finish()
                    return
            conn, t_ns, raw = self._next
            if self._t0_log is None:
                self._t0_log, self._t0_wall = t_ns, time.monotonic()
            if self.rate > 0:
                due = self._t0_wall + (t_ns - self._t0_log) / 1e9 / self.rate
                if time.monotonic() < due:
                    return
            self.pubs[conn.topic].publish(bytes(raw))
            self.published += 1
            self._next = None

    def _finish(self) -> None:
        self._timer.cancel()
        self._reader.close()
        timeout = Duration(nanoseconds=int(max(self.wait_for_acked_s, 0.0) * 1e9))
        unacked = [t for t, pub in self.pubs.items() if not pub.wait_for_all_acked(timeout)]
        if unacked:
            self.get_logger().warning(
                f"not acknowledged within {self.wait_for_acked_s} s on {', '.join(unacked)}"
            )
        self.done = True
        self.get_logger().info(f"played {self.published} messages from {self.bag}")

    def close(self) -> None:
        """Release the bag reader."""
        if not self.done:
            self._reader.close()
            self.done = True


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_msgs_tools player_node --ros-args -p bag:=BAG -p rate:=1.0``."""
    run_node(PlayerNode, args)


if __name__ == "__main__":
    main()
