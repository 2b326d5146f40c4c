"""Temporary folders of launchers that a later start cleans when their launcher died.

A launcher (``rfl hil --layout multi``, the launch file, a campaign task) writes its node
parameter files into :func:`scratch_dir` (or :func:`new_scratch`); an embedded Dask cluster
(``--workers``) keeps its scheduler's and workers' folders in one
(:func:`rfl_msgs_tools.scale.tasks.run_tasks`):
``TMPDIR/rfl-KIND-PID-XXXXXXXX``, holding the lock ``.owner``
(:class:`~rfl_plant_sim.common.host_lock.HostLock`) while it runs. It removes the folder when it
ends; a launcher killed with ``kill -9`` cannot, so every new scratch folder first removes the
folders of :data:`KINDS` whose owner lock is free (their launcher is gone) or, without a lock
file yet, whose pid no longer runs (:func:`sweep_dead`), and so does every ``rfl`` command as
it starts (:func:`rfl_msgs_tools.cli.main.main`): the next run of any kind cleans up.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from rfl_plant_sim.common.host_lock import HostLock

__all__ = ["KINDS", "OWNER_FILE", "Scratch", "new_scratch", "scratch_dir", "sweep_dead"]

#: The launchers that make scratch folders: ``rfl hil``, the launch file, a campaign task, an
#: embedded Dask cluster.
KINDS = ("hil", "launch", "task", "dask")
#: The lock file inside a scratch folder, held by its launcher.
OWNER_FILE = ".owner"
_NAME = re.compile(rf"^rfl-(?:{'|'.join(KINDS)})-(?P<pid>\d+)-[A-Za-z0-9_]+$")


def _pid_runs(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _owner_gone(folder: Path, pid: int) -> bool:
    """Whether the launcher of ``folder`` is gone (its lock free, or no lock and no pid)."""
    owner = folder / OWNER_FILE
    if not owner.exists():
        return not _pid_runs(pid)
    try:
        lock = HostLock.try_acquire(owner)
    except OSError:  # not ours to clean
        return False
    if lock is None:
        return False
    lock.release()
    return True


def sweep_dead(root: str | Path | None = None) -> list[Path]:
    """Remove the scratch folders in ``root`` (None: the temp folder) of launchers that are
    gone; the folders removed. Other users' folders and any other name are left alone.
    """
    root = Path(tempfile.gettempdir() if root is None else root)
    removed: list[Path] = []
    try:
        entries = list(root.iterdir())
    except OSError:
        return removed
    uid = os.getuid()
    for folder in entries:
        match = _NAME.match(folder.name)
        if match is None or folder.is_symlink() or not folder.is_dir():
            continue
        try:
            if folder.stat().st_uid != uid:
                continue
        except OSError:
            continue
        if _owner_gone(folder, int(match["pid"])):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


@dataclass
class Scratch:
    """One launcher's scratch folder and the owner lock it holds."""

    path: Path
    lock: HostLock | None

    def remove(self) -> None:
        """Drop the lock and remove the folder (idempotent)."""
        if self.lock is not None:
            self.lock.release()
        shutil.rmtree(self.path, ignore_errors=True)


def new_scratch(kind: str, root: str | Path | None = None) -> Scratch:
    """Sweep the dead launchers' folders (:func:`sweep_dead`), then make this launcher's.

    Parameters
    ----------
    kind
        One of :data:`KINDS`.
    root
        Where to make it; None for the temp folder.
    """
    if kind not in KINDS:
        raise ValueError(f"scratch folder kind must be one of {KINDS}, got {kind!r}")
    sweep_dead(root)
    folder = Path(tempfile.mkdtemp(prefix=f"rfl-{kind}-{os.getpid()}-", dir=root))
    return Scratch(folder, HostLock.try_acquire(folder / OWNER_FILE))


@contextmanager
def scratch_dir(kind: str, root: str | Path | None = None) -> Iterator[Path]:
    """:func:`new_scratch` for the ``with`` block; the folder is removed at its end."""
    scratch = new_scratch(kind, root)
    try:
        yield scratch.path
    finally:
        scratch.remove()
