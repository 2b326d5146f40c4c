"""Locate a package's data folders (config, models) in a source tree or a colcon install.

In a source checkout or an editable ``pip install -e`` the folders sit beside the Python
package (``src/<pkg>/config``); after ``colcon build`` they are installed under
``share/<pkg>/`` and found through the ament index.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

__all__ = ["PackageDataError", "package_data_dir"]


class PackageDataError(FileNotFoundError):
    """A package data folder cannot be found."""


def package_data_dir(package: str, folder: str) -> Path:
    """Return ``<package root>/<folder>``, searching the source tree first, then the ament index.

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
