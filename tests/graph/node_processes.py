"""Node executables as processes for the graph tests: start one, watch its log, end it; run an
``rfl`` command as a process group of its own.

Importable from the graph tests (``pythonpath`` in pyproject.toml): ``from node_processes
import Proc, node, run_rfl``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import psutil
import pytest

from rfl_msgs_tools.hil.children import stop_child
from rfl_plant_sim.common.exit_codes import EXIT_FAULT, EXIT_INTERRUPTED
from rfl_plant_sim.common.node_main import TEARDOWN_DEADLINE_S
from rfl_plant_sim.common.rclpy_compat import has, rclpy_distro

#: Marks a test that needs the nodes to tell a second publisher's messages apart by the GID
#: in rclpy's message info, which rclpy 7.1 (Jazzy) does not give (docs/distributions.md).
needs_publisher_gid = pytest.mark.skipif(
    not has("message_info_publisher_gid"),
    reason=f"rclpy of {rclpy_distro()} puts no publisher GID in the message info: the nodes "
           "cannot refuse a second publisher's messages (docs/distributions.md)")
#: Where the venv (or colcon) put the node executables.
BIN = Path(sys.executable).parent
#: Default wait for a log line, s: a hang detector (a cold process on an overloaded 2-core
#: machine took tens of seconds).
START_TIMEOUT_S = 120.0
#: How long a signalled process may take to exit before it is killed, s.
STOP_TIMEOUT_S = 15.0
#: The line faulthandler prints when a node process's teardown outlives its deadline
#: (``rfl_plant_sim.common.node_main.TEARDOWN_DEADLINE_S``), before the stacks and exit code 1.
TEARDOWN_TIMEOUT = f"Timeout (0:00:{TEARDOWN_DEADLINE_S:02.0f})!"


def node(exe: str, *params: str) -> list[str]:
    """The command line of node executable ``exe`` with ``-p NAME:=VALUE`` parameters
    (skips the test when the executable is not installed).
    """
    path = BIN / exe
    if not path.exists():
        pytest.skip(f"{exe} is not installed in {BIN}")
    return [str(path), "--ros-args", *[a for p in params for a in ("-p", p)]]


class Proc:
    """A node process; its stderr lines are collected (and one may be waited for), its
    stdout is kept whole.
    """

    def __init__(self, args: list[str], env: dict[str, str] | None = None,
                 unset: Sequence[str] = ()) -> None:
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._eof = False
        self.p = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={k: v for k, v in {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}.items()
                 if k not in unset},
        )
        self.stdout = ""
        self._readers = [threading.Thread(target=self._read, daemon=True),
                         threading.Thread(target=self._read_stdout, daemon=True)]
        for reader in self._readers:
            reader.start()

    def _read(self) -> None:
        assert self.p.stderr is not None
        for line in self.p.stderr:
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()
        with self._cond:
            self._eof = True
            self._cond.notify_all()

    def _read_stdout(self) -> None:
        assert self.p.stdout is not None
        self.stdout = self.p.stdout.read()

    def wait_for(self, text: str, timeout: float = START_TIMEOUT_S, nth: int = 1) -> str:
        """The ``nth`` stderr line holding ``text``; AssertionError with the log when it did
        not come within ``timeout`` s or the process ended without it.
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                found = [line for line in self.lines if text in line]
                if len(found) >= nth:
                    return found[nth - 1]
                left = deadline - time.monotonic()
                if left <= 0 or self._eof:
                    raise AssertionError(f"no {text!r} in:\n{self.log}")
                self._cond.wait(min(left, 0.1))

    @property
    def log(self) -> str:
        """The last 30 stderr lines."""
        return "".join(self.lines[-30:])

    def grep(self, text: str) -> list[str]:
        """Every stderr line holding ``text``."""
        return [line for line in self.lines if text in line]

    def ended_by_teardown_deadline(self) -> bool:
        """Whether the process exited 1 through its teardown deadline (a hung DDS teardown
        after its own ``close()``, which a test of a clean stop accepts). Looks once the
        process's stderr is closed; prints the process's stacks to the test's output.
        """
        if self.p.poll() != EXIT_FAULT:
            return False
        with self._cond:
            self._cond.wait_for(lambda: self._eof, timeout=START_TIMEOUT_S)
        if not self.grep(TEARDOWN_TIMEOUT):
            return False
        print(f"{Path(self.p.args[0]).name}: teardown deadline fired\n{self.log}")
        return True

    def stop(self, sig: int = signal.SIGINT) -> int:
        """Send ``sig`` (if still running), kill after :data:`STOP_TIMEOUT_S`; the exit code,
        once all the process wrote is read (:attr:`stdout` whole, :attr:`lines` complete).
        """
        code = stop_child(self.p, STOP_TIMEOUT_S, sig)
        for reader in self._readers:
            reader.join(STOP_TIMEOUT_S)
        return code


#: Exit codes of a node process ended by SIGINT (or done before it came).
SIGINT_EXITS = (0, -signal.SIGINT, EXIT_INTERRUPTED)


def launch_file_lockstep(bag: Path, plant_params: Path, *ros_args: str) -> list[Proc]:
    """The lock-step graph as hil.launch.py starts it, start-up handshake included: the
    recorder into ``bag``, the reference node (step), the LQR controller and, last, the plant
    with its parameters file ``plant_params``; ``ros_args`` go to every node.
    """
    return [
        Proc([*node("recorder_node", f"output:={bag}", "lockstep:=true", "use_sim_time:=true",
                    "wait_for_commands:=true"), *ros_args]),
        Proc([*node("reference_node", "scenario:=step", "mode:=lockstep"), *ros_args]),
        Proc([*node("controller_node", "controller:=lqr", "mode:=lockstep",
                    "min_command_subscribers:=2"), *ros_args]),
        Proc([*node("plant_node"), *ros_args, "--params-file", str(plant_params)]),
    ]


def until_the_plant_finishes(procs: list[Proc], timeout_s: float) -> list[int]:
    """Wait for the plant (the last of ``procs``) to log its last sample, then end every
    process, last started first; their exit codes (in that order).
    """
    try:
        procs[-1].wait_for("finished after", timeout_s)
    finally:
        codes = [p.stop() for p in reversed(procs)]
    return codes


#: ``python -m rfl_msgs_tools.cli``: the ``rfl`` command of this interpreter.
RFL = [sys.executable, "-m", "rfl_msgs_tools.cli"]


def process_ended(proc: psutil.Process) -> bool:
    """Whether ``proc`` has exited (gone, or a zombie its parent has not reaped)."""
    try:
        return proc.status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def end_group(pgid: int, grace_s: float = STOP_TIMEOUT_S) -> None:
    """SIGTERM every process left in group ``pgid``, then SIGKILL what outlives ``grace_s``."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline:
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.1)


def start_rfl(args: Sequence[str]) -> subprocess.Popen:
    """Start ``rfl ARGS`` in a process group of its own (what it starts is in it too)."""
    return subprocess.Popen([*RFL, *map(str, args)], stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def finish_rfl(proc: subprocess.Popen, timeout_s: float) -> subprocess.CompletedProcess:
    """Wait for a :func:`start_rfl` process (at most ``timeout_s`` s), then end whatever is
    left of its group; its exit code and output.
    """
    try:
        stdout, stderr = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        end_group(proc.pid)
        stdout, stderr = proc.communicate()
        raise AssertionError(
            f"rfl {proc.args[3:]} ran past {timeout_s:g} s:\n{stderr[-3000:]}"
        ) from None
    finally:
        end_group(proc.pid)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def run_rfl(args: Sequence[str], timeout_s: float) -> subprocess.CompletedProcess:
    """``rfl ARGS`` as a process group of its own, ended afterwards whatever the outcome."""
    return finish_rfl(start_rfl(args), timeout_s)
