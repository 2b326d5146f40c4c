"""The plant as a managed (lifecycle) node, driven by hand: its transitions, the safe voltage on
deactivate, a new run after cleanup, and its run-time parameters (no DDS traffic is needed).

tests/graph/test_lifecycle.py drives a plant process through its lifecycle services.
"""

from __future__ import annotations

import pytest
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from rfl_plant_sim.common.cdr import parse_joint_state
from rfl_plant_sim.plant.profile import ProfileError

pytestmark = pytest.mark.graph  # builds rclpy nodes (no DDS traffic is needed)
SUCCESS = TransitionCallbackReturn.SUCCESS


def managed_plant(context, **params):
    from rfl_plant_sim.plant_node import PlantNode

    values = {"managed": True, "mode": "lockstep", "stats_period_s": 0.0, **params}
    return PlantNode(context=context,
                     parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])


def capture(plant) -> list[float]:
    """effort[0] of every joint_states sample the plant publishes from now on."""
    efforts: list[float] = []
    plant.pub_state.publish = (  # type: ignore[method-assign]
        lambda data: efforts.append(parse_joint_state(data).effort[0]))
    plant.peers_ready = lambda: True  # type: ignore[method-assign]
    return efforts


def state(plant) -> str:
    return plant._state_machine.current_state[1]


def test_transitions_of_a_managed_plant(context) -> None:
    plant = managed_plant(context, duration_s=1.0)
    try:
        assert state(plant) == "unconfigured" and not plant.configured
        assert not hasattr(plant, "pub_state")  # nothing is built before configure
        assert plant.trigger_configure() == SUCCESS and state(plant) == "inactive"
        efforts = capture(plant)
        plant._on_voltage(Float64(data=1.0))  # inactive: ignored
        assert efforts == [] and plant.run.ignored_commands == 1
        # inactive, no run: any safe voltage within the amplifier limit
        assert plant.set_parameters([Parameter("safe_voltage_v", value=-1.0)])[0].successful
        assert plant.trigger_activate() == SUCCESS and state(plant) == "active"
        assert plant.started and efforts == [0.0]  # activating started the run: sample 0
        for _ in range(3):
            plant._on_voltage(Float64(data=1.0))
        assert efforts == [0.0, 1.0, 1.0, 1.0]
        # while the run is active the safe voltage only moves toward 0 V, the limits tighten
        (refused,) = plant.set_parameters([Parameter("safe_voltage_v", value=-2.0)])
        assert not refused.successful and "may only move toward 0 V" in refused.reason
        for name, value in (("alpha_limit_rad", 0.0), ("alpha_limit_rad", 0.3),
                            ("watchdog_s", -1.0), ("watchdog_s", 2.0)):
            (refused,) = plant.set_parameters([Parameter(name, value=value)])
            assert not refused.successful, name
            assert ("may only be tightened" if name == "alpha_limit_rad" else
                    "may only be retuned and stays on, at most 1 s") in refused.reason, name
        assert plant.supervisor.alpha_limit_rad == 0.15 and plant.supervisor.watchdog_s == 1.0
        assert plant.set_parameters([Parameter("safe_voltage_v", value=-0.5)])[0].successful
        assert plant.set_parameters([Parameter("watchdog_s", value=0.5)])[0].successful
        assert plant.changes == ["parameter safe_voltage_v = -0.5", "parameter watchdog_s = 0.5"]
        # deactivate: one more step with the safe voltage, then none
        assert plant.trigger_deactivate() == SUCCESS and state(plant) == "inactive"
        assert efforts[-1] == -0.5 and plant.finished and plant.run.fault is None
        assert plant.stopped_by == "deactivate" and plant.changes[-1] == "deactivate"
        assert plant.final_stats["stopped_by"] == "deactivate"
        assert plant.finished_future.done() and plant.sim.k == 4
        plant._on_voltage(Float64(data=1.0))
        assert len(efforts) == 5 and plant.run.ignored_commands == 2
        # the run does not resume; cleanup and configure make a new one
        assert plant.trigger_activate() != SUCCESS and state(plant) == "inactive"
        assert plant.trigger_cleanup() == SUCCESS and state(plant) == "unconfigured"
        assert plant.trigger_configure() == SUCCESS
        assert plant.sim.k == 0 and not plant.started and not plant.finished
        assert plant.changes == [] and plant.stopped_by is None  # a new run
        assert plant.supervisor.safe_voltage_v == -0.5  # the parameter stayed set
        assert plant.trigger_shutdown() == SUCCESS and state(plant) == "finalized"
        assert plant.done and not plant.configured
    finally:
        plant.destroy_node()


def test_parameters_at_run_time(context) -> None:
    plant = managed_plant(context, mode="realtime")
    try:
        assert plant.set_parameters([Parameter("watchdog_s", value=0.3)])[0].successful
        assert plant.supervisor is None  # stored before configure, read by it
        assert plant.trigger_configure() == SUCCESS and plant.supervisor.watchdog_s == 0.3
        result = plant.set_parameters([Parameter("watchdog_s", value=0.1),
                                       Parameter("alpha_limit_rad", value=0.2)])
        assert all(r.successful for r in result)
        assert plant.supervisor.watchdog_s == 0.1 and plant.supervisor.alpha_limit_rad == 0.2
        (refused,) = plant.set_parameters([Parameter("safe_voltage_v", value=20.0)])
        assert not refused.successful and "within +-saturation_v (10 V)" in refused.reason
        assert plant.supervisor.safe_voltage_v == 0.0
        (refused,) = plant.set_parameters([Parameter("mode", value="lockstep")])
        assert not refused.successful and "read-only" in refused.reason
        assert plant.get_parameter("mode").value == "realtime"
    finally:
        plant.destroy_node()


def test_lockstep_watchdog_follows_a_live_change(context) -> None:
    plant = managed_plant(context)
    try:
        plant.trigger_configure()
        assert plant._watchdog_timer.timer_period_ns == 200_000_000  # 1 s / 5
        plant.set_parameters([Parameter("watchdog_s", value=0.1)])
        assert plant._watchdog_timer.timer_period_ns == 20_000_000
        plant.set_parameters([Parameter("watchdog_s", value=-1.0)])  # off: no check
        assert plant._watchdog_timer is None
    finally:
        plant.destroy_node()


def test_configure_errors(context) -> None:
    # unmanaged, the error leaves the constructor (and the node is destroyed):
    # tests/rfl_plant_sim/common/test_node_construction.py
    plant = managed_plant(context, profile="nope")
    try:  # managed: the transition fails, the node stays unconfigured, the main exits 2
        assert plant.trigger_configure() != SUCCESS and state(plant) == "unconfigured"
        assert isinstance(plant.start_error, ProfileError) and not plant.configured
    finally:
        plant.destroy_node()
