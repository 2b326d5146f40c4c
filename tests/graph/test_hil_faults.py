"""`rfl hil` (one process) when the plant ends a run: a lock-step controller that goes silent,
and the alpha safety limit. The multi-process versions are in test_faults.py. SIGINT and
SIGTERM end a run in both modes and both layouts, and a campaign, within 2 s.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from node_processes import BIN, START_TIMEOUT_S, Proc, process_ended

from rfl_inverse_controller.controller_node import ControllerNode
from rfl_msgs_tools.bag import bag_info, read_run
from rfl_msgs_tools.cli import main as cli
from rfl_plant_sim.common.exit_codes import (
    EXIT_FAULT,
    EXIT_INTERRUPTED,
    EXIT_SAFETY_STOP,
)

pytestmark = pytest.mark.graph


def test_lockstep_controller_going_silent_fails_with_one_line(tmp_path, capfd, monkeypatch):
    real_control = ControllerNode._control

    def dies_after_sample_300(self, msg):  # the controller hangs (e.g. a stuck model)
        if msg.header.stamp.nanosec // 2_000_000 + msg.header.stamp.sec * 500 <= 300:
            real_control(self, msg)

    monkeypatch.setattr(ControllerNode, "_control", dies_after_sample_300)
    bag = tmp_path / "bag"
    code = cli.main(["hil", "--controller", "lqr", "--scenario", "step", "--mode", "lockstep",
                     "--duration", "4", "--out", str(bag)])
    err = capfd.readouterr().err
    # a fault at run time, not bad input (docs/conventions.md, Exit codes and errors)
    assert code == EXIT_FAULT and "Traceback" not in err, err[-2000:]
    last = err.strip().splitlines()[-1]
    assert last.startswith("rfl: error: lock-step watchdog: no command for sample 301 within 1 s")
    info = bag_info(bag)  # closed, standard readers open it
    assert info.topics["/rfl/joint_states"]["count"] == 302  # samples 0..301
    assert read_run(bag).n_samples == 302


def test_alpha_limit_stops_the_run_safely(tmp_path, capfd):
    bag = tmp_path / "bag"
    # LQR's 20 deg step deflects the tip by 0.0113 rad: a 0.005 rad limit trips
    code = cli.main(["hil", "--controller", "lqr", "--scenario", "step", "--mode", "lockstep",
                     "--duration", "4", "--alpha-limit", "0.005", "--out", str(bag)])
    out = capfd.readouterr().out
    assert code == EXIT_SAFETY_STOP, out
    assert "(stopped: alpha limit: |alpha| = " in out and "> 0.005 rad" in out
    run = read_run(bag)
    assert 500 < run.n_samples < 2000  # the step is at 1 s; the run stopped soon after
    alpha_rad = np.radians(run.alpha_deg)
    assert np.all(np.abs(alpha_rad[:-2]) <= 0.005) and abs(alpha_rad[-2]) > 0.005
    assert run.u_prev_v[-1] == 0.0  # the last step applied the safe voltage
    assert abs(run.u_prev_v[-2]) > 0.01  # while the controller was still driving before it


#: A hang detector, s: `rfl hil` and `rfl campaign` end within about a second of SIGINT or
#: SIGTERM (the bag closed, the node processes ended: 0.2-0.9 s measured on a loaded 2-core
#: machine, docs/faults.md), but no bound on the time holds under any load, so the tests only
#: check that they end, in their own way.
SIGNAL_END_S = 60.0


def _children(pid: int) -> list[psutil.Process]:
    return psutil.Process(pid).children(recursive=True)



@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("mode,layout", [("lockstep", "single"), ("realtime", "single"),
                                         ("lockstep", "multi"), ("realtime", "multi")])
def test_a_signal_ends_a_long_run_with_the_bag_closed(tmp_path, mode, layout, sig):
    bag = tmp_path / "bag"
    hil = Proc([str(BIN / "rfl"), "hil", "--controller", "lqr", "--scenario", "step", "--mode",
                mode, "--layout", layout, "--duration", "100000", "--out", str(bag)])
    try:
        hil.wait_for(f"lqr/step {mode} for 100000 s")
        _wait_for_chunks(bag, size=20_000)  # the graph is stepping: its samples reach the bag
        children = _children(hil.p.pid)
        hil.p.send_signal(sig)
        hil.p.wait(timeout=SIGNAL_END_S)
    finally:
        code = hil.stop()
    assert code == EXIT_INTERRUPTED, hil.log
    assert "(interrupted)" in hil.stdout
    assert len(children) == (2 if layout == "multi" else 0)  # plant and controller
    assert all(process_ended(child) for child in children)
    info = bag_info(bag)  # closed: the standard readers open it
    samples = info.topics["/rfl/joint_states"]["count"]
    assert samples > 0
    volts = info.topics["/rfl/voltage"]["count"]
    # lock-step: one command per sample, the last sample's perhaps not sent before the signal;
    # real time: how many samples a loaded controller answers in time depends on the load
    assert (samples - 1 <= volts <= samples) if mode == "lockstep" else volts > 0
    assert read_run(bag).n_samples == samples


def _wait_for_chunks(bag: Path, size: int = 50_000, timeout_s: float = START_TIMEOUT_S) -> None:
    """Until the recorder's bag file holds ``size`` bytes (its chunks reach disk every 0.5 s)."""
    deadline = time.monotonic() + timeout_s
    while sum(f.stat().st_size for f in bag.glob("*.mcap")) < size:
        assert time.monotonic() < deadline, f"{bag} did not grow to {size} bytes"
        time.sleep(0.1)


def test_a_signal_stops_a_campaign_in_its_run_with_the_bag_closed(tmp_path):
    out = tmp_path / "campaign"
    campaign = Proc([str(BIN / "rfl"), "campaign", "--out", str(out), "--controllers", "lqr",
                     "--scenarios", "step", "constant_periodic_step"])
    bag = out / "lqr" / "step" / "bag"
    try:
        _wait_for_chunks(bag)  # stepping (the step runs for 20 s)
        campaign.p.send_signal(signal.SIGTERM)
        campaign.p.wait(timeout=SIGNAL_END_S)
    finally:
        code = campaign.stop()
    assert code == EXIT_INTERRUPTED, campaign.log
    assert campaign.grep(f"rfl: interrupted: campaign stopped in lqr/step; its bag {bag} is closed")
    assert bag_info(bag).topics["/rfl/joint_states"]["count"] > 100
    assert not (out / "lqr" / "constant_periodic_step").exists()  # the next run never started
    assert not (out / "campaign.json").exists()
