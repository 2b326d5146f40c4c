"""Small numeric helpers every analysis shares: checked arrays and JSON-ready values."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rfl_plant_sim.common.errors import RflError

__all__ = ["as_finite_1d", "finite_or_none", "json_ready", "positive_seconds"]


def as_finite_1d(
    name: str, x: ArrayLike, error: type[Exception] = RflError
) -> NDArray[np.float64]:
    """``x`` as a finite 1-D float array.

    Raises
    ------
    error
        Naming ``name``: not numeric, not 1-D, or holding non-finite values (how many, and the
        first with its index).
    """
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f"{name} is not a numeric array: {exc}") from None
    if a.ndim != 1:
        raise error(f"{name} must be 1-D, got shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise error(
            f"{name} holds {int(bad.sum())} non-finite value(s), first {a[first]} at index {first}"
        )
    return a


def finite_or_none(value: float) -> float | None:
    """``float(value)``, or None where it is NaN or infinite (JSON has no such numbers)."""
    value = float(value)
    return value if math.isfinite(value) else None


def json_ready(obj: Any) -> Any:
    """A copy of nested dicts, lists and tuples that ``json.dumps(..., allow_nan=False)`` takes.

    numpy scalars become Python bool, int or float; a non-finite float becomes None; dict keys
    become strings; tuples become lists. Other values are kept as they are.
    """
    if isinstance(obj, dict):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return finite_or_none(obj)
    return obj


def positive_seconds(name: str, value: object, error: type[Exception] = RflError) -> float:
    """``value`` as a positive, finite number of seconds.

    Raises
    ------
    error
        ``<name> must be a number of seconds, got …`` (not a number, or a bool) or
        ``<name> must be a positive finite number of seconds, got …``.
    """
    if isinstance(value, bool):
        raise error(f"{name} must be a number of seconds, got {value!r}")
    try:
        seconds = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise error(f"{name} must be a number of seconds, got {value!r}") from None
    if not (math.isfinite(seconds) and seconds > 0.0):
        raise error(f"{name} must be a positive finite number of seconds, got {value!r}")
    return seconds
