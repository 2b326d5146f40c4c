"""The stated limits of the ``rfl`` commands' numeric options, checked before any work starts.

Each numeric option is added with :func:`limited`: its help ends with its limit
(``(limit 1 to 64)``), and the parser records the :class:`Limit`. :func:`check_limits` checks
every recorded option of the parsed command at once, before the command's handler runs, and
raises :class:`~rfl_plant_sim.common.bounds.LimitError`: one line such as ``--workers must be
at most 64 (docs/conventions.md, Limits), got 1000``, exit 2. A float option is also refused
when it is not finite.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from typing import Any

from rfl_plant_sim.common.bounds import LimitError

__all__ = ["LIMITS_KEY", "Limit", "check_limits", "limited"]

#: The parsed arguments' attribute that holds the command's limits (``{dest: Limit}``).
LIMITS_KEY = "_rfl_limits"


@dataclass(frozen=True)
class Limit:
    """The closed range ``[low, high]`` of one option (``low_open``: ``(low, high]``;
    ``high_open``: ``[low, high)``).

    Attributes
    ----------
    flag
        The option as typed (``--workers``), for messages.
    low, high
        The bounds, in ``unit``.
    unit
        The unit for messages and help (``s``, ``ms``, ``Hz``; ``""`` for a count).
    low_open, high_open
        Whether ``low`` (a period or a rate that must be positive) or ``high`` itself is
        refused.
    """

    flag: str
    low: float
    high: float
    unit: str = ""
    low_open: bool = False
    high_open: bool = False

    def text(self) -> str:
        """The limit as the help states it: ``1 to 64``, ``> 0 to 3600 s``."""
        unit = f" {self.unit}" if self.unit else ""
        low = f"> {_number(self.low)}" if self.low_open else _number(self.low)
        high = f"< {_number(self.high)}" if self.high_open else _number(self.high)
        return f"{low} to {high}{unit}"

    def check(self, value: Any) -> None:
        """Raise :class:`LimitError` when ``value`` (not None) lies outside the limit."""
        if value is None:
            return
        unit = f" {self.unit}" if self.unit else ""
        if isinstance(value, float) and not math.isfinite(value):
            raise LimitError(f"{self.flag} must be a finite number, got {value}")
        if value > self.high or (self.high_open and value == self.high):
            most = "below" if self.high_open else "at most"
            raise LimitError(f"{self.flag} must be {most} {_number(self.high)}{unit} "
                             f"(docs/conventions.md, Limits), got {_number(value)}")
        if value < self.low or (self.low_open and value == self.low):
            least = "above" if self.low_open else "at least"
            raise LimitError(f"{self.flag} must be {least} {_number(self.low)}{unit} "
                             f"(docs/conventions.md, Limits), got {_number(value)}")


def _number(value: float) -> str:
    """``64``, ``9223372036854775807``, ``0.5``, ``1e+06``: whole numbers in full."""
    if isinstance(value, int) or (isinstance(value, float) and value.is_integer()
                                  and abs(value) < 1e16):
        return str(int(value))
    return f"{value:g}"


def limited(parser: argparse.ArgumentParser, *flags: str, low: float, high: float,
            unit: str = "", low_open: bool = False, high_open: bool = False,
            help: str | None = None, **kwargs: Any) -> argparse.Action:
    """``parser.add_argument(*flags, **kwargs)`` with the limit ``[low, high]`` recorded.

    Parameters
    ----------
    parser
        The command's parser, or an argument group of it (a group shares its parser's
        defaults, where the limit is recorded).
    flags
        The option's flags, the long one last or alone.
    low, high, unit, low_open, high_open
        The limit (:class:`Limit`).
    help
        The option's help; the limit is appended to it.
    kwargs
        The other :meth:`argparse.ArgumentParser.add_argument` arguments (``type`` is required).

    Returns
    -------
    argparse.Action
        The option's action.
    """
    long_flag = next((f for f in flags if f.startswith("--")), flags[0])
    limit = Limit(long_flag, low, high, unit, low_open, high_open)
    stated = f"limit {limit.text()}"
    text = f"{help} ({stated})" if help else stated
    action = parser.add_argument(*flags, help=text, **kwargs)
    known = dict(parser.get_default(LIMITS_KEY) or {})
    known[action.dest] = limit
    parser.set_defaults(**{LIMITS_KEY: known})
    return action


def check_limits(args: argparse.Namespace) -> None:
    """Check every limited option of the parsed command ``args``.

    Raises
    ------
    LimitError
        The first option (in the order they were added) outside its limit.
    """
    for dest, limit in (getattr(args, LIMITS_KEY, None) or {}).items():
        limit.check(getattr(args, dest, None))
