"""A plant process driven as a ROS 2 user drives it: its lifecycle through the ``change_state`` /
``get_state`` services (what ``ros2 lifecycle set|get`` call) and its parameters through rclpy's
parameter client (what ``ros2 param set|get`` call). The test node stands in for the controller:
it answers every real-time sample with 1 V until told to stop.
"""

from __future__ import annotations

import re
import time

import pytest
from node_processes import START_TIMEOUT_S, STOP_TIMEOUT_S, Proc, node
from spun_node import SpunNode

from rfl_plant_sim.common.rclpy_compat import has

pytestmark = pytest.mark.graph
VOLTS = 1.0
PLANT = "/rfl_plant"


class User(SpunNode):
    """The test's node: lifecycle and parameter clients of ``rfl_plant``, a controller that
    answers each joint_states sample with :data:`VOLTS` while ``answering``, and the plant's
    ``/diagnostics`` loop statuses.
    """

    def __init__(self, commanding: bool = True) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from rfl_plant_sim.common.qos import command_qos, diagnostics_qos, loop_qos

        super().__init__("rfl_test_user", spin_timeout_s=0.05)
        self.efforts: list[float] = []
        self.diagnostics: list[dict[str, str]] = []
        self.answering = commanding
        self.pub = (self.node.create_publisher(Float64, "/rfl/voltage",
                                               command_qos("reliable", False))
                    if commanding else None)
        self.node.create_subscription(JointState, "/rfl/joint_states", self._on_state,
                                      loop_qos("reliable", False))
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                      diagnostics_qos())
        self.start()


    def _on_state(self, msg) -> None:
        from std_msgs.msg import Float64

        self.efforts.append(float(msg.effort[0]))
        if self.answering:
            self.pub.publish(Float64(data=VOLTS))

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == "rfl_plant: loop":
                self.diagnostics.append({kv.key: kv.value for kv in status.values})

    def wait_samples(self, n: int) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        while len(self.efforts) < n:
            assert time.monotonic() < deadline, f"only {len(self.efforts)} samples arrived"
            time.sleep(0.01)



def plant_process(*params: str) -> Proc:
    return Proc(node("plant_node", "mode:=realtime", "min_subscribers:=1", *params))


def test_plant_process_through_its_lifecycle() -> None:
    plant = plant_process("managed:=true")
    user = User()
    try:
        assert user.state(PLANT) == "unconfigured"
        assert user.transition(PLANT, "configure") and user.state(PLANT) == "inactive"
        time.sleep(0.3)
        assert user.efforts == []  # configured, not active: no sample
        assert user.transition(PLANT, "activate") and user.state(PLANT) == "active"
        user.wait_samples(200)
        assert VOLTS in user.efforts[-50:]
        assert user.transition(PLANT, "deactivate") and user.state(PLANT) == "inactive"
        # deactivated at sample k: one more sample, k + 1, stepped with the safe voltage; the
        # user, subscribed before the start, gets every sample, however late on a loaded host
        k = int(re.search(r"deactivated at sample (\d+)",
                          plant.wait_for("deactivated at sample")).group(1))
        user.wait_samples(k + 2)
        assert user.efforts[-1] == 0.0  # the last sample stepped with the safe voltage
        time.sleep(0.3)
        assert len(user.efforts) == k + 2  # and no sample after it
        assert not user.transition(PLANT, "activate")  # the run ended: refused, with its reason
        plant.wait_for("cannot activate: the run ended")
        assert user.state(PLANT) == "inactive"
        assert user.transition(PLANT, "cleanup") and user.state(PLANT) == "unconfigured"
        assert user.transition(PLANT, "shutdown", ends_process=True)
        assert plant.p.wait(STOP_TIMEOUT_S) == 0  # shutdown ends the process
    finally:
        user.close()
        plant.stop()


def test_plant_parameters_at_run_time() -> None:
    plant = plant_process("watchdog_s:=0.5")  # unmanaged (the default): it starts by itself
    user = User()
    try:
        user.wait_samples(100)
        # the run is active: the watchdog may be retuned (as the README does) but stays on and
        # at most 1 s
        refused = user.set(PLANT, "watchdog_s", 5.0)
        assert not refused.successful and "stays on, at most 1 s" in refused.reason
        refused = user.set(PLANT, "watchdog_s", -1.0)
        assert not refused.successful and "asked off" in refused.reason
        assert user.set(PLANT, "watchdog_s", 0.2).successful
        refused = user.set(PLANT, "mode", "lockstep")
        assert not refused.successful and "read-only" in refused.reason
        refused = user.set(PLANT, "safe_voltage_v", 2.0)
        assert not refused.successful and "may only move toward 0 V" in refused.reason
        deadline = time.monotonic() + START_TIMEOUT_S
        while not any(d.get("watchdog_s") == "0.2" for d in user.diagnostics):
            assert time.monotonic() < deadline, user.diagnostics[-1:]
            time.sleep(0.05)  # the value in use is reported
        user.answering = False
        # the new timeout, not the 50 ms default (a trip under load before the change says so)
        line = plant.wait_for("(limit 200 ms)")
        silence_ms = float(re.search(r"no command for ([0-9.]+) ms", line).group(1))
        assert silence_ms >= 199.95  # logged rounded to 0.1 ms
    finally:
        user.close()
        plant.stop()


def test_a_plant_configured_again_is_followed_by_the_running_controller() -> None:
    """The README's nodes started alone, the plant managed: after a run, cleanup and configure
    give the plant's samples a new publisher GID. The controller and the reference node, still
    running from the first run, follow the same node to it, so the second run is controlled.
    """
    plant = plant_process("managed:=true", "duration_s:=2.0", "min_subscribers:=3")
    reference = Proc(node("reference_node", "scenario:=step", "mode:=realtime"))
    controller = Proc(node("controller_node", "controller:=lqr", "mode:=realtime",
                           "min_command_subscribers:=1"))
    user = User(commanding=False)  # the controller answers, the test only watches
    try:
        for run in (1, 2):
            if run == 2:
                assert user.transition(PLANT, "deactivate") and user.transition(PLANT, "cleanup")
            start = len(user.efforts)
            assert user.transition(PLANT, "configure") and user.transition(PLANT, "activate")
            plant.wait_for("finished after", START_TIMEOUT_S, nth=run)
            efforts = user.efforts[start:]
            # the step (20 deg from t = 1 s) commanded by the LQR, not a plant at rest
            assert len(efforts) > 500 and max(abs(v) for v in efforts) > 1.0, (run, efforts[-5:])
        if has("message_info_publisher_gid"):  # without GIDs (Jazzy) there is none to follow
            line = controller.wait_for("came back with a new gid", STOP_TIMEOUT_S)
            assert "/rfl/joint_states: its publisher /rfl_plant" in line and "following it" in line
            reference.wait_for("/rfl/joint_states: its publisher /rfl_plant came back",
                               STOP_TIMEOUT_S)
    finally:
        user.close()
        for proc in (controller, reference, plant):
            proc.stop()
def test_a_plant_deactivated_before_its_run_started_activates_again() -> None:
    """As any ROS 2 lifecycle node: inactive -> active again, as long as no sample was stepped
    (a run that started does not resume: test_plant_process_through_its_lifecycle).
    """
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    plant = plant_process("managed:=true", "min_subscribers:=2")  # waits for a 2nd subscriber
    user = User()
    try:
        assert user.transition(PLANT, "configure") and user.transition(PLANT, "activate")
        plant.wait_for("activated")  # active, waiting for its second subscriber: no run yet
        assert user.transition(PLANT, "deactivate") and user.state(PLANT) == "inactive"
        # no run had started: it may be activated again
        assert user.transition(PLANT, "activate") and user.state(PLANT) == "active"
        assert user.efforts == []
        user.node.create_subscription(JointState, "/rfl/joint_states", lambda _msg: None,
                                      QoSProfile(depth=10,
                                                 reliability=ReliabilityPolicy.BEST_EFFORT))
        user.wait_samples(100)  # the re-activated plant started once its peers were there
        assert VOLTS in user.efforts[-50:]
    finally:
        user.close()
        plant.stop()
