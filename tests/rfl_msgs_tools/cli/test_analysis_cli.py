"""The analysis commands through `rfl` on bags: identify, bibo, metrics, campaign, report."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import lfilter

from rfl_msgs_tools.bag import read_run, record_to_bag
from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.plant.model import load_model_file, paper_model_path

RFL = [sys.executable, "-m", "rfl_msgs_tools.cli.main"]
MODEL = load_model_file(paper_model_path())


def rfl(*args: str) -> subprocess.CompletedProcess[str]:
    result = subprocess.run([*RFL, *args], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return result


def test_identify_an_unseen_bag_reaches_the_targets(tmp_path) -> None:
    """120 s, pseudo-random square voltage, 0.01 deg noise, a seed used nowhere else."""
    bag = tmp_path / "ident"
    rfl("excite", "--seconds", "120", "--noise-deg", "0.01", "--seed", "90210", "--out", str(bag))
    out = tmp_path / "ident.json"
    model_out = tmp_path / "model.yaml"
    rfl("identify", str(bag), "--json", str(out), "--model-out", str(model_out),
        "--plot", str(tmp_path / "ident.png"))
    data = json.loads(out.read_text())
    assert data["selected_order"] == 4
    o4 = next(o for o in data["orders"] if o["n"] == 4)
    assert o4["fit_free_run_pct"]["theta"] >= 99.0
    assert o4["fit_free_run_pct"]["alpha"] >= 90.0
    poles = np.array([complex(re, im) for re, im in o4["poles"]])
    for true in MODEL.poles():
        nearest = poles[np.argmin(np.abs(poles - true))]
        assert abs(nearest - true) / max(abs(true), 0.2) < 0.01
    assert o4["dc_gain"][0] == pytest.approx(MODEL.dc_gain()[0], rel=0.01)
    lower = {o["n"]: o["fit_free_run_pct"]["theta"] for o in data["orders"]}
    assert lower[2] < lower[4] - 0.5 and lower[3] < lower[4] - 0.5
    # The model file closes the loop: the plant accepts it and it has the plant's poles.
    identified = load_model_file(model_out)
    assert identified.discretization == "euler"
    assert np.sort_complex(identified.poles()) == pytest.approx(
        np.sort_complex(MODEL.poles()), rel=0.01, abs=0.01)
    assert (tmp_path / "ident.png").stat().st_size > 10_000


def test_identify_profile_out_feeds_sim_and_the_monte_carlo(tmp_path) -> None:
    """The profile written from a bag: it loads, `rfl sim` runs on it, its Monte-Carlo plants
    spread as its covariance says, and `rfl robustness --monte-carlo` evaluates over it.
    """
    from scipy.stats import chi2

    from rfl_msgs_tools.analysis.robustness.monte_carlo import sample_plants
    from rfl_plant_sim.plant.parametric import ModalNormal
    from rfl_plant_sim.plant.profile import load_profile

    bag = tmp_path / "ident"
    rfl("excite", "--seconds", "30", "--noise-deg", "0.01", "--seed", "4711", "--out", str(bag))
    out, prof_path = tmp_path / "ident.json", tmp_path / "rig.yaml"
    run = rfl("identify", str(bag), "--orders", "4", "--json", str(out), "--confidence", "0.9",
              "--profile-out", str(prof_path), "--plot", str(tmp_path / "ident.png"))
    assert "90 % intervals" in run.stdout and "flexible mode" in run.stdout
    unc = json.loads(out.read_text())["orders"][0]["uncertainty"]
    assert unc["confidence"] == 0.9
    f = unc["quantities"]["flex_natural_frequency_rad_s"]
    lam = np.linalg.eigvals(MODEL.A)
    true_wn = abs(lam[np.argmax(lam.imag)])
    assert f["low"] - 3 * f["std"] < true_wn < f["high"] + 3 * f["std"]

    profile = load_profile(prof_path)
    normal = profile.model.parameters
    assert isinstance(normal, ModalNormal) and normal.confidence == 0.99
    assert list(normal.mean.values) == pytest.approx(
        [p["value"] for p in unc["parameters"].values()], rel=1e-12)
    assert np.array(normal.covariance) == pytest.approx(np.array(unc["covariance"]), rel=1e-12)
    assert profile.sensors.alpha_noise_std_deg == pytest.approx(0.01, rel=0.1)

    # the Monte-Carlo's plants: their parameters spread as the covariance (inside 99 %)
    plants = sample_plants(profile, 1500, seed=0, corners=False)
    X = np.array([p.model.parameters.values for p in plants.profiles])
    d = X.shape[1]
    q = chi2.ppf(0.99, d)
    shrink = chi2.cdf(q, d + 2) / chi2.cdf(q, d)
    ratio = np.std(X, axis=0, ddof=1) / np.sqrt(np.diag(normal.matrix) * shrink)
    np.testing.assert_allclose(ratio, 1.0, atol=0.08)

    sim = tmp_path / "sim.npz"
    run = rfl("sim", "--controller", "lqr", "--scenario", "step", "--duration", "2",
              "--profile", str(prof_path), "--profile-seed", "3", "--out", str(sim))
    assert "plant profile 'rig'" in run.stderr and "model.parameters=[" in run.stderr
    assert np.load(sim)["theta_deg"].size == 1000
    mc = tmp_path / "mc"
    rfl("robustness", "--monte-carlo", "1", "--controllers", "lqr", "--profile", str(prof_path),
        "--workers", "1", "--out", str(mc), "--no-plots", "--quiet")
    record = json.loads((mc / "monte_carlo.json").read_text())
    assert record["plants"] == 1 and record["corners"] == 2 * d
    assert "parameters" in record["profile"]["model"]


def _record(t: np.ndarray, theta: np.ndarray, ref: np.ndarray) -> RunRecord:
    zeros = np.zeros_like(t)
    return RunRecord(t, theta, zeros, zeros, zeros, zeros, zeros, ref)


def test_bibo_recovers_the_papers_eq20(tmp_path) -> None:
    dt = 0.002
    t = np.arange(10_000) * dt
    ref = np.where(t >= 1.0, 20.0, 0.0)
    theta = lfilter([0.0, 0.0002971], [1.0, -1.966, 0.9667], ref)
    theta += np.random.default_rng(4).normal(0.0, 0.01, t.size)
    bag = record_to_bag(_record(t, theta, ref), tmp_path / "eq20")
    out = tmp_path / "bibo.json"
    rfl("bibo", str(bag), "--json", str(out), "--plot", str(tmp_path / "poles.png"))
    data = json.loads(out.read_text())
    poles = sorted((complex(re, im) for re, im in data["poles"]), key=lambda p: p.imag)
    expected = [0.9830 - 0.0203j, 0.9830 + 0.0203j]
    for got, want in zip(poles, expected):
        assert abs(got - want) < 2e-3
    assert data["bibo_stable"] is True and data["fit_pct"] > 95


def _independent_metrics(t, theta, alpha, ref, dt):
    """The metrics of docs/metrics.md for one step, from scratch (no project code)."""
    e = ref - theta
    k0 = int(np.argmax(np.abs(np.diff(ref)) > 0)) + 1
    r_final, step = ref[-1], ref[-1] - ref[k0 - 1]
    after = theta[k0:]
    outside = np.nonzero(np.abs(after - r_final) > 0.02 * abs(step))[0]
    settling = 0.0 if outside.size == 0 else (outside[-1] + 1) * dt
    return {
        "rmse_deg": float(np.sqrt(np.mean(e**2))),
        "iae": float(np.sum(np.abs(e)) * dt),
        "itae": float(np.sum(t * np.abs(e)) * dt),
        "overshoot_pct": float(
            max(0.0, 100 * np.max(np.sign(step) * (after - r_final)) / abs(step))),
        "settling_time_s": float(settling),
        "ess_deg": float(np.mean(e[-int(round(1.0 / dt)):])),
        "alpha_peak_deg": float(np.max(np.abs(alpha))),
    }


@pytest.mark.graph
def test_metrics_agree_with_an_independent_computation(tmp_path) -> None:
    bag = tmp_path / "pid"
    rfl("hil", "--controller", "lqr", "--scenario", "step", "--out", str(bag))
    out = tmp_path / "m.json"
    rfl("metrics", str(bag), "--json", str(out))
    ours = json.loads(out.read_text())
    run = read_run(bag)
    ref = _independent_metrics(run.t_s, run.theta_deg, run.alpha_deg, run.ref_deg, 0.002)
    for key in ("rmse_deg", "iae", "itae", "alpha_peak_deg"):
        assert ours[key] == pytest.approx(ref[key], rel=0.01), key
    assert ours["overshoot_pct"] == pytest.approx(ref["overshoot_pct"], abs=0.01)
    assert abs(ours["settling_time_s"] - ref["settling_time_s"]) <= 2 * 0.002
    assert ours["ess_deg"] == pytest.approx(ref["ess_deg"], abs=1e-6)


@pytest.mark.graph
def test_identify_reports_the_sensors_and_actuator_of_a_profiled_rig(tmp_path) -> None:
    """`rfl excite --profile` of a rig with a 2-sample delay, an encoder on theta and a noisy
    alpha; `rfl identify` finds them (JSON, summary) and writes them into the profile.
    """
    from rfl_plant_sim.plant.profile import load_profile

    rig = tmp_path / "rig_truth.yaml"
    rig.write_text("name: rig_truth\ndescription: test rig\nactuator:\n"
                   "  input_delay_samples: 2\nsensors:\n"
                   "  theta_quantization_deg: 0.087890625\n  alpha_noise_std_deg: 0.02\n")
    bag = tmp_path / "rig_bag"
    run = rfl("excite", "--seconds", "10", "--profile", str(rig), "--seed", "8", "--out",
              str(bag))
    assert "profile 'rig_truth'" in run.stdout
    out, prof = tmp_path / "rig.json", tmp_path / "rig.yaml"
    run = rfl("identify", str(bag), "--orders", "4", "--json", str(out),
              "--profile-out", str(prof))
    assert "input delay: 2 samples (95 % set {2}" in run.stdout
    assert "theta sensor: quantisation step 0.0878906" in run.stdout
    fx = json.loads(out.read_text())["effects"]
    assert fx["input_delay"]["samples"] == 2
    assert fx["sensors"]["theta"]["quantisation"]["step_deg"] == pytest.approx(0.087890625)
    assert not fx["sensors"]["alpha"]["quantisation"]["detected"]
    noise = fx["sensors"]["alpha"]["noise"]
    assert abs(noise["std_deg"] - 0.02) <= 3 * noise["std_std_deg"]
    profile = load_profile(prof)
    assert profile.actuator.input_delay_samples == 2
    assert profile.sensors.theta_quantization_deg == pytest.approx(0.087890625)
    assert profile.sensors.alpha_noise_std_deg == pytest.approx(noise["std_deg"])
