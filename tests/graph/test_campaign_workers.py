"""``rfl campaign --workers 2`` equals the serial campaign: the same bags, the same numbers.

Both campaigns run as ``rfl`` processes in a process group of their own (the local cluster's
worker processes and each run's ``rfl hil`` process are in it too), and the whole group is
ended after each, whatever the outcome. Two controllers on the step make two tasks, which the
two workers run at the same time, each on a ROS domain of its own. The serial campaign's
tables and its HTML report (``rfl report``) are checked too.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from node_processes import end_group

from rfl_msgs_tools.bag import read_run
from rfl_plant_sim.common.records import SIGNAL_FIELDS

pytestmark = pytest.mark.graph

CONTROLLERS = ("lqr", "pid")
SCENARIO = "step"
#: Wall-time limit of one campaign process, s.
CAMPAIGN_TIMEOUT_S = 150.0


def _campaign(out: Path, *extra: str) -> tuple[dict[str, Any], str]:
    """``rfl campaign`` of :data:`CONTROLLERS` on the step into ``out``: campaign.json, stderr."""
    cmd = [sys.executable, "-m", "rfl_msgs_tools.cli", "campaign", "--controllers",
           *CONTROLLERS, "--scenarios", SCENARIO, "--out", str(out), *extra]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _, stderr = proc.communicate(timeout=CAMPAIGN_TIMEOUT_S)
    finally:
        end_group(proc.pid, grace_s=10.0)
        proc.wait()
    assert proc.returncode == 0, f"{' '.join(extra) or 'serial'}: {stderr[-3000:]}"
    return json.loads((out / "campaign.json").read_text()), stderr


def _without_wall_times(campaign: dict[str, Any]) -> dict[str, Any]:
    runs = [{k: v for k, v in run.items() if k != "wall_s"} for run in campaign["runs"]]
    return {**campaign, "runs": runs}


def test_two_workers_give_the_serial_campaign(tmp_path: Path) -> None:
    serial, serial_err = _campaign(tmp_path / "serial")
    _check_campaign_and_report(tmp_path / "serial", serial)
    workers, workers_err = _campaign(tmp_path / "workers", "--workers", "2")
    assert "campaign runs" in workers_err and "campaign runs" not in serial_err
    assert [(r["controller"], r["scenario"]) for r in workers["runs"]] == [
        (c, SCENARIO) for c in CONTROLLERS]
    for a, b in zip(serial["runs"], workers["runs"]):
        assert a["metrics"] == b["metrics"], a["controller"]
        assert a["bibo"] == b["bibo"] and a["certificate"] == b["certificate"]
        assert a["samples"] == b["samples"] == 10_000 and a["bag"] == b["bag"]
    assert _without_wall_times(serial) == _without_wall_times(workers)
    for controller in CONTROLLERS:
        bag = Path(controller) / SCENARIO / "bag"
        x, y = read_run(tmp_path / "serial" / bag), read_run(tmp_path / "workers" / bag)
        for name in SIGNAL_FIELDS:
            assert np.array_equal(getattr(x, name), getattr(y, name), equal_nan=True), name
    assert (tmp_path / "workers" / "tables.md").read_text() == \
        (tmp_path / "serial" / "tables.md").read_text()


def _check_campaign_and_report(out: Path, campaign: dict[str, Any]) -> None:
    """What a campaign writes for its runs, and the HTML report ``rfl report`` makes of it."""
    lqr = next(run for run in campaign["runs"] if run["controller"] == "lqr")
    assert lqr["metrics"]["meets_criteria"]["all"]
    assert lqr["bibo"]["bibo_stable"] is True and max(lqr["bibo"]["pole_magnitudes"]) < 1.0
    assert campaign["best_neural"] is None  # neither lqr nor pid is a neural controller
    assert (out / "lqr" / SCENARIO / "bag" / "metadata.yaml").is_file()
    tables = (out / "tables.md").read_text()
    assert "Table 3 analogue" in tables and "| lqr |" in tables
    subprocess.run([sys.executable, "-m", "rfl_msgs_tools.cli", "report", str(out)], check=True,
                   capture_output=True, timeout=CAMPAIGN_TIMEOUT_S)
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "Table 4 analogue" in html
