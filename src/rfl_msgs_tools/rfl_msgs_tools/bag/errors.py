"""The error of the bag tools (docs/conventions.md, Exit codes and errors)."""

from __future__ import annotations

from pathlib import Path

from rfl_plant_sim.common.errors import RflError

__all__ = ["BagError", "CorruptRecordError", "damaged_bag"]


class BagError(RflError):
    """A bag is missing, unreadable, or lacks the topics or types an analysis needs."""


class CorruptRecordError(BagError):
    """An MCAP record is cut short, or its fields disagree with its length, its CRC or its
    compression (the file checks and the repair find these and go on past them).
    """


def damaged_bag(path: Path, exc: Exception) -> BagError:
    """The one-line error for a bag whose index opened but whose data does not decode."""
    detail = str(exc).splitlines()[0] if str(exc) else ""
    return BagError(
        f"{path}: damaged bag data ({type(exc).__name__}{': ' + detail if detail else ''}); "
        f"'rfl bag repair {path}' recovers the readable chunks"
    )
