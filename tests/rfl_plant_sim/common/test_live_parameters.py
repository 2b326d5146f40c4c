"""Run-time parameter changes checked against the node's table
(rfl_plant_sim.common.parameters.live_parameter_callback), and the supervisor's setters they
call in the plant.
"""

from __future__ import annotations

import math

import pytest
from rclpy.parameter import Parameter

from rfl_plant_sim.common.parameters import (
    LIVE_NOTE,
    ParameterError,
    ParameterSpec,
    check_live_values,
    live_parameter_callback,
)
from rfl_plant_sim.plant.supervisor import PlantSupervisor, SupervisorError

TABLE = (
    ParameterSpec("mode", "realtime", "the mode", choices=("realtime", "lockstep")),
    ParameterSpec("watchdog_s", 0.0, "the watchdog", unit="s", read_only=False),
    ParameterSpec("gain", 1.0, "a gain", minimum=0.0, maximum=2.0, read_only=False),
)


def test_live_parameters_are_documented_as_such() -> None:
    assert TABLE[1].full_description.endswith(LIVE_NOTE)
    assert LIVE_NOTE not in TABLE[0].full_description


def test_check_live_values() -> None:
    check_live_values(TABLE, {"watchdog_s": 0.2, "gain": 2.0, "use_sim_time": True})
    with pytest.raises(ParameterError, match="parameter mode is read-only: it applies at start"):
        check_live_values(TABLE, {"mode": "lockstep"})
    with pytest.raises(ParameterError, match=r"parameter gain must be in \[0, 2\], got 3.0"):
        check_live_values(TABLE, {"gain": 3.0})
    with pytest.raises(ParameterError, match="must be finite"):
        check_live_values(TABLE, {"watchdog_s": math.nan})
    with pytest.raises(ParameterError, match="within \\+-1e\\+06 s"):
        check_live_values(TABLE, {"watchdog_s": 1e7})


def test_the_callback_applies_or_refuses_with_the_reason() -> None:
    applied: list[dict] = []

    def apply(values: dict) -> None:
        if values.get("gain") == 0.0:
            raise ParameterError("gain 0 would open the loop")
        applied.append(values)

    callback = live_parameter_callback(TABLE, apply)
    assert callback([Parameter("watchdog_s", value=0.3)]).successful
    assert applied == [{"watchdog_s": 0.3}]
    refused = callback([Parameter("gain", value=0.0)])
    assert not refused.successful and refused.reason == "gain 0 would open the loop"
    refused = callback([Parameter("watchdog_s", value=0.3), Parameter("mode", value="lockstep")])
    assert not refused.successful and "mode is read-only" in refused.reason
    assert applied == [{"watchdog_s": 0.3}]  # a refused request changes nothing
    assert callback([Parameter("use_sim_time", value=True)]).successful  # rclpy's own


def test_supervisor_settings_apply_at_run_time() -> None:
    sup = PlantSupervisor("realtime", 2_000_000, 10.0)
    assert sup.watchdog_s == 0.05
    sup.set_watchdog_s(0.2)
    assert sup.watchdog_s == 0.2 and sup._watchdog_ticks == 100
    sup.set_watchdog_s(-1.0)
    assert math.isinf(sup.watchdog_s) and sup.silence_check_period_s is None
    sup.set_safe_voltage_v(-2.5)
    assert sup.safe_voltage_v == -2.5
    with pytest.raises(SupervisorError, match=r"within \+-saturation_v \(10 V\), got 20.0"):
        sup.set_safe_voltage_v(20.0)
    assert sup.safe_voltage_v == -2.5
    sup.set_alpha_limit_rad(0.0)
    assert sup.published(1.0, 5) is None  # off
    with pytest.raises(SupervisorError, match="alpha_limit_rad must be >= 0"):
        sup.set_alpha_limit_rad(-0.1)
    lockstep = PlantSupervisor("lockstep", 2_000_000, 10.0)
    assert lockstep.silence_check_period_s == 0.2
    lockstep.set_watchdog_s(0.1)
    assert lockstep.silence_check_period_s == 0.02


def test_while_running_policies() -> None:
    from rfl_plant_sim.common.parameters import (
        RUNNING_KEPT_ON,
        RUNNING_TIGHTER,
        RUNNING_TOWARD_ZERO,
        WHILE_RUNNING,
        check_running_change,
    )

    limit = ParameterSpec("limit_rad", 0.15, "a limit", unit="rad", read_only=False,
                          while_running=RUNNING_TIGHTER)
    volts = ParameterSpec("safe_v", 0.0, "a safe voltage", unit="V", read_only=False,
                          while_running=RUNNING_TOWARD_ZERO)
    assert limit.full_description.endswith(WHILE_RUNNING[RUNNING_TIGHTER])
    check_running_change(limit, 0.15, 0.1)
    check_running_change(limit, math.inf, 0.3)  # off -> on: tighter
    with pytest.raises(ParameterError, match=r"in force 0.15 rad, asked off"):
        check_running_change(limit, 0.15, math.inf)
    with pytest.raises(ParameterError, match="may only be tightened"):
        check_running_change(limit, 0.15, 0.2)
    check_running_change(volts, -2.0, 1.0)
    with pytest.raises(ParameterError, match="may only move toward 0 V"):
        check_running_change(volts, 0.0, 10.0)
    watchdog = ParameterSpec("watchdog_s", 0.0, "a watchdog", unit="s", read_only=False,
                             while_running=RUNNING_KEPT_ON, running_max=1.0)
    assert "stays on, at most 1 s" in watchdog.full_description
    check_running_change(watchdog, 0.05, 0.2)  # retuned, as the README does
    check_running_change(watchdog, 2.0, 1.5)  # shorter than one in force longer than 1 s
    with pytest.raises(ParameterError, match=r"stays on, at most 1 s \(in force 0.05 s, asked off"):
        check_running_change(watchdog, 0.05, math.inf)
    with pytest.raises(ParameterError, match=r"at most 1 s \(in force 0.05 s, asked 1e\+06 s"):
        check_running_change(watchdog, 0.05, 1e6)
    with pytest.raises(ParameterError, match="running_max goes with while_running"):
        ParameterSpec("w", 0.0, "w", read_only=False, while_running=RUNNING_KEPT_ON)
    with pytest.raises(ParameterError, match="no while_running policy"):
        ParameterSpec("mode", "a", "read-only", while_running=RUNNING_TIGHTER)
    with pytest.raises(ParameterError, match="is not one of"):
        ParameterSpec("x", 0.0, "x", read_only=False, while_running="sometimes")


def test_the_callback_applies_the_policy_only_while_running() -> None:
    from rfl_plant_sim.common.parameters import RUNNING_TIGHTER

    table = (ParameterSpec("watchdog_s", 0.5, "w", unit="s", read_only=False,
                           while_running=RUNNING_TIGHTER),
             ParameterSpec("gain", 1.0, "g", read_only=False))
    state = {"running": True, "watchdog_s": 0.5}
    applied: list[dict] = []
    callback = live_parameter_callback(
        table, applied.append, running=lambda: state["running"],
        in_force=lambda name, v: math.inf if name == "watchdog_s" and v < 0 else float(v),
        current=state.__getitem__)
    refused = callback([Parameter("watchdog_s", value=-1.0)])
    assert not refused.successful and "asked off" in refused.reason and applied == []
    assert callback([Parameter("gain", value=2.0)]).successful  # tuning: any value in range
    assert callback([Parameter("watchdog_s", value=0.2)]).successful
    state["running"] = False
    assert callback([Parameter("watchdog_s", value=-1.0)]).successful  # no run: any value
    assert applied == [{"gain": 2.0}, {"watchdog_s": 0.2}, {"watchdog_s": -1.0}]
