"""Markdown of a :class:`~rfl_msgs_tools.present.tables.Table` under its heading (the grid
itself: :func:`rfl_plant_sim.common.markdown.markdown_grid`).
"""

from __future__ import annotations

from rfl_msgs_tools.present.tables import Table
from rfl_plant_sim.common.markdown import markdown_grid

__all__ = ["markdown_grid", "table_markdown"]


def table_markdown(table: Table, level: int = 3) -> str:
    """The table under a heading of ``level``, its note below; ends with a newline.

    A ``|`` inside a cell or a header is escaped, so it does not split the cell.
    """
    lines = [f"{'#' * level} {table.title}", "", *markdown_grid(table.header, table.rows)]
    if table.note:
        lines += ["", table.note]
    return "\n".join(lines) + "\n"
