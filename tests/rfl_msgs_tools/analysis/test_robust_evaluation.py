"""The robust evaluation through `rfl robustness --monte-carlo` on a profile of the test's own."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rfl_inverse_controller.policy.exported import load_policy
from rfl_msgs_tools.analysis.certificate import certify
from rfl_msgs_tools.campaign.ranking import robust_best_neural
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.profile import load_profile

RFL = [sys.executable, "-m", "rfl_msgs_tools.cli.main"]
MODEL = load_model_file(paper_model_path())
#: Two random fields: 4 corners. The gain goes well past U, so some plant should fail.
PROFILE = """\
name: gain_and_delay
model: {input_gain_scale: {uniform: [0.7, 1.6]}}
actuator: {input_delay_samples: {uniform: [0, 3]}}
sensors: {theta_quantization_deg: 0.087890625}
"""


@pytest.fixture(scope="module")
def evaluation(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    tmp = tmp_path_factory.mktemp("mc")
    profile = tmp / "gain_and_delay.yaml"
    profile.write_text(PROFILE)
    out = tmp / "out"
    run = subprocess.run([*RFL, "robustness", "--controllers", "lqr", "S200",
                          "--monte-carlo", "6", "--profile", str(profile), "--seed", "11",
                          "--workers", "1", "--out", str(out), "--quiet"],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    return profile, json.loads((out / "monte_carlo.json").read_text())


def test_record_holds_every_plant_and_corner(evaluation) -> None:
    profile, record = evaluation
    assert record["plants"] == 6 and record["corners"] == 4
    assert record["profile"]["name"] == "gain_and_delay"
    for summary in record["controllers"].values():
        for scenario in ("step", "variable_periodic_step", "constant_periodic_step"):
            rows = summary["scenarios"][scenario]["per_plant"]
            assert len(rows["iae"]) == 10
            rate = summary["scenarios"][scenario]["criteria_pass_rate"]
            assert rate == pytest.approx(sum(rows["meets_criteria"]) / 10)
        assert len(summary["corner_certificates"]) == 4


def test_corner_certificates_are_the_certificates_of_the_corners(evaluation) -> None:
    profile, record = evaluation
    corners = load_profile(profile).corners()
    rows = record["controllers"]["lqr"]["corner_certificates"]
    for corner, row in zip(corners, rows):
        cert = certify(load_policy("lqr"), model=corner.perturb(MODEL), theta_ref_deg=20.0,
                       delay_samples=int(corner.actuator.input_delay_samples))
        assert row["spectral_radius"] == pytest.approx(cert.spectral_radius, abs=1e-12)
        assert row["stable"] == cert.stable


def test_worst_plant_replays_and_margins_are_cross_checked(evaluation) -> None:
    _, record = evaluation
    s200 = record["controllers"]["S200"]
    worst = s200["worst_plant"]
    if not worst["corner"]:
        assert worst["replay"].endswith(f"--profile-seed {11 + worst['index']}")
    m = s200["nominal_margins"]
    assert m["gain_margin_db"] == pytest.approx(0.943, abs=0.01)
    assert m["python_control"]["gain_margin_db"] == pytest.approx(m["gain_margin_db"], abs=0.05)
    assert m["meets_goal"] is False and record["controllers"]["lqr"]["nominal_margins"][
        "meets_goal"] is True


def test_robust_best_neural_follows_the_robust_goal() -> None:
    def summary(met: bool, rate: float, fraction: float, iae: float,
                worst: float | None = 2.6) -> dict:
        scen = {"step": {"criteria_pass_rate": rate, "iae": {"median": iae}}}
        return {"robust_goal": {"met": met, "worst_scenario_fraction": fraction},
                "scenarios": scen, "worst_plant": {"slowest_plateau_s": worst}}

    kinds = {"A": "mlp_specialized", "B": "mlp_specialized", "lqr": "lqr"}
    record = {"controllers": {"A": summary(True, 1.0, 1.0, 20.0),
                              "B": summary(True, 1.0, 1.0, 10.0),
                              "lqr": summary(True, 1.0, 1.0, 1.0)}}
    assert robust_best_neural(record, kinds)[0] == "B"
    record["controllers"]["B"] = summary(False, 0.9, 0.95, 5.0)
    assert robust_best_neural(record, kinds)[0] == "A"
    record["controllers"]["A"] = summary(False, 0.8, 0.99, 5.0)
    best, rule = robust_best_neural(record, kinds)
    assert best == "B" and "no neural controller meets" in rule
    # a tie on both shares: the faster worst plant, and a plateau that never settles is slowest
    record["controllers"]["A"] = summary(False, 0.9, 0.95, 5.0, worst=2.55)
    record["controllers"]["B"] = summary(False, 0.9, 0.95, 5.0, worst=2.57)
    assert robust_best_neural(record, kinds)[0] == "A"
    record["controllers"]["A"] = summary(False, 0.9, 0.95, 5.0, worst=None)
    assert robust_best_neural(record, kinds)[0] == "B"
