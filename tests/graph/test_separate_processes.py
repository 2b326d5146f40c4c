"""The five executables as separate processes over DDS, configured by ROS parameters."""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from node_processes import (
    BIN,
    SIGINT_EXITS,
    STOP_TIMEOUT_S,
    Proc,
    launch_file_lockstep,
    node,
    process_ended,
    until_the_plant_finishes,
)
from numpy.testing import assert_allclose

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import load_policy
from rfl_msgs_tools.bag import bag_info, read_run
from rfl_msgs_tools.hil.scratch import scratch_dir
from rfl_plant_sim.common.node_main import TEARDOWN_DEADLINE_S
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import load_scenario

pytestmark = pytest.mark.graph
#: Upper bound for a sub-second lock-step run to finish on a loaded 2-core machine, s.
RUN_TIMEOUT_S = 60.0


def test_lockstep_graph_of_separate_processes(tmp_path) -> None:
    bag = tmp_path / "bag"
    params = tmp_path / "plant.yaml"
    params.write_text(
        "rfl_plant:\n  ros__parameters:\n    mode: lockstep\n    duration_s: 0.6\n"
        "    min_subscribers: 2\n"
    )
    codes = until_the_plant_finishes(launch_file_lockstep(bag, params), RUN_TIMEOUT_S)
    assert all(code in SIGINT_EXITS for code in codes), codes
    info = bag_info(bag)  # the recorder closed its bag on SIGINT: standard readers open it
    assert info.topics["/rfl/joint_states"]["count"] == 300
    run = read_run(bag)
    policy = load_policy("lqr")
    offline = simulate_closed_loop(PlantSimulator(load_model_file(paper_model_path())),
                                   policy, policy.regressor, load_scenario("step"), 0.6)
    assert_allclose(run.theta_deg, offline.theta_deg, atol=1e-9)
    assert np.isfinite(run.ref_deg).all()


def test_player_republishes_a_bag(tmp_path) -> None:
    from rfl_msgs_tools.hil.request import HilRequest
    from rfl_msgs_tools.hil.runner import run_hil

    source = tmp_path / "source"
    run_hil(HilRequest("lqr", "step", "lockstep", source, duration_s=0.4))
    copy = tmp_path / "copy"
    # transient-local, as the lock-step bag's publishers offered (and the player offers again):
    # the recorder gets the player's history whichever end of the match comes first
    recorder = Proc(node("recorder_node", f"output:={copy}", "topics:=['/rfl/joint_states']",
                         "lockstep:=true"))
    player = Proc(node("player_node", f"bag:={source}", "rate:=50.0",
                        "topics:=['/rfl/joint_states']",
                        f"wait_for_subscribers_s:={RUN_TIMEOUT_S}"))
    try:
        player.wait_for("played", RUN_TIMEOUT_S)
        player.p.wait(STOP_TIMEOUT_S)
    finally:
        player.stop()
        recorder.stop()
    assert bag_info(copy).topics["/rfl/joint_states"]["count"] == 200
    assert_allclose(read_run(copy).theta_deg, read_run(source).theta_deg, rtol=0, atol=0)
    shutil.rmtree(copy)


def test_rfl_hil_multi_process_layout_realtime(tmp_path) -> None:
    """``rfl hil --layout multi``: plant and controller as processes, real time."""
    from rfl_msgs_tools.hil.options import LoopOptions
    from rfl_msgs_tools.hil.request import HilRequest
    from rfl_msgs_tools.hil.runner import run_hil

    bag = tmp_path / "rt"
    summary = run_hil(HilRequest("lqr", "step", "realtime", bag, duration_s=2.0,
                                 loop=LoopOptions(layout="multi"),
                                 stats_json=tmp_path / "stats.json"))
    info = bag_info(bag)
    assert info.topics["/rfl/joint_states"]["count"] == 1000 == summary.samples
    # one command per sample at most; how many a loaded controller gets in on time varies
    assert 0 < info.topics["/rfl/voltage"]["count"] <= 1000
    run = read_run(bag)
    assert_allclose(np.diff(run.t_s), 0.002, atol=1e-12)
    plant = summary.stats["plant"]
    assert plant["final"] and plant["samples"] == 1000 and plant["executor"] == "events"
    assert summary.stats["controller"]["commands_sent"] > 0
    assert (tmp_path / "stats.json").is_file()


@pytest.mark.parametrize("managed", [False, True])
def test_rfl_hil_multi_process_layout_lockstep_equals_offline(tmp_path, managed) -> None:
    """Also with ``--managed``: the processes' lifecycle driven over their services."""
    from rfl_msgs_tools.hil.options import LoopOptions
    from rfl_msgs_tools.hil.request import HilRequest
    from rfl_msgs_tools.hil.runner import run_hil

    bag = tmp_path / "ls"
    summary = run_hil(HilRequest("lqr", "step", "lockstep", bag, duration_s=0.6,
                                 loop=LoopOptions(layout="multi"), managed=managed))
    assert summary.samples == 300 and summary.late_commands == 0
    info = bag_info(bag)
    assert info.topics["/rfl/voltage"]["count"] == 300
    assert info.topics["/clock"]["count"] == 300
    run = read_run(bag)
    policy = load_policy("lqr")
    offline = simulate_closed_loop(PlantSimulator(load_model_file(paper_model_path())),
                                   policy, policy.regressor, load_scenario("step"), 0.6)
    for field in ("theta_deg", "alpha_deg", "command_v", "ref_deg"):
        assert_allclose(getattr(run, field), getattr(offline, field), rtol=0, atol=1e-9)


#: How long the node processes of a launcher killed with SIGKILL may outlive it, s: they get
#: SIGTERM at once (measured 0.04-0.14 s to exit), but a node whose Fast DDS teardown hangs
#: exits only at its teardown deadline (docs/faults.md), so the bound is that deadline and a
#: margin. Without the parent-death signal they ran on for good.
ORPHAN_S = TEARDOWN_DEADLINE_S + 3.0


def test_kill_9_of_a_multi_layout_launcher_takes_its_node_processes(tmp_path) -> None:
    hil = Proc([str(BIN / "rfl"), "hil", "--controller", "lqr", "--scenario", "step",
                "--mode", "lockstep", "--layout", "multi", "--duration", "100000",
                "--out", str(tmp_path / "bag")])
    children: list[psutil.Process] = []
    try:
        hil.wait_for("(plant and controller in their own processes)")
        children = psutil.Process(hil.p.pid).children(recursive=True)
        scratch = list(Path(tempfile.gettempdir()).glob(f"rfl-hil-{hil.p.pid}-*"))
        hil.p.kill()  # kill -9: none of the launcher's own code runs
        hil.p.wait()
        deadline = time.monotonic() + ORPHAN_S
        while not all(process_ended(c) for c in children) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = [c.pid for c in children if not process_ended(c)]
    finally:
        hil.stop()
        for child in children:  # whatever the outcome, nothing of the run survives the test
            if not process_ended(child):
                child.kill()
    assert len(children) == 2 and left == [], f"node processes {left} outlived the launcher"
    assert len(scratch) == 1  # the run's parameter folder, which no code of it removed ...
    with scratch_dir("hil"):  # ... is gone once a launcher has started: this one, or any
        assert not scratch[0].exists()  # other on the host that came first



def test_a_node_started_alone_logs_its_domain_and_discovery_range(own_ros_domain) -> None:
    reference = Proc(node("reference_node", "scenario:=step"),
                     env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    try:
        reference.wait_for("scenario 'step'", RUN_TIMEOUT_S)  # built; the line follows at once
        line = reference.wait_for("ROS domain", STOP_TIMEOUT_S)
    finally:
        reference.stop()
    assert "[INFO]" in line and "[rfl_reference]" in line
    assert line.rstrip().endswith(
        f"ROS domain {own_ros_domain} (ROS_DOMAIN_ID), discovery range LOCALHOST "
        "(ROS_AUTOMATIC_DISCOVERY_RANGE)")
