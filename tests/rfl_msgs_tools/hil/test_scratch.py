"""Launchers' scratch folders: removed at the end, and by a later start when their launcher died."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from rfl_msgs_tools.hil.scratch import OWNER_FILE, new_scratch, scratch_dir, sweep_dead


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_scratch_folder_is_named_with_the_pid_and_removed_at_the_end(tmp_path: Path) -> None:
    with scratch_dir("hil", tmp_path) as folder:
        assert folder.parent == tmp_path and folder.name.startswith(f"rfl-hil-{os.getpid()}-")
        (folder / "params.yaml").write_text("x: 1\n")
        assert (folder / OWNER_FILE).is_file()
        assert sweep_dead(tmp_path) == []  # its owner is alive and holds the lock
    assert not folder.exists()


def test_a_later_start_removes_the_folders_of_dead_launchers_only(tmp_path: Path) -> None:
    dead = tmp_path / f"rfl-hil-{_dead_pid()}-abc_1234"  # killed before it took its lock
    dead.mkdir()
    locked_dead = tmp_path / f"rfl-launch-{os.getpid()}-reused_pid"  # its lock is free
    locked_dead.mkdir()
    (locked_dead / OWNER_FILE).write_text("1\n")
    alive = tmp_path / f"rfl-task-{os.getpid()}-starting"  # no lock yet, its pid runs
    alive.mkdir()
    other = tmp_path / f"rfl-colcon-{_dead_pid()}-x"  # not a launcher's
    other.mkdir()
    scratch = new_scratch("task", tmp_path)
    try:
        assert not dead.exists() and not locked_dead.exists()
        assert alive.is_dir() and other.is_dir() and scratch.path.is_dir()
    finally:
        scratch.remove()
    assert not scratch.path.exists()


def test_a_folder_of_a_killed_launcher_is_removed(tmp_path: Path) -> None:
    code = ("import sys, time\nfrom rfl_msgs_tools.hil.scratch import new_scratch\n"
            f"s = new_scratch('hil', {str(tmp_path)!r})\nprint(s.path, flush=True)\n"
            "time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        folder = Path(proc.stdout.readline().strip())
        assert folder.is_dir() and sweep_dead(tmp_path) == []
    finally:
        proc.kill()
        proc.wait()
    assert sweep_dead(tmp_path) == [folder] and not folder.exists()


def test_an_unknown_kind_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="kind must be one of"):
        new_scratch("bench", tmp_path)


def test_any_rfl_command_removes_what_killed_runs_left(tmp_path: Path, monkeypatch,
                                                       capsys) -> None:
    """A kill -9'd multi-layout launcher's folder, or a Dask cluster's, is swept by the next
    ``rfl`` command of any kind (here one that fails on its input), not only by the next
    launcher of the same kind.
    """
    import tempfile

    from rfl_msgs_tools.cli import main as cli

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    left = [tmp_path / f"rfl-{kind}-{_dead_pid()}-abcd1234" for kind in ("hil", "dask")]
    for folder in left:
        (folder / "dask-scratch-space" / "worker-x").mkdir(parents=True)
    cli.main(["bag", "info", str(tmp_path / "no_such_bag")])
    capsys.readouterr()
    assert not any(folder.exists() for folder in left)
