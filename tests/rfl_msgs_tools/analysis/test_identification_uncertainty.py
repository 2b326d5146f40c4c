"""The covariance of the identified model: calibrated against many noise seeds of one plant."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.signal import lfilter

from rfl_inverse_controller.training.data import pseudo_random_square_voltage
from rfl_msgs_tools.analysis.identification import IdentificationError, identify
from rfl_msgs_tools.analysis.identification.covariance import (
    bartlett_long_run,
    sandwich_covariance,
)
from rfl_msgs_tools.analysis.identification.uncertainty import z_value
from rfl_plant_sim.plant.batch import BatchPlant, PlantSpec
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.parametric import modal_model

MODEL = load_model_file(paper_model_path())
NOISE_DEG = 0.01
RUNS = 100
SECONDS = 20.0


def true_quantities(model) -> dict[str, float]:
    """What the identified intervals must cover, from the plant model's own modes."""
    lam, V = np.linalg.eig(model.A)
    W = np.linalg.inv(V)
    pair = lam[np.argmax(lam.imag)]
    wn = abs(pair)
    real = sorted([i for i in range(lam.size) if abs(lam[i].imag) < 1e-9],
                  key=lambda i: abs(lam[i]))
    slow, motor = real[0], real[1]
    residue = (model.C @ V[:, slow]) * (W[slow] @ model.B[:, 0])
    dc = model.dc_gain()
    return {
        "flex_natural_frequency_rad_s": wn, "flex_natural_frequency_hz": wn / (2 * math.pi),
        "flex_damping_ratio": -pair.real / wn, "flex_sigma_rad_s": pair.real,
        "flex_omega_rad_s": pair.imag, "slow_pole_rad_s": lam[slow].real,
        "motor_velocity_gain_deg_s_per_v": residue[0].real, "motor_pole_rad_s": lam[motor].real,
        "motor_time_constant_s": -1.0 / lam[motor].real, "dc_gain_theta_deg_per_v": dc[0],
        "dc_gain_alpha_deg_per_v": dc[1],
    }


def noisy_records(runs: int, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """The plant simulator, one plant per noise seed, all driven by one excitation."""
    u = pseudo_random_square_voltage(seconds, MODEL.dt, seed=0)
    plants = BatchPlant([PlantSpec(MODEL, noise_seed=1000 + i, theta_noise_std_deg=NOISE_DEG,
                                   alpha_noise_std_deg=NOISE_DEG) for i in range(runs)])
    Y = np.empty((u.size, runs, 2))
    for k in range(u.size):
        Y[k] = plants.measure()[0]
        plants.step(np.full(runs, u[k]))
    return u, Y


@pytest.fixture(scope="module")
def calibration() -> dict[str, dict[str, np.ndarray]]:
    u, Y = noisy_records(RUNS, SECONDS)
    out: dict[str, dict[str, list]] = {}
    for i in range(RUNS):
        unc = identify(u, Y[:, i], MODEL.dt, orders=[4], horizon=20).selected.uncertainty
        assert unc is not None and unc.confidence == 0.95
        rows = {**unc.quantities, **{f"fit_{k}": v for k, v in unc.fit_free_run_pct.items()}}
        for name, q in rows.items():
            entry = out.setdefault(name, {"value": [], "std": [], "low": [], "high": []})
            for key in entry:
                entry[key].append(getattr(q, key))
    return {name: {k: np.array(v) for k, v in e.items()} for name, e in out.items()}


def test_reported_spread_matches_the_spread_over_noise_seeds(calibration) -> None:
    names = [*true_quantities(MODEL), "fit_theta", "fit_alpha"]
    for name in names:
        q = calibration[name]
        ratio = np.std(q["value"], ddof=1) / np.mean(q["std"])
        assert 1 / 1.5 <= ratio <= 1.5, (name, ratio)


def test_95_percent_intervals_cover_the_true_plant(calibration) -> None:
    for name, truth in true_quantities(MODEL).items():
        q = calibration[name]
        inside = np.mean((q["low"] <= truth) & (truth <= q["high"]))
        assert 0.90 <= inside <= 0.995, (name, inside)
    for name in ("fit_theta", "fit_alpha"):  # the fit's target: its mean over repeats
        q = calibration[name]
        target = np.mean(q["value"])
        inside = np.mean((q["low"] <= target) & (target <= q["high"]))
        assert 0.90 <= inside <= 0.995, (name, inside)


@pytest.fixture(scope="module")
def one_run():
    u, Y = noisy_records(1, 30.0)
    return u, Y[:, 0]


@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_uncertainty_parameters_give_back_the_identified_model(one_run, method) -> None:
    u, y = one_run
    sel = identify(u, y, MODEL.dt, orders=[4], discretization=method).selected
    unc = sel.uncertainty
    rebuilt = modal_model(unc.structure, unc.values, unc.dt, unc.discretization)
    assert unc.discretization == method
    np.testing.assert_allclose(rebuilt.A, sel.model.A, atol=1e-6)
    np.testing.assert_allclose(rebuilt.B, sel.model.B, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(rebuilt.C, sel.model.C, atol=1e-12)
    assert unc.covariance.shape == (12, 12)
    assert np.all(np.linalg.eigvalsh(unc.covariance) > -1e-12 * np.max(unc.covariance))
    # white measurement noise: the sandwich is the textbook form
    np.testing.assert_allclose(unc.naive_std_ratio, 1.0, atol=0.15)
    assert unc.white_lag <= 3 and unc.free_run_std.shape == sel.y_val.shape


def test_confidence_scales_the_intervals_and_none_skips_them(one_run) -> None:
    u, y = one_run
    r95 = identify(u, y, MODEL.dt, orders=[4])
    r99 = identify(u, y, MODEL.dt, orders=[4], confidence=0.99)
    q95 = r95.selected.uncertainty.quantities["flex_natural_frequency_hz"]
    q99 = r99.selected.uncertainty.quantities["flex_natural_frequency_hz"]
    assert q99.std == pytest.approx(q95.std)
    assert (q99.high - q99.low) / (q95.high - q95.low) == pytest.approx(
        z_value(0.99) / 1.959964, rel=1e-6)
    assert identify(u, y, MODEL.dt, orders=[4], confidence=None).selected.uncertainty is None
    for bad in (0.0, 1.0, 1.5, True):
        with pytest.raises(IdentificationError, match="confidence must be in"):
            identify(u, y, MODEL.dt, orders=[4], confidence=bad)


def test_uncertainty_is_json_ready_and_only_on_the_selected_order(one_run) -> None:
    u, y = one_run
    result = identify(u, y, MODEL.dt, orders=[3, 4])
    data = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    by_n = {o["n"]: o for o in data["orders"]}
    assert by_n[3]["uncertainty"] is None
    unc = by_n[result.selected_order]["uncertainty"]
    f = unc["quantities"]["flex_natural_frequency_hz"]
    assert f["low"] < f["value"] < f["high"] and f["unit"] == "Hz"
    assert set(unc["parameters"]) == {"pole0", "sigma1", "omega1", "pole3", *(
        f"C_{o}_{j}" for o in ("theta", "alpha") for j in range(4))}


def test_bartlett_long_run_equals_the_direct_sum() -> None:
    rng = np.random.default_rng(1)
    G = rng.standard_normal((500, 3)).cumsum(axis=0) * 0.01 + rng.standard_normal((500, 3))
    lag = 17
    direct = G.T @ G
    for j in range(1, lag + 1):
        gamma = G[j:].T @ G[:-j]
        direct += (1 - j / (lag + 1)) * (gamma + gamma.T)
    np.testing.assert_allclose(bartlett_long_run(G, lag), direct, rtol=1e-10, atol=1e-9)


def test_newey_west_keeps_coloured_residuals_honest() -> None:
    """Least squares with AR(1) errors (rho 0.95) and smooth regressors: the textbook
    ``s^2 (X^T X)^-1`` is over-confident by a factor of several; the sandwich is not.
    """
    rng = np.random.default_rng(7)
    N, reps, rho = 2000, 300, 0.95
    t = np.arange(N)
    X = np.column_stack([np.sin(2 * np.pi * t / 400), np.cos(2 * np.pi * t / 150)])
    est, naive, sandwich = [], [], []
    for _ in range(reps):
        e = lfilter([1.0], [1.0, -rho], rng.standard_normal(2 * N))
        # two "outputs": the regression repeated on two independent error halves
        y = np.concatenate([X @ [1.0, 2.0] + e[:N], X @ [1.0, 2.0] + e[N:]])
        J = -np.vstack([X, X])
        beta = np.linalg.lstsq(-J, y, rcond=None)[0]
        r = y + J @ beta
        c = sandwich_covariance(J, r)
        est.append(beta)
        naive.append(np.sqrt(np.diag(c.naive)))
        sandwich.append(np.sqrt(np.diag(c.covariance)))
    spread = np.std(est, axis=0, ddof=1)
    assert np.all(spread / np.mean(naive, axis=0) > 3.0)
    ratio = spread / np.mean(sandwich, axis=0)
    assert np.all((ratio > 1 / 1.5) & (ratio < 1.5)), ratio


def test_delta_method_agrees_with_sampling_the_normal(one_run) -> None:
    """The maps from parameters to quantities are close to linear over the covariance: the
    spread of 3000 draws from the normal matches the delta method's std within 5 %.
    """
    from rfl_msgs_tools.analysis.identification.uncertainty import model_quantities

    u, y = one_run
    unc = identify(u, y, MODEL.dt, orders=[4]).selected.uncertainty
    f = model_quantities(unc.structure, unc.dt, unc.discretization, unc.values)
    draws = np.random.default_rng(2).multivariate_normal(unc.values, unc.covariance, 3000)
    rows = [f(v) for v in draws]
    for name in true_quantities(MODEL):
        spread = np.std([r[name] for r in rows], ddof=1)
        assert spread == pytest.approx(unc.quantities[name].std, rel=0.05), name


@pytest.mark.parametrize("order", [2, 3])
def test_lower_orders_report_what_their_structure_has(one_run, order) -> None:
    """An under-modelled order still gets its covariance; the quantities its structure lacks
    are left out, and the summary, the JSON and the profile take that.
    """
    from rfl_msgs_tools.analysis.identification.profile import identified_profile
    from rfl_msgs_tools.present.identification import uncertainty_lines

    u, y = one_run
    result = identify(u, y, MODEL.dt, orders=[order])
    unc = result.selected.uncertainty
    reals = unc.structure.count("real")
    assert ("motor_pole_rad_s" in unc.quantities) == (reals >= 2)
    assert ("flex_damping_ratio" in unc.quantities) == ("pair" in unc.structure)
    assert all(np.isfinite(q.std) for q in unc.quantities.values())
    json.dumps(result.to_dict(), allow_nan=False)
    lines = uncertainty_lines(result)
    assert lines[0].startswith(f"order {order}, 95 % intervals") and "DC gain" in lines[-4]
    assert identified_profile(result).model.parameters.mean.structure == unc.structure
