"""The summary of an `rfl hil` run, built from its bag, and its statistics JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rfl_msgs_tools.bag import record_to_bag
from rfl_msgs_tools.bag.errors import BagError
from rfl_msgs_tools.hil.request import HilRequest
from rfl_msgs_tools.hil.summary import summarize_run, write_stats_json
from rfl_plant_sim.common.records import RunRecord

N = 200


def test_summary_from_the_bag(tmp_path) -> None:
    plan = HilRequest("lqr", "step", "lockstep", tmp_path / "bag", duration_s=N * 0.002).resolve()
    t = plan.model.dt * np.arange(N)
    theta = np.full(N, 1.0)
    ref = np.full(N, 2.0)
    zeros = np.zeros(N)
    record_to_bag(RunRecord(t, theta, zeros, zeros, zeros, zeros, zeros, ref), plan.out)
    summary = summarize_run(plan, 0.5, 3, False, {"fault": None, "watchdog_trips": 2},
                            {"plant": {"samples": N}})
    assert summary.samples == N and summary.sim_s == N * plan.model.dt
    assert summary.theta_rmse_deg == pytest.approx(1.0)
    assert summary.real_time_factor == pytest.approx(N * plan.model.dt / 0.5)
    assert summary.controller == "lqr" and summary.scenario == "step"
    assert summary.watchdog_trips == 2 and summary.non_finite_commands == 0
    line = summary.line()
    assert line.startswith(f"lqr/step lockstep: {N} samples") and "watchdog trips 2" in line
    assert summary.to_dict()["real_time_factor"] == summary.real_time_factor
    stats = tmp_path / "out" / "stats.json"
    write_stats_json(stats, summary)
    data = json.loads(stats.read_text())
    assert data["samples"] == N and data["plant"] == {"samples": N}
    write_stats_json(None, summary)  # nothing asked, nothing written


def test_a_run_interrupted_before_its_second_sample_has_a_summary(tmp_path) -> None:
    plan = HilRequest("lqr", "step", "lockstep", tmp_path / "bag", duration_s=1.0).resolve()
    zero = np.zeros(1)
    record_to_bag(RunRecord(zero, zero, zero, zero, zero, zero, zero, zero), plan.out)
    summary = summarize_run(plan, 0.1, 0, True, {}, {})
    assert summary.samples == 1 and summary.interrupted and np.isnan(summary.theta_rmse_deg)
    assert summary.line().startswith("lqr/step lockstep: 1 samples") and "(interrupted)" in (
        summary.line())
    with pytest.raises(BagError, match="need at least 2"):  # not interrupted: an error
        summarize_run(plan, 0.1, 0, False, {}, {})


def test_the_live_views_clients_in_the_summary(tmp_path) -> None:
    plan = HilRequest("lqr", "step", "lockstep", tmp_path / "bag", duration_s=N * 0.002,
                      live_port=0).resolve()
    t = plan.model.dt * np.arange(N)
    zeros = np.zeros(N)
    record_to_bag(RunRecord(t, zeros, zeros, zeros, zeros, zeros, zeros, zeros), plan.out)
    quiet = {"accepted": 1, "refused": 0, "handshake_timeouts": 0, "bad_handshakes": 0,
             "connected": 1, "dropped_messages": 0, "slow_clients_closed": 0,
             "open_at_close": 0, "sent": {"/rfl/joint_states": N}, "stop_timed_out": False}
    line = summarize_run(plan, 0.5, 0, False, {}, {}, quiet).line()
    assert "live view" not in line  # nothing to say about well-behaved clients
    busy = {**quiet, "refused": 185, "handshake_timeouts": 16, "dropped_messages": 5080}
    summary = summarize_run(plan, 0.5, 0, True, {}, {}, busy)
    assert summary.to_dict()["live_view"] == busy
    assert ("live view: clients 185 refused, 16 timed out in the handshake; messages dropped "
            "for slow readers 5080 (interrupted)") in summary.line()
    assert summarize_run(plan, 0.5, 0, False, {}, {}).live_view is None  # no --live
def test_a_run_changed_from_outside_says_so(tmp_path) -> None:
    from rfl_msgs_tools.graph_events import GraphChange

    plan = HilRequest("lqr", "step", "lockstep", tmp_path / "bag", duration_s=N * 0.002).resolve()
    zeros = np.zeros(N)
    record_to_bag(RunRecord(plan.model.dt * np.arange(N), zeros, zeros, zeros, zeros, zeros,
                            zeros, zeros), plan.out)
    tuned = GraphChange("/rfl_plant", "parameter", "watchdog_s = 0.5", 10)
    summary = summarize_run(plan, 0.5, 0, False, {}, {}, changes=[tuned])
    assert summary.stopped_by is None and summary.changes == (tuned.to_dict(),)
    assert "changed from outside 1 times (last /rfl_plant: watchdog_s = 0.5)" in summary.line()
    stop = GraphChange("/rfl_controller", "transition", "active -> shuttingdown (shutdown)", 20,
                       stops_run=True)
    summary = summarize_run(plan, 0.5, 0, False, {}, {}, changes=[tuned, stop])
    assert summary.stopped_by == "/rfl_controller: active -> shuttingdown (shutdown)"
    assert "(stopped from outside: /rfl_controller: active -> shuttingdown (shutdown))" in (
        summary.line())
    assert json.loads(json.dumps(summary.to_dict()))["changes"][1]["stops_run"] is True
    one = tmp_path / "one"  # stopped before its second sample: a summary, not an error
    plan_one = HilRequest("lqr", "step", "lockstep", one, duration_s=1.0).resolve()
    zero = np.zeros(1)
    record_to_bag(RunRecord(zero, zero, zero, zero, zero, zero, zero, zero), one)
    assert summarize_run(plan_one, 0.1, 0, False, {}, {}, changes=[stop]).samples == 1


def test_a_run_that_ends_early_or_loses_samples_is_a_fault(tmp_path) -> None:
    from rfl_msgs_tools.hil.errors import HilFault
    from rfl_msgs_tools.hil.runner import check_complete

    plan = HilRequest("lqr", "step", "realtime", tmp_path / "bag",
                      duration_s=2 * N * 0.002).resolve()
    t = plan.model.dt * np.arange(N)
    zeros = np.zeros(N)
    record_to_bag(RunRecord(t, zeros, zeros, zeros, zeros, zeros, zeros, zeros), plan.out)
    short = summarize_run(plan, 0.5, 0, False, {}, {"plant": {"samples": N}})
    with pytest.raises(HilFault, match=f"ended after {N} of {2 * N} samples with no signal"):
        check_complete(plan, short)
    # the same samples with a cause are the run's honest end
    check_complete(plan, summarize_run(plan, 0.5, 0, True, {}, {"plant": {"samples": N}}))
    check_complete(plan, summarize_run(plan, 0.5, 0, False, {"fault": "alpha limit"},
                                       {"plant": {"samples": N}}))
    check_complete(plan, summarize_run(plan, 0.5, 0, False, {}, {"plant": {"samples": 2 * N}}))
    # a bag short of what the plant published is a fault whatever ended the run
    for interrupted in (False, True):
        lossy = summarize_run(plan, 0.5, 0, interrupted, {},
                              {"plant": {"samples": N + 1, "final": True}})
        with pytest.raises(HilFault, match=f"holds {N} of the {N + 1} samples the plant"):
            check_complete(plan, lossy)
    check_complete(plan, summarize_run(plan, 0.5, 0, True, {},
                                       {"plant": {"samples": N, "final": True}}))
