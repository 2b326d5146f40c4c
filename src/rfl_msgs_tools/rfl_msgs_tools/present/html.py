"""HTML pieces of the self-contained report: a :class:`~rfl_msgs_tools.present.tables.Table`
and an inline PNG.
"""

from __future__ import annotations

import base64
import html
from pathlib import Path

from rfl_msgs_tools.present.tables import Table

__all__ = ["image_html", "table_html"]


def table_html(table: Table) -> str:
    """The table under an ``<h3>`` title, its note as ``<p class="note">`` below."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in table.header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
        for row in table.rows
    )
    note = f'<p class="note">{html.escape(table.note)}</p>' if table.note else ""
    return f"<h3>{html.escape(table.title)}</h3><table><tr>{head}</tr>{body}</table>{note}"


def image_html(path: Path, alt: str) -> str:
    """The PNG at ``path`` inline, as a base64 data URL."""
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'
