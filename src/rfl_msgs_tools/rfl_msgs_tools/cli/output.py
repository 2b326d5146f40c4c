"""The one JSON writer of every ``rfl`` command."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["STDOUT", "write_json"]

#: The ``--json`` value that means standard output.
STDOUT = "-"


def write_json(path: str | None, data: dict[str, Any]) -> None:
    """Write ``data`` as indented JSON to ``path`` (creating its folder), or print it.

    ``None`` or :data:`STDOUT` prints it. Non-finite numbers are refused
    (``allow_nan=False``): every command hands over JSON-ready data.
    """
    text = json.dumps(data, indent=2, allow_nan=False)
    if path is None or path == STDOUT:
        print(text)
    else:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text + "\n")
