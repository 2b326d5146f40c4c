"""A ``--workers`` run ended by SIGINT or kill -9: no worker process outlives it, and its
scratch folder goes (at the exit after SIGINT, with the next ``rfl`` command of any kind after
kill -9). Real processes: ``rfl robustness --monte-carlo`` on an embedded Dask cluster.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from node_processes import process_ended

from rfl_plant_sim.common.exit_codes import EXIT_INTERRUPTED

#: Up to the cluster's workers being there, and a process ending after its signal, s: hang
#: detectors sized for a loaded host.
START_TIMEOUT_S = 240.0
EXIT_TIMEOUT_S = 60.0


def _scratch_with_workers(tmp: Path, pid: int, proc: subprocess.Popen) -> Path:
    """The run's ``rfl-dask-PID-*`` folder, once its workers have their folders in it."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        for folder in tmp.glob(f"rfl-dask-{pid}-*"):
            if len(list(folder.glob("dask-scratch-space/worker-*.dirlock"))) >= 2:
                return folder
        time.sleep(0.2)
    raise AssertionError("the run's cluster did not start its two workers")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_a_workers_run_ended_by_a_signal_leaves_nothing(tmp_path: Path,
                                                        sig: signal.Signals) -> None:
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    args = [sys.executable, "-m", "rfl_msgs_tools.cli", "robustness", "--controllers", "lqr",
            "--out", str(tmp_path / "out"), "--monte-carlo", "20000", "--workers", "2",
            "--quiet", "--no-plots", "--no-linear"]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    children: list[psutil.Process] = []
    try:
        folder = _scratch_with_workers(tmp_path, proc.pid, proc)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert len(children) >= 2, children  # the workers (and Python's resource tracker)
        os.kill(proc.pid, sig)
        _, stderr = proc.communicate(timeout=EXIT_TIMEOUT_S)
        deadline = time.monotonic() + EXIT_TIMEOUT_S
        while not all(map(process_ended, children)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert all(map(process_ended, children)), "worker processes outlived the run"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        for child in children:
            if not process_ended(child):
                child.kill()
    if sig == signal.SIGINT:
        assert proc.returncode == EXIT_INTERRUPTED, stderr[-3000:]
        assert not folder.exists()  # removed on the way out
    else:
        assert proc.returncode == -signal.SIGKILL and folder.exists()
        done = subprocess.run([sys.executable, "-m", "rfl_msgs_tools.cli", "bag", "info",
                               str(tmp_path / "no_such_bag")], env=env, capture_output=True,
                              text=True, timeout=EXIT_TIMEOUT_S)
        assert done.returncode == 2 and "no_such_bag" in done.stderr
        assert not folder.exists()  # the next rfl command swept it
    assert list(tmp_path.glob("rfl-dask-*")) == []
