"""Node processes end with their launcher; children stop together; a signal while a run starts."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from rfl_msgs_tools.hil.children import stop_children
from rfl_msgs_tools.hil.stop_latch import StopLatch, take_pending_stop

#: How long a child may outlive its killed parent, s.
ORPHAN_S = 2.0


def _ended(pid: int) -> bool:
    """Gone, or a zombie nobody reaped yet."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux's")
def test_a_child_ends_when_its_launcher_is_killed() -> None:
    launcher = subprocess.Popen(
        [sys.executable, "-c",
         "import subprocess, time\nfrom rfl_msgs_tools.hil.children import END_WITH_PARENT\n"
         "p = subprocess.Popen(['sleep', '60'], preexec_fn=END_WITH_PARENT)\n"
         "print(p.pid, flush=True)\ntime.sleep(60)\n"],
        stdout=subprocess.PIPE, text=True,
    )
    child = int(launcher.stdout.readline())
    try:
        assert not _ended(child)
        launcher.kill()  # kill -9: nothing of the launcher's own code runs
        launcher.wait()
        deadline = time.monotonic() + ORPHAN_S
        while not _ended(child) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert _ended(child)
    finally:
        if not _ended(child):
            os.kill(child, signal.SIGKILL)


def test_children_are_stopped_together() -> None:
    procs = [subprocess.Popen(["sleep", "60"]) for _ in range(3)]
    start = time.monotonic()
    assert stop_children(procs, timeout_s=5.0) == [-signal.SIGTERM] * 3
    assert time.monotonic() - start < 5.0  # signalled together: none waited out a deadline
    stubborn = subprocess.Popen([sys.executable, "-c",
                                 "import signal, time\nsignal.signal(signal.SIGTERM, "
                                 "signal.SIG_IGN)\nprint(flush=True)\ntime.sleep(60)\n"],
                                stdout=subprocess.PIPE)
    stubborn.stdout.readline()
    assert stop_children([stubborn], timeout_s=0.3) == [-signal.SIGKILL]


def test_a_signal_while_a_run_starts_is_handed_to_its_session() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with StopLatch():
        os.kill(os.getpid(), signal.SIGTERM)  # noted, not raised
        assert take_pending_stop() == signal.SIGTERM  # the session takes it: no raise
    assert signal.getsignal(signal.SIGTERM) is before
    assert take_pending_stop() is None


def test_a_signal_nobody_took_is_raised_when_the_latch_closes() -> None:
    with pytest.raises(KeyboardInterrupt, match="SIGINT"):
        with StopLatch():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
    with StopLatch() as latch:
        pass
    assert latch.signum is None
