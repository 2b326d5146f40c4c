"""Medians over repeated benchmark rounds, ignoring missing and non-finite values."""

from __future__ import annotations

import math
import statistics
from typing import Any

__all__ = ["median", "median_row"]

#: Decimals of a median row's values.
ROW_DIGITS = 4


def median(values: list[float | None]) -> float:
    """The median of the finite values; NaN when there is none."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.median(finite) if finite else math.nan


def median_row(name: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One row per variant: the median of each numeric column over ``rows`` (its rounds)."""
    out: dict[str, Any] = {"variant": name, "rounds": len(rows)}
    for key in rows[0]:
        if key == "variant":
            continue
        vals = [r[key] for r in rows if isinstance(r.get(key), (int, float))]
        out[key] = round(median(vals), ROW_DIGITS) if vals else None
    return out
