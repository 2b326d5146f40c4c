"""The one JSON writer of every ``rfl`` command, and its ``.npz`` array writer.

Both write atomically (:func:`rfl_plant_sim.common.files.write_atomic`): a reader, or a crash,
never sees half a file.
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rfl_plant_sim.common.files import write_atomic

__all__ = ["NPZ_SUFFIX", "STDOUT", "npz_path", "write_json", "write_npz"]

#: The ``--json`` value that means standard output.
STDOUT = "-"
#: The suffix numpy gives an array archive (appended when the path lacks it).
NPZ_SUFFIX = ".npz"


def write_json(path: str | None, data: dict[str, Any]) -> None:
    """Write ``data`` as indented JSON to ``path`` (creating its folder), or print it.

    ``None`` or :data:`STDOUT` prints it. A NaN or infinite number is written as ``null``
    (:func:`~rfl_plant_sim.common.numeric.json_ready`: the theta RMSE of a run interrupted
    before its first sample, the real-time factor of a run of no wall time); JSON has no such
    numbers, and the file stays standard JSON (``allow_nan=False``).
    """
    from rfl_plant_sim.common.numeric import json_ready

    text = json.dumps(json_ready(data), indent=2, allow_nan=False)
    if path is None or path == STDOUT:
        print(text)
    else:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, text + "\n")


def npz_path(path: str | Path) -> Path:
    """The file :func:`write_npz` writes for ``path``: :data:`NPZ_SUFFIX` appended if missing."""
    path = Path(path)
    return path if path.name.endswith(NPZ_SUFFIX) else path.with_name(path.name + NPZ_SUFFIX)


def write_npz(path: str | Path, arrays: Mapping[str, Any], compressed: bool = False) -> Path:
    """Write ``arrays`` as a numpy ``.npz`` archive, as :func:`numpy.savez` names it.

    Parameters
    ----------
    path
        The file; :data:`NPZ_SUFFIX` is appended when its name does not end with it.
    arrays
        Array name to array.
    compressed
        Deflate the archive (:func:`numpy.savez_compressed`).

    Returns
    -------
    Path
        The file written.
    """
    import numpy as np

    path = npz_path(path)
    buffer = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buffer, **arrays)
    return write_atomic(path, buffer.getvalue())
