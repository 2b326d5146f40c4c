"""The controller node's fault handling, driven by hand without spinning.

Before the first reference, non-finite inputs, bad messages (stamps, shapes), and a
sidecar/ONNX mismatch at start-up of the executable (one line, exit code 2, no traceback).
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from sensor_msgs.msg import JointState

from rfl_inverse_controller.policy.exported import models_dir

pytestmark = pytest.mark.graph  # builds rclpy nodes (no DDS traffic is needed)
DT_NS = 2_000_000


def lqr_node(context, mode: str):
    """The LQR controller node in ``mode``, its commands kept in ``node.sent`` (V)."""
    from rclpy.parameter import Parameter

    from rfl_inverse_controller.controller_node import ControllerNode

    node = ControllerNode(
        context=context,
        parameter_overrides=[Parameter("controller", value="lqr"),
                             Parameter("mode", value=mode),
                             Parameter("stats_period_s", value=0.0)],
    )
    sent: list[float] = []
    node.pub.publish = lambda msg: sent.append(msg.data)  # type: ignore[method-assign]
    node.sent = sent  # type: ignore[attr-defined]
    return node


@pytest.fixture
def controller(context):
    node = lqr_node(context, "realtime")
    yield node
    node.destroy_node()


def state(k: int, theta: float = 0.0, n: int = 2) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * DT_NS, 1_000_000_000)
    msg.position = [theta, 0.0][:n]
    msg.velocity = [0.0, 0.0][:n]
    msg.effort = [0.0, 0.0][:n]
    return msg


def reference(k: int, value_rad: float) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * DT_NS, 1_000_000_000)
    msg.position = [value_rad]
    return msg


def test_zero_volts_before_the_first_reference(controller) -> None:
    for k in range(5):
        controller._on_state(state(k))
    assert controller.sent == [0.0] * 5
    assert controller.core.steps == 0  # the window stays empty
    controller._on_reference(reference(5, math.radians(20.0)))
    controller._on_state(state(5))
    assert controller.sent[-1] != 0.0 and controller.core.steps == 1


def test_non_finite_inputs_hold_the_last_output(controller) -> None:
    for k in range(12):
        controller._on_reference(reference(k, math.radians(20.0)))
    controller._on_reference(reference(12, math.nan))
    for k in range(13, 40):
        controller._on_reference(reference(k, math.radians(20.0)))
    for k in range(10):
        controller._on_state(state(k))
    good = controller.sent[-1]
    assert math.isfinite(good) and good != 0.0
    controller._on_state(state(10, theta=math.nan))
    controller._on_state(state(11, theta=math.inf))
    controller._on_state(state(12))  # reference NaN
    assert controller.sent[-3:] == [good, good, good]
    assert controller.non_finite_inputs == 3 and controller._non_finite_logged
    controller._on_state(state(13, theta=0.1))  # good again: the controller computes anew
    assert controller.sent[-1] != good and controller.non_finite_inputs == 3
    assert controller.bad.total == 0


def test_bad_messages_are_ignored_and_counted(controller) -> None:
    for k in range(40):
        controller._on_reference(reference(k, math.radians(20.0)))
    for k in range(10):
        controller._on_state(state(k))
    sent, steps = list(controller.sent), controller.core.steps
    controller._on_state(state(11, n=1))  # malformed: one position only
    far = state(10)
    far.header.stamp.sec = 1_000_000  # 1e6 s: 5e8 samples ahead
    controller._on_state(far)
    controller._on_state(state(3))  # backwards
    controller._on_reference(JointState())  # no position
    controller._on_reference(reference(500_000_000, 0.0))  # far ahead
    controller._on_reference(reference(20, 0.0))  # a repeat: the first value stays
    # none was answered, none entered the window or the reference queue
    assert controller.sent == sent and controller.core.steps == steps
    window = controller.references.samples
    assert max(window) == 39 and window[20] == 20.0
    assert controller.bad.counts == {"/rfl/joint_states": 3, "/rfl/reference": 3}
    assert controller.compute_stats()["bad_messages"] == controller.bad.counts
    assert controller.non_finite_inputs == 0
    controller._on_state(state(10))  # the stream goes on
    assert len(controller.sent) == len(sent) + 1 and controller.core.steps == steps + 1


def test_a_spoofed_sample_cannot_stall_the_lockstep_queue(context) -> None:
    node = lqr_node(context, "lockstep")
    sent = node.sent
    try:
        far = state(0)
        far.header.stamp.sec = 1_000_000
        node._on_state(far)  # would wait for its reference (sample 5e8) forever
        for k in range(5):
            node._on_reference(reference(k, 0.1))
            node._on_state(state(k))
        assert len(sent) == 5 and not node.pending
        assert node.bad.counts == {"/rfl/joint_states": 1}
    finally:
        node.destroy_node()


def test_mismatched_sidecar_fails_at_start_with_one_line(tmp_path: Path) -> None:
    exe = Path(sys.executable).parent / "controller_node"
    if not exe.exists():
        pytest.skip("controller_node is not installed")
    shutil.copy(models_dir() / "lqr.onnx", tmp_path / "lqr.onnx")
    side = json.loads((models_dir() / "lqr.json").read_text())
    side["regressor"]["terms"] = side["regressor"]["terms"][:5]
    side["regressor"]["length"] = 5
    (tmp_path / "lqr.json").write_text(json.dumps(side))
    r = subprocess.run([str(exe), "--ros-args", "-p", f"controller:={tmp_path / 'lqr.json'}"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "cannot start" in lines[0]
    assert "5 terms but lqr.onnx takes 6 inputs" in lines[0]
