"""``write_atomic``: a result file is replaced whole or not at all."""

from __future__ import annotations

import os
import stat

import pytest

from rfl_plant_sim.common import files
from rfl_plant_sim.common.files import write_atomic


def _names(folder) -> list[str]:  # type: ignore[no-untyped-def]
    return sorted(p.name for p in folder.iterdir())


def test_text_and_bytes_land_and_no_temporary_file_remains(tmp_path) -> None:
    text = tmp_path / "report.html"
    assert write_atomic(text, "θ and α — §3\n") == text
    assert text.read_text(encoding="utf-8") == "θ and α — §3\n"
    blob = tmp_path / "data.npz"
    write_atomic(str(blob), b"\x00\x01\xff")
    assert blob.read_bytes() == b"\x00\x01\xff"
    write_atomic(text, "second")  # replaces an existing file
    assert text.read_text() == "second"
    assert _names(tmp_path) == ["data.npz", "report.html"]


def test_a_new_file_gets_the_usual_permissions(tmp_path) -> None:
    umask = os.umask(0o022)
    try:
        write_atomic(tmp_path / "a.json", "{}")
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == 0o644


def test_a_replaced_file_keeps_its_permissions(tmp_path) -> None:
    path = tmp_path / "a.json"
    path.write_text("old")
    path.chmod(0o600)
    write_atomic(path, "new")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and path.read_text() == "new"


def test_a_symlink_is_written_through(tmp_path) -> None:
    (tmp_path / "real").mkdir()
    (tmp_path / "real" / "out.md").write_text("old")
    (tmp_path / "link.md").symlink_to(tmp_path / "real" / "out.md")
    write_atomic(tmp_path / "link.md", "new")
    assert (tmp_path / "link.md").is_symlink()
    assert (tmp_path / "real" / "out.md").read_text() == "new"
    assert _names(tmp_path / "real") == ["out.md"]


def test_a_failure_before_the_replace_keeps_the_old_file(tmp_path, monkeypatch) -> None:
    path = tmp_path / "campaign.json"
    path.write_text("old")

    def broken_replace(src, dst) -> None:  # type: ignore[no-untyped-def]
        raise OSError("disk full")

    monkeypatch.setattr(files.os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        write_atomic(path, "new content")
    assert path.read_text() == "old"
    assert _names(tmp_path) == ["campaign.json"]


def test_a_failure_while_writing_keeps_the_old_file(tmp_path, monkeypatch) -> None:
    path = tmp_path / "model.yaml"
    path.write_text("old")

    def broken_fsync(fd: int) -> None:
        raise OSError("I/O error")

    monkeypatch.setattr(files.os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="I/O error"):
        write_atomic(path, b"new")
    assert path.read_text() == "old"
    assert _names(tmp_path) == ["model.yaml"]


def test_text_that_cannot_be_encoded_keeps_the_old_file(tmp_path) -> None:
    path = tmp_path / "tables.md"
    path.write_text("old")
    with pytest.raises(UnicodeEncodeError):
        write_atomic(path, "lone surrogate \ud800")
    assert path.read_text() == "old"
    assert _names(tmp_path) == ["tables.md"]
