"""The plant's safety supervisor on plain numbers: no ROS, a hand-driven clock.

Watchdog (real time and lock-step), non-finite commands, the alpha safety limit and the
real-time catch-up schedule. tests/rfl_plant_sim/test_plant_faults.py shows the node wires the
supervisor up; tests/graph/test_faults.py runs the same faults with real processes.
"""

from __future__ import annotations

import math

import pytest

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.wire import deg_to_rad
from rfl_plant_sim.plant.limits import ALPHA_LIMIT_RAD, SATURATION_V
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_plant_sim.plant.supervisor import (
    FAULT_ALPHA_LIMIT,
    FAULT_WATCHDOG,
    MAX_LOGGED_TRIPS,
    DeadlineSchedule,
    PlantSupervisor,
    SupervisorError,
    limit_in_force,
)

DT = 0.002
DT_NS = 2_000_000
T0 = 1000.0  # the fake monotonic clock's start, s


class RealtimeLoop:
    """The real-time node's use of the supervisor: held command, one tick per period."""

    def __init__(self, sup: PlantSupervisor) -> None:
        self.sup = sup
        self.t = T0
        self.k = 0
        self.held = 0.0
        self.applied: list[float] = []
        self.log: list[str] = []

    def command(self, value: float) -> None:
        decision = self.sup.command(value, self.t, self.k)
        self.log += [line.text for line in decision.log]
        if decision.voltage_v is not None:
            self.held = decision.voltage_v

    def tick(self, dt: float = DT) -> float:
        self.t += dt
        decision = self.sup.tick(self.held, self.t, self.k)
        self.log += [line.text for line in decision.log]
        self.k += 1
        self.applied.append(decision.voltage_v)
        return decision.voltage_v


def realtime(**kwargs: float) -> PlantSupervisor:
    return PlantSupervisor("realtime", DT_NS, SATURATION_V, **kwargs)


def lockstep(**kwargs: float) -> PlantSupervisor:
    return PlantSupervisor("lockstep", DT_NS, SATURATION_V, **kwargs)


def test_realtime_watchdog_applies_safe_voltage_and_resumes() -> None:
    loop = RealtimeLoop(realtime(safe_voltage_v=-0.5))
    sup = loop.sup
    assert sup.watchdog_s == 0.05  # the real-time default
    for _ in range(10):  # a healthy controller: a command per 2 ms tick
        loop.command(1.0)
        loop.tick()
    assert loop.applied[-1] == 1.0 and sup.watchdog_trips == 0
    # the controller goes silent: the held 1 V stays until 50 ms have passed
    efforts = [loop.tick() for _ in range(40)]
    held = efforts.index(-0.5)
    assert all(e == 1.0 for e in efforts[:held]) and all(e == -0.5 for e in efforts[held:])
    assert 0.05 <= (held + 1) * 0.002 <= 0.054  # trips on the first tick past 50 ms
    assert sup.watchdog_trips == 1 and sup.watchdog_active
    assert sup.watchdog_samples == 40 - held
    assert len(loop.log) == 1 and loop.log[0].startswith("watchdog: no command for")
    # commands return: the next tick applies them again
    loop.command(2.0)
    assert loop.tick() == 2.0 and not sup.watchdog_active
    assert sup.watchdog_trips == 1
    assert loop.log[-1].startswith("commands resumed at sample")


def test_a_stall_of_the_plants_own_process_is_not_a_silent_controller() -> None:
    loop = RealtimeLoop(realtime())
    loop.command(1.0)
    loop.tick()
    loop.t += 0.08  # the whole process stalled: no tick, no command for 80 ms
    for _ in range(10):  # the plant catches up (a burst of ticks) before commands arrive
        loop.tick(dt=0.0)
    loop.command(1.0)
    assert loop.tick() == 1.0 and loop.sup.watchdog_trips == 0
    for _ in range(30):  # but a controller silent for 50 ms of ticking plant trips it
        loop.tick()
    assert loop.sup.watchdog_trips == 1


def test_safe_voltage_before_the_first_command() -> None:
    """The watchdog arms with the first good command; until then the safe voltage applies."""
    loop = RealtimeLoop(realtime(safe_voltage_v=0.3))
    loop.held = 1.0
    assert [loop.tick() for _ in range(100)] == [0.3] * 100
    assert not loop.sup.armed and loop.sup.watchdog_trips == 0


def test_realtime_non_finite_commands_are_ignored() -> None:
    loop = RealtimeLoop(realtime())
    loop.command(1.5)
    loop.tick()
    for bad in (math.nan, math.inf, -math.inf):
        assert loop.sup.command(bad, loop.t, loop.k).voltage_v is None
        loop.tick()
    assert loop.applied == [1.5] * 4  # the last good one is held
    assert loop.sup.non_finite_commands == 3
    assert all(math.isfinite(v) for v in loop.applied)  # nothing non-finite reaches the model
    # ignored commands do not feed the watchdog: NaN only for 50 ms trips it
    for _ in range(30):
        loop.command(math.nan)
        loop.tick()
    assert loop.sup.watchdog_trips == 1 and loop.applied[-1] == 0.0


def test_non_finite_command_is_logged_once() -> None:
    sup = realtime()
    logs = [sup.command(math.nan, T0, k).log for k in range(5)]
    assert len(logs[0]) == 1 and logs[0][0].level == "warning"
    assert "ignoring non-finite command nan at sample 0" in logs[0][0].text
    assert all(not log for log in logs[1:]) and sup.non_finite_commands == 5


def test_lockstep_non_finite_command_steps_with_last_good() -> None:
    sup = lockstep()
    assert sup.watchdog_s == 1.0  # the lock-step default
    steps = [sup.command(v, T0, k).voltage_v for k, v in enumerate((math.nan, 0.7, math.nan, 0.9))]
    assert [0.0, *steps] == [0.0, 0.0, 0.7, 0.7, 0.9]  # sample 0 is published with 0 V
    assert sup.non_finite_commands == 2


def test_lockstep_watchdog_ends_the_run() -> None:
    sup = lockstep()
    sup.command(0.5, T0, 0)  # the first command arms the watchdog
    assert sup.check_silence(T0 + 0.9, 1) is None
    fault = sup.check_silence(T0 + 0.9 + 0.2, 1)
    assert fault is not None and fault.kind == FAULT_WATCHDOG
    assert "no command for sample 1 within 1 s" in fault.reason
    assert sup.watchdog_trips == 1


def test_lockstep_watchdog_waits_for_a_slow_first_command() -> None:
    """A cold controller process may answer sample 0 late: that is no silent controller."""
    sup = lockstep()
    assert sup.check_silence(T0 + 5.0, 0) is None
    assert sup.command(0.5, T0 + 5.0, 0).voltage_v == 0.5


def test_watchdog_parameter() -> None:
    assert realtime(watchdog_s=0.2).watchdog_s == 0.2
    assert realtime().silence_check_period_s is None  # real time checks on its ticks
    assert lockstep().silence_check_period_s == 0.2
    off = lockstep(watchdog_s=-1.0)  # disabled
    assert off.watchdog_s == math.inf and off.silence_check_period_s is None
    assert off.counts()["watchdog_s"] is None


def test_trips_are_logged_up_to_a_cap() -> None:
    loop = RealtimeLoop(realtime())
    for _ in range(MAX_LOGGED_TRIPS + 3):
        loop.command(1.0)
        for _ in range(30):
            loop.tick()
    trips = [line for line in loop.log if line.startswith("watchdog")]
    resumed = [line for line in loop.log if line.startswith("commands resumed")]
    assert loop.sup.watchdog_trips == MAX_LOGGED_TRIPS + 3
    assert len(trips) == MAX_LOGGED_TRIPS and trips[-1].endswith("counted, not logged")
    assert len(resumed) == MAX_LOGGED_TRIPS  # the resumptions after logged trips


def _alpha_run(sup: PlantSupervisor, mode: str) -> tuple[list[tuple[int, float, float]], object]:
    """The node's stepping with the supervisor around the simulator, 10 V commands."""
    sim = PlantSimulator(load_model_file(paper_model_path()))
    sample = sim.measure()
    published = [(sample.k, deg_to_rad(sample.alpha_deg), sample.u_prev_v)]  # sample 0
    t = T0
    for _ in range(500):
        decision = sup.command(10.0, t, sim.k)
        if mode == "realtime":
            t += DT
            decision = sup.tick(decision.voltage_v, t, sim.k)
        sim.step(sup.step_voltage(decision.voltage_v))
        sample = sim.measure()
        alpha = deg_to_rad(sample.alpha_deg)
        published.append((sample.k, alpha, sample.u_prev_v))
        fault = sup.published(alpha, sample.k)
        if fault is not None:
            return published, fault
    return published, None


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_alpha_limit_applies_safe_voltage_and_stops(mode: str) -> None:
    sup = PlantSupervisor(mode, DT_NS, SATURATION_V, alpha_limit_rad=0.002, safe_voltage_v=0.25)
    published, fault = _alpha_run(sup, mode)
    assert fault is not None and fault.kind == FAULT_ALPHA_LIMIT
    assert "alpha limit" in fault.reason and "0.002 rad" in fault.reason
    (k_trip, alpha_trip, _), (k_last, _, effort_last) = published[-2:]
    assert abs(alpha_trip) > 0.002 and k_last == k_trip + 1
    assert effort_last == 0.25  # the step after the trip applied the safe voltage
    assert all(abs(a) <= 0.002 for _, a, _ in published[:-2])


def test_alpha_limit_default_and_disabled() -> None:
    assert lockstep().alpha_limit_rad == ALPHA_LIMIT_RAD == 0.15
    sup = lockstep(alpha_limit_rad=0.0)
    sim = PlantSimulator(load_model_file(paper_model_path()))
    for k in range(300):
        sim.step(sup.step_voltage(sup.command(10.0, T0, k).voltage_v))
        assert sup.published(deg_to_rad(sim.measure().alpha_deg), sim.k) is None
    assert sim.k == 300


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"safe_voltage_v": 12.0}, "safe_voltage_v must lie within"),
        ({"alpha_limit_rad": -0.1}, "alpha_limit_rad must be >= 0"),
    ],
)
def test_fault_parameters_are_checked(kwargs: dict, message: str) -> None:
    with pytest.raises(SupervisorError, match=message) as info:
        realtime(**kwargs)
    assert isinstance(info.value, RflError)


def test_unknown_mode_is_refused() -> None:
    with pytest.raises(SupervisorError, match="mode must be one of"):
        PlantSupervisor("fast", DT_NS, SATURATION_V)


@pytest.mark.parametrize("fraction", [0.9, 0.0])
def test_realtime_catch_up_after_a_stall_is_slewed(fraction: float) -> None:
    """After a 30 ms stall the loop ticks at least ``fraction`` of a period apart until it is
    back on its schedule (0: back to back); 500 periods behind it re-anchors instead.
    """
    schedule = DeadlineSchedule(DT_NS, fraction)
    t_start = t = T0
    schedule.start(t_start)  # sample 0 published at t_start
    k, last = 0, t_start
    assert schedule.next_deadline(k, t, last).due == pytest.approx(t_start + DT)  # on schedule
    t = t_start + DT
    k, last = 1, t  # the tick publishes sample 1
    t += 0.030  # the process stalls for 30 ms
    ticks = []
    while True:
        deadline = schedule.next_deadline(k, t, last)
        due = deadline.due
        assert deadline.resync_s is None
        if due <= t_start + (k + 1) * DT + 1e-12 and due > t:
            break  # back on schedule: the next tick waits for its own deadline
        t = max(t, due)
        ticks.append(t)
        k, last = k + 1, t
    periods = [b - a for a, b in zip(ticks, ticks[1:])]
    assert min(periods) == pytest.approx(fraction * DT, abs=1e-12)
    # the stall leaves 14 periods of backlog: made up 10 % of a period per tick, 140 ticks
    # (back to back: 14)
    assert len(ticks) == (140 if fraction else 14)
    assert schedule.resyncs == 0
    t += 1.5  # a stall of more than 500 periods: re-anchored, no catch-up
    deadline = schedule.next_deadline(k, t, last)
    assert deadline.due == t and schedule.resyncs == 1 and deadline.resync_s > 1.4


def test_catch_up_fraction_is_checked() -> None:
    with pytest.raises(SupervisorError, match=r"catch_up_period_fraction must be in \[0, 1\]"):
        DeadlineSchedule(DT_NS, 1.5)


def test_commands_beyond_the_sanity_bound_are_counted_apart() -> None:
    """A command of 162 V (the LQR on a 30° step) is only saturated; 1e308 V is counted as out
    of range, logged once, and applied like any command beyond the limit (the plant clips it).
    """
    sup = realtime()
    assert sup.command(162.0, T0, 0).voltage_v == 162.0
    assert sup.out_of_range_commands == 0
    decisions = [sup.command(v, T0, k) for k, v in enumerate((1e308, -2e3, 1e308), start=1)]
    assert [d.voltage_v for d in decisions] == [1e308, -2e3, 1e308]
    assert sup.out_of_range_commands == 3 and sup.counts()["out_of_range_commands"] == 3
    assert "beyond the sanity bound ±1000 V" in decisions[0].log[0].text
    assert not decisions[1].log and not decisions[2].log


def test_live_settings_apply_together_or_not_at_all() -> None:
    sup = PlantSupervisor("realtime", DT_NS, SATURATION_V)
    sup.apply_live({"watchdog_s": 0.1, "alpha_limit_rad": 0.1, "mode": "ignored"})
    assert sup.watchdog_s == 0.1 and sup.alpha_limit_rad == 0.1
    with pytest.raises(SupervisorError, match="safe_voltage_v"):
        sup.apply_live({"watchdog_s": 0.2, "safe_voltage_v": 2 * SATURATION_V})
    assert sup.watchdog_s == 0.1 and sup.safe_voltage_v == 0.0  # nothing of it applied


def test_a_limit_in_force_reads_off_and_default_values() -> None:
    assert limit_in_force("realtime", "watchdog_s", 0.0) == 0.05  # the mode's default
    assert limit_in_force("lockstep", "watchdog_s", 0.0) == 1.0
    assert limit_in_force("lockstep", "watchdog_s", -1.0) == math.inf
    assert limit_in_force("realtime", "alpha_limit_rad", 0.0) == math.inf
    assert limit_in_force("realtime", "alpha_limit_rad", 0.1) == 0.1
    assert limit_in_force("realtime", "safe_voltage_v", -2.0) == -2.0
