"""`rfl hil` through the real rclpy graph: lock-step determinism and equality with offline."""

from __future__ import annotations

import os
import re
import subprocess

import numpy as np
import pytest
from node_processes import RFL, Proc, finish_rfl
from numpy.testing import assert_allclose

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import load_policy
from rfl_msgs_tools.bag import bag_info, read_run
from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.request import HilRequest
from rfl_msgs_tools.hil.runner import run_hil
from rfl_plant_sim.common.records import SIGNAL_FIELDS
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator, simulate_open_loop
from rfl_reference.scenarios import load_scenario
from rfl_reference.tracking.criteria import ACCEPTANCE
from rfl_reference.tracking.metrics import compute_metrics

pytestmark = pytest.mark.graph
MODEL = load_model_file(paper_model_path())
#: Upper bound for a sub-second lock-step run to finish on a loaded 2-core machine, s.
RUN_TIMEOUT_S = 90.0


@pytest.fixture(scope="module")
def lqr_step_bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("hil")
    summaries = [run_hil(HilRequest("lqr", "step", "lockstep", root / f"run{i}"))
                 for i in range(2)]
    return root, summaries


def test_bag_holds_one_sample_per_step(lqr_step_bags) -> None:
    root, summaries = lqr_step_bags
    info = bag_info(root / "run0")
    assert info.topics["/rfl/joint_states"]["count"] == 10_000
    assert info.topics["/rfl/voltage"]["count"] == 10_000
    assert info.topics["/clock"]["count"] == 10_000
    assert summaries[0].samples == 10_000 and summaries[0].late_commands == 0


def test_two_lockstep_runs_are_identical(lqr_step_bags) -> None:
    root, _ = lqr_step_bags
    a, b = read_run(root / "run0"), read_run(root / "run1")
    for field in ("theta_deg", "alpha_deg", "theta_rate_deg_s", "u_prev_v", "command_v", "ref_deg"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field


def test_a_managed_run_gives_the_same_bag(lqr_step_bags) -> None:
    """``rfl hil --managed``: configure, activate driven by the run, the same samples."""
    root, summaries = lqr_step_bags
    managed = run_hil(HilRequest("lqr", "step", "lockstep", root / "managed", managed=True))
    assert managed.samples == summaries[0].samples and managed.late_commands == 0
    assert bag_info(root / "managed").topics == bag_info(root / "run0").topics
    a, b = read_run(root / "run0"), read_run(root / "managed")
    for field in SIGNAL_FIELDS:
        assert np.array_equal(getattr(a, field), getattr(b, field), equal_nan=True), field


def test_lockstep_equals_offline_simulation(lqr_step_bags) -> None:
    root, _ = lqr_step_bags
    bag = read_run(root / "run0")
    policy = load_policy("lqr")
    offline = simulate_closed_loop(PlantSimulator(MODEL), policy, policy.regressor,
                                   load_scenario("step"))
    for field in ("theta_deg", "alpha_deg", "u_prev_v", "command_v", "ref_deg"):
        assert_allclose(getattr(bag, field), getattr(offline, field), rtol=0, atol=1e-9)


def test_replaying_recorded_voltages_reproduces_outputs(lqr_step_bags) -> None:
    root, _ = lqr_step_bags
    bag = read_run(root / "run0")
    y, _, _ = simulate_open_loop(MODEL, bag.command_v)
    assert_allclose(y[:, 0], bag.theta_deg, rtol=0, atol=1e-6)
    assert_allclose(y[:, 1], bag.alpha_deg, rtol=0, atol=1e-6)


def test_lqr_step_meets_its_targets(lqr_step_bags) -> None:
    root, _ = lqr_step_bags
    bag = read_run(root / "run0")
    m = compute_metrics(bag.t_s, bag.theta_deg, bag.alpha_deg, bag.ref_deg, MODEL.dt)
    assert m.settling_time_s is not None and m.settling_time_s < ACCEPTANCE["settling_time_s"]
    assert abs(m.ess_deg) < 0.5


def test_bad_mode_and_existing_output(tmp_path) -> None:
    with pytest.raises(HilError, match="mode must be"):
        run_hil(HilRequest("lqr", "step", "fast", tmp_path / "x"))
    with pytest.raises(HilError, match="already exists"):
        run_hil(HilRequest("lqr", "step", "lockstep", tmp_path))


def test_realtime_run_records_at_500_hz(tmp_path) -> None:
    summary = run_hil(HilRequest("lqr", "step", "realtime", tmp_path / "rt", duration_s=2.0))
    bag = read_run(tmp_path / "rt")
    assert bag.n_samples == 1000 and summary.samples == 1000
    assert_allclose(np.diff(bag.t_s), MODEL.dt, atol=1e-12)  # header stamps are sample times
    # real time never runs ahead of the clock: at least the 999 periods between the first and
    # the last sample (how much longer depends on the host's load)
    assert summary.wall_s >= 0.99 * 999 * MODEL.dt, summary.wall_s


_PICKED = re.compile(r"rfl hil: ROS domain (\d+) \(picked, free on this host; set ROS_DOMAIN_ID "
                     r"to choose\), discovery range LOCALHOST \(set by the launcher\)")


def test_two_runs_at_the_same_time_pick_different_free_domains(tmp_path) -> None:
    """Without ROS_DOMAIN_ID each ``rfl hil`` claims a free domain of its own, discovery on
    the host; neither sees the other's nodes, so both bags are the offline run. The second
    starts while the first is running (it holds its domain until it exits): on a loaded host
    two runs started "at once" may not overlap at all, and then may share a domain rightly.
    """
    unset = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")
    env = {k: v for k, v in os.environ.items() if k not in unset}
    first = Proc([*RFL, "hil", "--controller", "lqr", "--scenario", "step", "--mode",
                  "lockstep", "--duration", "100000", "--out", str(tmp_path / "run0")],
                 unset=unset)
    try:
        first.wait_for("lqr/step lockstep for 100000 s", RUN_TIMEOUT_S)
        second = subprocess.Popen(
            [*RFL, "hil", "--controller", "lqr", "--scenario", "step", "--mode", "lockstep",
             "--duration", "0.6", "--out", str(tmp_path / "run1")],
            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True, start_new_session=True)
        result = finish_rfl(second, RUN_TIMEOUT_S)
        assert first.p.poll() is None  # still running: its domain stayed claimed
    finally:
        first.stop()
    assert result.returncode == 0, result.stderr[-2000:]
    domains = []
    for err in ("".join(first.lines), result.stderr):
        found = _PICKED.search(err)
        assert found, err[-2000:]
        domains.append(int(found[1]))
    assert domains[0] != domains[1] and all(50 <= d <= 101 for d in domains)
    policy = load_policy("lqr")
    offline = simulate_closed_loop(PlantSimulator(MODEL), policy, policy.regressor,
                                   load_scenario("step"), 0.6)
    info = bag_info(tmp_path / "run1")
    assert info.topics["/rfl/joint_states"]["count"] == 300
    assert info.topics["/rfl/voltage"]["count"] == 300
    assert_allclose(read_run(tmp_path / "run1").theta_deg, offline.theta_deg, rtol=0, atol=1e-9)
    # the first run, stopped by SIGINT: the offline run up to its last sample
    theta = read_run(tmp_path / "run0").theta_deg
    n = min(theta.size, offline.theta_deg.size)
    assert n > 1
    assert_allclose(theta[:n], offline.theta_deg[:n], rtol=0, atol=1e-9)
