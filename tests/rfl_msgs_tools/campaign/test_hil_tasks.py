"""A campaign run as a task: its rfl hil command, its environment, its bag and summary."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from rfl_msgs_tools.campaign.hil_tasks import (
    HilTask,
    HilTaskResult,
    hil_command,
    run_hil_task,
    task_timeout_s,
    write_bag,
)
from rfl_msgs_tools.cli.main import build_parser
from rfl_msgs_tools.hil.errors import HilError

SUMMARY = {"bag": "/worker/tmp/bag", "controller": "lqr", "scenario": "step", "mode": "lockstep",
           "samples": 10, "wall_s": 0.5, "sim_s": 0.02, "theta_rmse_deg": 0.1,
           "late_commands": 0, "interrupted": False, "fault": None, "watchdog_trips": 0,
           "non_finite_commands": 0, "stats": {}, "real_time_factor": 0.04}


def test_the_command_is_a_lockstep_rfl_hil_without_the_alpha_stop(tmp_path: Path) -> None:
    task = HilTask("lqr", "step", {"ROS_DOMAIN_ID": "43"}, alpha_limit_rad=0.0)
    cmd = hil_command(task, tmp_path / "bag", tmp_path / "s.json")
    assert cmd[:4] == [sys.executable, "-m", "rfl_msgs_tools.cli", "hil"]
    args = build_parser().parse_args(cmd[3:])
    assert (args.controller, args.scenario, args.mode) == ("lqr", "step", "lockstep")
    assert args.alpha_limit == 0.0 and args.out == str(tmp_path / "bag")
    assert args.summary_json == str(tmp_path / "s.json")
    assert task.name == "lqr/step"


def test_an_outside_controllers_task_passes_its_command(tmp_path: Path) -> None:
    task = HilTask("mine", "step", external_command="python3 ctl.py --ros-args -p a:=1")
    args = build_parser().parse_args(hil_command(task, tmp_path / "b", tmp_path / "s")[3:])
    assert args.controller is None and args.external == "mine=python3 ctl.py --ros-args -p a:=1"
    assert (args.scenario, args.mode) == ("step", "lockstep")


def test_the_result_becomes_the_campaigns_bag_and_summary(tmp_path: Path) -> None:
    result = HilTaskResult(SUMMARY, {"bag.mcap": b"\x89MCAP", "metadata.yaml": b"a: 1\n"})
    bag = write_bag(result, tmp_path / "lqr" / "step" / "bag")
    assert (bag / "bag.mcap").read_bytes() == b"\x89MCAP"
    summary = result.hil_summary(bag)
    assert summary.bag == str(bag) and summary.samples == 10 and summary.wall_s == 0.5
    assert summary.line().endswith(f"-> {bag}")
    with pytest.raises(FileExistsError):
        write_bag(result, bag)


def test_timeout_grows_with_the_run() -> None:
    assert task_timeout_s(60.0) > task_timeout_s(20.0) > 20.0


def test_a_failing_rfl_hil_is_one_line_naming_the_run() -> None:
    task = HilTask("no_such_controller", "step", {"ROS_DOMAIN_ID": "43"})
    with pytest.raises(HilError, match=r"^rfl hil no_such_controller/step exited with 2: "
                                       r"rfl: error: .*no_such_controller") as info:
        run_hil_task(task)
    assert "\n" not in str(info.value)


def test_a_campaign_stops_at_a_run_stopped_from_outside(tmp_path: Path, monkeypatch) -> None:
    from rfl_msgs_tools.campaign import campaign
    from rfl_msgs_tools.hil.summary import HilSummary

    stopped = HilSummary(**{k: v for k, v in SUMMARY.items() if k != "real_time_factor"},
                         stopped_by="/rfl_plant: active -> deactivating (deactivate)")
    monkeypatch.setattr(campaign, "run_hil", lambda _request: stopped)
    runs = campaign._runs_in_process(tmp_path, [("lqr", "step"), ("lqr", "ramp")], {})
    with pytest.raises(HilError, match=r"campaign stopped in lqr/step: the run was stopped from "
                                       r"outside \(/rfl_plant: active -> deactivating"):
        next(runs)
