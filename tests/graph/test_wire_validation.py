"""Spoofed and malformed messages published into a running graph (docs/faults.md).

The plant, reference and controller nodes run as processes of their own (the installed
executables); the test process publishes the bad messages and watches the topics. Each node
is bound to the first publisher of each topic it takes, so it must refuse the test's messages
as a second publisher's, go on, count them, log the publisher once with its node, and
report the count at shutdown (and the controller in its statistics). One joint state stamped
1e6 s once made the reference node publish 5e8 samples in one callback (ignoring SIGINT
meanwhile); the binding refuses it, and behind it the stamp guard refuses such a stamp from the
bound publisher too (tests/rfl_plant_sim/common/test_stamp_guard.py).
"""

from __future__ import annotations

import json
import re
import signal
import threading
import time

import pytest
from node_processes import START_TIMEOUT_S, STOP_TIMEOUT_S, Proc, needs_publisher_gid, node
from spun_node import SpunNode

pytestmark = pytest.mark.graph

DT_NS = 2_000_000
#: How far ahead of the plant's clock the bad stamps jump: 1e6 s, 5e8 samples of 2 ms.
FAR_NS = 1_000_000 * 1_000_000_000


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Wire(SpunNode):
    """The test's rclpy node: watches the RFL topics and publishes the bad messages."""

    def __init__(self, lockstep: bool) -> None:
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, String

        from rfl_plant_sim.common.qos import command_qos, rfl_qos, stats_qos

        super().__init__("rfl_wire_spoofer", spin_timeout_s=0.05)
        qos = rfl_qos(lockstep)
        self.lock = threading.Lock()
        self.states: list[tuple[float, int]] = []  # (receive time, stamp ns), 2 joints
        self.references: list[tuple[float, int]] = []  # with a position
        self.spoofed: set[int] = set()  # the stamps this node published, not recorded
        self.voltages: list[float] = []
        self.controller_stats: dict = {}
        sub = self.node.create_subscription
        sub(JointState, "/rfl/joint_states", self._on_state, qos)
        sub(JointState, "/rfl/reference", self._on_reference, qos)
        sub(Float64, "/rfl/voltage", lambda _m: self._add(self.voltages, time.monotonic()),
            command_qos("reliable", lockstep))
        sub(String, "/rfl/controller_stats", self._on_stats, stats_qos())
        self.pub_state = self.node.create_publisher(JointState, "/rfl/joint_states", qos)
        self.pub_reference = self.node.create_publisher(JointState, "/rfl/reference", qos)
        self.pub_clock = self.node.create_publisher(Clock, "/clock", qos)
        self.JointState, self.Clock = JointState, Clock
        self.start()

    def _add(self, target: list, item) -> None:
        with self.lock:
            target.append(item)

    def _on_state(self, msg) -> None:
        stamp = _stamp_ns(msg.header.stamp)
        if len(msg.position) == 2 and stamp not in self.spoofed:
            self._add(self.states, (time.monotonic(), stamp))

    def _on_reference(self, msg) -> None:
        stamp = _stamp_ns(msg.header.stamp)
        if len(msg.position) == 1 and stamp not in self.spoofed:
            self._add(self.references, (time.monotonic(), stamp))

    def _on_stats(self, msg) -> None:
        with self.lock:
            self.controller_stats = json.loads(msg.data)


    def wait_states(self, n: int, timeout: float = START_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout
        while len(self.states) < n:
            if time.monotonic() > deadline:
                raise AssertionError(f"only {len(self.states)} plant samples arrived")
            time.sleep(0.01)

    def wait_matched(self, publisher, count: int, timeout: float = START_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout
        while publisher.get_subscription_count() < count:
            if time.monotonic() > deadline:
                raise AssertionError(f"{publisher.topic_name}: {count} subscribers never matched")
            time.sleep(0.01)

    def joint_state(self, stamp_ns: int, joints: int = 2):
        self.spoofed.add(stamp_ns)
        msg = self.JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.position = [0.0] * joints
        msg.velocity = [0.0] * joints
        msg.effort = [0.0] * joints
        return msg

    def reference(self, stamp_ns: int, with_position: bool = True):
        self.spoofed.add(stamp_ns)
        msg = self.JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.position = [0.0] if with_position else []
        return msg

    def clock(self, stamp_ns: int):
        msg = self.Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
        return msg



def _in_window(times: list[float], start: float, end: float) -> int:
    return sum(1 for t in times if start <= t < end)


class _Graph:
    """The reference node (step), the LQR controller and a plant that ends itself after
    ``duration_s``, all in ``mode``, as processes.
    """

    def __init__(self, mode: str, duration_s: float, min_subscribers: int,
                 *controller_params: str) -> None:
        self.reference = Proc(node("reference_node", "scenario:=step", f"mode:={mode}"))
        self.controller = Proc(node("controller_node", "controller:=lqr", f"mode:={mode}",
                                    *controller_params))
        self.plant = Proc(node("plant_node", f"mode:={mode}", f"duration_s:={duration_s}",
                               f"min_subscribers:={min_subscribers}", "shutdown_when_done:=true"))
        self.codes: dict[str, int | None] = {}

    def plant_finished(self, timeout_s: float) -> str:
        """The plant's "finished after" line, once it logged it and exited."""
        final = self.plant.wait_for("finished after", timeout=timeout_s)
        self.codes["plant"] = self.plant.p.wait(STOP_TIMEOUT_S)
        return final

    def end_peers(self) -> None:
        """SIGINT to the reference node and the controller, which honour it at once."""
        for name, proc in (("reference", self.reference), ("controller", self.controller)):
            proc.p.send_signal(signal.SIGINT)
            self.codes[name] = proc.p.wait(STOP_TIMEOUT_S)

    def stop(self, wire: Wire | None) -> None:
        """Close the test's own node (if it was made), then end every process."""
        if wire is not None:
            wire.close()
        for proc in (self.plant, self.controller, self.reference):
            proc.stop()

    def assert_clean_exits(self) -> None:
        """Each ended with 0, or at the teardown deadline (the node's own hang guard)."""
        for name, proc in (("plant", self.plant), ("reference", self.reference),
                           ("controller", self.controller)):
            code = self.codes[name]
            assert code == 0 or proc.ended_by_teardown_deadline(), proc.log


@needs_publisher_gid
def test_spoofed_messages_into_a_realtime_graph() -> None:
    """A joint state stamped 1e6 s ahead of the plant's clock, one stamped 0 (the plant stamps
    ROS time), one with a single joint, a reference without a position and one 1e6 s ahead: the
    reference node and the controller refuse and count each, and the graph goes on.
    """
    graph = _Graph("realtime", 5.0, 3, "stats_period_s:=0.2")
    reference, controller, plant = graph.reference, graph.controller, graph.plant
    wire = None
    try:
        wire = Wire(lockstep=False)
        wire.wait_states(500)  # 1 s into the run
        wire.wait_matched(wire.pub_state, 3)  # reference node, controller, this node
        wire.wait_matched(wire.pub_reference, 2)  # controller, this node
        with wire.lock:
            newest = wire.states[-1][1]
        t_spoof = time.monotonic()
        wire.pub_state.publish(wire.joint_state(newest + FAR_NS))
        wire.pub_state.publish(wire.joint_state(0))  # backwards (the plant stamps ROS time)
        wire.pub_state.publish(wire.joint_state(newest + 2 * DT_NS + 1, joints=1))  # one joint
        wire.pub_reference.publish(wire.reference(newest + 3 * DT_NS + 1, with_position=False))
        wire.pub_reference.publish(wire.reference(newest + FAR_NS))
        graph.plant_finished(START_TIMEOUT_S)
        time.sleep(0.3)  # the controller's last statistics
        with wire.lock:
            states = list(wire.states)
            references = list(wire.references)
            voltages = list(wire.voltages)
            stats = dict(wire.controller_stats)
        graph.end_peers()
    finally:
        graph.stop(wire)
    graph.assert_clean_exits()
    # the graph goes on after the spoofs: plant samples, references and commands keep coming
    # (at what rate depends on the host's load; bench/ measures the rates)
    after = {name: _in_window([t for t, *_ in series], t_spoof, float("inf"))
             for name, series in (("plant", states), ("reference", references),
                                  ("controller", [(t,) for t in voltages]))}
    print(f"messages after the spoofs: {after}")
    assert all(n > 0 for n in after.values()), after
    # the reference node published no sample ahead of the plant's clock: no burst to 1e6 s
    last_state_ns = max(stamp for _t, stamp in states)
    assert max(stamp for _t, stamp in references) <= last_state_ns + 2 * DT_NS
    assert len(references) <= len(states) + 2
    # refused, counted, logged once per publisher with its node, reported at shutdown and in
    # the controller's statistics
    refusal = "refusing the messages of a second publisher, gid "
    lines = reference.grep(f"/rfl/joint_states: {refusal}")
    assert len(lines) == 1 and "(node /rfl_wire_spoofer)" in lines[0], reference.log
    assert reference.grep("refused 3 messages of other publishers: /rfl/joint_states 3"), \
        reference.log
    assert len(controller.grep(refusal)) == 2, controller.log  # one per topic
    assert controller.grep("refused 5 messages of other publishers: /rfl/joint_states 3, "
                           "/rfl/reference 2"), controller.log
    assert stats["bad_messages"] == {}, stats
    assert {t: b["foreign_messages"] for t, b in stats["publishers"].items()} == {
        "/rfl/joint_states": 3, "/rfl/reference": 2}, stats
    assert "Traceback" not in "".join(reference.lines + controller.lines + plant.lines)


@needs_publisher_gid
def test_spoofed_stamps_into_a_lockstep_graph() -> None:
    """A joint state and a /clock stamped 1e6 s in the middle of a lock-step run: the run
    completes every sample (the controller's queue does not wait for sample 5e8, the reference
    node does not publish up to it), and both nodes report the message they refused.
    """
    graph = _Graph("lockstep", 3.0, 2)
    reference, controller, plant = graph.reference, graph.controller, graph.plant
    wire = None
    try:
        wire = Wire(lockstep=True)
        wire.wait_states(300)
        wire.wait_matched(wire.pub_state, 2)  # controller, this node
        wire.wait_matched(wire.pub_clock, 1)  # the reference node
        with wire.lock:
            newest = wire.states[-1][1]
        wire.pub_state.publish(wire.joint_state(newest + FAR_NS))
        wire.pub_clock.publish(wire.clock(newest + FAR_NS))
        final = graph.plant_finished(60)
        graph.end_peers()
    finally:
        graph.stop(wire)
    graph.assert_clean_exits()
    assert int(re.search(r"finished after (\d+) samples", final).group(1)) == 1500
    assert not plant.grep("lock-step watchdog")
    assert reference.grep("refused 1 message of other publishers: /clock 1"), reference.log
    assert controller.grep("refused 1 message of other publishers: /rfl/joint_states 1"), \
        controller.log
