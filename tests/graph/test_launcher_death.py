"""A node started by a launch file ends with it (rfl_plant_sim.common.parent_death).

There is no ``ros2 launch`` on this machine, so a small Python launcher stands in for it: it
names itself in RFL_LAUNCHER_PID, as the launch files do, and starts a real node process.
``kill -9`` of the launcher must take the node with it; without the variable the node lives on.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import psutil
import pytest
from node_processes import BIN

pytestmark = pytest.mark.graph

#: A hang detector, s: a named node ends at once when its launcher is killed (SIGTERM from the
#: kernel), but a loaded host may take long to run its teardown.
END_S = 60.0
#: How long an unnamed node is watched to outlive its launcher, s.
OUTLIVE_S = 5.0

LAUNCHER = """
import os, subprocess, sys, time
env = dict(os.environ)
if sys.argv[2] == "named":
    env["RFL_LAUNCHER_PID"] = str(os.getpid())
node = subprocess.Popen([sys.argv[1], "--ros-args", "-p", "mode:=lockstep"], env=env)
print(node.pid, flush=True)
time.sleep(600)
"""


def _start(named: str) -> tuple[subprocess.Popen, int]:
    launcher = subprocess.Popen([sys.executable, "-c", LAUNCHER, str(BIN / "reference_node"),
                                 named], stdout=subprocess.PIPE, text=True,
                                start_new_session=True)
    node_pid = int(launcher.stdout.readline())
    time.sleep(2.0)  # the node is up and spinning
    return launcher, node_pid


def _gone(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


@pytest.mark.parametrize("named", ["named", "unnamed"])
def test_kill_9_of_the_launcher_takes_its_node(named: str) -> None:
    launcher, node_pid = _start(named)
    try:
        assert not _gone(node_pid)
        launcher.send_signal(signal.SIGKILL)
        launcher.wait(5)
        deadline = time.monotonic() + (END_S if named == "named" else OUTLIVE_S)
        while not _gone(node_pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        if named == "named":
            assert _gone(node_pid), "the node outlived its launcher"
        else:  # without the variable a node outlives whatever started it, as before
            assert not _gone(node_pid)
    finally:
        try:
            os.kill(node_pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_a_node_whose_launcher_is_gone_exits_at_once() -> None:
    env = {**os.environ, "RFL_LAUNCHER_PID": "1"}  # not this node's parent
    done = subprocess.run([str(BIN / "reference_node"), "--ros-args", "-p", "mode:=lockstep"],
                          env=env, timeout=120, capture_output=True, text=True)
    assert done.returncode == 1
    assert "scenario 'step'" not in done.stderr  # it exited before it built its node
