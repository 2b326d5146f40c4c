"""Node processes that ``rfl hil`` (and the benchmarks and tests) start and end.

A child started here gets SIGTERM from the kernel when the thread that started it ends (Linux's
``prctl(PR_SET_PDEATHSIG)``, :data:`END_WITH_PARENT`), so a launcher killed with ``kill -9``
takes its node processes with it; a child whose parent died before that was set exits at once.
The node mains treat SIGTERM like SIGINT (they close what they recorded).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from rfl_msgs_tools.hil.namespace import namespace_arguments
from rfl_plant_sim.common.parent_death import set_parent_death_signal

__all__ = [
    "CHILD_STOP_TIMEOUT_S",
    "END_WITH_PARENT",
    "spawn_node_module",
    "stop_child",
    "stop_children",
]

#: How long a child process gets to exit after SIGINT before it is killed, s.
CHILD_STOP_TIMEOUT_S = 10.0


#: The pid of the process that forked last, recorded just before the fork (the child compares
#: it with its parent after ``prctl``: a parent killed in between would never signal it).
_forking_pid = os.getpid()


def _remember_forking_pid() -> None:
    global _forking_pid
    _forking_pid = os.getpid()


os.register_at_fork(before=_remember_forking_pid)


def _end_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """SIGTERM this child when the thread that started it ends (a killed parent); exit now
    when the parent is already gone.
    """
    set_parent_death_signal(signal.SIGTERM)
    if os.getppid() != _forking_pid:
        os._exit(1)


#: ``preexec_fn`` of a child that must not outlive the thread that started it (Linux; None
#: elsewhere).
END_WITH_PARENT: Callable[[], None] | None = (
    _end_with_parent if sys.platform.startswith("linux") else None)


def spawn_node_module(
    module: str, param_files: list[Path], namespace: str = ""
) -> subprocess.Popen:
    """Start ``python -m module --ros-args [-r __ns:=NS] --params-file ...`` with unbuffered
    output; ``namespace`` ``""`` for none.
    """
    args = [sys.executable, "-m", module, "--ros-args", *namespace_arguments(namespace)]
    for path in param_files:
        args += ["--params-file", str(path)]
    return subprocess.Popen(args, env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            preexec_fn=END_WITH_PARENT)


def stop_children(
    procs: Iterable[subprocess.Popen],
    timeout_s: float = CHILD_STOP_TIMEOUT_S,
    sig: int = signal.SIGTERM,
) -> list[int]:
    """Send ``sig`` to every running child at once, then wait for all of them together;
    kill those still running after ``timeout_s`` s. Their exit codes, in order.

    SIGTERM by default: a child still importing ends at once without a traceback, a running
    node stops as on SIGINT.
    """
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(sig)
    deadline = time.monotonic() + timeout_s
    for proc in procs:
        try:
            proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return [int(proc.returncode) for proc in procs]


def stop_child(
    proc: subprocess.Popen,
    timeout_s: float = CHILD_STOP_TIMEOUT_S,
    sig: int = signal.SIGINT,
) -> int:
    """Send ``sig`` to a running child, kill it after ``timeout_s`` s; its exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return int(proc.returncode)
