"""One function over a list of independent tasks: serially, on a local cluster, or on a cluster.

:func:`run_tasks` is the one entry point. With neither ``workers`` nor ``scheduler`` it calls the
function on each task in this process, in order. With ``workers=N`` it starts an embedded Dask
cluster of N worker processes of one thread each, runs the tasks there and shuts the cluster
down afterwards, whatever happens; the cluster keeps its files in a scratch folder of its own
(:mod:`rfl_msgs_tools.hil.scratch`, kind ``dask``), removed with it, or by the next ``rfl``
command after a ``kill -9``, instead of Dask's shared ``/tmp/dask-scratch-space``. With
``scheduler=ADDRESS`` it connects to a running Dask cluster (``dask scheduler`` and
``dask worker`` on one or several machines, docs/scale_out.md) and leaves it running. An
interrupt (``KeyboardInterrupt``) or a failure ends an embedded cluster's workers at once, the
tasks they were running with them. In every case:

- the results come back in task order, equal to the serial run's for a deterministic function;
- a tqdm bar counts finished tasks;
- a task that raises is run again up to ``retries`` times (Dask's own ``retries`` on a
  cluster); if it fails on every attempt, the remaining tasks are cancelled and
  :class:`~rfl_msgs_tools.scale.errors.TaskError` names the task. No task is dropped.

On a cluster the function and its tasks are pickled: the function must be importable on the
workers (a module of the installed packages), and tasks and results picklable. Dask is imported
only when a cluster is used.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import uuid
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from tqdm import tqdm

from rfl_msgs_tools.hil.scratch import new_scratch
from rfl_msgs_tools.scale.errors import ScaleError, TaskError

__all__ = [
    "CONNECT_TIMEOUT_S",
    "LOCAL_HOST",
    "ScaleError",
    "TaskError",
    "check_placement",
    "run_tasks",
]

#: How long to wait for a scheduler to answer, and for its first worker, s.
CONNECT_TIMEOUT_S = 30.0
#: Where an embedded cluster listens: this host only, on free ports (its scheduler and the
#: HTTP server that Dask always starts).
LOCAL_HOST = "127.0.0.1"
#: The Dask setting an embedded cluster's workers start without. Dask sets glibc's
#: ``MALLOC_TRIM_THRESHOLD_`` to 64 KiB for its workers, which also fixes glibc's mmap
#: threshold: every numpy temporary over 128 KiB is then mapped and unmapped afresh. The
#: batched loop makes a dozen of those per sample (a 1000-plant batch's hidden layers are
#: 256 KiB), and ran 2x slower in such a worker than in a plain process (measured, 32 s
#: against 15 s for 1000 plants on variable_periodic_step).
MALLOC_TRIM_SETTING = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"
#: The Dask setting of its workers' statistical profiler, off in an embedded cluster. It takes
#: the interpreter from the task every 10 ms to read its stack; a task of the batched loop (one
#: long Python loop) then ran about a fifth slower than in a plain process (measured: 1000
#: plants on constant_periodic_step, 25 s without it and 32 s with it, one run each).
PROFILE_SETTING = "distributed.worker.profile.enabled"
#: The Dask setting of the folder its scheduler, nannies and workers keep their files in
#: (``dask-scratch-space/worker-*``, their ``.dirlock`` files ...).
TEMPORARY_DIRECTORY_SETTING = "temporary-directory"
#: Characters of a task's ``repr`` that name it when no names are given.
NAME_CHARS = 60

T = TypeVar("T")
R = TypeVar("R")


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{exc.__class__.__name__}: {text[0]}" if text else exc.__class__.__name__


def _default_name(task: Any) -> str:
    text = repr(task)
    return text if len(text) <= NAME_CHARS else text[: NAME_CHARS - 3] + "..."


def _failure(index: int, name: str, attempts: int, exc: BaseException) -> TaskError:
    tries = "once" if attempts == 1 else ("twice" if attempts == 2 else f"{attempts} times")
    return TaskError(f"task {index} ({name}) failed {tries}; last error: {_one_line(exc)}",
                     index, name)


def check_placement(workers: int | None, scheduler: str | None) -> None:
    """Check where :func:`run_tasks` is asked to run, before anything starts.

    Parameters
    ----------
    workers
        Worker processes of a local cluster, or None.
    scheduler
        Address of a running Dask scheduler, or None.

    Raises
    ------
    ScaleError
        Both given, ``workers`` not a whole number of 1 or more, or an empty address.
    """
    if workers is not None and scheduler is not None:
        raise ScaleError("give workers or a scheduler address, not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ScaleError(f"workers must be a whole number of 1 or more, got {workers!r}")
    if scheduler is not None and not str(scheduler).strip():
        raise ScaleError("the scheduler address is empty")


def _check(n_tasks: int, workers: int | None, scheduler: str | None, retries: int,
           names: Sequence[str] | None) -> None:
    check_placement(workers, scheduler)
    if retries < 0:
        raise ScaleError(f"retries must be 0 or more, got {retries}")
    if names is not None and len(names) != n_tasks:
        raise ScaleError(f"{len(names)} names for {n_tasks} tasks")


def run_tasks(
    tasks: Sequence[T],
    fn: Callable[[T], R],
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    retries: int = 1,
    names: Sequence[str] | None = None,
    desc: str = "tasks",
) -> list[R]:
    """``[fn(task) for task in tasks]``, here, on a local cluster or on a running cluster.

    Parameters
    ----------
    tasks
        The tasks, each one argument of ``fn``.
    fn
        The function; on a cluster it must be importable on the workers.
    workers
        Start a local cluster of this many worker processes (one thread each) for the run.
    scheduler
        Address of a running Dask scheduler (``tcp://host:8786``) to run on instead.
    progress
        Show a tqdm bar over the tasks (on stderr).
    retries
        How many times a task that raised is run again before the run fails.
    names
        One name per task for the bar's errors; default: each task's ``repr``.
    desc
        The bar's label.

    Returns
    -------
    list
        ``fn(task)`` for each task, in task order.

    Raises
    ------
    ScaleError
        Both ``workers`` and ``scheduler``, ``workers < 1``, ``retries < 0``, names that do not
        match the tasks, or a scheduler that does not answer (or has no worker) within
        :data:`CONNECT_TIMEOUT_S`.
    TaskError
        A task failed on every attempt; it names the task and its last error (the cause).
    """
    tasks = list(tasks)
    _check(len(tasks), workers, scheduler, retries, names)
    labels = list(names) if names is not None else [_default_name(t) for t in tasks]
    if not tasks:
        return []
    if workers is None and scheduler is None:
        return _run_serially(tasks, fn, labels, progress, retries, desc)
    return _run_on_cluster(tasks, fn, labels, workers, scheduler, progress, retries, desc)


def _run_serially(tasks: list[T], fn: Callable[[T], R], labels: list[str], progress: bool,
                  retries: int, desc: str) -> list[R]:
    """Each task in this process, in order, each attempted up to ``retries + 1`` times."""
    results: list[R] = []
    with tqdm(total=len(tasks), desc=desc, unit="task", disable=not progress) as bar:
        for index, task in enumerate(tasks):
            for attempt in range(retries + 1):
                try:
                    results.append(fn(task))
                    break
                except Exception as exc:
                    if attempt == retries:
                        raise _failure(index, labels[index], retries + 1, exc) from exc
            bar.update()
    return results


def _connect(scheduler: str) -> Any:
    """A Dask client of the running scheduler at ``scheduler`` with at least one worker."""
    from distributed import Client

    try:
        client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ScaleError(f"cannot connect to the Dask scheduler at {scheduler}: "
                         f"{_one_line(exc)}") from exc
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        client.close()
        raise ScaleError(f"the Dask scheduler at {scheduler} has no worker after "
                         f"{CONNECT_TIMEOUT_S:g} s") from exc
    return client


def _end_workers_on_error(cluster: Any) -> Callable[..., bool]:
    """An exit callback that ends an embedded cluster's worker processes at once when the run
    fails or is interrupted, before the cluster closes.

    A worker busy in a task would finish it before it closes (4 s and more, while the task runs
    on). Each nanny is told not to restart its worker (as a cluster shutdown does), then the
    worker gets SIGTERM; its task's child processes end with it
    (:data:`rfl_msgs_tools.hil.children.END_WITH_PARENT`).
    """
    def end(exc_type: type[BaseException] | None, *_: object) -> bool:
        if exc_type is None:
            return False
        for nanny in list(getattr(cluster, "workers", {}).values()):
            pid = getattr(nanny, "pid", None)
            close_gracefully = getattr(nanny, "close_gracefully", None)
            if not pid or close_gracefully is None:
                continue
            close_gracefully(reason="rfl-interrupted")
            with contextlib.suppress(ProcessLookupError):
                os.kill(int(pid), signal.SIGTERM)
        return False

    return end


def _run_on_cluster(tasks: list[T], fn: Callable[[T], R], labels: list[str],
                    workers: int | None, scheduler: str | None, progress: bool, retries: int,
                    desc: str) -> list[R]:
    """The tasks as Dask futures on an embedded local cluster or a running one."""
    import dask
    from distributed import LocalCluster, as_completed

    with contextlib.ExitStack() as stack:
        if workers is not None:
            # the cluster's files in a scratch folder of ours, removed after the cluster has
            # closed (the stack unwinds in reverse); a kill -9'd run's by the next rfl command
            scratch = new_scratch("dask")
            stack.callback(scratch.remove)
            stack.enter_context(dask.config.set({MALLOC_TRIM_SETTING: None,  # None: unset
                                                 PROFILE_SETTING: False,
                                                 TEMPORARY_DIRECTORY_SETTING: str(scratch.path)}))
            cluster = stack.enter_context(LocalCluster(
                n_workers=int(workers), threads_per_worker=1, processes=True,
                host=LOCAL_HOST, dashboard_address=f"{LOCAL_HOST}:0",
                local_directory=str(scratch.path), silence_logs=logging.ERROR))
            client = stack.enter_context(cluster.get_client())
            stack.push(_end_workers_on_error(cluster))
        else:
            client = stack.enter_context(_connect(str(scheduler)))
        run = uuid.uuid4().hex[:12]
        futures = [client.submit(fn, task, key=f"rfl-task-{run}-{i}", pure=False,
                                 retries=retries) for i, task in enumerate(tasks)]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            with tqdm(total=len(tasks), desc=desc, unit="task", disable=not progress) as bar:
                for future in as_completed(futures):
                    if future.status != "finished":
                        i = index[future.key]
                        try:
                            exc = future.exception()
                        except Exception as err:  # cancelled by the scheduler or another client
                            exc = err
                        raise _failure(i, labels[i], retries + 1, exc) from exc
                    bar.update()
            return list(client.gather(futures))
        finally:
            client.cancel(futures)
