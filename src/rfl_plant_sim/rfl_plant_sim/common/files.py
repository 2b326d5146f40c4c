"""The files every package reads and writes: its shipped data folders, YAML mappings, and
result files written atomically.

In a source checkout or an editable ``pip install -e`` a package's data folders (``config``,
``models``) sit beside its Python package (``src/<pkg>/config``); after ``colcon build`` they
are installed under ``share/<pkg>/`` and found through the ament index. A YAML file is read
with one-line errors that name the file. A result file is written with :func:`write_atomic`,
so a reader (or a crash) never sees half of it.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import secrets
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml

from rfl_plant_sim.common.bounds import MAX_JSON_BYTES, MAX_YAML_BYTES, check_file_size
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.yaml_loader import YamlLimitError, load_bounded

__all__ = [
    "TEXT_ENCODING",
    "PackageDataError",
    "check_output_path",
    "content_of",
    "package_data_dir",
    "read_json_file",
    "read_yaml_mapping",
    "write_atomic",
]

#: The encoding :func:`write_atomic` writes text in.
TEXT_ENCODING = "utf-8"
#: The mode a new file is created with, before the umask (as ``open(..., "w")``).
_NEW_FILE_MODE = 0o666
#: Random bytes in a temporary file's name, and how many names to try.
_TEMP_TOKEN_BYTES = 8
_TEMP_ATTEMPTS = 16


class PackageDataError(RflError, FileNotFoundError):
    """A package data folder cannot be found (also a ``FileNotFoundError``)."""


def package_data_dir(package: str, folder: str) -> Path:
    """Return ``<package root>/<folder>``, searching the source tree first, then the ament index.

    Parameters
    ----------
    package
        The Python package name, e.g. ``"rfl_plant_sim"``.
    folder
        The data folder, e.g. ``"config"``.

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    PackageDataError
        Neither location holds the folder.
    """
    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin is not None:
        candidate = Path(spec.origin).resolve().parent.parent / folder
        if candidate.is_dir():
            return candidate
    try:
        from ament_index_python.packages import get_package_share_directory

        candidate = Path(get_package_share_directory(package)) / folder
        if candidate.is_dir():
            return candidate
    except (ImportError, LookupError, OSError, ValueError):
        pass
    raise PackageDataError(f"cannot find the '{folder}' folder of package {package}")


def read_yaml_mapping(
    path: str | Path, what: str, error: type[Exception] = RflError
) -> dict[str, Any]:
    """The top-level mapping of a YAML file.

    Parameters
    ----------
    path
        The file.
    what
        What the file is, for messages ("model file", "scenario file").
    error
        The exception class to raise (the caller's package error type).

    Returns
    -------
    dict
        The file's top-level mapping.

    Raises
    ------
    error
        ``<path>: <what> not found``, ``<path>: not valid YAML (...)``,
        ``<path>: expected a mapping``, or a file beyond the bounds of
        :mod:`rfl_plant_sim.common.bounds` (its size, its aliases, nesting or expanded size:
        :class:`~rfl_plant_sim.common.yaml_loader.BoundedSafeLoader`), refused before it is
        built.
    """
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {what} not found")
    check_file_size(path, MAX_YAML_BYTES, what, error)
    try:
        data = load_bounded(path.read_text())
    except YamlLimitError as exc:
        raise error(f"{path}: {what} refused: {exc} (docs/conventions.md, Limits)") from exc
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML ({exc.__class__.__name__})") from exc
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a text file ({exc.reason})") from exc
    if not isinstance(data, dict):
        raise error(f"{path}: expected a mapping in the {what}")
    return data


def read_json_file(path: str | Path, what: str, error: type[Exception] = RflError) -> Any:
    """The JSON document in ``path`` (``what`` names it in messages).

    Raises
    ------
    error
        ``<path>: <what> not found``, a file beyond
        :data:`~rfl_plant_sim.common.bounds.MAX_JSON_BYTES`, ``<path>: not valid JSON (line
        N)``, ``<path>: JSON nested too deeply`` or ``<path>: not a text file``.
    """
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {what} not found")
    check_file_size(path, MAX_JSON_BYTES, what, error)
    try:
        return json.loads(path.read_text(encoding=TEXT_ENCODING))
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not valid JSON (line {exc.lineno})") from exc
    except RecursionError as exc:
        raise error(f"{path}: JSON nested too deeply") from exc
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a text file ({exc.reason})") from exc


@contextlib.contextmanager
def content_of(path: str | Path, error: type[Exception] = RflError) -> Iterator[None]:
    """Read a user's file's content inside this: a field it lacks or holds with the wrong type
    (the ``KeyError``, ``TypeError``, ``IndexError`` or ``ValueError`` of walking it) becomes
    ``error``, one line naming the file; the packages' own errors pass as they are.
    """
    try:
        yield
    except RflError:
        raise
    except (KeyError, TypeError, IndexError, ValueError, AttributeError) as exc:
        detail = str(exc).splitlines()[0] if str(exc) else ""
        raise error(f"{path}: unexpected content ({type(exc).__name__}"
                    f"{': ' + detail if detail else ''})") from exc


def check_output_path(
    path: str | Path, what: str = "output", error: type[Exception] = RflError
) -> Path:
    """Refuse an output path no writer can use, before anything is run.

    Parameters
    ----------
    path
        The file or folder to write (``--out``).
    what
        What it is, for the message (``--out``, ``bag directory``).
    error
        The exception class to raise.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    error
        ``<path>: <what> is a dangling symlink (to <target>) ...`` (a symlink whose target does
        not exist: a bag writer cannot make its folder through it, and a file written through
        it would land somewhere the user did not name), or ``<path>: the folder <parent> of
        <what> is not a folder``.
    """
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise error(
            f"{path}: {what} is a dangling symlink (to {os.readlink(path)}); remove it or "
            "choose another path"
        )
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise error(f"{path}: the folder {parent} of {what} is not a folder")
    return path


def _create_temporary(target: Path) -> tuple[int, Path]:
    """A new, empty file beside ``target``: its descriptor (open for writing) and its path."""
    for _ in range(_TEMP_ATTEMPTS):
        temp = target.with_name(f".{target.name}.{secrets.token_hex(_TEMP_TOKEN_BYTES)}.tmp")
        try:
            return os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, _NEW_FILE_MODE), temp
        except FileExistsError:
            continue
    raise FileExistsError(f"{target}: no free temporary file name beside it")


def _sync_folder(folder: Path) -> None:
    """Flush ``folder``'s entries to disk where the platform allows it (best effort)."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_atomic(path: str | Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` whole or not at all.

    The content goes to a temporary file in the same folder, is flushed and fsynced, then
    replaces ``path`` with :func:`os.replace`. If anything fails, the temporary file is removed
    and ``path`` is left as it was. A new file gets the usual mode (``0o666`` less the umask),
    a replaced file keeps its mode, and a symlink is written through to its target.

    Parameters
    ----------
    path
        The file to write; its folder must exist.
    data
        The content: bytes as they are, text encoded as :data:`TEXT_ENCODING`.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    payload = data.encode(TEXT_ENCODING) if isinstance(data, str) else bytes(data)
    target = Path(os.path.realpath(path))
    if path.is_symlink() and not target.parent.is_dir():
        check_output_path(path)  # a dangling symlink into a missing folder: one clear line
    try:
        mode: int | None = stat.S_IMODE(target.stat().st_mode)
    except FileNotFoundError:
        mode = None
    fd, temp = _create_temporary(target)
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(payload)
            stream.flush()
            os.fsync(stream.fileno())
        if mode is not None:
            os.chmod(temp, mode)
        os.replace(temp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temp)
        raise
    _sync_folder(target.parent)
    return path
