"""rfl_reference.tracking.metrics against analytic responses and python-control's step_info."""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from rfl_reference.tracking.criteria import ACCEPTANCE
from rfl_reference.tracking.metrics import (
    MetricsError,
    RunMetrics,
    Step,
    StepSegment,
    compute_metrics,
    find_steps,
)

DT = 0.002

RUN_KEYS = {
    'rmse_deg', 'iae', 'itae', 'overshoot_pct', 'settling_time_s', 'ess_deg', 'alpha_min_deg',
    'alpha_max_deg', 'alpha_peak_deg', 'meets_criteria', 'steps', 'duration_s', 'n_samples',
}


def time_axis(duration_s: float) -> np.ndarray:
    """Sample times 0, dt, ... up to, not including, duration_s (exact multiples of DT)."""
    return np.arange(int(round(duration_s / DT))) * DT


def first_order(t: np.ndarray, tau: float) -> np.ndarray:
    """Unit step response 1 - exp(-t/tau), 0 for t < 0."""
    return np.where(t >= 0.0, 1.0 - np.exp(-np.clip(t, 0.0, None) / tau), 0.0)


def second_order(t: np.ndarray, zeta: float, wn: float) -> np.ndarray:
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), 0 for t < 0."""
    tc = np.clip(t, 0.0, None)
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    y = 1.0 - np.exp(-zeta * wn * tc) * (
        np.cos(wd * tc) + zeta / math.sqrt(1.0 - zeta ** 2) * np.sin(wd * tc))
    return np.where(t >= 0.0, y, 0.0)


def response(t: np.ndarray, ref: np.ndarray, unit_step) -> np.ndarray:
    """Linear response to a piecewise-constant reference: superposed shifted step responses."""
    y = np.full_like(t, ref[0])
    for s in find_steps(t, ref):
        y += (s.r_to_deg - s.r_from_deg) * unit_step(t - t[s.index])
    return y


def variable_periodic_step() -> tuple[np.ndarray, np.ndarray]:
    """Scenario 2 (variable periodic step): 0 before 1 s, then 10, -10, 20, -5, 15, -15 deg,
    5 s each, 31 s.
    """
    t = time_axis(31.0)
    ref = np.zeros_like(t)
    for i, level in enumerate((10.0, -10.0, 20.0, -5.0, 15.0, -15.0)):
        ref[t >= 1.0 + 5.0 * i - 1e-9] = level
    return t, ref


def os_analytic(zeta: float) -> float:
    return 100.0 * math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta ** 2))


def step_info_of(t: np.ndarray, theta: np.ndarray, seg: StepSegment) -> dict:
    """python-control step_info on one plateau, time shifted to 0 and output shifted by r_from."""
    mask = (t >= seg.t_start_s - 1e-12) & (t <= seg.t_end_s + 1e-12)
    return control.step_info(sysdata=theta[mask] - seg.r_from_deg, T=t[mask] - seg.t_start_s,
                             yfinal=seg.step_deg, SettlingTimeThreshold=0.02)


# --------------------------------------------------------------------------- find_steps

def test_find_steps_reports_index_and_levels():
    t = time_axis(2.0)
    ref = np.where(t >= 1.0 - 1e-9, 20.0, 0.0)
    steps = find_steps(t, ref)
    assert steps == [(500, 0.0, 20.0)]
    assert isinstance(steps[0], Step)
    assert steps[0].index == 500 and steps[0].r_to_deg == 20.0


def test_find_steps_multi_plateau_and_tolerance():
    t, ref = variable_periodic_step()
    steps = find_steps(t, ref)
    assert [s.index for s in steps] == [500 + 2500 * i for i in range(6)]
    assert [(s.r_from_deg, s.r_to_deg) for s in steps] == [
        (0.0, 10.0), (10.0, -10.0), (-10.0, 20.0), (20.0, -5.0), (-5.0, 15.0), (15.0, -15.0)]
    noisy = ref + 1e-12 * np.sin(np.arange(t.size))
    assert [s.index for s in find_steps(t, noisy)] == [s.index for s in steps]
    assert find_steps(t, np.full_like(t, 3.0)) == []


def test_find_steps_ignores_a_level_at_sample_zero():
    t = time_axis(1.0)
    assert find_steps(t, np.full_like(t, 20.0)) == []


# --------------------------------------------------------------------------- analytic responses

@pytest.mark.parametrize('tau', [0.2, 0.5, 1.3])
def test_first_order_settling_time_is_tau_ln50(tau):
    t = time_axis(20.0)
    ref = np.where(t >= 1.0 - 1e-9, 20.0, 0.0)
    theta = 20.0 * first_order(t - 1.0, tau)
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert m.settling_time_s == pytest.approx(tau * math.log(50.0), abs=DT)
    assert m.overshoot_pct == 0.0
    assert abs(m.ess_deg) < 1e-4          # 20 exp(-18/tau) at most
    assert len(m.steps) == 1
    seg = m.steps[0]
    assert seg.index == 500 and seg.t_start_s == pytest.approx(1.0)
    assert seg.t_end_s == pytest.approx(t[-1])
    assert seg.step_deg == 20.0


@pytest.mark.parametrize('zeta', [0.2, 0.45, 0.7])
def test_second_order_overshoot_matches_formula(zeta):
    t = time_axis(20.0)
    ref = np.where(t >= 1.0 - 1e-9, 20.0, 0.0)
    theta = 20.0 * second_order(t - 1.0, zeta, wn=4.0)
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert m.overshoot_pct == pytest.approx(os_analytic(zeta), rel=1e-4, abs=1e-6)
    assert m.settling_time_s is not None and 0.0 < m.settling_time_s < 19.0
    assert abs(m.ess_deg) < 1e-3


def test_negative_step_sign_handling():
    zeta = 0.3
    t = time_axis(20.0)
    ref = np.where(t >= 1.0 - 1e-9, -20.0, 0.0)
    theta = -20.0 * second_order(t - 1.0, zeta, wn=4.0)
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    pos = compute_metrics(t, -theta, np.zeros_like(t), -ref, DT)
    assert m.overshoot_pct == pytest.approx(os_analytic(zeta), rel=1e-4)
    assert m.overshoot_pct == pytest.approx(pos.overshoot_pct, abs=1e-12)
    assert m.settling_time_s == pytest.approx(pos.settling_time_s, abs=1e-12)
    assert m.steps[0].step_deg == -20.0


def test_undershoot_against_the_step_is_not_overshoot():
    # non-minimum-phase loop (1 - s) / (0.3 s + 1)^2: theta first moves the wrong way, then
    # rises to r without passing it
    t = time_axis(20.0)
    ref = np.where(t >= 1.0 - 1e-9, 20.0, 0.0)
    tt = t[500:] - 1.0
    _, y = control.forced_response(control.tf([-1.0, 1.0], [0.09, 0.6, 1.0]), T=tt,
                                   U=np.ones_like(tt))
    theta = np.concatenate((np.zeros(500), 20.0 * y))
    assert theta.min() < -5.0 and theta.max() <= 20.0
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert m.overshoot_pct == 0.0
    assert compute_metrics(t, -theta, np.zeros_like(t), -ref, DT).overshoot_pct == 0.0


def test_steady_state_error_is_mean_of_last_second_and_signed():
    t = time_axis(20.0)
    ref = np.where(t >= 1.0 - 1e-9, 20.0, 0.0)
    theta = 20.0 * first_order(t - 1.0, 0.3) - 1.5     # constant offset: e = +1.5 at the end
    theta[-250:] -= 1.0                               # last half second 1 deg further off
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert m.ess_deg == pytest.approx(2.0, abs=1e-9)  # mean of 250 x 1.5 and 250 x 2.5
    assert m.meets_criteria['ess'] is False           # |ess| < 2 is strict


def test_short_plateau_uses_the_whole_plateau_for_ess():
    t = time_axis(3.0)
    ref = np.zeros_like(t)
    ref[t >= 1.0 - 1e-9] = 10.0
    ref[t >= 2.4 - 1e-9] = 12.0                        # 0.6 s plateau
    theta = ref - np.where(ref == 12.0, 0.25, 0.0)
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert len(m.steps) == 2
    assert m.steps[1].ess_deg == pytest.approx(0.25)
    assert m.steps[0].ess_deg == pytest.approx(0.0)


def test_error_integrals_closed_form():
    t = time_axis(4.0)                                  # 2000 samples
    n = t.size
    ref = np.where(t >= 1.0 - 1e-9, 3.0, 1.0)
    theta = ref - 0.5                                   # e = 0.5 everywhere
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert m.rmse_deg == pytest.approx(0.5)
    assert m.iae == pytest.approx(0.5 * n * DT)
    assert m.itae == pytest.approx(0.5 * DT * DT * n * (n - 1) / 2.0)
    # time origin is the first sample, not t = 0
    m2 = compute_metrics(t + 100.0, theta, np.zeros_like(t), ref, DT)
    assert m2.itae == pytest.approx(m.itae)
    assert m.duration_s == pytest.approx(t[-1]) and m.n_samples == n


def test_alpha_range_and_peak():
    t = time_axis(20.0)
    ref = np.where(t >= 1.0 - 1e-9, 20.0, 0.0)
    theta = 20.0 * first_order(t - 1.0, 0.3)
    alpha = np.zeros_like(t)
    alpha[600] = -3.5
    alpha[900] = 0.8
    m = compute_metrics(t, theta, alpha, ref, DT)
    assert (m.alpha_min_deg, m.alpha_max_deg, m.alpha_peak_deg) == (-3.5, 0.8, 3.5)
    assert m.meets_criteria == {'ess': True, 'settling': True, 'alpha': True, 'all': True}
    alpha[700] = -9.0
    m = compute_metrics(t, theta, alpha, ref, DT)
    assert m.alpha_peak_deg == 9.0
    assert m.meets_criteria == {'ess': True, 'settling': True, 'alpha': False, 'all': False}


def test_acceptance_constants_and_override():
    assert ACCEPTANCE == {'ess_deg': 2.0, 'settling_time_s': 6.0, 'alpha_peak_deg': 8.6}
    t = time_axis(20.0)
    ref = np.where(t >= 1.0 - 1e-9, 20.0, 0.0)
    theta = 20.0 * first_order(t - 1.0, 2.0)          # settles in 2 ln 50 = 7.8 s
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert m.meets_criteria['settling'] is False and m.meets_criteria['all'] is False
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT, acceptance={'settling_time_s': 8.0})
    assert m.meets_criteria['settling'] is True
    with pytest.raises(MetricsError, match='unknown acceptance'):
        compute_metrics(t, theta, np.zeros_like(t), ref, DT, acceptance={'ts': 1.0})


def test_never_settling_gives_none_and_valid_json():
    t = time_axis(20.0)
    ref = np.where(t >= 1.0 - 1e-9, 20.0, 0.0)
    theta = 20.0 * second_order(t - 1.0, 0.01, wn=4.0)  # barely damped: still ringing at the end
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert m.steps[0].settling_time_s is None
    assert m.settling_time_s is None
    assert m.meets_criteria['settling'] is False and m.meets_criteria['all'] is False
    d = json.loads(json.dumps(m.to_dict(), allow_nan=False))
    assert d['settling_time_s'] is None and d['steps'][0]['settling_time_s'] is None


def test_already_within_band_settles_at_zero():
    t = time_axis(3.0)
    ref = np.where(t >= 1.0 - 1e-9, 20.0, 19.9)        # step of 0.1 deg
    theta = np.full_like(t, 20.0)
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert m.steps[0].settling_time_s == 0.0


# ------------------------------------------------------------------ multi-plateau + step_info

def test_variable_periodic_step_per_plateau_and_worst_case():
    zeta, wn = 0.5, 5.0
    t, ref = variable_periodic_step()
    theta = response(t, ref, lambda tt: second_order(tt, zeta, wn))
    alpha = 0.1 * np.gradient(theta, DT)
    m = compute_metrics(t, theta, alpha, ref, DT)
    assert len(m.steps) == 6
    assert [s.step_deg for s in m.steps] == [10.0, -20.0, 30.0, -25.0, 20.0, -30.0]
    for seg in m.steps:
        # each response has decayed to e^-12.5 of its size before the next step
        assert seg.overshoot_pct == pytest.approx(os_analytic(zeta), rel=1e-3)
        assert seg.settling_time_s is not None
        assert abs(seg.ess_deg) < 1e-3
        assert seg.t_end_s - seg.t_start_s == pytest.approx(5.0 - DT, abs=1e-9)
    assert m.overshoot_pct == max(s.overshoot_pct for s in m.steps)
    assert m.settling_time_s == max(s.settling_time_s for s in m.steps)
    assert abs(m.ess_deg) == max(abs(s.ess_deg) for s in m.steps)
    assert m.alpha_peak_deg == pytest.approx(np.max(np.abs(alpha)))


def test_worst_ess_is_signed_and_one_unsettled_plateau_makes_run_unsettled():
    t, ref = variable_periodic_step()
    theta = ref.copy()
    plateau = [s.index for s in find_steps(t, ref)]
    theta[plateau[2]:plateau[3]] -= 0.5                # e = +0.5 on the 20 deg plateau (band 0.6)
    theta[plateau[4]:plateau[5]] += 1.1                # e = -1.1 on the 15 deg plateau
    theta[plateau[2] - 1] += 5.0                       # last sample of -10 deg plateau: out of band
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert m.ess_deg == pytest.approx(-1.1, abs=1e-9)
    assert m.steps[1].ess_deg == pytest.approx(-5.0 / 500, abs=1e-12)
    assert m.steps[1].settling_time_s is None
    assert m.settling_time_s is None
    assert m.steps[2].settling_time_s == 0.0


def test_cross_check_with_control_step_info_single_step():
    # second-order plant with a zero, simulated by python-control itself
    sys = control.tf([0.5, 4.0], [1.0, 1.6, 4.0])
    t = time_axis(20.0)
    ref = np.where(t >= 1.0 - 1e-9, 20.0, 0.0)
    tt = t[500:] - 1.0
    _, y = control.forced_response(sys, T=tt, U=np.ones_like(tt))
    theta = np.concatenate((np.zeros(500), 20.0 * y))
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    info = control.step_info(sysdata=theta[500:], T=tt, yfinal=20.0, SettlingTimeThreshold=0.02)
    assert m.overshoot_pct == pytest.approx(info['Overshoot'], rel=1e-9, abs=1e-9)
    assert m.settling_time_s == pytest.approx(info['SettlingTime'], abs=DT)


def test_cross_check_with_control_step_info_every_plateau():
    t, ref = variable_periodic_step()
    theta = response(t, ref, lambda tt: second_order(tt, 0.35, 3.0))
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    for seg in m.steps:
        info = step_info_of(t, theta, seg)
        assert seg.overshoot_pct == pytest.approx(info['Overshoot'], rel=1e-9, abs=1e-9)
        assert seg.settling_time_s == pytest.approx(info['SettlingTime'], abs=DT)


# --------------------------------------------------------------------------- results and errors

def test_to_dict_has_exactly_the_documented_keys():
    t, ref = variable_periodic_step()
    theta = response(t, ref, lambda tt: first_order(tt, 0.4))
    m = compute_metrics(t, theta, np.zeros_like(t), ref, DT)
    assert isinstance(m, RunMetrics)
    d = m.to_dict()
    assert set(d) == RUN_KEYS
    assert set(d['meets_criteria']) == {'ess', 'settling', 'alpha', 'all'}
    assert len(d['steps']) == 6
    assert set(d['steps'][0]) == {'index', 't_start_s', 't_end_s', 'r_from_deg', 'r_to_deg',
                                  'step_deg', 'overshoot_pct', 'settling_time_s', 'ess_deg'}
    text = json.dumps(d, allow_nan=False)
    assert json.loads(text)['n_samples'] == t.size
    with pytest.raises(AttributeError):
        m.rmse_deg = 0.0  # type: ignore[misc]


def test_flat_reference_raises():
    t = time_axis(5.0)
    with pytest.raises(MetricsError, match='^flat reference with no step'):
        compute_metrics(t, np.zeros_like(t), np.zeros_like(t), np.full_like(t, 20.0), DT)


@pytest.mark.parametrize('kwargs, pattern', [
    ({'theta_deg': np.zeros(9)}, r'equal lengths.*theta_deg=9'),
    ({'t_s': np.array([0.0]), 'theta_deg': [0.0], 'alpha_deg': [0.0], 'ref_deg': [1.0]},
     'at least 2 samples, got 1'),
    ({'alpha_deg': np.r_[np.zeros(5), np.nan, np.zeros(4)]},
     r'alpha_deg holds 1 non-finite.*index 5'),
    ({'ref_deg': np.r_[np.zeros(5), np.full(5, np.inf)]}, r'ref_deg holds 5 non-finite'),
    ({'t_s': np.r_[0.0, 0.002, 0.002, np.arange(3, 10) * 0.002]}, r'strictly increasing.*t_s\[2\]'),
    ({'theta_deg': np.zeros((10, 2))}, r'theta_deg must be 1-D'),
    ({'dt_s': -0.002}, r'dt_s must be a positive.*-0.002'),
    ({'dt_s': 2.0}, r'dt_s=2.0 s disagrees'),
    ({'dt_s': 'fast'}, r"dt_s must be a number.*'fast'"),
])
def test_input_validation(kwargs, pattern):
    t = np.arange(10) * DT
    args = {'t_s': t, 'theta_deg': np.zeros(10), 'alpha_deg': np.zeros(10),
            'ref_deg': np.r_[np.zeros(5), np.ones(5)], 'dt_s': DT}
    args.update(kwargs)
    with pytest.raises(MetricsError, match=pattern) as info:
        compute_metrics(**args)
    assert '\n' not in str(info.value)
    assert isinstance(info.value, ValueError)


def test_find_steps_validation():
    with pytest.raises(MetricsError, match=r'equal lengths.*ref_deg=3'):
        find_steps(np.arange(4) * DT, np.zeros(3))
    with pytest.raises(MetricsError, match='tol_deg'):
        find_steps(np.arange(4) * DT, np.zeros(4), tol_deg=-1.0)
