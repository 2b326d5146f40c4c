"""Read a YAML mapping from a file with one-line errors that name the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ["read_yaml_mapping"]


def read_yaml_mapping(
    path: str | Path, what: str, error: type[Exception] = ValueError
) -> dict[str, Any]:
    """The top-level mapping of a YAML file.

    Parameters
    ----------
    what
        What the file is, for messages ("model file", "scenario file").
    error
        The exception class to raise (the caller's package error type).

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
