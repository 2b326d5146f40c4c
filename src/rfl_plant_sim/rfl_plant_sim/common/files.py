"""The files every package reads: its shipped data folders and YAML mappings.

In a source checkout or an editable ``pip install -e`` a package's data folders (``config``,
``models``) sit beside its Python package (``src/<pkg>/config``); after ``colcon build`` they
are installed under ``share/<pkg>/`` and found through the ament index. A YAML file is read
with one-line errors that name the file.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import yaml

from rfl_plant_sim.common.errors import RflError

__all__ = ["PackageDataError", "package_data_dir", "read_yaml_mapping"]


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
        ``<path>: <what> not found``, ``<path>: not valid YAML (...)`` or
        ``<path>: expected a mapping``.
    """
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {what} not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise error(f"{path}: not valid YAML ({exc.__class__.__name__})") from exc
    if not isinstance(data, dict):
        raise error(f"{path}: expected a mapping in the {what}")
    return data
