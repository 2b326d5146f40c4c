"""One publisher per loop topic, through `rfl hil` (docs/faults.md).

A second process on the run's domain publishes on /rfl/voltage or /rfl/reference while a run
goes on. In lock-step the run must stop with one clear line naming the intruder (its commands
would otherwise step the plant: another run, silently), the bag closed and readable. In real
time the plant must refuse and count the intruder's commands: none of them reaches the plant
or the bag, and the run goes on with its own controller.
"""

from __future__ import annotations

import json
import signal
import time

import numpy as np
import pytest
from node_processes import RFL, Proc, finish_rfl, needs_publisher_gid, start_rfl
from spun_node import SpunNode

from rfl_msgs_tools.bag import bag_info, read_run
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT, EXIT_FAULT, EXIT_INTERRUPTED

pytestmark = pytest.mark.graph

#: The intruder's command, V: a value no shipped controller sends on the step scenario.
INTRUDER_V = 7.77
#: Its period, s.
INTRUDER_PERIOD_S = 0.002
#: It starts once it has seen this many of the plant's samples: the run is under way.
START_AFTER_SAMPLES = 50


class Intruder(SpunNode):
    """A node of its own context that publishes on ``topic`` every period once the run is
    under way, until closed; its publisher exists from the start (``from_start``) or turns
    up when it starts publishing.
    """

    def __init__(self, topic: str, from_start: bool = False) -> None:
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from rfl_plant_sim.common.qos import rfl_qos

        super().__init__("rfl_intruder", spin_timeout_s=INTRUDER_PERIOD_S / 4)
        self.seen_samples = 0
        self.sent = 0
        qos = rfl_qos(True)
        # best effort: matches the plant's publisher in both modes
        self.node.create_subscription(JointState, "/rfl/joint_states", self._on_state,
                                      qos_profile_sensor_data)
        if topic == "/rfl/voltage":
            self._publisher_args = (Float64, topic, 10)
            self.message = Float64(data=INTRUDER_V)
        else:
            self._publisher_args = (JointState, topic, qos)
            self.message = JointState()
            self.message.position = [0.5]
        self.pub = self.node.create_publisher(*self._publisher_args) if from_start else None
        self._next_t = time.monotonic()
        self.start()

    def _on_state(self, _msg) -> None:
        self.seen_samples += 1

    def spin_step(self) -> None:
        """Take what came in; once the run is under way, publish every period."""
        super().spin_step()
        now = time.monotonic()
        if self.seen_samples >= START_AFTER_SAMPLES and now >= self._next_t:
            if self.pub is None:  # it turns up in the middle of the run
                self.pub = self.node.create_publisher(*self._publisher_args)
            self.pub.publish(self.message)
            self.sent += 1
            self._next_t = now + INTRUDER_PERIOD_S


@pytest.fixture
def localhost(monkeypatch):
    """The intruder discovers on the host only, as `rfl hil` does by default."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def _run_with_intruder(topic: str, args: list[str], timeout_s: float,
                       from_start: bool = False):
    intruder = Intruder(topic, from_start) if from_start else None
    proc = start_rfl(["hil", "--controller", "lqr", "--scenario", "step", *args])
    intruder = intruder or Intruder(topic)
    try:
        result = finish_rfl(proc, timeout_s)
    finally:
        intruder.close()
    return result, intruder


def _refused_at_start(last: str, topic: str) -> bool:
    """Whether ``last`` is the refusal of a run that sees a second publisher on ``topic`` as it
    starts (the graph may list a node before its name: "a node not named yet" stands for it).
    """
    return (last.startswith(f"rfl: error: 2 publishers on {topic} (")
            and ("/rfl_intruder" in last or "a node not named yet" in last)
            and last.endswith("): a run takes the commands of one controller; stop the "
                              "other or use another ROS_DOMAIN_ID"))


def _refused_mid_run(last: str, topic: str) -> bool:
    """Whether ``last`` is the refusal of a lock-step run that meets a second publisher's
    message on ``topic`` (named once the graph knows its node).
    """
    return (last.startswith("rfl: error: lock-step needs exactly one ")
            and topic in last and " gid 01." in last and "run stopped" in last
            and ("(node " not in last or "(node /rfl_intruder)" in last))


@needs_publisher_gid
@pytest.mark.parametrize("layout", ["single", "multi"])
@pytest.mark.parametrize("topic", ["/rfl/voltage", "/rfl/reference"])
def test_a_second_publisher_stops_a_lockstep_run(tmp_path, localhost, topic, layout):
    bag = tmp_path / "bag"
    result, intruder = _run_with_intruder(
        topic, ["--mode", "lockstep", "--layout", layout, "--duration", "60", "--out", bag], 90)
    assert intruder.sent > 0
    assert "Traceback" not in result.stderr
    last = result.stderr.strip().splitlines()[-1]
    # Two refusals are correct: the intruder's first message stops the run, a fault at run
    # time, or (on a loaded machine, where the run's start checks come late) the start checks
    # see its publisher and refuse to start (docs/conventions.md, Exit codes).
    if _refused_at_start(last, topic):
        assert result.returncode == EXIT_BAD_INPUT, result.stderr[-3000:]
    else:
        assert _refused_mid_run(last, topic), last
        assert result.returncode == EXIT_FAULT, result.stderr[-3000:]
    samples = bag_info(bag).topics["/rfl/joint_states"]["count"]  # closed and readable
    assert samples < 30_000  # stopped long before the 60 s
    if samples > 1:
        run = read_run(bag)
        assert not np.any(np.isclose(run.command_v, INTRUDER_V))  # none of its commands


@needs_publisher_gid
@pytest.mark.parametrize("layout", ["single", "multi"])
def test_a_run_does_not_start_beside_a_second_commanding_node(tmp_path, localhost, layout):
    bag = tmp_path / "bag"
    result, intruder = _run_with_intruder(
        "/rfl/voltage", ["--layout", layout, "--out", bag], 60, from_start=True)
    last = result.stderr.strip().splitlines()[-1]
    refused = _refused_at_start(last, "/rfl/voltage")
    # Discovery may show the intruder only after the start (it then commands mid-run): the
    # run stops at its first command instead, a fault at run time, as in the test above.
    if refused:
        assert result.returncode == EXIT_BAD_INPUT, result.stderr[-3000:]
        assert intruder.sent == 0  # the run never started
    else:
        assert _refused_mid_run(last, "/rfl/voltage"), last
        assert result.returncode == EXIT_FAULT, result.stderr[-3000:]


@needs_publisher_gid
def test_a_second_controller_is_refused_in_real_time(tmp_path, localhost):
    bag = tmp_path / "bag"
    summary = tmp_path / "summary.json"
    hil = Proc([*RFL, "hil", "--controller", "lqr", "--scenario", "step", "--mode", "realtime",
                "--duration", "100000", "--out", str(bag), "--summary-json", str(summary)])
    intruder = Intruder("/rfl/voltage")
    try:
        # the plant refuses the intruder while the run goes on (however late, on a loaded
        # host, the intruder starts), and so does the recorder, whichever discovers it first;
        # then the run is stopped
        for node in ("rfl_plant", "rfl_recorder"):
            hil.wait_for(f"[{node}]: /rfl/voltage: refusing the messages of a second publisher")
        hil.p.send_signal(signal.SIGINT)
        hil.p.wait(timeout=60)
    finally:
        code = hil.stop()
        intruder.close()
    assert code == EXIT_INTERRUPTED, hil.log
    data = json.loads(summary.read_text())
    assert intruder.sent > 0
    # the plant refused the commands it got from the intruder and took none of them
    assert 0 < data["foreign_commands"] <= intruder.sent, data
    assert data["stats"]["plant"]["faults"]["foreign_commands"] == data["foreign_commands"]
    assert data["stats"]["plant"]["faults"]["foreign_command_publishers"] == 1
    assert data["stats"]["recorder_refused"]["/rfl/voltage"] > 0
    run = read_run(bag)
    assert not np.any(np.isclose(run.command_v, INTRUDER_V))
    assert not np.any(np.isclose(run.u_prev_v, INTRUDER_V))  # applied voltages
    # the controller kept commanding (how many samples a loaded controller answers in time
    # depends on the load; every command recorded is its own, above)
    assert bag_info(bag).topics["/rfl/voltage"]["count"] > 0
    assert "refused commands of another publisher" in hil.stdout
