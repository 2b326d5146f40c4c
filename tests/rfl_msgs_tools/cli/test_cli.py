"""`rfl` reports bad input as one line, exit code 2, no traceback."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rfl_inverse_controller.policy.exported import models_dir

RFL = [sys.executable, "-m", "rfl_msgs_tools.cli.main"]


def rfl(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*RFL, *args], capture_output=True, text=True, timeout=120)


def assert_clean_error(result: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rfl: error: "), result.stderr
    for needle in needles:
        assert needle in lines[0]


def test_unknown_scenario(tmp_path) -> None:
    r = rfl("hil", "--controller", "lqr", "--scenario", "nope", "--out", str(tmp_path / "b"))
    assert_clean_error(r, "unknown scenario 'nope'")


def test_malformed_model_file(tmp_path) -> None:
    model = tmp_path / "model.yaml"
    model.write_text("A: [[1, 2]]\nB: [1]\nC: [[1, 0]]\ndt: 0.002\n")
    r = rfl("hil", "--controller", "lqr", "--scenario", "step", "--model", str(model),
            "--out", str(tmp_path / "b"))
    assert_clean_error(r, str(model), "A has shape")


def test_missing_onnx_and_mismatched_sidecar(tmp_path) -> None:
    shutil.copy(models_dir() / "lqr.json", tmp_path / "lqr.json")
    r = rfl("hil", "--controller", str(tmp_path / "lqr.json"), "--scenario", "step",
            "--out", str(tmp_path / "b"))
    assert_clean_error(r, "lqr.onnx: ONNX model not found")
    shutil.copy(models_dir() / "lqr.onnx", tmp_path / "lqr.onnx")
    side = json.loads((tmp_path / "lqr.json").read_text())
    side["regressor"]["terms"] = side["regressor"]["terms"][:5]
    side["regressor"]["length"] = 5
    (tmp_path / "lqr.json").write_text(json.dumps(side))
    r = rfl("hil", "--controller", str(tmp_path / "lqr.json"), "--scenario", "step",
            "--out", str(tmp_path / "b"))
    assert_clean_error(r, "5 terms but lqr.onnx takes 6 inputs")


def test_unknown_controller_and_missing_bag(tmp_path) -> None:
    r = rfl("hil", "--controller", "C99", "--scenario", "step", "--out", str(tmp_path / "b"))
    assert_clean_error(r, "unknown controller 'C99'")
    assert_clean_error(rfl("metrics", str(tmp_path / "nothing")), "bag not found")
    assert_clean_error(rfl("bag", "info", str(tmp_path / "nothing")), "bag not found")


def test_debug_shows_the_traceback(tmp_path) -> None:
    r = rfl("--debug", "metrics", str(tmp_path / "nothing"))
    assert r.returncode != 0 and "Traceback" in r.stderr


def test_sim_and_metrics_commands(tmp_path) -> None:
    out = tmp_path / "run.npz"
    r = rfl("sim", "--controller", "lqr", "--scenario", "step", "--duration", "4",
            "--out", str(out))
    assert r.returncode == 0, r.stderr
    import numpy as np

    data = np.load(out)
    assert data["theta_deg"].shape == (2000,)
    assert abs(data["theta_deg"][-1] - 20.0) < 0.4


@pytest.mark.graph
def test_hil_then_metrics_json(tmp_path) -> None:
    bag = tmp_path / "bag"
    r = rfl("hil", "--controller", "lqr", "--scenario", "step", "--mode", "lockstep",
            "--duration", "6", "--out", str(bag))
    assert r.returncode == 0, r.stderr
    assert "3000 samples" in r.stdout
    r = rfl("metrics", str(bag), "--json", str(tmp_path / "m.json"))
    assert r.returncode == 0, r.stderr
    m = json.loads(Path(tmp_path / "m.json").read_text())
    assert m["settling_time_s"] < 2.0 and abs(m["ess_deg"]) < 0.01
    assert m["meets_criteria"]["all"] is True
