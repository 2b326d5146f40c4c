"""One robustness point: a fixed controller against one perturbed plant, and its response flags.

Definitions of ``bounded``, ``settled`` and ``stable`` are in the package docstring.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_msgs_tools.analysis.robustness.errors import RobustnessError
from rfl_msgs_tools.analysis.robustness.perturbations import Perturbation, flexible_mode
from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.plant.model import PlantModel
from rfl_reference.tracking.metrics import STEP_TOL_DEG

__all__ = [
    "ALPHA_BOUND_DEG",
    "ALPHA_REST_DEG",
    "ALPHA_REST_FRACTION",
    "BLOCK_S",
    "MAX_SATURATED_FRACTION",
    "NOISE_SIGMAS",
    "SHORT_TAIL_FRACTION",
    "TAIL_S",
    "THETA_BOUND_FACTOR",
    "THETA_BOUND_MIN_DEG",
    "THETA_REST_FRACTION",
    "evaluate_point",
    "evaluate_points",
    "plant_info",
    "response_flags",
]

FloatArray = NDArray[np.float64]

#: ``settled`` looks at the last this many seconds of the run, s ...
TAIL_S = 2.0
#: ... or at this fraction of a shorter final plateau.
SHORT_TAIL_FRACTION = 0.25
#: Length of the blocks whose means must come to rest, s.
BLOCK_S = 0.1
#: ``bounded``: ``max |theta| <= THETA_BOUND_FACTOR max |theta_ref|`` ...
THETA_BOUND_FACTOR = 5.0
#: ... but at least this, deg ...
THETA_BOUND_MIN_DEG = 10.0
#: ... and ``max |alpha| <= ALPHA_BOUND_DEG``, deg.
ALPHA_BOUND_DEG = 45.0
#: At rest: theta's block means within this fraction of the last step ...
THETA_REST_FRACTION = 0.02
#: ... alpha's within this fraction of the last step plus :data:`ALPHA_REST_DEG`, deg ...
ALPHA_REST_FRACTION = 0.01
ALPHA_REST_DEG = 0.1
#: ... both plus this many standard deviations of a block mean of the measurement noise ...
NOISE_SIGMAS = 4.0
#: ... and the applied voltage at the limit in less than this fraction of the tail.
MAX_SATURATED_FRACTION = 0.5

# a voltage within this relative distance of the limit counts as saturated
_AT_LIMIT_TOL = 1e-9


def response_flags(
    record: RunRecord, saturation_v: float, noise_std_deg: float = 0.0, tail_s: float = TAIL_S
) -> dict[str, Any]:
    """``bounded``, ``settled`` and ``stable`` of one run (package docstring), with inputs."""
    theta, alpha = record.theta_deg, record.alpha_deg
    ref = record.ref_deg[np.isfinite(record.ref_deg)]
    finite = bool(np.all(np.isfinite(theta)) and np.all(np.isfinite(alpha)))
    r_max = float(np.max(np.abs(ref))) if ref.size else 0.0
    dref = np.abs(np.diff(ref)) if ref.size > 1 else np.zeros(1)
    steps = dref[dref > STEP_TOL_DEG]
    last_step = float(steps[-1]) if steps.size else 1.0
    theta_bound = max(THETA_BOUND_FACTOR * r_max, THETA_BOUND_MIN_DEG)
    theta_peak = float(np.max(np.abs(theta))) if finite else math.inf
    alpha_peak = float(np.max(np.abs(alpha))) if finite else math.inf
    bounded = finite and theta_peak <= theta_bound and alpha_peak <= ALPHA_BOUND_DEG
    dt = float(np.median(np.diff(record.t_s)))
    block = max(1, int(round(BLOCK_S / dt)))
    jumps = np.flatnonzero(np.abs(np.diff(np.nan_to_num(record.ref_deg))) > STEP_TOL_DEG)
    plateau_s = (theta.size - (jumps[-1] + 1 if jumps.size else 0)) * dt
    tail_s = max(min(tail_s, SHORT_TAIL_FRACTION * plateau_s), 2 * BLOCK_S)  # short runs
    n_tail = min(theta.size, int(round(tail_s / dt)) // block * block)
    if finite and n_tail >= block:
        th_b = theta[-n_tail:].reshape(-1, block).mean(axis=1)
        al_b = alpha[-n_tail:].reshape(-1, block).mean(axis=1)
        theta_ptp, alpha_ptp = float(np.ptp(th_b)), float(np.ptp(al_b))
        applied = record.applied_v[-n_tail:-1]
        sat_frac = float(np.mean(np.abs(applied) >= saturation_v * (1 - _AT_LIMIT_TOL)))
    else:
        theta_ptp = alpha_ptp = math.inf
        sat_frac = 1.0
    noise_tol = NOISE_SIGMAS * noise_std_deg / math.sqrt(block)
    theta_tol = THETA_REST_FRACTION * last_step + noise_tol
    alpha_tol = ALPHA_REST_FRACTION * last_step + ALPHA_REST_DEG + noise_tol
    settled = bool(theta_ptp <= theta_tol and alpha_ptp <= alpha_tol
                   and sat_frac < MAX_SATURATED_FRACTION)
    cmd = record.command_v[np.isfinite(record.command_v)]
    return {
        "bounded": bool(bounded),
        "settled": settled,
        "stable": bool(bounded and settled),
        "theta_peak_deg": theta_peak if math.isfinite(theta_peak) else None,
        "theta_bound_deg": theta_bound,
        "tail_theta_ptp_deg": theta_ptp if math.isfinite(theta_ptp) else None,
        "tail_theta_tol_deg": theta_tol,
        "tail_alpha_ptp_deg": alpha_ptp if math.isfinite(alpha_ptp) else None,
        "tail_alpha_tol_deg": alpha_tol,
        "tail_s": n_tail * dt,
        "tail_saturated_fraction": sat_frac,
        "command_peak_v": float(np.max(np.abs(cmd))) if cmd.size else None,
    }


_METRIC_KEYS = ("settling_time_s", "overshoot_pct", "ess_deg", "alpha_peak_deg", "iae",
                "rmse_deg", "itae", "alpha_min_deg", "alpha_max_deg")


def plant_info(model: PlantModel) -> dict[str, Any]:
    """Name, DC gain and flexible mode (pole, w_n, Hz, zeta) of a plant model."""
    info: dict[str, Any] = {"name": model.name,
                            "dc_gain_theta_deg_per_v": float(model.dc_gain()[0])}
    try:
        lam, wn, zeta = flexible_mode(model.A)
        info.update(flex_pole=[lam.real, lam.imag], flex_wn_rad_s=wn,
                    flex_hz=wn / (2 * math.pi), flex_zeta=zeta)
    except RobustnessError:
        pass
    return info


def evaluate_point(
    policy: Callable[[FloatArray], float],
    spec: Any,
    model: PlantModel,
    scenario: Any,
    perturbation: Perturbation,
    duration_s: float | None = None,
    noise_seed: int = 0,
    linear: bool = True,
) -> dict[str, Any]:
    """Simulate one (controller, perturbed plant) pair; metrics, flags and the certificate."""
    from rfl_inverse_controller.loop.simulate import simulate_closed_loop
    from rfl_plant_sim.plant.simulator import PlantSimulator

    plant_model = perturbation.apply(model)
    plant = PlantSimulator.from_spec(_plant_spec(plant_model, perturbation, noise_seed))
    record = simulate_closed_loop(plant, policy, spec, scenario, duration_s,
                                  delay_samples=perturbation.delay_samples)
    return _point(policy, spec, plant_model, perturbation, record, plant.dt, linear)


def evaluate_points(
    policy: Any,
    spec: Any,
    model: PlantModel,
    scenario: Any,
    perturbations: Sequence[Perturbation],
    duration_s: float | None = None,
    noise_seed: int = 0,
    linear: bool = True,
) -> list[dict[str, Any]]:
    """:func:`evaluate_point` of every perturbation, the closed loops in one batch.

    ``policy`` is an exported controller (:class:`~rfl_inverse_controller.policy.exported.
    OnnxPolicy`): the loops run through
    :func:`~rfl_inverse_controller.loop.batched.simulate_batch`, each loop the rule of the
    single closed loop (to round-off, 1e-9). The default sweeps of lqr, R200 and S200 (78
    points, certificates included) took 7.0 s so, against 21.1 s one loop at a time.
    """
    from rfl_inverse_controller.loop.batched import simulate_batch
    from rfl_inverse_controller.policy.batch import BatchPolicy
    from rfl_plant_sim.plant.batch import BatchPlant

    models = [p.apply(model) for p in perturbations]
    plant = BatchPlant([_plant_spec(m, p, noise_seed) for m, p in zip(models, perturbations)])
    samples = scenario.sample_count(plant.dt, duration_s)
    reference = scenario.sample(samples, plant.dt, spec.max_lead)
    record = simulate_batch(plant, BatchPolicy(policy.onnx_path), spec, reference, samples,
                            delay_samples=[p.delay_samples for p in perturbations])
    return [_point(policy, spec, m, p, record.loop(i), plant.dt, linear)
            for i, (m, p) in enumerate(zip(models, perturbations))]


def _plant_spec(plant_model: PlantModel, perturbation: Perturbation, noise_seed: int) -> Any:
    from rfl_plant_sim.plant.batch import PlantSpec

    sigma = perturbation.noise_std_deg
    return PlantSpec(plant_model, perturbation.saturation_v, noise_seed=noise_seed,
                     theta_noise_std_deg=sigma, alpha_noise_std_deg=sigma)


def _point(policy: Any, spec: Any, plant_model: PlantModel, perturbation: Perturbation,
           record: RunRecord, dt_s: float, linear: bool) -> dict[str, Any]:
    """A point's flags, metrics and certificate from its run's record."""
    from rfl_reference.tracking.metrics import MetricsError, compute_metrics

    flags = response_flags(record, perturbation.saturation_v, perturbation.noise_std_deg)
    point: dict[str, Any] = {"perturbation": asdict(perturbation),
                             "plant": plant_info(plant_model), "response": flags,
                             "stable": flags["stable"], "metrics": None}
    try:
        m = compute_metrics(record.t_s, record.theta_deg, record.alpha_deg, record.ref_deg,
                            dt_s).to_dict()
        point["metrics"] = {k: m[k] for k in _METRIC_KEYS} | {
            "meets_criteria": m["meets_criteria"]}
    except MetricsError as exc:
        point["metrics_error"] = str(exc)
    if linear:
        from rfl_msgs_tools.analysis.certificate import CertificateError, certify

        finals = record.ref_deg[np.isfinite(record.ref_deg)]
        try:
            cert = certify(policy, model=plant_model, theta_ref_deg=float(finals[-1]),
                           delay_samples=perturbation.delay_samples,
                           saturation_v=perturbation.saturation_v, spec=spec)
            mg = cert.margins
            point["linear"] = {
                "spectral_radius": cert.spectral_radius, "stable": cert.stable,
                "gain_margin_db": mg["gain_margin_db"],
                "phase_margin_deg": mg["phase_margin_deg"],
                "delay_margin_samples": mg["delay_margin_samples"],
                "stability_margin": mg["stability_margin"],
                "equilibrium_theta_deg": cert.operating_point.theta_deg,
            }
        except (CertificateError, np.linalg.LinAlgError) as exc:
            point["linear"] = {"error": str(exc)}
    return point
