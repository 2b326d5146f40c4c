"""Node processes that ``rfl hil`` (and the benchmarks and tests) start and end."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

__all__ = ["CHILD_STOP_TIMEOUT_S", "spawn_node_module", "stop_child"]

#: How long a child process gets to exit after SIGINT before it is killed, s.
CHILD_STOP_TIMEOUT_S = 10.0


def spawn_node_module(module: str, param_files: list[Path]) -> subprocess.Popen:
    """Start ``python -m module --ros-args --params-file ...`` with unbuffered output."""
    args = [sys.executable, "-m", module, "--ros-args"]
    for path in param_files:
        args += ["--params-file", str(path)]
    return subprocess.Popen(args, env={**os.environ, "PYTHONUNBUFFERED": "1"})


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
