"""`rfl hil`'s one check of a run (HilRequest.resolve) and the settings it gives each node.

Nothing here starts a node: the plan is built and inspected without ROS traffic.
"""

from __future__ import annotations

import pytest

from rfl_inverse_controller.policy.exported import models_dir
from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.node_parameters import (
    ALL_NODES,
    GRAPH_NODES,
    PLANT,
    RECORDER,
    graph_parameter_names,
    node_settings,
)
from rfl_msgs_tools.hil.options import LAYOUT_MULTI, LoopOptions
from rfl_msgs_tools.hil.request import HilRequest
from rfl_msgs_tools.hil.settings import (
    controller_settings,
    plant_settings,
    recorder_settings,
    reference_settings,
)
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.parameters import ParameterError


def test_hil_error_is_bad_input() -> None:
    assert issubclass(HilError, RflError) and issubclass(HilError, ValueError)


def test_bad_mode_existing_output_and_loop_options(tmp_path) -> None:
    with pytest.raises(HilError, match="mode must be"):
        HilRequest("lqr", "step", "fast", tmp_path / "x").resolve()
    with pytest.raises(HilError, match="already exists"):
        HilRequest("lqr", "step", "lockstep", tmp_path).resolve()
    with pytest.raises(ValueError, match="layout"):
        HilRequest("lqr", "step", "realtime", tmp_path / "x",
                   loop=LoopOptions(layout="cluster")).resolve()
    with pytest.raises(HilError, match="rt_priority must be 0..99"):
        LoopOptions(rt_priority=100).check()
    with pytest.raises(HilError, match="holds no sample"):
        HilRequest("lqr", "step", "lockstep", tmp_path / "x", duration_s=0.0001).resolve()


def test_plan_loads_what_the_run_needs(tmp_path) -> None:
    plan = HilRequest("lqr", "step", "lockstep", tmp_path / "bag", duration_s=0.1,
                      loop=LoopOptions(layout=LAYOUT_MULTI, reliability="best_effort")).resolve()
    assert plan.lockstep and plan.mode == "lockstep" and plan.loop.layout == LAYOUT_MULTI
    assert plan.n_samples == int(round(0.1 / plan.model.dt))
    assert plan.sidecar_path == models_dir() / "lqr.json"
    assert plan.preview_s == plan.sidecar.regressor.max_lead * plan.model.dt
    assert plan.files[RECORDER] == {"reliability": "best_effort"}
    assert plan.files[PLANT]["reliability"] == "best_effort"
    assert plan.describe() == f"running lqr/step lockstep for 0.1 s -> {tmp_path / 'bag'}"
    assert recorder_settings(plan)["clock_source"] == "clock_topic"
    assert reference_settings(plan)["dt_s"] == plan.model.dt
    assert controller_settings(plan) == {"controller": str(plan.sidecar_path),
                                         "mode": "lockstep", "dt_s": plan.model.dt}
    assert "alpha_limit_rad" not in plant_settings(plan)
    limited = HilRequest("lqr", "step", "realtime", tmp_path / "b", alpha_limit_rad=0.0).resolve()
    assert plant_settings(limited)["alpha_limit_rad"] == 0.0
    assert recorder_settings(limited)["clock_source"] == "node"
    assert limited.duration_s == limited.scenario.duration_s


def test_parameter_file_is_checked_before_the_graph_starts(tmp_path) -> None:
    params = tmp_path / "params.yaml"
    base = {"controller": "lqr", "scenario": "step", "mode": "lockstep",
            "out": tmp_path / "bag", "params_file": params}
    params.write_text("rfl_plant:\n  ros__parameters:\n    watchdog_sec: 0.1\n")
    with pytest.raises(ParameterError, match="node 'rfl_plant' has no parameter 'watchdog_sec'"):
        HilRequest(**base).resolve()
    params.write_text("rfl_plnt:\n  ros__parameters:\n    watchdog_s: 0.1\n")
    with pytest.raises(ParameterError, match="unknown node 'rfl_plnt'"):
        HilRequest(**base).resolve()
    params.write_text("/**:\n  ros__parameters:\n    use_sim_time: false\n"
                      "rfl_plant:\n  ros__parameters:\n    watchdog_s: 0.5\n"
                      "    start_type_description_service: false\n")
    plan = HilRequest(**base).resolve()  # rclpy's own parameters are accepted too
    assert node_settings(PLANT, plant_settings(plan), plan.files)["watchdog_s"] == 0.5
    assert plan.files[ALL_NODES] == {"use_sim_time": False}


def test_graph_tables_cover_the_graph() -> None:
    names = graph_parameter_names()
    assert tuple(names) == GRAPH_NODES
    assert all("use_sim_time" in declared for declared in names.values())
    assert "watchdog_s" in names[PLANT] and "output" in names[RECORDER]


def test_node_settings_merge_order() -> None:
    files = {ALL_NODES: {"a": 1, "b": 1}, PLANT: {"b": 2, "c": 2}}
    assert node_settings(PLANT, {"c": 3}, files) == {"a": 1, "b": 2, "c": 3}
    assert node_settings(RECORDER, {}, files) == {"a": 1, "b": 1}
