"""An outsider changes a running ``rfl hil`` run through the services every ROS 2 node offers:
the plant's and the controller's lifecycle (``change_state``, what ``ros2 lifecycle set`` calls)
and their parameters (``set_parameters``, what ``ros2 param set`` calls), from this test
process on the run's domain.

A run stopped by a transition ends with its own exit code, a line naming it, a summary that
lists it and a closed bag that holds the transition events; the safety limits cannot be loosened
while the run is active; a change the run accepts is in the summary and the bag.
"""

from __future__ import annotations

import json
import subprocess
import time

import pytest
from node_processes import BIN, START_TIMEOUT_S, Proc
from spun_node import SpunNode

from rfl_msgs_tools.bag import bag_info, iter_messages
from rfl_plant_sim.common.exit_codes import EXIT_STOPPED_FROM_OUTSIDE

pytestmark = pytest.mark.graph

#: How long a stopped run may take to end, with its bag closed and its summary written, s.
END_TIMEOUT_S = 30.0


class Outsider(SpunNode):
    """A node of the test's own on the run's domain: lifecycle and parameter clients of any
    node, and a count of the plant's samples. It spins in the test's thread, while it waits.
    """

    def __init__(self) -> None:
        super().__init__("outsider")

    def wait_samples(self, n: int) -> None:
        """Until ``n`` plant samples arrived (subscribed now: after the run's start, so that this
        subscriber never counts among the plant's ``min_subscribers``).
        """
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        seen = []
        self.node.create_subscription(
            JointState, "/rfl/joint_states", seen.append,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        deadline = time.monotonic() + START_TIMEOUT_S
        while len(seen) < n:
            assert time.monotonic() < deadline, f"only {len(seen)} samples arrived"
            self.executor.spin_once(timeout_sec=0.05)

    def wait_diagnostics(self, name: str, done) -> dict[str, str]:
        """The values of the first ``/diagnostics`` status ``name`` for which ``done(values)``
        holds (subscribed now).
        """
        from diagnostic_msgs.msg import DiagnosticArray

        from rfl_plant_sim.common.qos import diagnostics_qos

        seen: list[dict[str, str]] = []

        def on_message(msg) -> None:
            seen.extend({kv.key: kv.value for kv in s.values} | {"level": str(s.level[0])}
                        for s in msg.status if s.name == name)

        sub = self.node.create_subscription(DiagnosticArray, "/diagnostics", on_message,
                                            diagnostics_qos())
        deadline = time.monotonic() + START_TIMEOUT_S
        try:
            while True:
                found = next((v for v in seen if done(v)), None)
                if found is not None:
                    return found
                assert time.monotonic() < deadline, seen[-1:]
                self.executor.spin_once(timeout_sec=0.05)
        finally:
            self.node.destroy_subscription(sub)


@pytest.fixture
def outsider():
    user = Outsider()
    yield user
    user.close()


#: Samples the outsider waits for before it changes the run.
STEPPING_SAMPLES = 100


def start_hil(tmp_path, mode: str, layout: str, outsider: Outsider) -> Proc:
    """A long ``rfl hil`` run, once :data:`STEPPING_SAMPLES` of its samples arrived."""
    hil = Proc([str(BIN / "rfl"), "hil", "--controller", "lqr", "--scenario", "step", "--mode",
                mode, "--layout", layout, "--duration", "100000", "--out", str(tmp_path / "bag"),
                "--summary-json", str(tmp_path / "summary.json")])
    try:
        hil.wait_for(f"lqr/step {mode} for 100000 s")
        outsider.wait_samples(STEPPING_SAMPLES)
    except BaseException:
        hil.stop()
        raise
    return hil


def finish(hil: Proc) -> int:
    """The run's exit code once it ended (it is killed past :data:`END_TIMEOUT_S`)."""
    start = time.monotonic()
    try:
        code = hil.p.wait(timeout=END_TIMEOUT_S)
        print(f"rfl hil ended {time.monotonic() - start:.2f} s after the change")  # docs/faults.md
        return code
    except subprocess.TimeoutExpired:
        hil.stop()
        raise AssertionError(
            f"rfl hil did not end within {END_TIMEOUT_S:g} s:\n{hil.log}") from None


def transition_events(bag) -> list[str]:
    """``node: start -> goal`` of every transition event in the bag."""
    out = []
    for topic, _t, msg in iter_messages(bag, topics=["/rfl_plant/transition_event",
                                                     "/rfl_controller/transition_event"]):
        node = topic.removesuffix("/transition_event")
        out.append(f"{node}: {msg.start_state.label} -> {msg.goal_state.label}")
    return out


def assert_stopped_from_outside(tmp_path, hil: Proc, code: int, node: str, label: str) -> dict:
    """The run ended with its own code, a line naming the transition, a summary and a bag
    holding it; the summary's JSON.
    """
    err = "".join(hil.lines)
    assert code == EXIT_STOPPED_FROM_OUTSIDE, err[-3000:]
    assert "Traceback" not in err and "FATAL" not in err and "rfl: error" not in err, err[-3000:]
    assert f"(stopped from outside: {node}: active -> " in hil.stdout, hil.stdout
    assert f"({label})" in hil.stdout, hil.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stopped_by"].startswith(f"{node}: active -> ")
    assert summary["interrupted"] is False
    assert any(c["node"] == node and c["stops_run"] for c in summary["changes"])
    bag = tmp_path / "bag"
    info = bag_info(bag)  # closed: metadata written, the standard readers open it
    assert info.topics["/rfl/joint_states"]["count"] == summary["samples"] >= STEPPING_SAMPLES
    assert any(e.startswith(f"{node}: active -> ") for e in transition_events(bag))
    return summary


#: What an outsider does to a running graph: (node, transition, mode, layout). Before, a plant
#: deactivate truncated a run that exited 0, a plant shutdown hung a lock-step single-layout run
#: (memory growing), a controller shutdown gave a FATAL stack trace and "cannot use Destroyable".
OUTSIDER_TRANSITIONS = [
    *[("/rfl_plant", "deactivate", m, lay) for m, lay in
      (("realtime", "single"), ("lockstep", "single"), ("realtime", "multi"))],
    *[("/rfl_plant", "shutdown", m, lay) for m, lay in
      (("lockstep", "single"), ("realtime", "single"), ("realtime", "multi"))],
    *[("/rfl_controller", "shutdown", m, lay) for m, lay in
      (("realtime", "single"), ("lockstep", "single"), ("realtime", "multi"))],
]


@pytest.mark.parametrize("node,label,mode,layout", OUTSIDER_TRANSITIONS)
def test_a_transition_from_outside_ends_the_run_with_its_own_code(tmp_path, outsider, node,
                                                                  label, mode, layout):
    hil = start_hil(tmp_path, mode, layout, outsider)
    try:
        assert outsider.transition(node, label, ends_process=True)
        code = finish(hil)
    finally:
        hil.stop()
    assert_stopped_from_outside(tmp_path, hil, code, node, label)


#: Changes that would loosen a safety limit of the running plant, and what it keeps.
LOOSENING = [("watchdog_s", -1.0), ("alpha_limit_rad", 0.0), ("alpha_limit_rad", 1e308),
             ("safe_voltage_v", 10.0)]


def test_safety_limits_cannot_be_loosened_while_the_run_is_active(tmp_path, outsider):
    hil = start_hil(tmp_path, "realtime", "single", outsider)
    try:
        for name, value in LOOSENING:
            result = outsider.set("/rfl_plant", name, value)
            assert not result.successful, (name, value)
            assert "while a run is active it may only" in result.reason, result.reason
            hil.wait_for(f"refused parameter change {name} = {value!r}")
        result = outsider.set("/rfl_controller", "safe_voltage_v", 5.0)
        assert not result.successful and "toward 0 V" in result.reason
        assert outsider.set("/rfl_plant", "alpha_limit_rad", 0.14).successful  # tighter
        assert outsider.set("/rfl_plant", "watchdog_s", 0.04).successful  # tighter: accepted
        hil.wait_for("changed during the run: /rfl_plant: watchdog_s = 0.04")  # the recorder
        faults = outsider.wait_diagnostics(  # /diagnostics says it too, as a warning
            "rfl_plant: faults", lambda v: v.get("changes_during_run") == "2")
        assert faults["level"] == "1"  # WARN
        loop = outsider.wait_diagnostics("rfl_plant: loop", lambda v: "last_change" in v)
        assert loop["last_change"] == "parameter watchdog_s = 0.04"
        assert outsider.transition("/rfl_controller", "deactivate", ends_process=True)
        code = finish(hil)
    finally:
        hil.stop()
    summary = assert_stopped_from_outside(tmp_path, hil, code, "/rfl_controller", "deactivate")
    whats = [(c["node"], c["what"]) for c in summary["changes"]]
    assert ("/rfl_plant", "watchdog_s = 0.04") in whats
    assert not [w for w in whats if "safe_voltage_v" in w[1] or "-1.0" in w[1]]
    assert summary["stats"]["plant"]["faults"]["safe_voltage_v"] == 0.0  # never 10 V
    assert summary["stats"]["plant"]["faults"]["watchdog_s"] == 0.04
    events = [msg for _topic, _t, msg in iter_messages(tmp_path / "bag",
                                                       topics=["/parameter_events"])]
    changed = [(e.node, p.name, p.value.double_value) for e in events
               for p in e.changed_parameters]
    assert ("/rfl_plant", "watchdog_s", 0.04) in changed
    assert not [c for c in changed if c[1] == "safe_voltage_v"]
