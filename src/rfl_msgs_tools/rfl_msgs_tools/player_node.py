"""ROS 2 node replaying a bag with its recorded timing, as ``ros2 bag play`` does.

Messages are republished as their recorded CDR bytes, on a playback clock in bag time
(:mod:`rfl_msgs_tools.bag.playback`): ``rate`` scales it (2.0 plays twice as fast),
``start_offset_s`` starts that far into the bag, ``playback_duration_s`` stops after that much
bag time, ``loop`` starts again at the end (after ``delay_s``, which also comes before the first
pass), ``clock_hz`` publishes the playback clock on ``/clock`` (the bag's own ``/clock`` is then
not played), ``topics`` and ``exclude_topics`` choose what plays (every topic by default).
``rfl bag play`` maps ``ros2 bag play``'s flags onto these parameters (docs/bags.md).

Each topic is offered with the QoS its recorded publishers offered (the bag's
``offered_qos_profiles``: reliability and durability, when all publishers agreed; rosbag2's
rule), at the bench's history depth. Without ``loop`` the node exits when the bag is done and
every subscriber acknowledged every message (reliable QoS: a message a subscriber has not yet
taken is resent until then, at most ``wait_for_acked_s``), so a player that ends right after its
last message does not take the unacknowledged ones with it. Topic names are relative (the node's
namespace applies).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from rfl_msgs_tools.bag import BagError, open_reader
from rfl_msgs_tools.bag.playback import PlaybackClock, PlaybackOptions
from rfl_msgs_tools.bag.qos import adapt_offer_to_recorded, profile_from_rosbags
from rfl_msgs_tools.recorder_node import _message_class
from rfl_plant_sim.common.node_main import destroyed_on_error, run_node
from rfl_plant_sim.common.parameters import ParameterSpec, declare_parameters
from rfl_plant_sim.common.qos import rfl_qos
from rfl_plant_sim.common.sim_time import fix_use_sim_time
from rfl_plant_sim.common.wire import CLOCK_TOPIC, NS_PER_S, relative

__all__ = ["PARAMETERS", "PlayerNode", "main"]

#: Default of ``wait_for_subscribers_s``: how long the player waits for a subscriber on each
#: topic before it starts anyway, s.
WAIT_FOR_SUBSCRIBERS_S = 2.0
#: Default of ``wait_for_acked_s``: how long the player waits, after its last message, for the
#: subscribers to acknowledge every message, s.
WAIT_FOR_ACKED_S = 5.0
#: Period of the timer that publishes due messages, s.
TICK_S = 0.0005

#: The player's ROS parameters (docs/conventions.md, Parameters).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "bag", "",
        "Bag folder to replay (path). Required: the default \"\" names no bag and the node "
        "exits with an error, so set it, e.g. -p bag:=bags/run1",
    ),
    ParameterSpec(
        "rate", 1.0,
        "Playback speed factor (> 0, no unit): 1.0 = recorded timing, 2.0 = twice as fast "
        "(ros2 bag play --rate)",
        minimum=0.0,
    ),
    ParameterSpec(
        "topics", [""],
        "Topics to replay (names); [''] or [] = every topic of the bag (ros2 bag play --topics)",
    ),
    ParameterSpec(
        "exclude_topics", [""],
        "Topics not to replay (names); [''] = none (ros2 bag play --exclude-topics)",
    ),
    ParameterSpec(
        "loop", False,
        "Start again at the start offset when the bag is done, until stopped (ros2 bag play "
        "--loop)",
    ),
    ParameterSpec(
        "clock_hz", 0.0,
        "Publish the playback clock (bag time) on /clock at this rate; the bag's own /clock is "
        "then not replayed. 0 = no /clock (ros2 bag play --clock)",
        unit="Hz", minimum=0.0,
    ),
    ParameterSpec(
        "start_offset_s", 0.0,
        "Start this far after the bag's first message (ros2 bag play --start-offset)",
        unit="s", minimum=0.0,
    ),
    ParameterSpec(
        "delay_s", 0.0,
        "Wait this long before playing, on every loop (ros2 bag play --delay)",
        unit="s", minimum=0.0,
    ),
    ParameterSpec(
        "playback_duration_s", -1.0,
        "Play this much bag time from the start offset; negative = to the end (ros2 bag play "
        "--playback-duration)",
        unit="s",
    ),
    ParameterSpec(
        "wait_for_subscribers_s", WAIT_FOR_SUBSCRIBERS_S,
        "Wait at most this long for a matched subscriber on each topic before playing anyway",
        unit="s",
    ),
    ParameterSpec(
        "wait_for_acked_s", WAIT_FOR_ACKED_S,
        "After the last message, wait at most this long for every subscriber to acknowledge "
        "every message (reliable QoS) before the node exits; 0 = do not wait (ros2 bag play "
        "--wait-for-all-acked, in ms there)",
        unit="s", minimum=0.0,
    ),
)


def _names(values: list[str]) -> tuple[str, ...]:
    """A string-array parameter without its empty placeholders."""
    return tuple(str(v) for v in values if str(v))


def _publisher_qos(connection: Any) -> QoSProfile:
    """The QoS to offer on a topic: the recorded publishers' reliability and durability when
    they all agreed (rosbag2's rule), else the bench's default; the bench's history depth.
    """
    qos = rfl_qos(False)
    recorded = adapt_offer_to_recorded(
        [profile_from_rosbags(q) for q in getattr(connection.ext, "offered_qos_profiles", [])]
    )
    if recorded is not None:
        if recorded["reliability"] == "best_effort":
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        if recorded["durability"] == "transient_local":
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


class PlayerNode(Node):
    """Replays ``bag``; :attr:`done` turns True after the last message (never with ``loop``)."""

    @destroyed_on_error
    def __init__(self, **kwargs: object) -> None:
        super().__init__("rfl_player", **kwargs)
        declare_parameters(self, PARAMETERS)
        fix_use_sim_time(self, owns_clock=True)  # it publishes the bag's /clock
        p = self.get_parameter
        self.bag = Path(str(p("bag").value))
        self.options = PlaybackOptions(
            rate=float(p("rate").value),
            loop=bool(p("loop").value),
            clock_hz=float(p("clock_hz").value),
            topics=_names(p("topics").value),
            exclude_topics=_names(p("exclude_topics").value),
            start_offset_s=float(p("start_offset_s").value),
            delay_s=float(p("delay_s").value),
            playback_duration_s=float(p("playback_duration_s").value),
        ).check()
        self.wait_for_subscribers_s = float(p("wait_for_subscribers_s").value)
        self.wait_for_acked_s = float(p("wait_for_acked_s").value)
        reader = open_reader(self.bag)
        chosen = set(self.options.select(c.topic for c in reader.connections))
        self._conns = [c for c in reader.connections if c.topic in chosen]
        if not self._conns:
            reader.close()
            raise BagError(f"{self.bag}: none of its topics is chosen to play "
                           f"(topics {list(self.options.topics) or 'all'}, excluded "
                           f"{list(self.options.exclude_topics)})")
        self._reader = reader
        self.start_ns, self.stop_ns = self.options.window(int(reader.start_time),
                                                          int(reader.end_time) - 1)
        # matched subscriptions per topic (the publisher's matched event): a subscriber the
        # graph lists may not be matched yet, and a message before the match does not reach it
        self._matched: dict[str, int] = {c.topic: 0 for c in self._conns}
        self.pubs = {  # in the node's namespace: /rig1/rfl/joint_states in /rig1
            c.topic: self.create_publisher(
                _message_class(c.msgtype), relative(c.topic), _publisher_qos(c),
                event_callbacks=PublisherEventCallbacks(
                    matched=lambda info, t=c.topic: self._matched.__setitem__(
                        t, int(info.current_count))))
            for c in self._conns
        }
        self.pub_clock = None
        if self.options.clock_hz > 0:
            from rosgraph_msgs.msg import Clock as ClockMsg

            # rosbag2's clock QoS (rclcpp::ClockQoS): best effort, keep last 1.
            self.pub_clock = self.create_publisher(
                ClockMsg, relative(CLOCK_TOPIC),
                QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
            self._clock_msg = ClockMsg()
            self.create_timer(1.0 / self.options.clock_hz, self._publish_clock,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._iter: Any = None
        self._playback: PlaybackClock | None = None
        self._next: Any = None
        self._resume_at = math.inf
        self.published = 0
        self.passes = 0
        self.done = False
        self._created = time.monotonic()
        self._timer = self.create_timer(TICK_S, self._on_timer,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- the passes over the bag ---------------------------------------------------------
    def _begin_pass(self, now: float) -> None:
        """Start a pass: after ``delay_s``, the clock at the start offset."""
        self._iter = iter(self._reader.messages(connections=self._conns, start=self.start_ns,
                                                stop=self.stop_ns))
        self._playback = PlaybackClock(self.start_ns, self.options.rate, now + self.options.delay_s)
        self._next = None
        self.passes += 1

    def _waiting_for_subscribers(self) -> bool:
        waiting = any(count == 0 for count in self._matched.values())
        return waiting and time.monotonic() - self._created < self.wait_for_subscribers_s

    def _on_timer(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        if self._playback is None:
            if self._waiting_for_subscribers():
                return
            self._begin_pass(now)
        assert self._playback is not None
        while True:
            if self._next is None:
                self._next = next(self._iter, None)
                if self._next is None:
                    if self.options.loop:
                        self._begin_pass(time.monotonic())
                        continue
                    self._finish()
                    return
            conn, t_ns, raw = self._next
            if time.monotonic() < self._playback.due_s(t_ns):
                return
            self.pubs[conn.topic].publish(bytes(raw))
            self.published += 1
            self._next = None

    def _publish_clock(self) -> None:
        if self.done or self.pub_clock is None:
            return
        t_ns = self.start_ns if self._playback is None else self._playback.now_ns(time.monotonic())
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(t_ns, NS_PER_S)
        self.pub_clock.publish(self._clock_msg)

    def _finish(self) -> None:
        self._timer.cancel()
        self._reader.close()
        if self.wait_for_acked_s > 0:
            timeout = Duration(nanoseconds=int(self.wait_for_acked_s * NS_PER_S))
            unacked = [t for t, pub in self.pubs.items() if not pub.wait_for_all_acked(timeout)]
            if unacked:
                self.get_logger().warning(
                    f"not acknowledged within {self.wait_for_acked_s} s on {', '.join(unacked)}"
                )
        self.done = True
        self.get_logger().info(f"played {self.published} messages from {self.bag}")

    def close(self) -> None:
        """Release the bag reader (after a stop signal, or in a loop)."""
        if not self.done:
            self._reader.close()
            self.done = True
            self.get_logger().info(
                f"stopped after {self.published} messages ({self.passes} passes) from {self.bag}")


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_msgs_tools player_node --ros-args -p bag:=BAG -p rate:=1.0``."""
    run_node(PlayerNode, args)


if __name__ == "__main__":
    main()
