"""The floor of the real-time loop: the graph's shape, with callbacks that only answer.

``rfl bench`` runs it in the same run as the graph, as the baseline of the round trip, of the
late commands and of the recorder's log-time period (docs/realtime.md). Everything the graph's
real-time loop relies on is the same: one process, one EventsExecutor in one thread (``rfl
hil``'s default layout), the plant's deadline loop (:func:`~rfl_plant_sim.common.realtime.
drive_plant` over :class:`~rfl_plant_sim.plant.supervisor.DeadlineSchedule`), the loop's QoS
and message types, and :class:`~rfl_plant_sim.common.loop_stats.LoopStats` measuring what it
measures on the plant. What is left out is all of the nodes' own work:

- a bare plant publishes a JointState per sample (CDR bytes serialised once, as the plant node
  publishes bytes) and steps nothing;
- a bare controller answers each with a Float64 at once, computing nothing;
- a bare recorder takes both topics raw and notes when each joint state arrived, writing
  nothing.

So the graph's round trip and late commands cannot be better than this floor's on the same
host at the same time, and the recorder's log-time period deviation cannot be better than the
bare recorder's.
"""

from __future__ import annotations

import time
from typing import Any

from rfl_plant_sim.common.loop_stats import LoopStats, summarize
from rfl_plant_sim.common.realtime import drive_plant, freeze_gc
from rfl_plant_sim.plant.supervisor import DeadlineSchedule

__all__ = ["bench_echo_floor"]

#: Topics of the floor graph (apart from the graph's own).
STATE_TOPIC = "/rfl_floor/joint_states"
COMMAND_TOPIC = "/rfl_floor/voltage"
#: How long the floor graph may take to connect, s.
CONNECT_TIMEOUT_S = 10.0
#: How long, after the last deadline, the floor waits for the answers and deliveries still in
#: flight, s (a hang detector: an idle host needs a millisecond).
DRAIN_TIMEOUT_S = 30.0
NS_PER_S = 1_000_000_000


class _BarePlant:
    """What :func:`drive_plant` ticks: publish sample k on its deadline, count its command."""

    def __init__(self, node: Any, samples: int, dt_ns: int, qos: Any, cmd_qos: Any) -> None:
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        self.dt_ns = dt_ns
        self.samples = samples
        self.k = 0
        self.started = False
        self.finished = False
        self.command_fresh = False
        self.stats = LoopStats(dt_ns / NS_PER_S)
        self.schedule = DeadlineSchedule(dt_ns)
        self.pub = node.create_publisher(JointState, STATE_TOPIC, qos)
        node.create_subscription(Float64, COMMAND_TOPIC, self._on_command, cmd_qos, raw=True)
        msg = JointState()
        msg.position = [0.0, 0.0]
        msg.velocity = [0.0, 0.0]
        msg.effort = [0.0, 0.0]
        self._msg = serialize_message(msg)  # CDR bytes, as the plant node publishes its samples

    def start(self) -> None:
        self.started = True
        self.schedule.start(self._publish())

    def _publish(self) -> float:
        now = time.perf_counter()
        self.stats.published(self.k, now)
        self.pub.publish(self._msg)
        return now

    def _on_command(self, _raw: bytes) -> None:
        self.stats.command(time.perf_counter())
        self.command_fresh = True

    def next_deadline(self) -> float:
        deadline = self.schedule.next_deadline(self.k, time.perf_counter(), self.stats.last_t)
        if deadline.resync_s is not None:
            self.stats.reanchor(deadline.resync_s)
        return deadline.due

    def on_deadline(self) -> None:
        self.stats.tick(self.k)
        self.command_fresh = False
        self.k += 1
        if self.k >= self.samples:
            self.finished = True
            return
        self._publish()


def bench_echo_floor(seconds: float, dt_s: float = 0.002) -> dict[str, Any]:
    """Run the floor graph (module docstring) in real time for ``seconds``, then take the
    answers and deliveries still in flight (at most :data:`DRAIN_TIMEOUT_S`).

    Returns
    -------
    dict
        The bare plant's :meth:`LoopStats.summary` (round trip, late commands, period
        deviation; ms), and ``recorder_period_dev_ms``: the deviation of the bare recorder's
        receive times from the nominal period, ms.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from rfl_plant_sim.common.qos import command_qos, loop_qos

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        qos, cmd_qos = loop_qos("reliable", False), command_qos("reliable", False)
        plant_node, ctrl, rec = (rclpy.create_node(n, context=context)
                                 for n in ("floor_plant", "floor_controller", "floor_recorder"))
        dt_ns = round(dt_s * NS_PER_S)
        plant = _BarePlant(plant_node, round(seconds / dt_s), dt_ns, qos, cmd_qos)
        answer_pub = ctrl.create_publisher(Float64, COMMAND_TOPIC, cmd_qos)
        answer = Float64()
        ctrl.create_subscription(JointState, STATE_TOPIC,
                                 lambda _raw: answer_pub.publish(answer), qos, raw=True)
        received: list[float] = []
        rec.create_subscription(JointState, STATE_TOPIC,
                                lambda _raw: received.append(time.perf_counter()), qos, raw=True)
        rec.create_subscription(Float64, COMMAND_TOPIC, lambda _raw: None, cmd_qos, raw=True)
        executor = EventsExecutor(context=context)
        for node in (plant_node, ctrl, rec):
            executor.add_node(node)
        give_up = time.monotonic() + CONNECT_TIMEOUT_S
        while plant.pub.get_subscription_count() < 2 or answer_pub.get_subscription_count() < 2:
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() > give_up:
                raise RuntimeError("the floor graph did not connect")
        freeze_gc()
        plant.start()
        drive_plant(executor, plant, stop=lambda: False)
        # the last samples' answers and deliveries may still be in flight on a busy host: take
        # them, so that every sample is answered, timed and received, however late
        give_up = time.monotonic() + DRAIN_TIMEOUT_S
        while (plant.stats.commands < plant.samples or len(received) < plant.samples) \
                and time.monotonic() < give_up:
            executor.spin_once(timeout_sec=0.01)
        executor.shutdown()
    finally:
        rclpy.try_shutdown(context=context)
    periods = [b - a for a, b in zip(received, received[1:])]
    return {**plant.stats.summary(final=True),
            "recorder_period_dev_ms": summarize(abs(p - dt_s) for p in periods),
            "recorder_samples": len(received)}
