"""Markdown tables (GitHub-flavoured), written one way for every page the packages write:
the campaign's tables (``rfl_msgs_tools.present.markdown``), the benchmark pages and the
diagnostics table.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

__all__ = ["markdown_grid"]


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"


def markdown_grid(header: Sequence[str], rows: Iterable[Sequence[str]],
                  align: str = "") -> list[str]:
    """The lines of a table: ``header``, its rule, ``rows``.

    ``align`` gives a column's alignment, one letter a column (``l`` left, ``r`` right; the
    columns past it left). A ``|`` inside a cell is escaped, so it does not split the cell.
    """
    rule = "|" + "".join("---:|" if align[i:i + 1] == "r" else "---|"
                         for i in range(len(header)))
    return [_row(header), rule, *(_row(r) for r in rows)]
