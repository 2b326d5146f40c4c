"""The scripting fronts (:mod:`rfl_msgs_tools.api`) and the example script that uses them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rfl_msgs_tools import api
from rfl_msgs_tools.bag.errors import BagError

ROOT = Path(__file__).resolve().parents[2]
BAGS = ROOT / "bags"
EXAMPLE = ROOT / "docs" / "examples" / "analyse_bags.py"
#: The flexible mode of the paper's model, which made the identification bag, Hz.
TRUE_FLEX_HZ = 3.7965
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_the_example_script_analyses_the_shipped_bags(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, str(EXAMPLE), str(tmp_path)], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    closed, opened = summary["closed_loop"], summary["open_loop"]
    # the LQR on the step: settles in 1.498 s without overshoot, BIBO stable (the campaign's)
    assert closed["samples"] == 10_000
    assert closed["settling_time_s"] == pytest.approx(1.498, abs=1e-9)
    assert closed["overshoot_pct"] == 0.0 and closed["criteria_met"] and closed["bibo_stable"]
    low, high = opened["flex_frequency_95_hz"]
    assert opened["order"] == 4 and low < TRUE_FLEX_HZ < high and high - low < 0.01
    assert (tmp_path / "lqr_step.png").read_bytes()[:8] == PNG_MAGIC
    assert "flexible mode 3.79" in done.stdout


def test_a_bag_or_its_record_give_the_same_metrics() -> None:
    record = api.read_run(BAGS / "lqr_step")
    assert api.run_metrics(record).to_dict() == api.run_metrics(BAGS / "lqr_step").to_dict()


def test_a_bag_without_a_reference_is_refused_for_metrics() -> None:
    with pytest.raises(BagError, match="reference"):
        api.run_metrics(BAGS / "identification_prbs_120s")


def test_monte_carlo_of_the_nominal_plant_is_the_recorded_run() -> None:
    """One plant of the nominal profile (no randomness, so no corners): its step settling
    equals that of the shipped lock-step bag of the same law, read back by :func:`api.run_metrics`.
    """
    record = api.monte_carlo(["lqr"], "nominal", plants=1)
    lqr = record["controllers"]["lqr"]
    assert lqr["plants"] == 1 and lqr["corners"] == 0
    (settling,) = lqr["scenarios"]["step"]["per_plant"]["settling_time_s"]
    assert settling == pytest.approx(api.run_metrics(BAGS / "lqr_step").settling_time_s,
                                     abs=1e-9)
