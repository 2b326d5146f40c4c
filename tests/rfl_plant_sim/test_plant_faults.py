"""The plant node wires its supervisor up: driven by hand, no spinning, a fake wall clock.

The fault logic itself (every case, on plain numbers) is tested in
tests/rfl_plant_sim/plant/test_supervisor.py; here the node's callbacks (commands, ticks, the
lock-step watchdog's timer, the deadline loop) must reach it and act on its decisions. The
graph-level versions with real processes are in tests/graph/test_faults.py.
"""

from __future__ import annotations

import math

import pytest
from std_msgs.msg import Float64

from rfl_plant_sim.common.cdr import parse_joint_state

pytestmark = pytest.mark.graph  # builds rclpy nodes (no DDS traffic is needed)


class FakeClock:
    """Stands in for time.monotonic (or time.perf_counter) inside the plant node."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def clock(monkeypatch):
    from rfl_plant_sim.plant_node import node as plant_node

    fake = FakeClock()
    monkeypatch.setattr(plant_node.time, "monotonic", fake)
    return fake


def make_plant(context, **params):
    from rclpy.parameter import Parameter

    from rfl_plant_sim.plant_node import PlantNode

    defaults = {"autostart": False, "tick_source": "timer", "stats_period_s": 0.0}
    overrides = [Parameter(k, value=v) for k, v in {**defaults, **params}.items()]
    plant = PlantNode(context=context, parameter_overrides=overrides)
    published: list[tuple[int, float, float]] = []  # (k, alpha rad, effort[0] V)

    def capture(data: bytes) -> None:
        msg = parse_joint_state(data)  # the plant publishes CDR bytes
        k = round((msg.header.stamp.sec * 1e9 + msg.header.stamp.nanosec) / plant.dt_ns)
        published.append((k, msg.position[1], msg.effort[0]))

    plant.pub_state.publish = capture  # type: ignore[method-assign]
    plant.published = published  # type: ignore[attr-defined]
    return plant


def command(plant, value: float) -> None:
    plant._on_voltage(Float64(data=value))


def test_realtime_watchdog_applies_safe_voltage_and_resumes(context, clock) -> None:
    plant = make_plant(context, mode="realtime", safe_voltage_v=-0.5)
    try:
        assert plant.supervisor.watchdog_s == 0.05  # the real-time default
        plant.start()
        for _ in range(10):  # a healthy controller: a command per 2 ms tick
            command(plant, 1.0)
            clock.t += 0.002
            plant.on_deadline()
        assert plant.published[-1][2] == 1.0 and plant.supervisor.watchdog_trips == 0
        # the controller goes silent: the held 1 V stays until 50 ms have passed
        efforts = []
        for _ in range(40):
            clock.t += 0.002
            plant.on_deadline()
            efforts.append(plant.published[-1][2])
        held = efforts.index(-0.5)
        assert all(e == 1.0 for e in efforts[:held]) and all(e == -0.5 for e in efforts[held:])
        assert 0.05 <= (held + 1) * 0.002 <= 0.054  # trips on the first tick past 50 ms
        assert plant.supervisor.watchdog_trips == 1 and plant.supervisor.watchdog_active
        assert plant.supervisor.watchdog_samples == 40 - held
        # commands return: the next tick applies them again
        command(plant, 2.0)
        clock.t += 0.002
        plant.on_deadline()
        assert plant.published[-1][2] == 2.0 and not plant.supervisor.watchdog_active
        assert plant.supervisor.watchdog_trips == 1 and not plant.finished
        assert plant.run.fault is None
        assert plant.fault_counts()["watchdog_trips"] == 1
    finally:
        plant.destroy_node()


def test_realtime_non_finite_commands_are_ignored(context, clock) -> None:
    plant = make_plant(context, mode="realtime")
    try:
        plant.start()
        command(plant, 1.5)
        clock.t += 0.002
        plant.on_deadline()
        for bad in (math.nan, math.inf, -math.inf):
            command(plant, bad)
            clock.t += 0.002
            plant.on_deadline()
        assert [p[2] for p in plant.published[1:]] == [1.5] * 4  # the last good one is held
        assert plant.supervisor.non_finite_commands == 3
        assert plant.sim.non_finite_commands == 0  # nothing non-finite reached the model
    finally:
        plant.destroy_node()


def test_lockstep_non_finite_command_steps_with_last_good(context, clock) -> None:
    plant = make_plant(context, mode="lockstep")
    try:
        assert plant.supervisor.watchdog_s == 1.0  # the lock-step default
        plant.start()
        command(plant, math.nan)  # before any good command: 0 V
        command(plant, 0.7)
        command(plant, math.nan)
        command(plant, 0.9)
        assert [p[2] for p in plant.published] == [0.0, 0.0, 0.7, 0.7, 0.9]
        assert plant.sim.k == 4 and plant.supervisor.non_finite_commands == 2
    finally:
        plant.destroy_node()


def test_lockstep_watchdog_ends_the_run(context, clock) -> None:
    plant = make_plant(context, mode="lockstep")
    try:
        plant.start()
        command(plant, 0.5)  # the first command arms the watchdog
        clock.t += 0.9
        plant._check_lockstep_watchdog()
        assert not plant.finished
        clock.t += 0.2
        plant._check_lockstep_watchdog()
        assert plant.finished and plant.run.fault_kind == "watchdog"
        assert "no command for sample 1 within 1 s" in plant.run.fault
        command(plant, 0.5)  # too late: ignored
        assert plant.sim.k == 1 and plant.run.ignored_commands == 1
    finally:
        plant.destroy_node()


def test_watchdog_parameter(context, clock) -> None:
    plant = make_plant(context, mode="realtime", watchdog_s=0.2)
    assert plant.supervisor.watchdog_s == 0.2
    plant.destroy_node()
    plant = make_plant(context, mode="lockstep", watchdog_s=-1.0)  # disabled
    assert plant.supervisor.watchdog_s == math.inf and plant._watchdog_timer is None
    plant.destroy_node()


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_alpha_limit_applies_safe_voltage_and_stops(context, clock, mode: str) -> None:
    plant = make_plant(context, mode=mode, alpha_limit_rad=0.002, safe_voltage_v=0.25)
    try:
        plant.start()
        for _ in range(500):
            command(plant, 10.0)
            if mode == "realtime":
                clock.t += 0.002
                plant.on_deadline()
            if plant.finished:
                break
        assert plant.finished and plant.run.fault_kind == "alpha_limit"
        assert "alpha limit" in plant.run.fault and "0.002 rad" in plant.run.fault
        (k_trip, alpha_trip, _), (k_last, _, effort_last) = plant.published[-2:]
        assert abs(alpha_trip) > 0.002 and k_last == k_trip + 1
        assert effort_last == 0.25  # the step after the trip applied the safe voltage
        assert all(abs(a) <= 0.002 for _, a, _ in plant.published[:-2])
    finally:
        plant.destroy_node()


def test_alpha_limit_default_and_disabled(context, clock) -> None:
    plant = make_plant(context, mode="lockstep")
    assert plant.supervisor.alpha_limit_rad == 0.15
    plant.destroy_node()
    plant = make_plant(context, mode="lockstep", alpha_limit_rad=0.0)
    try:
        plant.start()
        for _ in range(300):
            command(plant, 10.0)
        assert not plant.finished and plant.sim.k == 300
    finally:
        plant.destroy_node()


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"safe_voltage_v": 12.0}, "safe_voltage_v must lie within"),
        ({"alpha_limit_rad": -0.1}, "alpha_limit_rad must be >= 0"),
    ],
)
def test_fault_parameters_are_checked(context, params, message) -> None:
    with pytest.raises(ValueError, match=message):
        make_plant(context, **params)


@pytest.mark.parametrize("fraction", [0.9, 0.0])
def test_realtime_catch_up_after_a_stall_is_slewed(context, monkeypatch, fraction) -> None:
    """After a 30 ms stall the loop ticks at least ``fraction`` of a period apart until it is
    back on its schedule (0: back to back); 500 periods behind it re-anchors instead.
    """
    from rfl_plant_sim.plant_node import node as plant_node

    fake = FakeClock()
    monkeypatch.setattr(plant_node.time, "perf_counter", fake)
    plant = make_plant(context, mode="realtime", tick_source="loop", watchdog_s=-1.0,
                       catch_up_period_fraction=fraction)
    dt = 0.002
    try:
        plant.start()  # sample 0 at t_start
        t_start = fake.t
        assert plant.next_deadline() == pytest.approx(t_start + dt)  # on schedule
        fake.t = t_start + dt
        plant.on_deadline()
        fake.t += 0.030  # the process stalls for 30 ms
        ticks = []
        while True:
            due = plant.next_deadline()
            if due <= t_start + (plant.sim.k + 1) * dt + 1e-12 and due > fake.t:
                break  # back on schedule: the next tick waits for its own deadline
            fake.t = max(fake.t, due)
            ticks.append(fake.t)
            plant.on_deadline()
        periods = [b - a for a, b in zip(ticks, ticks[1:])]
        assert min(periods) == pytest.approx(fraction * dt, abs=1e-12)
        # the stall leaves 14 periods of backlog: made up 10 % of a period per tick, 140 ticks
        # (back to back: 14)
        assert len(ticks) == (140 if fraction else 14)
        assert plant.schedule.resyncs == 0
        fake.t += 1.5  # a stall of more than 500 periods: re-anchored, no catch-up
        assert plant.next_deadline() == fake.t and plant.schedule.resyncs == 1
        assert plant.loop_summary()["deadline_resyncs"] == 1
    finally:
        plant.destroy_node()


def test_realtime_takes_one_command_per_sample_and_counts_the_rest(context, clock) -> None:
    """A flooding controller: of the commands between two ticks the newest is applied, the
    others are dropped and counted (excess_commands), and the run summary carries the count.
    """
    plant = make_plant(context, mode="realtime")
    try:
        plant.start()
        for k in range(20):
            for value in (0.1, 0.2, 0.3 + k * 0.01):  # three commands in one period
                command(plant, value)
            clock.t += 0.002
            plant.on_deadline()
        assert plant.run.excess_commands == 40  # two of every three
        assert plant.published[-1][2] == pytest.approx(0.3 + 19 * 0.01)  # the newest applied
        assert plant.fault_counts()["excess_commands"] == 40
        assert plant.run.late_commands == 0
    finally:
        plant.destroy_node()
