"""The shipped robust controller's Monte-Carlo figures, recomputed from its exported ONNX.

`rfl robustness --monte-carlo` evaluates R200 with the batched loop and the project's own
reader of the ONNX weights (BatchPolicy). Here every sampled plant's runs are recomputed with
onnxruntime running the exported graph (an independent reader), one plant at a time through
the serial closed loop, and the figures the report quotes are compared.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import onnxruntime as ort
import pytest

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import load_policy
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.profile import load_profile
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import PAPER_SCENARIOS, load_scenario
from rfl_reference.tracking.criteria import ROBUST_GOAL
from rfl_reference.tracking.metrics import compute_metrics

RFL = [sys.executable, "-m", "rfl_msgs_tools.cli.main"]
MODEL = load_model_file(paper_model_path())
PLANTS, SEED = 3, 5


class OrtController:
    """The exported graph under onnxruntime: one regressor vector in, one voltage out."""

    def __init__(self, onnx_path: str) -> None:
        self.session = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
        self.name = self.session.get_inputs()[0].name

    def __call__(self, phi: np.ndarray) -> float:
        x = np.asarray(phi, dtype=np.float64).reshape(1, -1)
        return float(self.session.run(None, {self.name: x})[0].reshape(-1)[0])


@pytest.fixture(scope="module")
def record(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("r200")
    run = subprocess.run([*RFL, "robustness", "--controllers", "R200", "--monte-carlo",
                          str(PLANTS), "--profile", "uncertain", "--seed", str(SEED),
                          "--workers", "1", "--out", str(out), "--quiet"],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    return json.loads((out / "monte_carlo.json").read_text())["controllers"]["R200"]


def test_r200_monte_carlo_figures_recomputed_with_onnxruntime(record: dict) -> None:
    policy = load_policy("R200")
    controller = OrtController(str(policy.onnx_path))
    profile = load_profile("uncertain")
    for name in PAPER_SCENARIOS:
        rows = record["scenarios"][name]["per_plant"]
        scenario = load_scenario(name)
        for i in range(PLANTS):
            _, spec = profile.realise(MODEL, SEED + i)  # plant i of the Monte-Carlo
            run = simulate_closed_loop(PlantSimulator.from_spec(spec), controller,
                                       policy.regressor, scenario)
            m = compute_metrics(run.t_s, run.theta_deg, run.alpha_deg, run.ref_deg, MODEL.dt)
            assert rows["iae"][i] == pytest.approx(m.iae, rel=1e-9), (name, i)
            assert rows["meets_criteria"][i] == bool(m.meets_criteria["all"]), (name, i)
            times = [s.settling_time_s for s in m.steps]
            in_goal = all(t is not None and t <= ROBUST_GOAL["settling_time_s"]
                          and s.overshoot_pct <= ROBUST_GOAL["overshoot_pct"]
                          for t, s in zip(times, m.steps))
            assert rows["in_robust_goal"][i] == in_goal, (name, i)
            slowest = math.inf if None in times else max(times)
            assert rows["settling_time_s"][i] == pytest.approx(slowest, abs=1e-9), (name, i)
