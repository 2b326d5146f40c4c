"""The plant's and the controller's ``/diagnostics``: values, thresholds and levels (no ROS).

Each node publishes one ``diagnostic_msgs/DiagnosticArray`` with its loop statistics and fault
counts every ``stats_period_s`` (1 s), with the periodic loop statistics while it runs and from
a timer while it does not (waiting, finished, inactive). Each array holds two statuses per
node, ``<node>: loop`` and ``<node>: faults``. A status's level is the worst level of its
checks, and its message names the check that set it.

The thresholds are :data:`PLANT_CHECKS` and :data:`CONTROLLER_CHECKS`, defined only here;
docs/diagnostics.md shows them as a table (:func:`render_table`, held equal by a test). The
timing thresholds are the real-time goals of docs/realtime.md (WARN: the goal is missed) and
the points where samples are lost (ERROR); they apply in real time only, since a lock-step
plant waits for every command. A value that is not known yet (no sample) sets no level.

:func:`to_message` turns the statuses into the ROS message (it imports diagnostic_msgs, the
rest of the module needs no ROS).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rfl_plant_sim.common.markdown import markdown_grid

__all__ = [
    "CONTROLLER_CHECKS",
    "ERROR",
    "LEVEL_NAMES",
    "OK",
    "PLANT_CHECKS",
    "WARN",
    "Check",
    "DiagnosticsSchedule",
    "SaturationWindow",
    "Status",
    "controller_values",
    "evaluate",
    "level_of",
    "plant_values",
    "render_table",
    "to_message",
]

#: ``diagnostic_msgs/DiagnosticStatus`` levels (the message's byte constants).
OK = 0
WARN = 1
ERROR = 2
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR"}
#: A timer publishes the diagnostics only when the statistics path has not for this many
#: periods (a running node publishes them with its periodic statistics).
IDLE_SLACK_PERIODS = 1.5


@dataclass(frozen=True)
class Check:
    """One value of a node's diagnostics and its thresholds.

    Attributes
    ----------
    status
        The status it belongs to: ``loop`` or ``faults``.
    key
        The ``KeyValue`` key (unit as suffix).
    meaning
        What the value is, for the documentation table.
    warn_above, error_above
        The level is WARN above ``warn_above`` and ERROR above ``error_above`` (None: never).
    realtime_only
        True where the value is reported in lock-step too but sets no level there.
    """

    status: str
    key: str
    meaning: str
    warn_above: float | None = None
    error_above: float | None = None
    realtime_only: bool = False


#: The plant's checks (docs/diagnostics.md). Window values are those of the last statistics
#: period; counts are since the run started.
#: What ``changes_during_run`` counts (both nodes; the ``loop`` status's ``last_change`` names
#: the latest).
CHANGES_MEANING = ("parameter changes and lifecycle transitions during the run, whoever made "
                   "them (count; docs/security.md)")

PLANT_CHECKS: tuple[Check, ...] = (
    Check("loop", "rate_hz", "achieved step rate, last window, Hz"),
    Check("loop", "rate_error_pct", "|achieved − nominal rate| / nominal, last window, %",
          0.2, 5.0, realtime_only=True),
    Check("loop", "period_dev_p99_ms", "period deviation p99, last window, ms",
          0.25, 1.0, realtime_only=True),
    Check("loop", "round_trip_p99_ms", "sample k published → u(k) received, p99, last window, ms",
          0.5, 2.0, realtime_only=True),
    Check("loop", "late_commands_pct", "ticks that found no command, last window, %",
          0.1, 5.0, realtime_only=True),
    Check("faults", "non_finite_commands", "non-finite commands ignored (count)", 0.0),
    Check("faults", "out_of_range_commands", "commands beyond the sanity bound "
          "(`COMMAND_SANITY_V`, docs/faults.md), applied saturated (count)", 0.0),
    Check("faults", "foreign_commands", "commands from a second publisher, refused (count)", 0.0),
    Check("faults", "excess_commands", "commands beyond one per sample (count): real time, "
          "the newest kept (a late command and its successor make one); lock-step, refused "
          "(sent before the sample they would answer was published)"),
    Check("faults", "saturated_commands", "commands clipped to ±saturation_v (count)"),
    Check("faults", "saturated_pct", "commands clipped to ±saturation_v, % of the steps since "
          "the previous diagnostics (a large step saturates for a while: WARN, not a fault)",
          50.0),
    Check("faults", "watchdog_trips", "controller-silence watchdog trips (count)", 0.0),
    Check("faults", "safe_voltage_held", "1 while the watchdog holds the safe voltage", None, 0.0),
    Check("faults", "bad_messages", "messages from the wire ignored (count, every topic)", 0.0),
    Check("faults", "stopped_by_fault", "1 once the alpha limit or the lock-step watchdog "
          "ended the run", None, 0.0),
    Check("faults", "changes_during_run", CHANGES_MEANING, 0.0),
)

#: The controller's checks (docs/diagnostics.md); counts since the node was configured.
CONTROLLER_CHECKS: tuple[Check, ...] = (
    Check("loop", "commands_sent", "commands published (count)"),
    Check("loop", "compute_p99_us", "time in the state callback (window, policy, publish), "
          "p99, µs", 500.0, 1000.0, realtime_only=True),
    Check("faults", "non_finite_inputs", "samples answered with the held output (count)", 0.0),
    Check("faults", "bad_messages", "messages from the wire ignored (count, every topic)", 0.0),
    Check("faults", "foreign_messages", "samples and references from a second publisher, "
          "refused (count)", 0.0),
    Check("faults", "changes_during_run", CHANGES_MEANING, 0.0),
)


@dataclass(frozen=True)
class Status:
    """One ``DiagnosticStatus``: name, level, message and its key/value pairs (strings)."""

    name: str
    level: int
    message: str
    values: tuple[tuple[str, str], ...]


def level_of(check: Check, value: float | None, realtime: bool = True) -> int:
    """The level ``value`` gives ``check`` (OK for an unknown value, or a real-time-only check in
    lock-step).
    """
    if value is None or not math.isfinite(value) or (check.realtime_only and not realtime):
        return OK
    if check.error_above is not None and value > check.error_above:
        return ERROR
    if check.warn_above is not None and value > check.warn_above:
        return WARN
    return OK


def _text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def evaluate(
    node: str,
    checks: Sequence[Check],
    values: Mapping[str, float | None],
    realtime: bool,
    context: Mapping[str, Any],
    state: str,
) -> list[Status]:
    """The statuses of one node.

    Parameters
    ----------
    node
        The node's name (``rfl_plant``); the statuses are ``<node>: <status>``.
    checks
        Its checks.
    values
        ``{key: value}`` of the checks (None: not known yet).
    realtime
        Whether the node runs in real time (else the real-time-only checks set no level).
    context
        More key/value pairs reported with the ``loop`` status (mode, samples, settings).
    state
        One word or phrase for the message (``running``, ``waiting for peers``, ``inactive``).
    """
    out = []
    for status in dict.fromkeys(c.status for c in checks):
        mine = [c for c in checks if c.status == status]
        worst, why = OK, ""
        for check in mine:
            level = level_of(check, values.get(check.key), realtime)
            if level > worst:
                limit = check.error_above if level == ERROR else check.warn_above
                worst = level
                why = f"{check.key} {_text(values.get(check.key))} > {limit:g}"
        pairs = [(c.key, _text(values.get(c.key))) for c in mine]
        if status == "loop":
            pairs += [(k, _text(v)) for k, v in context.items()]
        message = f"{state}; {LEVEL_NAMES[worst]}: {why}" if why else f"{state}; OK"
        out.append(Status(f"{node}: {status}", worst, message, tuple(pairs)))
    return out


def _get(data: Mapping[str, Any] | None, *path: str) -> Any:
    for key in path:
        if not isinstance(data, Mapping):
            return None
        data = data.get(key)
    return data


def plant_values(
    stats: Mapping[str, Any],
    faults: Mapping[str, Any],
    saturated: SaturationWindow,
    bad_messages: int,
    watchdog_active: bool,
) -> dict[str, float | None]:
    """The values of :data:`PLANT_CHECKS` from the plant's loop statistics.

    Parameters
    ----------
    stats
        :meth:`LoopStats.snapshot` (its ``window`` is used) or :meth:`LoopStats.summary`
        (cumulative, at the end of a run or while it does not run).
    faults
        The plant's ``fault_counts()``.
    saturated
        The clipped commands, so far and since the previous diagnostics.
    bad_messages
        Messages the plant ignored so far.
    watchdog_active
        Whether the real-time watchdog holds the safe voltage now.
    """
    window = stats.get("window") or stats
    rate = window.get("rate_hz")
    nominal = stats.get("nominal_rate_hz")
    samples = int(window.get("samples") or 0)
    return {
        "rate_hz": rate,
        "rate_error_pct": (abs(rate - nominal) / nominal * 100.0
                           if rate is not None and nominal else None),
        "period_dev_p99_ms": _get(window, "period_dev_ms", "p99"),
        "round_trip_p99_ms": _get(window, "round_trip_ms", "p99"),
        "late_commands_pct": (100.0 * int(window.get("late_commands") or 0) / samples
                              if samples else None),
        "non_finite_commands": faults.get("non_finite_commands"),
        "out_of_range_commands": faults.get("out_of_range_commands"),
        "foreign_commands": faults.get("foreign_commands"),
        "excess_commands": faults.get("excess_commands"),
        "saturated_pct": saturated.window_pct,
        "saturated_commands": saturated.total,
        "watchdog_trips": faults.get("watchdog_trips"),
        "safe_voltage_held": 1.0 if watchdog_active else 0.0,
        "bad_messages": bad_messages,
        "stopped_by_fault": 1.0 if faults.get("fault") else 0.0,
    }


def controller_values(stats: Mapping[str, Any], non_finite_inputs: int) -> dict[str, float | None]:
    """The values of :data:`CONTROLLER_CHECKS` from the controller's ``compute_stats()``."""
    bad = stats.get("bad_messages") or {}
    return {
        "commands_sent": stats.get("commands_sent"),
        "compute_p99_us": _get(stats, "compute_us", "p99"),
        "non_finite_inputs": non_finite_inputs,
        "bad_messages": sum(int(n) for n in bad.values()),
        "foreign_messages": sum(int(b.get("foreign_messages", 0))
                                for b in (stats.get("publishers") or {}).values()),
    }


class SaturationWindow:
    """The clipped commands since the previous diagnostics, from the simulator's counters."""

    def __init__(self) -> None:
        self.total = 0
        self.window_pct: float | None = None
        self._steps = 0

    def update(self, saturated_commands: int, steps: int) -> SaturationWindow:
        """Take the counters now (clipped commands and steps so far); returns itself."""
        if steps > self._steps:
            self.window_pct = 100.0 * (saturated_commands - self.total) / (steps - self._steps)
        self.total, self._steps = saturated_commands, steps
        return self


class DiagnosticsSchedule:
    """When a node's timer publishes its diagnostics: only when its statistics path has not
    for :data:`IDLE_SLACK_PERIODS` periods (the node does not run), so a running real-time
    node builds them once per period, in the slack after a command.

    Parameters
    ----------
    period_s
        The statistics period, s (> 0).
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = float(period_s)
        self.last_t = -math.inf

    def published(self, now: float | None = None) -> None:
        """The diagnostics went out now (``time.monotonic`` s)."""
        self.last_t = time.monotonic() if now is None else now

    def idle_due(self, now: float | None = None) -> bool:
        """Whether the timer should publish them now."""
        now = time.monotonic() if now is None else now
        return now - self.last_t >= IDLE_SLACK_PERIODS * self.period_s


def to_message(statuses: Iterable[Status], stamp_ns: int, hardware_id: str) -> Any:
    """A ``diagnostic_msgs/DiagnosticArray`` of ``statuses``, stamped ``stamp_ns`` (ROS time)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    out = DiagnosticArray()
    out.header.stamp.sec, out.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    for status in statuses:
        out.status.append(DiagnosticStatus(
            level=bytes([status.level]), name=status.name, message=status.message,
            hardware_id=hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in status.values],
        ))
    return out


def render_table() -> str:
    """The Markdown table of every check, for docs/diagnostics.md."""
    rows = [(f"{node}: {c.status}", f"`{c.key}`", c.meaning,
             "–" if c.warn_above is None else f"{c.warn_above:g}",
             "–" if c.error_above is None else f"{c.error_above:g}",
             "yes" if c.realtime_only else "no")
            for node, checks in (("rfl_plant", PLANT_CHECKS), ("rfl_controller", CONTROLLER_CHECKS))
            for c in checks]
    return "\n".join(markdown_grid(("node: status", "key", "meaning", "WARN above",
                                     "ERROR above", "real time only"), rows, "lllrrl")) + "\n"
