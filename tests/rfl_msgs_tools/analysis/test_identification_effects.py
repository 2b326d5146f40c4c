"""Sensors and actuator from bags of plants with known effects (the plant profiles make them),
read back through the bag reader as ``rfl identify`` reads them.
"""

from __future__ import annotations

import numpy as np
import pytest

from rfl_inverse_controller.training.data import (
    pseudo_random_square_voltage,
    spec_open_loop_record,
)
from rfl_msgs_tools.analysis.identification import identify
from rfl_msgs_tools.analysis.identification.effects import record_effects
from rfl_msgs_tools.analysis.identification.sensors import quantisation_step
from rfl_msgs_tools.analysis.identification.uncertainty import z_value
from rfl_msgs_tools.bag import read_run, record_to_bag
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.profile import (
    ActuatorSection,
    ModelSection,
    PlantProfile,
    SensorSection,
)

MODEL = load_model_file(paper_model_path())
Z = 3.0  # the assertions' width, in reported standard deviations


def bag_of(tmp_path, u: np.ndarray, seed: int = 5, model: ModelSection | None = None,
           **effects) -> object:
    """A bag of the paper plant (scaled by ``model``) with ``effects`` (profile fields), read
    back.
    """
    sensors = {k: v for k, v in effects.items() if k in SensorSection.__dataclass_fields__}
    actuator = {k: v for k, v in effects.items() if k in ActuatorSection.__dataclass_fields__}
    profile = PlantProfile(name="known", description="test", model=model or ModelSection(),
                           sensors=SensorSection(**sensors), actuator=ActuatorSection(**actuator))
    _, spec = profile.realise(MODEL, seed)
    path = record_to_bag(spec_open_loop_record(spec, u), tmp_path / "bag", compression="none")
    return read_run(path)


def effects_of(record, **kwargs):
    y = np.column_stack([record.theta_deg, record.alpha_deg])[:-1]
    result = identify(record.applied_v[:-1], y, MODEL.dt, orders=[4], horizon=20)
    return record_effects(result, record, **kwargs)


def test_quantisation_and_noise_recovered(tmp_path) -> None:
    q_theta, q_alpha, sigma_alpha = 360 / 4096, 20 / 2 ** 16, 0.01
    u = pseudo_random_square_voltage(10.0, MODEL.dt, seed=1)
    record = bag_of(tmp_path, u, theta_quantization_deg=q_theta,
                    alpha_quantization_deg=q_alpha, alpha_noise_std_deg=sigma_alpha)
    fx = effects_of(record, max_passes=0)
    for ch, q in (("theta", q_theta), ("alpha", q_alpha)):
        est = fx.quantisation[ch]
        assert est.detected, est.reason
        assert abs(est.step_deg - q) <= Z * est.std_deg + 1e-9 * q
    a = fx.noise["alpha"]
    assert abs(a.std_deg - sigma_alpha) <= Z * a.std_std_deg
    t = fx.noise["theta"]  # an encoder: no noise below its rounding
    assert t.std_deg < 0.05 * q_theta and t.upper_deg < 0.1 * q_theta
    sensors, _ = fx.profile_sections()
    assert sensors["theta_quantization_deg"] == pytest.approx(q_theta, rel=1e-9)
    assert sensors["alpha_noise_std_deg"] == pytest.approx(sigma_alpha, rel=0.05)


def test_continuous_channel_says_none_detected() -> None:
    rng = np.random.default_rng(0)
    est = quantisation_step(np.cumsum(rng.normal(size=5000)) * 0.01)
    assert not est.detected and est.reason.startswith("none detected")
    grid = quantisation_step(0.3 + 0.05 * np.round(rng.normal(size=5000) * 40))
    assert grid.detected and grid.step_deg == pytest.approx(0.05, rel=1e-9)


def test_noise_and_delay_recovered(tmp_path) -> None:
    u = pseudo_random_square_voltage(10.0, MODEL.dt, seed=2)
    record = bag_of(tmp_path, u, theta_noise_std_deg=0.02, alpha_noise_std_deg=0.005,
                    input_delay_samples=3)
    fx = effects_of(record)
    assert fx.passes == 0 and fx.converged  # no deadzone, no friction: no pass
    assert fx.actuator.deadzone_high_v <= 0.005 and abs(fx.actuator.friction_v) < 0.005
    for ch, sigma in (("theta", 0.02), ("alpha", 0.005)):
        n = fx.noise[ch]
        assert abs(n.std_deg - sigma) <= Z * n.std_std_deg, (ch, n)
        assert not fx.quantisation[ch].detected
    assert fx.delay is not None and fx.delay.samples == 3 and 3 in fx.delay.confidence_set
    assert fx.delay.confidence_set == (3,)
    _, actuator = fx.profile_sections()
    assert actuator == {"input_delay_samples": 3}  # the negligible effects stay nominal


@pytest.mark.parametrize("field,true", [("coulomb_friction_v", 0.1), ("deadzone_v", 0.2)])
def test_friction_and_deadzone_recovered(tmp_path, field, true) -> None:
    u = pseudo_random_square_voltage(10.0, MODEL.dt, seed=3)
    record = bag_of(tmp_path, u, theta_noise_std_deg=0.01, alpha_noise_std_deg=0.01,
                    **{field: true})
    fx = effects_of(record)
    a = fx.actuator
    assert a.deadzone_identifiable and a.friction_identifiable
    dz_true = true if field == "deadzone_v" else 0.0
    fc_true = true if field == "coulomb_friction_v" else 0.0
    assert a.deadzone_low_v - 0.005 <= dz_true <= a.deadzone_high_v + 0.005  # grid 0.005 V
    assert abs(a.friction_v - fc_true) <= Z * a.friction_std_v
    _, actuator = fx.profile_sections()
    written = actuator[field]  # a uniform over the interval, or its one value
    low, high = (written, written) if isinstance(written, float) else (written.low, written.high)
    assert low - 0.005 <= true <= high + 0.005


def test_a_coarse_encoder_does_not_invent_a_friction(tmp_path) -> None:
    """A friction-free plant with a 0.15 V deadzone, read by a 2048-count encoder: the linear
    model trades with the friction there, and the 95 % intervals (the friction's from its
    profile, the model identified again at each value) hold the truth. The first estimate, on
    the model identified with the deadzone in it, is a 0.105 V deadzone and a 0.13 V friction.
    The input delay, through the identified deadzone, is one delay: the truth.
    """
    u = pseudo_random_square_voltage(20.0, MODEL.dt, seed=3)
    record = bag_of(tmp_path, u, deadzone_v=0.15, theta_quantization_deg=360 / 2048,
                    alpha_noise_std_deg=0.03)
    fx = effects_of(record)
    assert fx.history[0][0] < 0.11 and fx.history[0][1] > 0.1
    a = fx.actuator
    assert a.deadzone_identifiable and a.friction_identifiable
    assert a.deadzone_low_v - 0.005 <= 0.15 <= a.deadzone_high_v + 0.005  # grid 0.005 V
    assert abs(a.friction_v) <= z_value(fx.confidence) * a.friction_std_v, a
    profile = fx.friction_profile
    assert profile is not None and profile.low_v <= 0.0 <= profile.high_v
    # the profile is a minimum: every value tried has a statistic of 0 or more
    assert min(s for _, s in profile.evaluations) == 0.0
    assert fx.to_dict()["friction_profile"]["friction_statistic"]
    # the delay through the identified deadzone: one delay, not the unmodelled deadzone's
    # coloured misfit spread over 0-2
    assert fx.delay is not None and fx.delay.confidence_set == (0,), fx.delay


def test_passes_far_from_white_start_again_from_the_best_of_a_grid(tmp_path) -> None:
    """A softer, stronger rig (mode x0.9 in frequency, x0.8 in damping, gain x1.1) with a
    0.13 V deadzone and 0.07 V of Coulomb friction, 40 s: the first passes end at no deadzone
    and 0.31 V of friction, their residual far from white. The search over both, each point's
    model identified again, starts the passes again near the truth; they end on the deadzone's
    grid (0.135 V, 0.057 V), and the refinement off the grid moves both down the valley along
    which they trade, to intervals that hold the truth (without its grid's slack).
    """
    u = pseudo_random_square_voltage(40.0, MODEL.dt, seed=3)
    rig = ModelSection(flex_frequency_scale=0.9, flex_damping_scale=0.8, input_gain_scale=1.1)
    record = bag_of(tmp_path, u, seed=3, model=rig, deadzone_v=0.13, coulomb_friction_v=0.07,
                    theta_quantization_deg=360 / 4096, alpha_noise_std_deg=0.03)
    fx = effects_of(record)
    assert fx.restart is not None and fx.to_dict()["passes"]["restarted_from_v"]
    refined = fx.to_dict()["passes"]["refinement"]
    assert refined["settled"] and refined["reason"] == "", refined
    assert fx.history[-1] != tuple(refined["deadzone_friction_v"])  # it moved off the grid
    a = fx.actuator
    assert (a.deadzone_v, a.friction_v) == tuple(refined["deadzone_friction_v"])
    assert a.deadzone_low_v <= 0.13 <= a.deadzone_high_v, a
    assert a.deadzone_high_v - a.deadzone_low_v < 0.005  # finer than the grid
    assert abs(a.friction_v - 0.07) <= z_value(fx.confidence) * a.friction_std_v, a
    dz_std, fc_std = np.sqrt(np.diag(refined["covariance_v2"]))
    assert a.friction_std_v == pytest.approx(fc_std)
    assert (a.deadzone_high_v - a.deadzone_low_v) / 2 == pytest.approx(
        z_value(fx.confidence) * dz_std)
    _, actuator = fx.profile_sections()
    assert actuator["deadzone_v"].low <= 0.13 <= actuator["deadzone_v"].high
    assert actuator["coulomb_friction_v"].low <= 0.07 <= actuator["coulomb_friction_v"].high


def test_a_deadzone_interval_flat_to_zero_starts_the_passes_again(tmp_path) -> None:
    """The ``realistic`` plant's actuator and sensors, 20 s of seed 15: the first passes end at
    0.06 V of deadzone with an interval down to 0 and 0.18 V of friction, their residual not
    far from white. That interval reaching 0 from a deadzone more than two grid steps above it
    starts the search over both, and the passes end near the truth, both intervals holding it.
    """
    u = pseudo_random_square_voltage(20.0, MODEL.dt, seed=15)
    record = bag_of(tmp_path, u, seed=15, deadzone_v=0.1, coulomb_friction_v=0.1,
                    theta_quantization_deg=360 / 4096, alpha_quantization_deg=20 / 2**16,
                    alpha_noise_std_deg=0.01)
    fx = effects_of(record)
    assert fx.restart is not None, fx.history
    a = fx.actuator
    assert a.deadzone_low_v <= 0.1 <= a.deadzone_high_v, a
    assert abs(a.friction_v - 0.1) <= z_value(fx.confidence) * a.friction_std_v, a


def test_no_reversals_and_one_amplitude_say_not_identifiable(tmp_path) -> None:
    k = np.arange(int(10.0 / MODEL.dt))
    u = np.where((k // 250) % 2 == 0, 2.0, 0.0)  # 0.5 s on, 0.5 s off: one way, one amplitude
    record = bag_of(tmp_path, u, theta_noise_std_deg=0.01, alpha_noise_std_deg=0.01,
                    deadzone_v=0.1, coulomb_friction_v=0.1)
    fx = effects_of(record)
    a = fx.actuator
    assert not a.deadzone_identifiable and "one amplitude" in a.deadzone_reason
    assert not a.friction_identifiable and "reversals" in a.friction_reason
    assert a.deadzone_reason.startswith("not identifiable from this bag")
    assert a.friction_reason.startswith("not identifiable from this bag")
    assert np.isnan(a.deadzone_v) and np.isnan(a.friction_v)
    text = "\n".join(fx.lines())
    assert text.count("not identifiable from this bag") == 2
    _, actuator = fx.profile_sections()
    assert "deadzone_v" not in actuator and "coulomb_friction_v" not in actuator


def test_a_record_at_rest_says_not_identifiable() -> None:
    """No input at all: neither the deadzone nor the friction, with the reason."""
    from rfl_msgs_tools.analysis.identification.actuator import deadzone_friction

    n = 2000
    y = np.random.default_rng(0).normal(0.0, 0.01, (n, 2))
    est = deadzone_friction(MODEL, np.zeros(n), y, np.zeros(n))
    assert est.deadzone_reason == "not identifiable from this bag: no input is non-zero"
    assert est.friction_reason.startswith("not identifiable from this bag: 0 theta rate")
    assert not est.deadzone_identifiable and not est.friction_identifiable


@pytest.mark.parametrize("friction", [True, False])
def test_the_shared_grid_fits_equal_the_fits_one_by_one(tmp_path, friction) -> None:
    """One factorisation for the whole deadzone grid gives each candidate's own fit."""
    from rfl_msgs_tools.analysis.identification.actuator import _Fit, _grid_fits
    from rfl_msgs_tools.analysis.identification.response import ModelResponse

    u = pseudo_random_square_voltage(6.0, MODEL.dt, seed=4)
    u = np.where(np.arange(u.size) % 700 < 350, u, 0.1 * np.sign(u))  # and some below 0.5 V
    record = bag_of(tmp_path, u, theta_noise_std_deg=0.01, alpha_noise_std_deg=0.01,
                    deadzone_v=0.15, coulomb_friction_v=0.05)
    v = record.applied_v[:-1]
    n = v.size
    y = np.column_stack([record.theta_deg, record.alpha_deg])[:-1]
    resp = ModelResponse(MODEL)
    parts = [resp.forced(np.tanh(record.theta_rate_deg_s[:-1] / 2.0))[:, :, None]] if friction \
        else []
    others = np.concatenate([*parts, resp.free_basis(n)], axis=2)

    def columns(dz: float) -> np.ndarray:
        return np.concatenate([resp.forced(v - np.clip(v, -dz, dz))[:, :, None], others], axis=2)

    grid = np.linspace(0.0, 0.5, 41)
    w = _Fit.weighted(y, columns(0.0)).w
    shared = _grid_fits(resp, v, y, others, grid, w, columns)
    one_by_one = _grid_fits(resp, v, y, others, grid, w, columns, max_levels=0)
    assert np.unique(np.abs(v[(v != 0) & (np.abs(v) <= 0.5)])).size >= 1
    np.testing.assert_allclose(shared[0], one_by_one[0], rtol=1e-9)
    np.testing.assert_allclose(shared[1], one_by_one[1], rtol=1e-6, atol=1e-9)
    assert np.argmin(shared[0]) == np.argmin(one_by_one[0])


def test_friction_profile_finds_a_minimum_far_from_its_start(tmp_path) -> None:
    """Started 0.1 V above a 0.1 V friction with a 5 mV step, the search widens down to the
    minimum, and its interval holds the truth, with both ends found.
    """
    from rfl_msgs_tools.analysis.identification.friction_profile import friction_profile

    u = pseudo_random_square_voltage(10.0, MODEL.dt, seed=3)
    record = bag_of(tmp_path, u, theta_noise_std_deg=0.01, alpha_noise_std_deg=0.01,
                    coulomb_friction_v=0.1)
    y = np.column_stack([record.theta_deg, record.alpha_deg])[:-1]
    v, rate = record.applied_v[:-1], record.theta_rate_deg_s[:-1]
    tried = []

    def identify_at(u_eff):
        tried.append(u_eff)
        return identify(u_eff, y, MODEL.dt, orders=[4], horizon=20, confidence=None).selected.model

    profile = friction_profile(identify_at, v, y, rate, 0.0, start=0.2, step=0.005)
    assert profile.bounded and profile.low_v <= 0.1 <= profile.high_v
    assert profile.high_v - profile.low_v < 0.05
    assert len(tried) == len(profile.evaluations) <= 14
    points = [fc for fc, _ in profile.evaluations]
    assert min(points) < profile.low_v and max(points) > profile.high_v
    with pytest.raises(ValueError, match="step must be positive"):
        friction_profile(identify_at, v, y, rate, 0.0, start=0.0, step=0.0)
