"""run_tasks: serial, on an embedded cluster, and on a running local cluster of two processes."""

from __future__ import annotations

import os
import socket
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cloudpickle
import psutil
import pytest
from distributed import LocalCluster

from rfl_msgs_tools.scale import ScaleError, TaskError, run_tasks
from rfl_msgs_tools.scale import tasks as scale_tasks
from rfl_plant_sim.common.errors import RflError

# The workers cannot import this test module by name: ship its functions by value.
cloudpickle.register_pickle_by_value(sys.modules[__name__])

TASKS = list(range(12))


def square_after(x: int) -> tuple[int, int]:
    """The square of x and the process it ran in; later tasks finish first."""
    time.sleep(0.02 * (len(TASKS) - x))
    return x * x, os.getpid()


def square(x: int) -> int:
    return x * x


def malloc_trim(_: int) -> str | None:
    return os.environ.get("MALLOC_TRIM_THRESHOLD_")


def worker_settings(_: int) -> tuple[str | None, bool]:
    """The worker's glibc trim setting and whether Dask's statistical profiler runs."""
    import dask

    return os.environ.get("MALLOC_TRIM_THRESHOLD_"), \
        bool(dask.config.get("distributed.worker.profile.enabled"))


def fail_first_time(arg: tuple[str, int]) -> int:
    """Fails on its first attempt (leaves a marker file), returns ``x`` on the next."""
    marker, x = arg
    if not os.path.exists(marker):
        Path(marker).write_text("failed once")
        raise RuntimeError(f"first attempt of {x} fails")
    return x


def fail_on_three(arg: tuple[str, int]) -> int:
    """Always fails for 3, counting its attempts in a file; returns ``x`` otherwise."""
    counter, x = arg
    if x == 3:
        with open(counter, "a") as fh:
            fh.write("attempt\n")
        raise ValueError("three is not allowed\nsecond line of the message")
    return x


@pytest.fixture(scope="module")
def cluster() -> Iterator[LocalCluster]:
    """A running local cluster of two worker processes, closed after the module's tests."""
    cl = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0")
    try:
        yield cl
    finally:
        cl.close()


def _attempts(counter: Path) -> int:
    return len(counter.read_text().splitlines()) if counter.exists() else 0


def test_serial_run_is_the_plain_loop() -> None:
    assert run_tasks(TASKS, square, progress=False) == [x * x for x in TASKS]
    assert run_tasks([], square) == []


def test_embedded_cluster_equals_serial_keeps_order_and_shuts_down() -> None:
    serial = [r for r, _ in run_tasks(TASKS, square_after, progress=False)]
    results = run_tasks(TASKS, square_after, workers=2, progress=True)
    assert [r for r, _ in results] == serial
    pids = {pid for _, pid in results}
    assert len(pids) == 2 and os.getpid() not in pids
    deadline = time.monotonic() + 10.0
    while any(psutil.pid_exists(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(psutil.pid_exists(p) for p in pids), "worker processes outlived the run"


def test_embedded_workers_keep_glibc_malloc_defaults(monkeypatch: pytest.MonkeyPatch) -> None:
    """Dask would start them with MALLOC_TRIM_THRESHOLD_=65536 (2x slower batched loop) and
    its statistical profiler on (a fifth slower); an embedded cluster's workers run with
    neither.
    """
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    assert run_tasks([0], worker_settings, workers=1, progress=False) == [(None, False)]
    # a plain LocalCluster does set it: the setting above is what removes it
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as plain:
        assert run_tasks([0], malloc_trim, scheduler=plain.scheduler_address,
                         progress=False) == ["65536"]


def test_running_cluster_equals_serial_in_task_order(cluster: LocalCluster) -> None:
    results = run_tasks(TASKS, square_after, scheduler=cluster.scheduler_address,
                        progress=False)
    assert [r for r, _ in results] == [x * x for x in TASKS]
    assert len({pid for _, pid in results}) == 2
    assert len(cluster.scheduler_info["workers"]) == 2  # left running for its owner


def test_a_task_that_fails_once_is_retried(cluster: LocalCluster, tmp_path: Path) -> None:
    tasks = [(str(tmp_path / f"marker{x}"), x) for x in range(4)]
    assert run_tasks(tasks, fail_first_time, scheduler=cluster.scheduler_address,
                     progress=False) == [0, 1, 2, 3]
    assert all((tmp_path / f"marker{x}").exists() for x in range(4))
    serial = [(str(tmp_path / f"serial{x}"), x) for x in range(4)]
    assert run_tasks(serial, fail_first_time, progress=False) == [0, 1, 2, 3]


def test_a_task_that_always_fails_is_named(cluster: LocalCluster, tmp_path: Path) -> None:
    counter = tmp_path / "attempts"
    tasks = [(str(counter), x) for x in range(6)]
    names = [f"run-{x}" for x in range(6)]
    with pytest.raises(TaskError) as info:
        run_tasks(tasks, fail_on_three, scheduler=cluster.scheduler_address, names=names,
                  progress=False)
    err = info.value
    assert str(err) == ("task 3 (run-3) failed twice; last error: ValueError: three is not "
                        "allowed")
    assert err.index == 3 and err.name == "run-3" and isinstance(err, RflError)
    assert isinstance(err.__cause__, ValueError)
    assert _attempts(counter) == 2  # the first attempt and one retry
    counter.unlink()
    with pytest.raises(TaskError, match=r"^task 3 \(run-3\) failed once; "):
        run_tasks(tasks, fail_on_three, names=names, retries=0, progress=False)
    assert _attempts(counter) == 1


def test_an_embedded_cluster_raises_the_named_error_too(tmp_path: Path) -> None:
    tasks = [(str(tmp_path / "attempts"), x) for x in range(4)]
    with pytest.raises(TaskError, match=r"^task 3 \(\('.*\) failed twice; last error: "
                                        r"ValueError: three is not allowed$"):
        run_tasks(tasks, fail_on_three, workers=2, progress=False)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"workers": 2, "scheduler": "tcp://127.0.0.1:8786"}, "not both"),
    ({"workers": 0}, "workers must be a whole number of 1 or more, got 0"),
    ({"workers": 1.5}, "workers must be a whole number"),
    ({"scheduler": " "}, "the scheduler address is empty"),
    ({"retries": -1}, "retries must be 0 or more, got -1"),
    ({"names": ["a"]}, "1 names for 12 tasks"),
])
def test_bad_arguments_are_one_line_errors(kwargs: dict, message: str) -> None:
    with pytest.raises(ScaleError, match=message) as info:
        run_tasks(TASKS, square, **kwargs)
    assert "\n" not in str(info.value)


def test_an_unreachable_scheduler_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(scale_tasks, "CONNECT_TIMEOUT_S", 1.0)
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ScaleError, match=f"cannot connect to the Dask scheduler at "
                                         f"tcp://127.0.0.1:{port}") as info:
        run_tasks(TASKS, square, scheduler=f"tcp://127.0.0.1:{port}")
    assert "\n" not in str(info.value)


def worker_directory(_: int) -> str:
    from distributed import get_worker

    return str(get_worker().local_directory)


def test_an_embedded_cluster_keeps_its_files_in_a_scratch_folder_it_removes() -> None:
    """Not in Dask's shared /tmp/dask-scratch-space (which SIGINT and kill -9 left full of
    ``worker-*`` folders and ``.dirlock`` files): in an ``rfl-dask-PID-...`` scratch folder,
    removed when the cluster has closed, by the next rfl command after a kill -9.
    """
    (folder,) = run_tasks([0], worker_directory, workers=1, progress=False)
    ours = [p for p in Path(folder).parents if p.name.startswith(f"rfl-dask-{os.getpid()}-")]
    assert len(ours) == 1, folder
    assert not ours[0].exists()
