"""The campaign's ``best_neural`` meets the nominal goal on the step and the variable periodic
step, measured from its own bags by an independent computation (the bags read with ``mcap`` +
``mcap_ros2``, the metrics of docs/metrics.md written from scratch here, no project metric code).

The LQR it is compared with runs offline, as ``rfl sim`` runs it: a lock-step run through the
graph equals the offline loop (tests/graph/test_lockstep_neural.py), and three runs fewer keep
this test short. For the same reason the 61 s constant periodic step, the longest scenario,
is left to the offline check of the shipped S200 on every scenario
(tests/rfl_inverse_controller/training/test_specialized.py).
"""

from __future__ import annotations

import glob
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import load_policy
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import load_scenario

pytestmark = [pytest.mark.graph, pytest.mark.slow]


DT = 0.002
SCENARIOS = ("step", "variable_periodic_step")


def _read(bag: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """θ, α (deg) per plant sample and θ_ref (deg) at those samples' stamps."""
    states: dict[int, tuple[float, float]] = {}
    refs: dict[int, float] = {}
    (path,) = glob.glob(str(bag / "*.mcap"))
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, msg in reader.iter_decoded_messages(
                topics=["/rfl/joint_states", "/rfl/reference"]):
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if channel.topic == "/rfl/joint_states":
                states[stamp] = (np.degrees(msg.position[0]), np.degrees(msg.position[1]))
            else:
                refs[stamp] = np.degrees(msg.position[0])
    stamps = sorted(states)
    assert np.all(np.diff(stamps) == 2_000_000)  # one sample every 2 ms, none missing
    theta = np.array([states[s][0] for s in stamps])
    alpha = np.array([states[s][1] for s in stamps])
    ref = np.array([refs[s] for s in stamps])  # KeyError = a sample without its reference
    return theta, alpha, ref


def _goal_metrics(theta: np.ndarray, alpha: np.ndarray, ref: np.ndarray) -> dict:
    """Per plateau after each reference step: ±2 % settling, overshoot, e_ss (last 1 s)."""
    starts = list(np.flatnonzero(np.diff(ref) != 0) + 1)
    ends = starts[1:] + [ref.size]
    plateaus = []
    for k0, k1 in zip(starts, ends):
        r, step = ref[k0], ref[k0] - ref[k0 - 1]
        seg = theta[k0:k1]
        out = np.flatnonzero(np.abs(seg - r) > 0.02 * abs(step))
        plateaus.append({
            "settling_s": 0.0 if out.size == 0 else (out[-1] + 1) * DT,
            "settled": out.size == 0 or out[-1] + 1 < seg.size,
            "overshoot_pct": max(0.0, 100.0 * np.max(np.sign(step) * (seg - r)) / abs(step)),
            "ess_deg": float(np.mean(r - seg[-int(round(1.0 / DT)):])),
        })
    return {"plateaus": plateaus, "alpha_peak_deg": float(np.max(np.abs(alpha))),
            "iae": float(np.sum(np.abs(ref - theta)) * DT)}


def _offline_lqr(scenario: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """θ, α, θ_ref (deg) of the shipped LQR on ``scenario``, offline."""
    policy = load_policy("lqr")
    rec = simulate_closed_loop(PlantSimulator(load_model_file(paper_model_path())), policy,
                               policy.regressor, load_scenario(scenario))
    return rec.theta_deg, rec.alpha_deg, rec.ref_deg


@pytest.mark.timeout(1800)  # four lock-step runs and their analyses: minutes on a loaded host
def test_campaign_best_neural_meets_the_goal_from_its_bags(tmp_path: Path) -> None:
    out = tmp_path / "campaign"
    subprocess.run([sys.executable, "-m", "rfl_msgs_tools.cli.main", "campaign", "--out", str(out),
                    "--controllers", "P50", "S200", "--scenarios", *SCENARIOS],
                   check=True, timeout=1700, capture_output=True)
    campaign = json.loads((out / "campaign.json").read_text())
    best = campaign["best_neural"]
    assert best == "S200", campaign["goal"]["checks"]
    assert campaign["goal"]["met"] == ["S200"]  # P50 misses the 2 s on one plateau
    for scenario in SCENARIOS:
        mine = _goal_metrics(*_read(out / best / scenario / "bag"))
        lqr = _goal_metrics(*_offline_lqr(scenario))
        for p in mine["plateaus"]:
            assert p["settled"] and p["settling_s"] <= 2.0, (scenario, p)
            assert p["overshoot_pct"] <= 2.0, (scenario, p)
            assert abs(p["ess_deg"]) <= 0.2, (scenario, p)
        assert mine["alpha_peak_deg"] < 8.6
        assert mine["iae"] <= 1.3 * lqr["iae"]
    # P50, measured the same way, misses exactly the plateaus the campaign says it misses
    # (-10 -> 20 deg in 2.054 s and 15 -> -15 deg in 2.006 s)
    p50 = _goal_metrics(*_read(out / "P50" / "variable_periodic_step" / "bag"))
    (run,) = [r for r in campaign["runs"]
              if r["controller"] == "P50" and r["scenario"] == "variable_periodic_step"]
    slow = [i for i, p in enumerate(p50["plateaus"]) if p["settling_s"] > 2.0]
    assert slow == [i for i, st in enumerate(run["metrics"]["steps"])
                    if st["settling_time_s"] > 2.0] == [2, 5]
    assert campaign["goal"]["checks"]["P50"]["variable_periodic_step"]["settling"] is False
