"""HTML pieces of the self-contained report: a :class:`~rfl_msgs_tools.present.tables.Table`
and an inline PNG, read only from inside the report's folder.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from rfl_msgs_tools.present.tables import Table
from rfl_plant_sim.common.errors import RflError

__all__ = ["PNG_SIGNATURE", "PNG_SUFFIX", "ReportError", "image_html", "read_figure", "table_html"]

#: The first bytes of every PNG file.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: The file name suffix a figure must have.
PNG_SUFFIX = ".png"


class ReportError(RflError):
    """A campaign folder lacks what a report needs, or names a figure it may not embed."""


def table_html(table: Table) -> str:
    """The table under an ``<h3>`` title, its note as ``<p class="note">`` below."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in table.header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
        for row in table.rows
    )
    note = f'<p class="note">{html.escape(table.note)}</p>' if table.note else ""
    return f"<h3>{html.escape(table.title)}</h3><table><tr>{head}</tr>{body}</table>{note}"


def read_figure(relative: object, base: Path, root: Path, source: Path) -> bytes | None:
    """The bytes of the PNG figure ``relative`` (to ``base``), which must lie inside ``root``.

    Parameters
    ----------
    relative
        The figure's path as the JSON file ``source`` gives it.
    base
        The folder ``relative`` is resolved against (the folder of ``source``).
    root
        The folder every figure must lie in, after following symlinks (the campaign folder).
    source
        The JSON file that names the figure, for messages.

    Returns
    -------
    bytes or None
        The PNG's content; ``None`` when no such file exists (the figure is left out).

    Raises
    ------
    ReportError
        ``<source>: figure '<path>' ...``: the path is not a string, resolves outside ``root``
        (an absolute path, ``..`` or a symlink), or is not a PNG file.
    """
    if not isinstance(relative, str):
        raise ReportError(f"{source}: figure {relative!r} must be a path string")
    resolved = (base / relative).resolve()
    if not resolved.is_relative_to(root.resolve()):
        raise ReportError(f"{source}: figure '{relative}' resolves outside the campaign "
                          f"folder {root}")
    if not resolved.is_file():
        return None
    data = resolved.read_bytes()
    if resolved.suffix.lower() != PNG_SUFFIX or not data.startswith(PNG_SIGNATURE):
        raise ReportError(f"{source}: figure '{relative}' is not a PNG file")
    return data


def image_html(png: bytes, alt: str) -> str:
    """The PNG ``png`` (its bytes, see :func:`read_figure`) inline, as a base64 data URL."""
    data = base64.b64encode(png).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'
