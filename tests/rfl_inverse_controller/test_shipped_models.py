"""The shipped paper models C1-C6: consistent exports, and C5 against independent data."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from rfl_inverse_controller.policy.exported import OnnxPolicy, models_dir
from rfl_inverse_controller.policy.mlp import ARCHITECTURES
from rfl_inverse_controller.policy.regressor import PAPER_REGRESSOR
from rfl_inverse_controller.training.data import DataRecipe
from rfl_inverse_controller.training.pipeline import make_paper_dataset
from rfl_plant_sim.plant.model import load_model_file, paper_model_path

MODEL = load_model_file(paper_model_path())
SHIPPED = [a for a in ARCHITECTURES if (models_dir() / f"{a}.json").is_file()]


@pytest.mark.parametrize("arch", SHIPPED)
def test_shipped_paper_model_is_consistent(arch: str) -> None:
    policy = OnnxPolicy(models_dir() / f"{arch}.json")
    side = policy.sidecar
    assert side.kind == "mlp_inverse" and side.regressor == PAPER_REGRESSOR
    assert side.architecture["hidden"] == list(ARCHITECTURES[arch])
    data = side.training["data"]
    assert (data["duration_s"], data["hold_s"], data["low_v"], data["high_v"]) == (
        1000.0, 2.0, -1.5, 1.5)
    sizes = side.training["split_sizes"]
    assert sum(sizes.values()) == data["samples"] == 499_997
    assert sizes["train"] == pytest.approx(0.85 * data["samples"], abs=1)
    log_text = (models_dir() / f"{arch}.log.jsonl").read_text()
    log = [json.loads(line) for line in log_text.splitlines()]
    assert len(log) == side.training["epochs_run"] + 1  # epoch 0 is the initial weights


def test_all_six_paper_models_are_shipped() -> None:
    assert SHIPPED == list(ARCHITECTURES)


@pytest.mark.skipif("C5" not in SHIPPED, reason="C5 not trained yet")
def test_c5_reproduces_u_on_independent_data() -> None:
    """RMSE <= 0.2 V on data made by the paper's recipe with another seed."""
    X, u = make_paper_dataset(MODEL, DataRecipe(duration_s=200.0, seed=4242))
    u_hat = OnnxPolicy(models_dir() / "C5.json").batch(X)
    rmse = float(np.sqrt(np.mean((u_hat - u) ** 2)))
    assert rmse <= 0.2, rmse


def test_rfl_train_writes_onnx_and_sidecar(tmp_path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "rfl_msgs_tools.cli.main", "train", "--arch", "C5",
         "--data-seconds", "40", "--seed", "1", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600,
    )
    assert result.returncode == 0, result.stderr
    side = json.loads((tmp_path / "C5.json").read_text())
    assert side["training"]["seed"] == 1 and side["training"]["data"]["samples"] == 19_997
    policy = OnnxPolicy(tmp_path / "C5.json")
    X, u = make_paper_dataset(MODEL, DataRecipe(duration_s=20.0, seed=77))
    assert np.sqrt(np.mean((policy.batch(X) - u) ** 2)) < 0.5


def test_unknown_architecture_is_a_clean_error(tmp_path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "rfl_msgs_tools.cli.main", "train", "--arch", "C9", "--out",
         str(tmp_path)], capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 2 and "unknown architecture 'C9'" in result.stderr
    assert "Traceback" not in result.stderr
