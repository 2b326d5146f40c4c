"""Bags that cannot support commissioning: one line naming the bag and the reason, exit 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rfl_inverse_controller.training.data import open_loop_record, pseudo_random_square_voltage
from rfl_inverse_controller.training.specialized_recipe import load_specialized_recipe
from rfl_msgs_tools.bag import record_to_bag
from rfl_msgs_tools.cli import main as cli
from rfl_msgs_tools.commission.bags import alpha_noise_floor
from rfl_msgs_tools.commission.recipe import load_commission_recipe, training_recipe
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT
from rfl_plant_sim.common.files import package_data_dir
from rfl_plant_sim.plant.model import load_model_file, paper_model_path

ROOT = Path(__file__).resolve().parents[2]
RECIPE = Path(__file__).with_name("small_recipe.yaml")


def _bag(tmp_path: Path, name: str, u: np.ndarray) -> Path:
    model = load_model_file(paper_model_path())
    record = open_loop_record(model, u, noise_std_deg=0.01, noise_seed=3)
    return record_to_bag(record, tmp_path / name)


def _refused(capsys: pytest.CaptureFixture[str], tmp_path: Path, bags: list[str]) -> str:
    code = cli.main(["commission", *bags, "--out", str(tmp_path / "out"),
                     "--recipe", str(RECIPE), "--budget", "1"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == EXIT_BAD_INPUT
    assert len(lines) == 1 and lines[0].startswith("rfl: error: "), err
    assert not (tmp_path / "out" / "K200.onnx").exists()
    return lines[0]


def test_too_short(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = _bag(tmp_path, "short", pseudo_random_square_voltage(8.0, 0.002, seed=1))
    line = _refused(capsys, tmp_path, [str(bag)])
    assert "too short" in line and str(bag) in line and "8.0 s" in line


def test_no_excitation_of_the_flexible_mode(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    t = np.arange(int(30.0 / 0.002)) * 0.002
    bag = _bag(tmp_path, "slow", 1.0 * np.sin(2 * np.pi * 0.1 * t))
    line = _refused(capsys, tmp_path, [str(bag)])
    assert "no excitation of the flexible mode" in line and str(bag) in line


def test_saturated(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    u = 10.0 * np.sign(pseudo_random_square_voltage(30.0, 0.002, seed=2))
    line = _refused(capsys, tmp_path, [str(_bag(tmp_path, "sat", u))])
    assert "saturated" in line and "100.0 %" in line


def test_open_loop_missing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _refused(capsys, tmp_path, [str(ROOT / "bags" / "lqr_step")])
    assert "open loop missing" in line and "lqr_step" in line


def test_noise_floor_of_white_noise_under_a_prbs() -> None:
    """The floor is the alpha channel's noise even where voltage steps jerk the link."""
    model = load_model_file(paper_model_path())
    record = open_loop_record(model, pseudo_random_square_voltage(30.0, model.dt, seed=4),
                              noise_std_deg=0.02, noise_seed=5)
    assert alpha_noise_floor(record.alpha_deg) == pytest.approx(0.02, rel=0.05)


@pytest.mark.parametrize(("old", "new", "field", "value"), [
    ("plants: 16", "plants: -3", "monte_carlo.plants", "-3"),
    ("settle_target_of_start: null", "settle_target_of_start: 1.2",
     "training.settle_target_of_start", "1.2"),
    ("settle_target_of_start: null", "settle_target_of_start: fast",
     "training.settle_target_of_start", "fast"),
])
def test_bad_recipe_field(tmp_path: Path, capsys: pytest.CaptureFixture[str], old: str,
                          new: str, field: str, value: str) -> None:
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(RECIPE.read_text().replace(old, new))
    code = cli.main(["commission", str(ROOT / "bags" / "rig_b" / "excite"), "--out",
                     str(tmp_path / "out"), "--recipe", str(recipe)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(lines) == 1
    assert str(recipe) in lines[0] and field in lines[0] and value in lines[0]


def test_overrides_merge_into_the_base_recipe() -> None:
    """The shipped overrides change the settle weight and the stages and nothing else: a
    nested mapping is merged field by field, a list replaced.
    """
    base = load_specialized_recipe(package_data_dir("rfl_inverse_controller", "config")
                                   / "robust.yaml")
    trained = training_recipe(load_commission_recipe(), "rig.yaml", 6)
    assert trained.loss == {**base.loss, "weights": {**base.loss["weights"], "settle": 400.0}}
    assert trained.stages()[0]["adam"] == {"steps": 20, "lr": 2.0e-3}
    assert sum(st["rounds"] for st in trained.stages()) == 6
    assert trained.lbfgs["history"] == base.lbfgs["history"]
    assert trained.robust == {**base.robust, "profile": "rig.yaml", "warm_start_from": "R200"}
    assert trained.episodes == base.episodes
