"""The one table type of every report: a title, a header row, rows of formatted cells, a note.

Campaign tables (:mod:`.campaign_tables`) and robustness tables (:mod:`.robustness_tables`) are
:class:`Table` objects; :mod:`.markdown` and :mod:`.html` render any of them.
"""

from __future__ import annotations

from dataclasses import dataclass

from rfl_reference.tracking.criteria import ACCEPTANCE

__all__ = ["MISSING", "Table", "acceptance_text", "format_number"]

#: The cell of a missing value.
MISSING = "—"


@dataclass(frozen=True)
class Table:
    """A titled table: a header row and rows of already formatted cells."""

    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""


def format_number(value: float | None, digits: int) -> str:
    """``value`` with ``digits`` decimals, or :data:`MISSING` for None."""
    return MISSING if value is None else f"{value:.{digits}f}"


def acceptance_text() -> str:
    """The acceptance criteria (paper eq. 15-17) as a table note states them."""
    return (f"|e_ss| < {ACCEPTANCE['ess_deg']:g}°, t_s < {ACCEPTANCE['settling_time_s']:g} s, "
            f"|α|peak < {ACCEPTANCE['alpha_peak_deg']:g}°")
