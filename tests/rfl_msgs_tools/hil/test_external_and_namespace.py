"""An outside controller's request (NAME[=CMD]) and a run's namespace, checked without ROS."""

from __future__ import annotations

import signal
import sys
import time

import pytest

from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.external import (
    ExternalController,
    Peer,
    check_started,
    not_connected,
    parse_external,
    peers_connected,
    start_external,
    stop_external,
)
from rfl_msgs_tools.hil.namespace import check_namespace, namespace_arguments, node_key
from rfl_msgs_tools.hil.request import HilRequest
from rfl_msgs_tools.hil.settings import recorder_settings, reference_settings


def test_name_and_command() -> None:
    assert parse_external("mine") == ("mine", None)
    assert parse_external("my_lqr=python3 ctl.py --ros-args -p a:=1") == (
        "my_lqr", "python3 ctl.py --ros-args -p a:=1")
    for bad in ("", "=python3 x.py", "a/b=x", "mine="):
        with pytest.raises(HilError, match="outside controller"):
            parse_external(bad)
    assert ExternalController("python3 'my file.py' -x").argv() == ["python3", "my file.py", "-x"]
    with pytest.raises(HilError, match="No closing quotation"):
        ExternalController("python3 'x.py").check()
    with pytest.raises(HilError, match="must be > 0 s"):
        ExternalController(None, wait_s=0.0).check()


def test_namespaces() -> None:
    assert check_namespace("") == "" and check_namespace(None) == "" and check_namespace("/") == ""
    assert check_namespace("rig1") == "/rig1" and check_namespace("/lab/rig_2/") == "/lab/rig_2"
    for bad in ("/1rig", "/rig-1", "/a//b", "/rig 1"):
        with pytest.raises(HilError, match="not a ROS name token"):
            check_namespace(bad)
    assert namespace_arguments("") == [] and namespace_arguments("/rig1") == ["-r", "__ns:=/rig1"]
    assert node_key("rfl_plant") == "/**/rfl_plant"


def test_an_outside_controllers_plan(tmp_path) -> None:
    plan = HilRequest("mine", "step", "lockstep", tmp_path / "bag", duration_s=0.1,
                      external=ExternalController(), namespace="rig1").resolve()
    assert plan.sidecar is None and plan.sidecar_path is None
    assert plan.controller_name == "mine" and plan.namespace == "/rig1"
    assert plan.preview_s == 0.0 and reference_settings(plan)["preview_s"] == 0.0
    assert recorder_settings(plan)["wait_for_commands"] is True
    assert plan.describe() == f"running mine/step lockstep in /rig1 for 0.1 s -> {tmp_path / 'bag'}"
    assert plan.summary_fields()["controller"] == "mine"
    ahead = HilRequest("mine", "step", "lockstep", tmp_path / "b", preview_s=0.024,
                       external=ExternalController()).resolve()
    assert ahead.preview_s == 0.024
    with pytest.raises(HilError, match="preview must be >= 0 s"):
        HilRequest("lqr", "step", "lockstep", tmp_path / "c", preview_s=-0.002).resolve()
    with pytest.raises(HilError, match="not a ROS name token"):
        HilRequest("lqr", "step", "lockstep", tmp_path / "c", namespace="/9").resolve()
    own = HilRequest("lqr", "step", "lockstep", tmp_path / "d").resolve()
    assert recorder_settings(own)["wait_for_commands"] is False and own.namespace == ""


def test_the_wait_names_what_is_missing() -> None:
    peers = [Peer("subscribers of /rig1/rfl/joint_states", lambda: 1, 2),
             Peer("publishers of /rig1/rfl/voltage", lambda: 1, 1)]
    assert not peers_connected(peers)
    line = not_connected(peers, 3.0)
    assert line.startswith("no outside controller connected within 3 s "
                           "(subscribers of /rig1/rfl/joint_states 1 of 2)")
    assert "voltage 1 of 1" not in line and "docs/external_controller.md" in line
    assert peers_connected(peers[1:])


def _wait_for_file(path, proc, timeout_s: float = 120.0) -> None:
    """Until the started command has written ``path`` (it runs its own code by then: the
    ROS 2 wheels re-execute Python once at start, and a signal before that is lost).
    """
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert proc.poll() is None and time.monotonic() < deadline, "the command did not start"
        time.sleep(0.05)


def test_a_started_command_is_watched_and_ended(tmp_path) -> None:
    quick = start_external(ExternalController(f"{sys.executable} -c 'raise SystemExit(3)'"))
    deadline = time.monotonic() + 30
    while quick.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    with pytest.raises(HilError, match="exited with code 3 before it connected"):
        check_started(quick)
    ready = tmp_path / "slow"
    slow = start_external(ExternalController(
        f"{sys.executable} -c 'import pathlib, time; pathlib.Path(\"{ready}\").touch(); "
        "time.sleep(60)'"))
    check_started(slow)
    _wait_for_file(ready, slow)
    assert stop_external(slow, timeout_s=10) in (1, -signal.SIGINT)  # SIGINT ended it
    ready = tmp_path / "deaf"
    deaf = start_external(ExternalController(
        f"{sys.executable} -c 'import pathlib, signal, time; "
        "signal.signal(signal.SIGINT, signal.SIG_IGN); "
        f"pathlib.Path(\"{ready}\").touch(); time.sleep(60)'"))
    _wait_for_file(ready, deaf)  # it ignores SIGINT before it gets one
    assert stop_external(deaf, timeout_s=2) == -signal.SIGTERM
    with pytest.raises(HilError, match="did not start"):
        start_external(ExternalController("/nonexistent/controller --x"))
