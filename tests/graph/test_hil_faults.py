"""`rfl hil` (one process) when the plant ends a run: a lock-step controller that goes silent,
and the alpha safety limit. The multi-process versions are in test_faults.py.
"""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest
from node_processes import BIN, Proc

from rfl_inverse_controller.controller_node import ControllerNode
from rfl_msgs_tools.bag import bag_info, read_run
from rfl_msgs_tools.cli import main as cli
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_SAFETY_STOP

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
    assert code == EXIT_BAD_INPUT and "Traceback" not in err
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


#: How long `rfl hil` may take to end after SIGINT or SIGTERM, s (the run's own bound is 2 s;
#: the margin is for a loaded 2-core machine, far below the endless run it used to be).
SIGNAL_END_S = 10.0


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_a_long_lockstep_run_with_the_bag_closed(tmp_path, sig):
    bag = tmp_path / "bag"
    hil = Proc([str(BIN / "rfl"), "hil", "--controller", "lqr", "--scenario", "step", "--mode",
                "lockstep", "--duration", "100000", "--out", str(bag)])
    try:
        hil.wait_for("in lockstep mode")
        time.sleep(1.0)  # the graph is stepping as fast as it can
        hil.p.send_signal(sig)
        hil.p.wait(timeout=SIGNAL_END_S)
    finally:
        code = hil.stop()
    assert code == EXIT_INTERRUPTED, hil.log
    assert "(interrupted)" in hil.stdout
    info = bag_info(bag)  # closed: the standard readers open it
    samples = info.topics["/rfl/joint_states"]["count"]
    assert samples > 100
    assert info.topics["/rfl/voltage"]["count"] >= samples - 1
