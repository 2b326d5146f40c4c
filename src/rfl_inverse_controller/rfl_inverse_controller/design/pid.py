"""PID baseline with anti-windup, exported through the same ONNX + sidecar path as the MLPs.

Velocity (incremental) form with set-point weight ``b`` on the proportional term and the
derivative on the measured rate (no derivative kick), e(k) = theta_ref(k) - theta(k):

    u(k) = u(k-1) + Kp [b (r(k) - r(k-1)) - (theta(k) - theta(k-1))] + Ki Ts e(k)
                  - Kd (theta_dot(k) - theta_dot(k-1))

``u(k-1)`` is the voltage the plant *applied* over the previous sample (the published
``effort[0]``, after saturation), so the integral state is the applied voltage itself and cannot
wind up: when the command saturates, the next increment starts from the limit (inherent
anti-windup of the velocity form, no separate clamp). The law is linear in the regressor

    phi = [theta_ref(k), theta_ref(k-1), theta(k), theta(k-1), theta_dot(k), theta_dot(k-1), u(k-1)]

and is exported as a one-layer linear :class:`~rfl_inverse_controller.policy.mlp.MlpWeights`, like
the LQR. Gains live in ``config/pid.yaml``; :func:`tune_pid` re-derives them by optimising
offline closed-loop step responses (scipy differential evolution, then Nelder-Mead).

On this plant the PID sees only theta: the flexible mode and the non-minimum-phase zeros
(+389, 0.58 ± 20.4j rad/s) limit how much the loop can do; see the sidecar's metrics.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.loop.linearise import LinearLoop, build_linear_loop
from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import Sidecar, write_sidecar
from rfl_inverse_controller.policy.mlp import linear_law
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.files import read_yaml_mapping
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel, load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import Scenario, parse_scenario
from rfl_reference.tracking.metrics import compute_metrics

__all__ = [
    "PID_REGRESSOR",
    "PidError",
    "PidGains",
    "closed_loop_matrix",
    "export_pid",
    "load_pid_config",
    "pid_linear_loop",
    "pid_weights",
    "spectral_radius",
    "step_cost",
    "step_scenario",
    "tune_pid",
]

FloatArray = NDArray[np.float64]

PID_REGRESSOR = RegressorSpec.parse(
    ["theta_ref@0", "theta_ref@1", "theta@0", "theta@1", "theta_dot@0", "theta_dot@1", "u@1"]
)

#: The step instant of a tuning run, s (the plant rests at 0 deg before it).
STEP_TIME_S = 0.2
#: Length of a tuning run, s.
STEP_RUN_S = 8.0
#: A run whose |theta| reaches this has diverged, deg.
DIVERGED_THETA_DEG = 1e4
#: Cost of a diverged run, and of a candidate outside the bounds or with invalid gains.
REJECTED_COST = 1e6
#: Weights of the tuning cost: ITAE (1/s), overshoot beyond the free part (s per %).
ITAE_WEIGHT = 0.02
OVERSHOOT_WEIGHT = 0.5
#: Overshoot that costs nothing, %.
OVERSHOOT_FREE_PCT = 1.0
#: |alpha| peak that costs nothing, deg.
ALPHA_SOFT_DEG = 4.0
#: Cost of a candidate whose linear loop breaks a spectral-radius constraint, and its slope.
CONSTRAINT_COST = 1e3
#: Convergence tolerance of the differential evolution, and the Nelder-Mead evaluation budget.
EVOLUTION_TOL = 1e-6
NELDER_MEAD_EVALUATIONS = 200
#: Input gains and computation delays (samples) at which the sidecar records the spectral radius.
SIDECAR_INPUT_GAINS = (0.8, 1.0, 1.2)
SIDECAR_DELAYS = (0, 1, 2, 3)


class PidError(RflError):
    """The PID configuration is invalid."""


@dataclass(frozen=True)
class PidGains:
    """``kp`` (V/deg), ``ki`` (V/(deg s)), ``kd`` (V s/deg), set-point weight ``b`` (0..1)."""

    kp: float
    ki: float
    kd: float
    setpoint_weight: float = 1.0

    def __post_init__(self) -> None:
        for key, value in asdict(self).items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise PidError(f"gain {key} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise PidError(f"gain {key} must be finite, got {value!r}")
        if self.kp < 0 or self.ki < 0:
            raise PidError(f"kp and ki must be >= 0, got kp={self.kp}, ki={self.ki}")
        if not 0.0 <= self.setpoint_weight <= 1.0:
            raise PidError(f"setpoint_weight must be in [0, 1], got {self.setpoint_weight}")

    def to_dict(self) -> dict[str, float]:
        """JSON/YAML form."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_vector(cls, v: Sequence[float]) -> PidGains:
        """From ``[kp, ki, kd, setpoint_weight]``."""
        return cls(float(v[0]), float(v[1]), float(v[2]), float(v[3]))


def pid_weights(gains: PidGains, dt_s: float) -> FloatArray:
    """The linear law's weights on :data:`PID_REGRESSOR`, shape (7,).

    Parameters
    ----------
    gains
        The PID gains.
    dt_s
        Sample period Ts, s (the integral increment is ``Ki Ts e(k)``).
    """
    kp, ki, kd, b = gains.kp, gains.ki, gains.kd, gains.setpoint_weight
    kit = ki * dt_s
    return np.array([b * kp + kit, -b * kp, -kp - kit, kp, -kd, kd, 1.0])


def pid_linear_loop(
    model: PlantModel, gains: PidGains, input_gain: float = 1.0, delay_samples: int = 0
) -> LinearLoop:
    """The linear (unsaturated) closed loop of the PID law with the plant.

    Parameters
    ----------
    model
        The plant.
    gains
        The PID gains.
    input_gain
        Scale of the plant's B (:meth:`PlantModel.with_input_gain`; the rates the window sees
        use the scaled B too).
    delay_samples
        Computation delay d: the command computed at k is applied over k + d, as in
        :func:`~rfl_inverse_controller.loop.simulate.simulate_closed_loop`.

    Returns
    -------
    LinearLoop
        :func:`~rfl_inverse_controller.loop.linearise.build_linear_loop` of the law's weights.
    """
    return build_linear_loop(model.with_input_gain(input_gain), PID_REGRESSOR,
                             pid_weights(gains, model.dt), delay_samples)


def closed_loop_matrix(
    model: PlantModel, gains: PidGains, input_gain: float = 1.0, delay_samples: int = 0
) -> FloatArray:
    """Transition matrix of :func:`pid_linear_loop`, reference set to 0.

    The state is ``[x(k), u_a(k-1), theta(k-1), theta_dot(k-1), c(k-1) .. c(k-d)]`` with
    ``u_a`` the applied voltage and ``c`` the commands still queued by the computation delay
    (:attr:`LinearLoop.state_labels`).
    """
    return pid_linear_loop(model, gains, input_gain, delay_samples).A_cl


def spectral_radius(
    model: PlantModel, gains: PidGains, input_gain: float = 1.0, delay_samples: int = 0
) -> float:
    """Largest |eigenvalue| of :func:`closed_loop_matrix` (< 1: the linear loop is stable)."""
    return pid_linear_loop(model, gains, input_gain, delay_samples).spectral_radius()


def step_scenario(
    step_deg: float, duration_s: float = STEP_RUN_S, t_step_s: float = STEP_TIME_S
) -> Scenario:
    """A tuning run's reference: 0 deg until ``t_step_s``, then ``step_deg`` to ``duration_s``."""
    return parse_scenario(f"step_{step_deg:g}", {"segments": [
        {"hold": 0.0, "duration_s": t_step_s},
        {"hold": float(step_deg), "duration_s": duration_s - t_step_s},
    ]})


def step_cost(
    model: PlantModel, gains: PidGains, step_deg: float = 20.0, duration_s: float = STEP_RUN_S,
    input_gain: float = 1.0, alpha_soft_deg: float = ALPHA_SOFT_DEG, delay_samples: int = 0,
) -> dict[str, float]:
    """Tuning cost of one step run: settling (±2 %) + 0.02 ITAE + overshoot and |alpha| penalties.

    The run is :func:`~rfl_inverse_controller.loop.simulate.simulate_closed_loop` of the PID law
    on :func:`step_scenario` (amplifier limit :data:`SATURATION_V`); settling time, overshoot
    and |alpha| peak are :func:`~rfl_reference.tracking.metrics.compute_metrics`' (a run that
    never settles counts ``duration_s``), and the ITAE is weighted by the time since the step.

    Parameters
    ----------
    model
        The plant.
    gains
        The PID gains.
    step_deg
        Step size, deg.
    duration_s
        Run length, s.
    input_gain
        Scale of the plant's B.
    alpha_soft_deg
        |alpha| peak below which alpha costs nothing, deg.
    delay_samples
        Computation delay, samples.

    Returns
    -------
    dict
        ``cost`` and its parts: ``settling_s`` (s), ``overshoot_pct`` (%), ``alpha_peak_deg``
        (deg), ``itae`` (deg s^2).
    """
    plant = PlantSimulator(model.with_input_gain(input_gain), saturation_v=SATURATION_V)
    w = pid_weights(gains, model.dt)
    record = simulate_closed_loop(plant, lambda phi: float(np.dot(w, phi)), PID_REGRESSOR,
                                  step_scenario(step_deg, duration_s), delay_samples=delay_samples)
    theta = record.theta_deg
    if not np.all(np.abs(theta) < DIVERGED_THETA_DEG):
        return {"cost": REJECTED_COST, "settling_s": math.inf, "overshoot_pct": math.inf,
                "alpha_peak_deg": math.inf, "itae": math.inf}
    metrics = compute_metrics(record.t_s, theta, record.alpha_deg, record.ref_deg, model.dt)
    k = metrics.steps[0].index
    t = record.t_s
    itae = float(np.sum((t[k:] - t[k]) * np.abs(record.ref_deg[k:] - theta[k:])) * model.dt)
    settling = duration_s if metrics.settling_time_s is None else metrics.settling_time_s
    overshoot = metrics.overshoot_pct
    peak = metrics.alpha_peak_deg
    cost = (settling + ITAE_WEIGHT * itae
            + OVERSHOOT_WEIGHT * max(0.0, overshoot - OVERSHOOT_FREE_PCT)
            + max(0.0, peak - alpha_soft_deg))
    return {"cost": float(cost), "settling_s": float(settling), "overshoot_pct": overshoot,
            "alpha_peak_deg": peak, "itae": itae}


def tune_pid(
    model: PlantModel,
    bounds: Sequence[tuple[float, float]] = ((0.0, 20.0), (0.0, 80.0), (-0.5, 0.5), (0.0, 1.0)),
    steps_deg: Sequence[float] = (20.0, 30.0),
    step_weights: Sequence[float] = (1.0, 0.5),
    delayed_step_weight: float = 0.25,
    robust_gains: Sequence[float] = (0.8, 1.2),
    robust_delays: Sequence[int] = (1, 2, 3),
    rho_max: float = 0.998,
    rho_delay_max: float = 0.9999,
    seed: int = 0,
    maxiter: int = 30,
    popsize: int = 10,
) -> tuple[PidGains, dict[str, Any]]:
    """Tune ``[kp, ki, kd, b]`` on offline step runs (differential evolution, then Nelder-Mead).

    Cost: the weighted sum of :func:`step_cost` over ``steps_deg`` (a 20° step and the
    voltage-limited 30° step of the variable scenario) plus ``delayed_step_weight`` times the
    cost of the 20° step with the largest of ``robust_delays`` samples of computation delay.
    Constraints (a candidate that breaks one is rejected): the linear closed loop's spectral
    radius is at most ``rho_max`` for input gains ``(1, *robust_gains)`` (±20 %) without delay,
    and below ``rho_delay_max`` (stable) with each delay in ``robust_delays``. Without the delay
    terms the optimum is a high-gain, nearly bang-bang PID (kp ≈ 17 V/deg) that limit-cycles
    with one sample of delay. The search stays inside ``bounds``.
    """
    from scipy.optimize import differential_evolution, minimize

    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    worst_delay = max(robust_delays, default=0)

    def cost(v: FloatArray) -> float:
        if np.any(v < lo) or np.any(v > hi):
            return REJECTED_COST
        try:
            gains = PidGains.from_vector(v)
        except PidError:
            return REJECTED_COST
        for ig in (1.0, *robust_gains):
            for delay in (0, *robust_delays):
                rho = spectral_radius(model, gains, ig, delay)
                limit = rho_max if delay == 0 else rho_delay_max
                if rho > limit:
                    return CONSTRAINT_COST + CONSTRAINT_COST * (rho - limit)
        total = sum(w * step_cost(model, gains, s)["cost"] for s, w in zip(steps_deg, step_weights))
        if delayed_step_weight and worst_delay:
            total += delayed_step_weight * step_cost(
                model, gains, steps_deg[0], delay_samples=worst_delay)["cost"]
        return float(total)

    de = differential_evolution(cost, list(bounds), seed=seed, popsize=popsize,
                                maxiter=maxiter, tol=EVOLUTION_TOL, polish=False)
    nm = minimize(cost, de.x, method="Nelder-Mead", options={"maxfev": NELDER_MEAD_EVALUATIONS})
    best = nm.x if nm.fun <= de.fun else de.x
    gains = PidGains.from_vector(best)
    info = {
        "method": "scipy differential_evolution then Nelder-Mead on offline step runs",
        "steps_deg": list(steps_deg),
        "step_weights": list(step_weights),
        "delayed_step_weight": delayed_step_weight,
        "robust_input_gains": list(robust_gains),
        "robust_delays_samples": list(robust_delays),
        "rho_max": rho_max,
        "rho_delay_max": rho_delay_max,
        "bounds": [list(b) for b in bounds],
        "seed": seed,
        "maxiter": maxiter,
        "popsize": popsize,
        "cost": float(min(nm.fun, de.fun)),
        "evaluations": int(de.nfev + nm.nfev),
    }
    return gains, info


def load_pid_config(path: str | Path) -> dict[str, Any]:
    """Read the PID YAML (``name``, ``model_file``, ``gains: {kp, ki, kd, setpoint_weight}``)."""
    path = Path(path)
    data = read_yaml_mapping(path, "PID configuration", PidError)
    gains = data.get("gains")
    if not isinstance(gains, dict):
        raise PidError(f"{path}: missing mapping 'gains' (kp, ki, kd, setpoint_weight)")
    for key in ("kp", "ki", "kd"):
        if key not in gains:
            raise PidError(f"{path}: missing field 'gains.{key}'")
    try:
        data["gains"] = PidGains(float(gains["kp"]), float(gains["ki"]), float(gains["kd"]),
                                 float(gains.get("setpoint_weight", 1.0)))
    except (TypeError, ValueError) as exc:
        raise PidError(f"{path}: {exc}") from exc
    return data


def export_pid(
    config_path: str | Path, out_dir: str | Path, evaluate: bool = True, tune: bool = False
) -> Path:
    """Write ``NAME.onnx`` + ``NAME.json`` (kind ``pid``) for the gains of ``config_path``.

    With ``tune`` the gains come from :func:`tune_pid` instead (the YAML is not changed). With
    ``evaluate`` the sidecar gets the offline closed-loop metrics of the three default
    scenarios. The sidecar always records the linear closed-loop spectral radius for input
    gains 0.8 / 1 / 1.2 and 0-3 samples of computation delay.
    """
    cfg = load_pid_config(config_path)
    model = load_model_file(cfg.get("model_file") or paper_model_path())
    gains: PidGains = cfg["gains"]
    if tune:
        gains, info = tune_pid(model)
        cfg["tuning"] = {**info, "from": "export_pid(tune=True)"}
    name = str(cfg.get("name", "pid"))
    w = pid_weights(gains, model.dt)
    out_dir = Path(out_dir)
    export_onnx(linear_law(w), out_dir / f"{name}.onnx", name=name)
    rho = {
        f"input_gain={ig},delay={d}": spectral_radius(model, gains, ig, d)
        for ig in SIDECAR_INPUT_GAINS
        for d in SIDECAR_DELAYS
    }
    training = {
        "method": "velocity-form PID, u(k-1) = applied voltage (inherent anti-windup)",
        "law": "u = u(k-1) + Kp[b(r-r1) - (th-th1)] + Ki Ts (r-th) - Kd (thd-thd1)",
        "gains": gains.to_dict(),
        "regressor_weights": w.tolist(),
        "model": model.name,
        "discretization": model.discretization,
        "dt": model.dt,
        "closed_loop_spectral_radius": rho,
        "tuning": cfg.get("tuning", {}),
    }
    sidecar = Sidecar(
        name=name, kind="pid", onnx_file=f"{name}.onnx", regressor=PID_REGRESSOR,
        architecture={"type": "linear", "layers": [{"size": 1, "activation": "linear"}]},
        training=training,
        description="Velocity-form PID on theta with set-point weight; baseline.",
    )
    path = write_sidecar(sidecar, out_dir / f"{name}.json")
    if evaluate:
        from rfl_inverse_controller.loop.offline_metrics import OFFLINE_SOURCE, closed_loop_metrics
        from rfl_inverse_controller.policy.exported import OnnxPolicy

        policy = OnnxPolicy(path)
        metrics = {
            "source": OFFLINE_SOURCE,
            "scenarios": closed_loop_metrics(policy, PID_REGRESSOR, model),
        }
        sidecar = Sidecar(**{**sidecar.__dict__, "metrics": metrics})
        path = write_sidecar(sidecar, path)
    return path
