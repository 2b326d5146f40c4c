"""The plant's safety supervisor: which voltage to apply, and when to stop the run (no ROS).

The plant node converts messages and calls :class:`PlantSupervisor` with plain numbers: times
in s (``time.monotonic`` for the watchdog), sample indices, command voltages in V and the
published tip deflection in rad. It returns decisions: the voltage to apply, the lines to log,
a :class:`Fault` that ends the run. :class:`DeadlineSchedule` keeps the real-time loop's tick
deadlines (``time.perf_counter`` s) and their catch-up after a stall.

Faults (parameters ``watchdog_s``, ``safe_voltage_v``, ``alpha_limit_rad``)
---------------------------------------------------------------------------
The three settings also change while the plant runs (the plant's run-time parameters):
:meth:`PlantSupervisor.set_watchdog_s`, :meth:`~PlantSupervisor.set_safe_voltage_v`,
:meth:`~PlantSupervisor.set_alpha_limit_rad`.

controller-silence watchdog
    ``watchdog_s`` (0: the mode's default, :data:`WATCHDOG_DEFAULT_S`, 0.05 s in real time and
    1 s in lock-step; < 0 disables). In real time, a tick that finds no command for longer than
    that (and for at least as many samples, so a stall of the plant's own process does not
    count) applies ``safe_voltage_v`` (default 0 V) instead of the held command, logs once,
    counts the trip (``watchdog_trips``) and the samples (``watchdog_samples``), and resumes the
    controller's commands as soon as they return. Before the first command (DDS discovery at
    start-up can lose the first samples) the plant applies ``safe_voltage_v`` and the watchdog
    is not armed. In lock-step the plant cannot step without a command: once the first command
    arrived, the watchdog ends the run (``fault``, the process exits 1, ``rfl hil`` fails with
    one line; docs/conventions.md, Lock-step protocol).
non-finite commands
    are ignored and counted (``non_finite_commands``, logged once): in real time the last good
    command stays held (and the watchdog keeps running); in lock-step the sample is stepped with
    the last good command (0 V before the first), so the run goes on deterministically.
alpha limit
    ``alpha_limit_rad`` (default :data:`~rfl_plant_sim.plant.limits.ALPHA_LIMIT_RAD`, 0.15 rad =
    8.6 deg, paper eq. 17; 0 disables): when a published |alpha| exceeds it, the next sample is
    stepped with ``safe_voltage_v`` whatever the command, published (its ``effort[0]`` shows the
    safe voltage) and the run stops with ``fault`` set; ``rfl hil`` reports it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.wire import NS_PER_S
from rfl_plant_sim.plant.limits import ALPHA_LIMIT_RAD, COMMAND_SANITY_V

__all__ = [
    "CATCH_UP_PERIOD_FRACTION",
    "FAULT_ALPHA_LIMIT",
    "FAULT_FOREIGN_PUBLISHER",
    "FAULT_WATCHDOG",
    "LIVE_SETTINGS",
    "LOCKSTEP",
    "MAX_CATCH_UP_PERIODS",
    "MAX_LOGGED_TRIPS",
    "MODES",
    "INFO",
    "REALTIME",
    "WARNING",
    "WATCHDOG_DEFAULT_S",
    "Deadline",
    "DeadlineSchedule",
    "Decision",
    "Fault",
    "LogLine",
    "PlantSupervisor",
    "SupervisorError",
    "limit_in_force",
    "watchdog_in_force_s",
]

REALTIME = "realtime"
LOCKSTEP = "lockstep"
#: The plant's modes (docs/conventions.md, Lock-step protocol).
MODES = (REALTIME, LOCKSTEP)
#: Controller-silence watchdog per mode when ``watchdog_s`` is 0, s.
WATCHDOG_DEFAULT_S = {REALTIME: 0.05, LOCKSTEP: 1.0}


def watchdog_in_force_s(mode: str, watchdog_s: float) -> float:
    """The controller-silence timeout a ``watchdog_s`` value means in ``mode``, s: 0 the mode's
    default (:data:`WATCHDOG_DEFAULT_S`), negative off (``math.inf``).
    """
    if watchdog_s == 0.0:
        return WATCHDOG_DEFAULT_S[mode]
    return watchdog_s if watchdog_s > 0 else math.inf


#: The supervisor's settings that apply at run time (the plant's live parameters).
LIVE_SETTINGS = ("watchdog_s", "safe_voltage_v", "alpha_limit_rad")


def limit_in_force(mode: str, name: str, value: float) -> float:
    """The limit a value of ``watchdog_s`` or ``alpha_limit_rad`` means in ``mode`` (s, rad;
    ``math.inf`` when it switches the limit off; a 0 s watchdog is the mode's default), else
    the value itself.
    """
    if name == "watchdog_s":
        return watchdog_in_force_s(mode, value)
    if name == "alpha_limit_rad":
        return value if value > 0 else math.inf
    return value


#: Watchdog trips logged individually; later ones are only counted.
MAX_LOGGED_TRIPS = 10
#: ``Fault.kind`` of a lock-step run ended by the watchdog.
FAULT_WATCHDOG = "watchdog"
#: ``Fault.kind`` of a run stopped by the alpha limit.
FAULT_ALPHA_LIMIT = "alpha_limit"
#: ``Fault.kind`` of a lock-step run stopped because a second publisher sent commands.
FAULT_FOREIGN_PUBLISHER = "foreign_publisher"
#: The lock-step watchdog is checked this many times per ``watchdog_s`` ...
LOCKSTEP_CHECKS_PER_WATCHDOG = 5
#: ... but at most this often, s ...
LOCKSTEP_CHECK_MIN_S = 0.01
#: ... and at least this often, s.
LOCKSTEP_CHECK_MAX_S = 0.2
#: Round-off allowance of the watchdog's sample count: a ``watchdog_s`` of a whole number of
#: periods needs exactly that many silent ticks.
WATCHDOG_TICKS_TOLERANCE = 1e-9
#: Fall this many periods (1 s) behind and the loop re-anchors its deadlines instead of
#: catching up (shorter stalls are caught up, so the sample clock keeps wall time).
MAX_CATCH_UP_PERIODS = 500
#: Default plant parameter ``catch_up_period_fraction``: while catching up, ticks come at
#: least this fraction of a period apart (0: back to back).
CATCH_UP_PERIOD_FRACTION = 0.9
#: ``LogLine.level`` of the supervisor's lines (the logger method's name).
INFO = "info"
WARNING = "warning"
MS_PER_S = 1e3


class SupervisorError(RflError):
    """A supervisor setting (a plant parameter) is not valid."""


@dataclass(frozen=True)
class LogLine:
    """One line for the node's logger.

    Attributes
    ----------
    level
        :data:`INFO` or :data:`WARNING`.
    text
        The message.
    """

    level: str
    text: str


@dataclass(frozen=True)
class Decision:
    """What to do with a command or a tick.

    Attributes
    ----------
    voltage_v
        The voltage to use, V; None: ignore the command (real time, non-finite).
    log
        Lines to log, in order.
    """

    voltage_v: float | None
    log: tuple[LogLine, ...] = ()


@dataclass(frozen=True)
class Fault:
    """The reason a run must end now.

    Attributes
    ----------
    kind
        :data:`FAULT_WATCHDOG` or :data:`FAULT_ALPHA_LIMIT`.
    reason
        One line for the log and ``rfl hil``.
    """

    kind: str
    reason: str


class PlantSupervisor:
    """The plant's fault handling (see the module docstring), on plain numbers.

    Parameters
    ----------
    mode
        ``"realtime"`` or ``"lockstep"``.
    dt_ns
        The plant's sample period, ns.
    saturation_v
        The amplifier limit in use, V; ``safe_voltage_v`` must lie within it.
    watchdog_s
        Controller-silence watchdog, s: 0 the mode's default, < 0 off.
    safe_voltage_v
        Voltage of the watchdog, before the first command and after the alpha limit, V.
    alpha_limit_rad
        Safety stop on the published |alpha|, rad; 0 off.

    Raises
    ------
    SupervisorError
        An unknown mode, a safe voltage beyond the saturation or a negative alpha limit.
    """

    def __init__(
        self,
        mode: str,
        dt_ns: int,
        saturation_v: float,
        watchdog_s: float = 0.0,
        safe_voltage_v: float = 0.0,
        alpha_limit_rad: float = ALPHA_LIMIT_RAD,
    ) -> None:
        if mode not in MODES:
            raise SupervisorError(f"parameter mode must be one of {MODES}, got {mode!r}")
        self.mode = mode
        self.lockstep = mode == LOCKSTEP
        self.dt_ns = dt_ns
        self.saturation_v = float(saturation_v)
        self.set_watchdog_s(watchdog_s)
        self.set_safe_voltage_v(safe_voltage_v)
        self.set_alpha_limit_rad(alpha_limit_rad)
        self.non_finite_commands = 0
        self.out_of_range_commands = 0
        self.watchdog_trips = 0
        self.watchdog_samples = 0
        self.watchdog_active = False
        self.last_good_command_v = 0.0
        self._last_command_t: float | None = None
        self._ticks_without_command = 0
        self._alpha_tripped = False
        self._alpha_message = ""

    # -- settings (the plant's live parameters apply through these) -------------------------
    def set_watchdog_s(self, watchdog_s: float) -> None:
        """Set the controller-silence watchdog, s: 0 the mode's default, < 0 off.

        Applies from the next check: a real-time tick, or the lock-step poll (whose period
        :attr:`silence_check_period_s` follows it).
        """
        watchdog = float(watchdog_s)
        if not math.isfinite(watchdog):
            raise SupervisorError(f"parameter watchdog_s must be finite, got {watchdog}")
        #: The watchdog in use, s (inf: off).
        self.watchdog_s = watchdog_in_force_s(self.mode, watchdog)
        self._watchdog_ticks = (
            math.ceil(self.watchdog_s * NS_PER_S / self.dt_ns - WATCHDOG_TICKS_TOLERANCE)
            if math.isfinite(self.watchdog_s) else 0
        )

    def check_safe_voltage_v(self, safe_voltage_v: float) -> float:
        """``safe_voltage_v`` as a float, V, if it lies within the amplifier limit.

        Raises
        ------
        SupervisorError
            Beyond +-``saturation_v`` (or not finite).
        """
        value = float(safe_voltage_v)
        if not abs(value) <= self.saturation_v:
            raise SupervisorError(
                f"parameter safe_voltage_v must lie within +-saturation_v "
                f"({self.saturation_v:g} V), got {value}"
            )
        return value

    def set_safe_voltage_v(self, safe_voltage_v: float) -> None:
        """Set the voltage of the watchdog, before the first command and after the alpha
        limit, V (:meth:`check_safe_voltage_v`); applies from the next sample.
        """
        self.safe_voltage_v = self.check_safe_voltage_v(safe_voltage_v)

    def set_alpha_limit_rad(self, alpha_limit_rad: float) -> None:
        """Set the safety stop on the published |alpha|, rad (0: off); applies from the next
        published sample.
        """
        value = float(alpha_limit_rad)
        if not (math.isfinite(value) and value >= 0):
            raise SupervisorError(
                f"parameter alpha_limit_rad must be >= 0 (0 disables), got {value}"
            )
        self.alpha_limit_rad = value

    def apply_live(self, values: Mapping[str, object]) -> None:
        """Apply the settings of :data:`LIVE_SETTINGS` in ``values`` (others are not the
        supervisor's) from the next sample; a safe voltage beyond the saturation refuses the
        whole change before any of it applies.

        Raises
        ------
        SupervisorError
            A value its setter refuses.
        """
        if "safe_voltage_v" in values:
            self.check_safe_voltage_v(float(values["safe_voltage_v"]))  # type: ignore[arg-type]
        for name in LIVE_SETTINGS:
            if name in values:
                getattr(self, f"set_{name}")(float(values[name]))  # type: ignore[arg-type]

    @property
    def armed(self) -> bool:
        """True once a good command arrived (the watchdog runs from then on)."""
        return self._last_command_t is not None

    @property
    def silence_check_period_s(self) -> float | None:
        """How often the node should call :meth:`check_silence`, s (None: never).

        Only a lock-step plant with a watchdog checks for silence from a timer.
        """
        if not self.lockstep or not math.isfinite(self.watchdog_s):
            return None
        return min(
            max(self.watchdog_s / LOCKSTEP_CHECKS_PER_WATCHDOG, LOCKSTEP_CHECK_MIN_S),
            LOCKSTEP_CHECK_MAX_S,
        )

    def command(self, value_v: float, now_s: float, k: int) -> Decision:
        """A command arrived while the plant runs.

        Parameters
        ----------
        value_v
            The command, V (may be non-finite).
        now_s
            Its arrival time, ``time.monotonic`` s.
        k
            The plant's current sample.

        Returns
        -------
        Decision
            The voltage to hold (real time) or to step with (lock-step); None to ignore the
            command (real time, non-finite: the last good command stays held).
        """
        if not math.isfinite(value_v):
            self.non_finite_commands += 1
            log: tuple[LogLine, ...] = ()
            if self.non_finite_commands == 1:
                log = (LogLine(WARNING, (
                    f"ignoring non-finite command {value_v!r} at sample {k} (counted; "
                    f"holding the last good command {self.last_good_command_v:g} V)"
                )),)
            if not self.lockstep:
                return Decision(None, log)
            self._last_command_t = now_s  # the plant steps: the watchdog is fed
            return Decision(self.last_good_command_v, log)
        self._last_command_t = now_s
        self._ticks_without_command = 0
        self.last_good_command_v = value_v
        log = ()
        if abs(value_v) > COMMAND_SANITY_V:  # applied saturated, like any command beyond it
            self.out_of_range_commands += 1
            if self.out_of_range_commands == 1:
                log = (LogLine(WARNING, (
                    f"command {value_v:g} V at sample {k} is beyond the sanity bound "
                    f"±{COMMAND_SANITY_V:g} V: not a controller at saturation (applied "
                    "saturated; further ones are counted)"
                )),)
        if self.watchdog_active:
            self.watchdog_active = False
            if self.watchdog_trips <= MAX_LOGGED_TRIPS:
                log += (LogLine(INFO, (
                    f"commands resumed at sample {k} after {self.watchdog_samples} "
                    f"samples at the safe voltage (trip {self.watchdog_trips})"
                )),)
        return Decision(value_v, log)

    def tick(self, held_v: float, now_s: float, k: int) -> Decision:
        """A real-time tick: the held command, or the safe voltage when the controller is silent.

        Parameters
        ----------
        held_v
            The newest accepted command, V.
        now_s
            The tick's time, ``time.monotonic`` s.
        k
            The sample about to be stepped.

        Returns
        -------
        Decision
            The voltage to step with (never None).
        """
        if self._last_command_t is None:  # no good command yet (the controller still connects)
            return Decision(self.safe_voltage_v)  # the watchdog arms with the first one
        self._ticks_without_command += 1
        silent = now_s - self._last_command_t
        # Silent for watchdog_s of wall time *and* for as many plant samples: a stall of the
        # whole process (the plant did not tick either, then catches up) is not the controller's.
        if silent <= self.watchdog_s or self._ticks_without_command < self._watchdog_ticks:
            return Decision(held_v)
        log: tuple[LogLine, ...] = ()
        if not self.watchdog_active:
            self.watchdog_active = True
            self.watchdog_trips += 1
            if self.watchdog_trips <= MAX_LOGGED_TRIPS:
                log = (LogLine(WARNING, (
                    f"watchdog: no command for {silent * MS_PER_S:.1f} ms (limit "
                    f"{self.watchdog_s * MS_PER_S:g} ms): applying the safe voltage "
                    f"{self.safe_voltage_v:g} V from sample {k}"
                    + ("; further trips are counted, not logged"
                       if self.watchdog_trips == MAX_LOGGED_TRIPS else "")
                )),)
        self.watchdog_samples += 1
        return Decision(self.safe_voltage_v, log)

    def check_silence(self, now_s: float, k: int) -> Fault | None:
        """The lock-step watchdog, polled every :attr:`silence_check_period_s` while running.

        Parameters
        ----------
        now_s
            ``time.monotonic`` s.
        k
            The sample waiting for its command.

        Returns
        -------
        Fault or None
            A :data:`FAULT_WATCHDOG` fault (the trip is counted) when no command came for
            ``watchdog_s``; None before the first command.
        """
        if self._last_command_t is None:
            # Armed by the first command, as in real time: a cold controller process may take
            # longer than watchdog_s to answer sample 0 (imports, first-call set-up).
            return None
        if now_s - self._last_command_t > self.watchdog_s:
            self.watchdog_trips += 1
            return Fault(FAULT_WATCHDOG, (
                f"lock-step watchdog: no command for sample {k} within "
                f"{self.watchdog_s:g} s (is the controller alive?); run ended"
            ))
        return None

    def step_voltage(self, command_v: float) -> float:
        """The voltage to step with: ``command_v``, or the safe voltage once the alpha limit
        tripped, V.
        """
        return self.safe_voltage_v if self._alpha_tripped else command_v

    def published(self, alpha_rad: float, k: int) -> Fault | None:
        """After publishing sample ``k`` with tip deflection ``alpha_rad`` (rad, as published).

        Returns
        -------
        Fault or None
            The :data:`FAULT_ALPHA_LIMIT` fault once the sample stepped with the safe voltage
            after a trip was published; None otherwise (a trip on this sample only sets the
            safe voltage for the next step, :meth:`step_voltage`).
        """
        if self._alpha_tripped:
            return Fault(FAULT_ALPHA_LIMIT, self._alpha_message)
        if self.alpha_limit_rad > 0 and not abs(alpha_rad) <= self.alpha_limit_rad:
            self._alpha_tripped = True
            self._alpha_message = (
                f"alpha limit: |alpha| = {abs(alpha_rad):.4f} rad > {self.alpha_limit_rad:g} rad "
                f"at t = {k * self.dt_ns / NS_PER_S:.3f} s (sample {k}); "
                f"applied the safe voltage {self.safe_voltage_v:g} V and stopped the run"
            )
        return None

    def counts(self) -> dict[str, Any]:
        """The fault counters and settings (JSON-ready; ``watchdog_s`` None when off)."""
        return {
            "non_finite_commands": self.non_finite_commands,
            "out_of_range_commands": self.out_of_range_commands,
            "watchdog_trips": self.watchdog_trips, "watchdog_samples": self.watchdog_samples,
            "watchdog_s": self.watchdog_s if math.isfinite(self.watchdog_s) else None,
            "safe_voltage_v": self.safe_voltage_v, "alpha_limit_rad": self.alpha_limit_rad,
        }


@dataclass(frozen=True)
class Deadline:
    """The next real-time tick.

    Attributes
    ----------
    due
        When it is due, ``time.perf_counter`` s.
    resync_s
        None on schedule or catching up; after a re-anchor, how far behind the loop was, s.
    """

    due: float
    resync_s: float | None = None


class DeadlineSchedule:
    """Absolute tick deadlines of the real-time plant, with a slewed catch-up after a stall.

    Sample k is due at ``t_start + k dt``. Behind schedule (after a stall of the process) the
    plant catches up, but ticks no sooner than ``catch_up_period_fraction`` · dt after its
    previous tick: with the default 0.9 a 30 ms stall (14 periods behind) is made up over the
    next 140 samples, each period 10 % short, instead of a burst of 14 back-to-back ticks the
    controller cannot answer (0 restores the burst). More than ``max_catch_up_periods`` behind,
    it re-anchors its deadlines (counted in :attr:`resyncs`) instead.

    Parameters
    ----------
    dt_ns
        The sample period, ns.
    catch_up_period_fraction
        Shortest period while catching up, as a fraction of dt, in [0, 1].
    max_catch_up_periods
        Periods behind beyond which the schedule re-anchors.

    Raises
    ------
    SupervisorError
        ``catch_up_period_fraction`` outside [0, 1].
    """

    def __init__(
        self,
        dt_ns: int,
        catch_up_period_fraction: float = CATCH_UP_PERIOD_FRACTION,
        max_catch_up_periods: int = MAX_CATCH_UP_PERIODS,
    ) -> None:
        if not 0.0 <= catch_up_period_fraction <= 1.0:
            raise SupervisorError(
                "parameter catch_up_period_fraction must be in [0, 1], got "
                f"{catch_up_period_fraction}"
            )
        self.dt_s = dt_ns / NS_PER_S
        self.catch_up_period_fraction = float(catch_up_period_fraction)
        self.max_catch_up_periods = max_catch_up_periods
        #: When sample 0 was published, ``time.perf_counter`` s (nan before :meth:`start`).
        self.t_start = math.nan
        #: Re-anchors so far.
        self.resyncs = 0
        self._offset = 0.0

    def start(self, t_start: float) -> None:
        """Anchor the schedule: sample 0 was published at ``t_start`` (perf_counter s)."""
        self.t_start = t_start

    def next_deadline(self, k: int, now: float, last_tick_t: float) -> Deadline:
        """The deadline of the tick that steps sample ``k`` to ``k + 1``.

        Parameters
        ----------
        k
            The plant's current sample.
        now
            ``time.perf_counter`` s.
        last_tick_t
            When the previous tick published, perf_counter s (nan before the first).

        Returns
        -------
        Deadline
            ``due`` is ``now`` after a re-anchor (and ``resync_s`` says by how much).
        """
        dt = self.dt_s
        due = self.t_start + self._offset + (k + 1) * dt
        if now - due > self.max_catch_up_periods * dt:
            behind = now - due
            self._offset += behind
            self.resyncs += 1
            return Deadline(now, resync_s=behind)
        if math.isfinite(last_tick_t):
            due = max(due, last_tick_t + self.catch_up_period_fraction * dt)
        return Deadline(due)
