"""ROS 2 node recording topics into a rosbag2 directory with MCAP storage.

Subscriptions are ``raw=True``: the wire CDR bytes go to the bag without re-serialisation, each
message logged at its receive time on the node's clock, as rosbag2 does (with
``use_sim_time`` in lock-step, that is the simulated clock). The recorder subscribes the topics
in its namespace (``/rig1/rfl/joint_states`` in ``/rig1``) and records them under their names in
the root namespace (``/rfl/joint_states``), so a rig's bag is the same in any namespace.

What a bag says about itself (docs/bags.md)
-------------------------------------------
- Per topic, the QoS its publishers offered, as rosbag2 records it (``offered_qos_profiles`` in
  ``metadata.yaml`` and in the MCAP channel): taken from the graph when the topic's first
  message arrives (or when the bag closes, for a topic without messages).
- ``ros_distro`` and ``custom_data``: the run's provenance from the ``controller``,
  ``scenario``, ``model_file`` and ``profile`` parameters (with the sha256 of the files they
  name) and ``lockstep`` (the mode); ``rfl hil`` sets them all.

Topics
------
The loop topics (joint states, voltage, reference, ``/clock``) are subscribed at once with the
loop's QoS. The others, ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) and any topic named
in ``extra_topics``, are subscribed once a publisher appears, with its type from the graph and
a QoS that matches every publisher (rosbag2's rule: reliable and transient-local only when every
publisher offers them); a bag can hold any standard ROS 2 message type.

What changed the run
--------------------
``/parameter_events`` and the plant's and the controller's ``transition_event`` topics
(:data:`~rfl_msgs_tools.bag.format.GRAPH_EVENT_TOPICS`, in the default ``topics``) are
subscribed at once, with the QoS ROS 2 publishes them with. A message is written only when it
announces a change (:func:`rfl_msgs_tools.graph_events.changes_of`: a parameter changed or
deleted, a transition other than configure and activate); each change is kept
(:attr:`RecorderNode.changes`) and the first transition out of the active state is announced to
the listeners of :meth:`RecorderNode.on_stop_from_outside` (``rfl hil`` ends the run on it).

One publisher per loop topic
----------------------------
Each loop topic is bound to its first publisher (by GID,
:class:`~rfl_plant_sim.common.publisher_binding.PublisherBinding`): another process publishing
on it is not recorded but counted, and reported once. The bag then holds the run's own
commands, samples and references only, however busy the topic is; :meth:`foreign_line` says
whether another publisher was refused (``rfl hil`` stops a lock-step run on it).

Start-up (``wait_for_commands``)
--------------------------------
With ``wait_for_commands`` the recorder subscribes to ``/rfl/joint_states`` only once its
``/rfl/voltage`` subscription has matched a publisher. The plant waits for its
``min_subscribers`` on joint_states, so a run cannot start before the recorder takes the
commands (commands are volatile in both modes: those sent before the match are lost). Together
with the controller's ``min_command_subscribers`` (the writer's side of the same match) the
launch file and ``rfl hil --layout multi`` set both; ``rfl hil`` sets it for an outside
controller too.

Crash safety
------------
- SIGINT or SIGTERM (:func:`run_node`): the node first takes the messages already delivered
  to it (:meth:`drain`, until none arrived for ``DRAIN_QUIET_S``, at most ``DRAIN_LIMIT_S``),
  then :meth:`close` writes the bag's footer and ``metadata.yaml``: standard readers open it
  and it holds everything received before the signal.
- SIGKILL or a crash: every ``chunk_interval_s`` (wall clock, default 0.5 s) the open MCAP chunk
  is finished and written to the file, so the bag on disk lacks at most that last interval;
  ``rfl bag repair BAG`` turns it into a closed bag.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from rfl_msgs_tools.bag import COMPRESSIONS, RFL_TOPIC_TYPES, BagError, BagWriter
from rfl_msgs_tools.bag.format import GRAPH_EVENT_TOPICS, ROOT_TOPICS
from rfl_msgs_tools.bag.provenance import run_provenance
from rfl_msgs_tools.bag.qos import adapt_request_to_offers, profile_from_endpoint
from rfl_msgs_tools.graph_events import GraphChange, changes_of
from rfl_plant_sim.common.node_main import (
    EXECUTOR_PARAMETER,
    call_when_ready,
    destroyed_on_error,
    run_node,
)
from rfl_plant_sim.common.parameters import ParameterError, ParameterSpec, declare_parameters
from rfl_plant_sim.common.publisher_binding import (
    PublisherBinding,
    bound_callback,
    owner_lookup,
    refused_summary,
)
from rfl_plant_sim.common.qos import (
    RECORD_QOS_DEPTH,
    RELIABILITIES,
    command_qos,
    loop_qos,
    record_qos,
)
from rfl_plant_sim.common.sim_time import fix_use_sim_time
from rfl_plant_sim.common.wire import (
    CLOCK_TOPIC,
    JOINT_STATES_TOPIC,
    REFERENCE_TOPIC,
    VOLTAGE_TOPIC,
    relative,
)

__all__ = ["PARAMETERS", "RecorderNode", "main"]

#: Default ``chunk_interval_s``: the most a SIGKILL'd recorder loses, s.
CHUNK_INTERVAL_S = 0.5
#: The choices of ``clock_source``: the node's clock, or the newest recorded ``/clock``.
CLOCK_SOURCES = ("node", "clock_topic")
#: The loop topics, subscribed at once with the loop's QoS; every other topic is discovered.
LOOP_TOPICS = (JOINT_STATES_TOPIC, VOLTAGE_TOPIC, REFERENCE_TOPIC, CLOCK_TOPIC)
#: How often the recorder looks for the publishers of the topics it still waits for, s
#: (rosbag2's default topic polling interval).
DISCOVERY_PERIOD_S = 0.1

#: The recorder's ROS parameters (docs/conventions.md, Parameters).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "output", "rfl_bag",
        "Bag folder to create (path, relative to the working directory); it must not exist yet",
    ),
    ParameterSpec(
        "topics", list(RFL_TOPIC_TYPES),
        "Topics to record (names); only the RFL topics, whose types are known, are accepted. "
        "/clock is published by the plant in lockstep mode only; /diagnostics is recorded once "
        "a node publishes it",
    ),
    ParameterSpec(
        "extra_topics", [""],
        "More topics to record (names; [''] = none), of any standard ROS 2 message type: each "
        "is subscribed once a publisher appears, with the type it publishes (rfl hil "
        "--record-topic)",
    ),
    ParameterSpec(
        "controller", "",
        "Provenance: the run's controller, a shipped name or a sidecar .json path (the bag's "
        "custom_data gets the sha256 of its sidecar and ONNX file); an outside controller's "
        "name is recorded as it is. \"\" = not recorded",
    ),
    ParameterSpec(
        "scenario", "", "Provenance: the run's reference scenario (name). \"\" = not recorded",
    ),
    ParameterSpec(
        "model_file", "",
        "Provenance: the plant model file of the run (path; its sha256 is recorded). \"\" = "
        "not recorded",
    ),
    ParameterSpec(
        "profile", "",
        "Provenance: the plant profile of the run (name, or path of its file, whose sha256 is "
        "then recorded). \"\" = none",
    ),
    ParameterSpec(
        "compression", COMPRESSIONS[0], "MCAP chunk compression", choices=COMPRESSIONS,
    ),
    ParameterSpec(
        "lockstep", False,
        "true = transient-local QoS as the lock-step graph uses; set it (and use_sim_time) when "
        "the plant runs in lockstep mode",
    ),
    ParameterSpec(
        "chunk_interval_s", CHUNK_INTERVAL_S,
        "Crash safety (> 0): the open MCAP chunk reaches the disk at least this often (wall "
        "clock), so a killed recorder loses at most that much; `rfl bag repair BAG` recovers "
        "the rest",
        unit="s", minimum=0.0,
    ),
    ParameterSpec(
        "wait_for_commands", False,
        "Subscribe to /rfl/joint_states only once /rfl/voltage has a publisher, so a plant "
        "waiting for its min_subscribers does not start before the commands reach the bag (the "
        "launch file and rfl hil --layout multi set true)",
    ),
    ParameterSpec(
        "use_sim_time", False,
        "ROS 2 built-in: stamp each message's log time with /clock (simulated time, ns) instead "
        "of the wall clock. Set true in lockstep mode",
        built_in=True,
    ),
    ParameterSpec(
        "reliability", RELIABILITIES[0],
        "Reliability of the subscriptions in real time (best_effort accepts both kinds of "
        "publisher). Lock-step: reliable",
        choices=RELIABILITIES,
    ),
    ParameterSpec(
        "clock_source", CLOCK_SOURCES[0],
        "Log time source: node (the node's clock; sim time with use_sim_time) | clock_topic "
        "(the newest recorded /clock value: the same simulated time without rclpy's time "
        "source, which costs lock-step a third of its throughput; rfl hil uses it in lockstep)",
        choices=CLOCK_SOURCES,
    ),
    EXECUTOR_PARAMETER,
)
#: :meth:`RecorderNode.drain` stops when no message arrived for this long, s ...
DRAIN_QUIET_S = 0.2
#: ... or after this long in any case, s.
DRAIN_LIMIT_S = 2.0


def _message_class(msgtype: str) -> type:
    package, _, name = msgtype.split("/")
    module = __import__(f"{package}.msg", fromlist=[name])
    return getattr(module, name)  # type: ignore[no-any-return]


def _event_qos(topic: str) -> Any:
    """The QoS ROS 2 publishes graph event topic ``topic`` with: rclpy's parameter events
    profile, and rcl's default (reliable, volatile, keep last 10) for a transition event.
    """
    from rclpy.qos import QoSProfile, qos_profile_parameter_events

    return qos_profile_parameter_events if topic in ROOT_TOPICS else QoSProfile(depth=10)


class RecorderNode(Node):
    """Records ``topics`` (default: every RFL topic) into ``output``."""

    @destroyed_on_error
    def __init__(self, **kwargs: object) -> None:
        super().__init__("rfl_recorder", **kwargs)
        declare_parameters(self, PARAMETERS)
        fix_use_sim_time(self, owns_clock=False)  # log times from /clock: at start only
        p = self.get_parameter
        chunk_interval = float(p("chunk_interval_s").value)
        if not chunk_interval > 0:
            raise ParameterError(
                f"parameter chunk_interval_s must be positive, got {chunk_interval}")
        topics = [str(t) for t in p("topics").value]
        unknown = [t for t in topics if t not in RFL_TOPIC_TYPES]
        if unknown:
            raise ParameterError(
                f"parameter topics: no known type for {', '.join(unknown)}; "
                f"known: {', '.join(RFL_TOPIC_TYPES)}"
            )
        extra = ["/" + str(t).lstrip("/") for t in p("extra_topics").value if str(t)]
        # Every topic the bag may hold is declared now; a discovered one's type may still be
        # unknown (None): the writer takes it when its publisher appears.
        self._discover: dict[str, str | None] = {
            t: RFL_TOPIC_TYPES.get(t) for t in [*topics, *extra]
            if t not in LOOP_TOPICS and t not in GRAPH_EVENT_TOPICS
        }
        reliability, lockstep = str(p("reliability").value), bool(p("lockstep").value)
        self.writer = BagWriter(
            str(p("output").value),
            {t: RFL_TOPIC_TYPES[t] for t in topics},
            compression=str(p("compression").value),
            chunk_interval_s=chunk_interval,
            held=lockstep,  # a chunk's messages written together: no deadline to keep
            custom_data=self._provenance(),
        ).open()
        # Wall-clock (steady) timer, also under use_sim_time: flushes the chunk when idle too.
        self._flush_timer = self.create_timer(
            chunk_interval, self._flush_chunk, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        # best_effort subscriptions match best-effort and reliable publishers alike; the
        # commands' volatile one matches any controller's publisher (rclpy's default too).
        self._qos = record_qos(loop_qos(reliability, lockstep))
        self._command_qos = record_qos(command_qos(reliability, lockstep))
        # wait_for_commands: joint_states last, once /rfl/voltage has a publisher (below).
        self._deferred = [JOINT_STATES_TOPIC] if (
            bool(p("wait_for_commands").value)
            and JOINT_STATES_TOPIC in topics and VOLTAGE_TOPIC in topics
        ) else []
        self.sources: dict[str, PublisherBinding] = {}
        self._first_foreign: str | None = None
        self._foreign_listeners: list[Callable[[], None]] = []
        self._subs = {t: self._subscribe(t) for t in topics
                      if t not in self._deferred and t in LOOP_TOPICS}
        self.changes: list[GraphChange] = []
        self._stop_listeners: list[Callable[[], None]] = []
        for topic in topics:
            if topic in GRAPH_EVENT_TOPICS:
                self._subs[topic] = self._subscribe_events(topic)
        if self._deferred:
            call_when_ready(self, self._commands_matched, self._subscribe_deferred)
        self._init_log_clock()
        self._discovery_timer = self.create_timer(
            DISCOVERY_PERIOD_S, self._discover_topics, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.get_logger().info(
            f"recording {', '.join([*topics, *extra])} to {self.writer.path}")

    # -- provenance and offered QoS (docs/bags.md) ----------------------------------------
    def _provenance(self) -> dict[str, str]:
        """The bag's ``custom_data`` from the provenance parameters (docs/bags.md)."""
        p = self.get_parameter
        data, notes = run_provenance(
            controller=str(p("controller").value), scenario=str(p("scenario").value),
            mode="lockstep" if bool(p("lockstep").value) else "realtime",
            model_file=str(p("model_file").value), profile=str(p("profile").value),
        )
        for note in notes:
            self.get_logger().info(note)
        return data

    def _offers(self, topic: str) -> list[Any]:
        """What the graph's publishers of ``topic`` offer (rclpy's endpoint info)."""
        return list(self.get_publishers_info_by_topic(relative(topic)))

    def _note_offers(self, topic: str) -> None:
        """Record the QoS the publishers of ``topic`` offer, before its first message. A graph
        event topic gets the one QoS ROS 2 publishes it with (every node of the domain publishes
        ``/parameter_events``: their number is not the run's).
        """
        if topic in GRAPH_EVENT_TOPICS:
            self.writer.set_offered_qos(topic, [profile_from_endpoint(_event_qos(topic))])
            return
        self.writer.set_offered_qos(
            topic, [profile_from_endpoint(info.qos_profile) for info in self._offers(topic)])

    def _discover_topics(self) -> None:
        """Subscribe every topic still waited for that has a publisher now."""
        for topic in [t for t in self._discover if t not in self._subs]:
            offers = self._offers(topic)
            if not offers:
                continue
            msgtype = self._discover[topic] or str(offers[0].topic_type)
            try:
                if topic not in self.writer.topics:
                    self.writer.add_topic(topic, msgtype)
                message_class = _message_class(msgtype)
            except (BagError, ImportError, AttributeError, ValueError) as exc:
                self.get_logger().warning(f"not recording {topic}: {exc}")
                self._discover.pop(topic)
                continue
            from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

            adapted = adapt_request_to_offers(
                [profile_from_endpoint(info.qos_profile) for info in offers])
            qos = QoSProfile(
                depth=RECORD_QOS_DEPTH,
                reliability=ReliabilityPolicy[adapted["reliability"].upper()],
                durability=DurabilityPolicy[adapted["durability"].upper()],
            )
            self._subs[topic] = self.create_subscription(
                message_class, relative(topic),
                lambda data, topic=topic: self._on_message(topic, data), qos, raw=True,
            )
            self.get_logger().info(f"recording {topic} ({msgtype})")
        if all(t in self._subs for t in self._discover):
            self._discovery_timer.cancel()

    def _subscribe(self, topic: str) -> object:
        """Subscribe to loop topic ``topic`` in this node's namespace, bound to its first
        publisher; it is recorded as ``topic``.
        """
        source = PublisherBinding(topic, self._on_foreign, owner_lookup(self, relative(topic)))
        self.sources[topic] = source
        return self.create_subscription(
            _message_class(RFL_TOPIC_TYPES[topic]),
            relative(topic),
            bound_callback(source, lambda data, topic=topic: self._on_message(topic, data)),
            self._command_qos if topic == VOLTAGE_TOPIC else self._qos,
            raw=True,
        )

    def _subscribe_events(self, topic: str) -> object:
        """Subscribe to graph event topic ``topic`` with the QoS ROS 2 publishes it with."""
        message_class = _message_class(GRAPH_EVENT_TOPICS[topic])
        name = topic if topic in ROOT_TOPICS else relative(topic)
        return self.create_subscription(
            message_class, name,
            lambda data, topic=topic, cls=message_class: self._on_event(topic, cls, data),
            _event_qos(topic), raw=True)

    def _on_event(self, topic: str, message_class: type, data: bytes) -> None:
        """Write and keep a graph event that announces a change (else drop it)."""
        from rclpy.serialization import deserialize_message

        time_ns = self._log_time_ns(topic, data)
        changes = changes_of(topic, deserialize_message(data, message_class), time_ns,
                             self.get_namespace())
        if not changes:
            return
        self._on_message(topic, data)
        first_stop = not any(c.stops_run for c in self.changes)
        self.changes.extend(changes)
        for change in changes:
            self.get_logger().warning(f"changed during the run: {change.line()}")
        if first_stop and any(c.stops_run for c in changes):
            for listener in self._stop_listeners:
                listener()

    def on_stop_from_outside(self, listener: Callable[[], None]) -> None:
        """Call ``listener()`` when the first transition out of the active state arrives."""
        self._stop_listeners.append(listener)

    @property
    def stop_from_outside(self) -> GraphChange | None:
        """The first transition out of the active state received, None while there is none."""
        return next((c for c in self.changes if c.stops_run), None)

    def _on_foreign(self, line: str) -> None:
        first = self._first_foreign is None
        if first:
            self._first_foreign = line
        self.get_logger().warning(line)
        if first:
            for listener in self._foreign_listeners:
                listener()

    def on_first_foreign(self, listener: Callable[[], None]) -> None:
        """Call ``listener()`` when a loop topic first refuses a second publisher."""
        self._foreign_listeners.append(listener)

    def foreign_line(self) -> str | None:
        """The report of the first publisher refused on a loop topic, None while there is none."""
        return self._first_foreign

    @property
    def foreign_messages(self) -> dict[str, int]:
        """Messages refused so far, per loop topic (those with any)."""
        return {t: b.foreign_messages for t, b in self.sources.items() if b.foreign_messages}

    def _commands_matched(self) -> bool:
        return self._subs[VOLTAGE_TOPIC].get_publisher_count() >= 1  # type: ignore[attr-defined]

    def _subscribe_deferred(self) -> None:
        """``wait_for_commands``: subscribe to joint_states once the commands' publisher has
        matched. A plant waiting for its ``min_subscribers`` then cannot start before this
        recorder takes the controller's commands (with the controller's
        ``min_command_subscribers`` the match is checked from both ends).
        """
        self.sources[VOLTAGE_TOPIC].bind_sole(  # the controller, when it is the only one
            self.get_publishers_info_by_topic(relative(VOLTAGE_TOPIC)))
        for topic in self._deferred:
            self._subs[topic] = self._subscribe(topic)
        self._deferred = []

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return self.writer.counts

    def messages_taken(self) -> int:
        """Messages written so far, all topics together (it only grows)."""
        return sum(self.writer.counts.values())

    def _on_message(self, topic: str, data: bytes) -> None:
        writer = self.writer
        if writer.is_open:
            if not writer.has_channel(topic):
                self._note_offers(topic)
            writer.write(topic, self._log_time_ns(topic, data), data)

    # -- log times -----------------------------------------------------------------------
    def _init_log_clock(self) -> None:
        """``clock_source``: ``node`` (the node's clock, ROS time or sim time with
        ``use_sim_time``) or ``clock_topic`` (the newest recorded ``/clock`` value: the same
        simulated time without rclpy's time source, which costs lock-step a third of its
        throughput; docs/realtime.md).
        """
        source = str(self.get_parameter("clock_source").value)
        self._clock_topic = CLOCK_TOPIC if source == CLOCK_SOURCES[1] else None
        self._sim_now_ns = 0
        if self._clock_topic is not None and self._clock_topic not in self.writer.topics:
            raise ParameterError("parameter clock_source clock_topic needs /clock among the topics")

    def _log_time_ns(self, topic: str, data: bytes) -> int:
        if self._clock_topic is None:
            return self.get_clock().now().nanoseconds
        if topic == self._clock_topic and len(data) >= 12:
            # CDR: 4-byte encapsulation header (byte 1: 1 little endian), int32 sec, uint32 ns.
            sec, nanosec = struct.unpack_from("<iI" if data[1] & 1 else ">iI", data, 4)
            self._sim_now_ns = sec * 1_000_000_000 + nanosec
        return self._sim_now_ns

    def _flush_chunk(self) -> None:
        if self.writer.is_open:
            self.writer.flush()

    def drain(self, spin: Callable[[float], None]) -> None:
        """After a stop signal: keep taking delivered messages until the topics are quiet.

        ``spin(timeout_s)`` runs this node's callbacks once; see :data:`DRAIN_QUIET_S` and
        :data:`DRAIN_LIMIT_S`.
        """
        start = last_change = time.monotonic()
        total = self.messages_taken()
        while self.writer.is_open:
            spin(DRAIN_QUIET_S / 4)
            now = time.monotonic()
            count = self.messages_taken()
            if count != total:
                total, last_change = count, now
            elif now - last_change >= DRAIN_QUIET_S or now - start >= DRAIN_LIMIT_S:
                break

    def close(self) -> None:
        """Close the bag (idempotent); a topic without messages gets its offered QoS now."""
        if self.writer.is_open:
            for topic in self.writer.topics:
                if not self.writer.has_channel(topic):
                    self._note_offers(topic)
            self.writer.close()
            refused = refused_summary(self.sources.values())
            self.get_logger().info(f"closed {self.writer.path}: {self.writer.counts}" + (
                f"; {refused}, not recorded" if refused else ""))


def main(args: list[str] | None = None) -> None:
    """``ros2 run rfl_msgs_tools recorder_node --ros-args -p output:=BAG``."""
    run_node(RecorderNode, args)


if __name__ == "__main__":
    main()
