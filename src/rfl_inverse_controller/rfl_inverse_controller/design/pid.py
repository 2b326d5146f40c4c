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

from rfl_inverse_controller.policy.exported import Sidecar, write_sidecar
from rfl_inverse_controller.policy.mlp import linear_law
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_plant_sim.common.yaml_file import read_yaml_mapping
from rfl_plant_sim.plant.model import PlantModel, load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator

__all__ = [
    "PID_SPEC",
    "PidError",
    "PidGains",
    "closed_loop_matrix",
    "spectral_radius",
    "export_pid",
    "load_pid_config",
    "pid_weights",
    "step_cost",
    "tune_pid",
]

FloatArray = NDArray[np.float64]

PID_SPEC = RegressorSpec.parse(
    ["theta_ref@0", "theta_ref@1", "theta@0", "theta@1", "theta_dot@0", "theta_dot@1", "u@1"]
)


class PidError(ValueError):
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
    """The linear law's weights on :data:`PID_SPEC`, shape (7,)."""
    kp, ki, kd, b = gains.kp, gains.ki, gains.kd, gains.setpoint_weight
    kit = ki * dt_s
    return np.array([b * kp + kit, -b * kp, -kp - kit, kp, -kd, kd, 1.0])


def closed_loop_matrix(
    model: PlantModel, gains: PidGains, input_gain: float = 1.0, delay_samples: int = 0
) -> FloatArray:
    """Linear (unsaturated) closed-loop transition matrix, reference set to 0.

    State ``[x(k), u_a(k-1), theta(k-1), theta_dot(k-1), c(k-d) .. c(k-1)]`` with ``u_a`` the
    applied voltage and ``c`` the commands still queued by a computation delay of
    ``delay_samples`` = d (the command computed at k is applied over k + d, as in
    :func:`~rfl_inverse_controller.loop.simulate.simulate_closed_loop`). ``input_gain`` scales
    the plant's B (the rates the window sees use the scaled B too).
    """
    Ad, Bd = model.discrete()
    b = model.B[:, 0] * input_gain
    bd = Bd[:, 0] * input_gain
    c0 = model.C[0]
    w = pid_weights(gains, model.dt)
    thd_x = c0 @ model.A
    thd_u = float(c0 @ b)
    n = model.order
    d = int(delay_samples)
    size = n + 3 + d
    # command c(k) = a_x x + a_u u_a(k-1) + a_t theta(k-1) + a_d theta_dot(k-1)
    row_c = np.zeros(size)
    row_c[:n] = w[2] * c0 + w[4] * thd_x
    row_c[n] = w[6] + w[4] * thd_u
    row_c[n + 1] = w[3]
    row_c[n + 2] = w[5]
    row_a = row_c.copy() if d == 0 else np.eye(size)[n + 3]  # applied over sample k
    Z = np.zeros((size, size))
    Z[:n, :n] = Ad
    Z[:n, :] += np.outer(bd, row_a)
    Z[n, :] = row_a
    Z[n + 1, :n] = c0
    Z[n + 2, :n] = thd_x
    Z[n + 2, n] = thd_u
    for j in range(d - 1):
        Z[n + 3 + j, n + 4 + j] = 1.0
    if d:
        Z[size - 1, :] = row_c
    return Z


def spectral_radius(
    model: PlantModel, gains: PidGains, input_gain: float = 1.0, delay_samples: int = 0
) -> float:
    """Largest |eigenvalue| of :func:`closed_loop_matrix` (< 1: the linear loop is stable)."""
    Z = closed_loop_matrix(model, gains, input_gain, delay_samples)
    return float(np.max(np.abs(np.linalg.eigvals(Z))))


def _simulate_step(
    model: PlantModel, gains: PidGains, step_deg: float, duration_s: float, t_step_s: float,
    input_gain: float = 1.0, saturation_v: float = 10.0, delay_samples: int = 0,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """theta, alpha, reference of a step run with the PID law (plant: :class:`PlantSimulator`)."""
    if input_gain != 1.0:
        model = PlantModel(A=model.A, B=model.B * input_gain, C=model.C, D=model.D,
                           dt=model.dt, discretization=model.discretization, name=model.name)
    plant = PlantSimulator(model, saturation_v=saturation_v)
    w = pid_weights(gains, model.dt)
    n = int(round(duration_s / model.dt))
    k_step = int(round(t_step_s / model.dt))
    theta = np.empty(n)
    alpha = np.empty(n)
    ref = np.where(np.arange(n) >= k_step, step_deg, 0.0)
    prev: tuple[float, float, float] | None = None
    queue = [0.0] * delay_samples
    for k in range(n):
        s = plant.measure()
        cur = (ref[k], s.theta_deg, s.theta_rate_deg_s)
        if prev is None:
            prev = cur
        phi = (cur[0], prev[0], cur[1], prev[1], cur[2], prev[2], s.u_prev_v)
        u = float(np.dot(w, phi))
        theta[k] = s.theta_deg
        alpha[k] = s.alpha_deg
        u = u if math.isfinite(u) else 0.0
        if delay_samples:
            queue.append(u)
            u = queue.pop(0)
        plant.step(u)
        prev = cur
        if not abs(s.theta_deg) < 1e4:
            theta[k:] = np.nan
            alpha[k:] = np.nan
            break
    return theta, alpha, ref


def step_cost(
    model: PlantModel, gains: PidGains, step_deg: float = 20.0, duration_s: float = 8.0,
    input_gain: float = 1.0, alpha_soft_deg: float = 4.0, delay_samples: int = 0,
) -> dict[str, float]:
    """Tuning cost of one step run: settling (±2 %) + 0.02 ITAE + overshoot and |alpha| penalties.

    Returns the cost and its parts (settling s, overshoot %, |alpha|peak deg, ITAE).
    """
    t_step = 0.2
    theta, alpha, ref = _simulate_step(model, gains, step_deg, duration_s, t_step, input_gain,
                                       delay_samples=delay_samples)
    if not np.all(np.isfinite(theta)):
        return {"cost": 1e6, "settling_s": math.inf, "overshoot_pct": math.inf,
                "alpha_peak_deg": math.inf, "itae": math.inf}
    dt = model.dt
    t = np.arange(theta.size) * dt
    after = t >= t_step - 1e-12
    e = ref - theta
    itae = float(np.sum((t[after] - t_step) * np.abs(e[after])) * dt)
    peak_excess = float(np.max(np.sign(step_deg) * (theta[after] - step_deg)))
    overshoot = max(0.0, peak_excess) / abs(step_deg) * 100
    outside = np.flatnonzero(np.abs(e[after]) > 0.02 * abs(step_deg))
    settling = 0.0 if outside.size == 0 else (outside[-1] + 1) * dt
    if outside.size and outside[-1] == int(np.count_nonzero(after)) - 1:
        settling = duration_s  # never settled within the run
    peak = float(np.max(np.abs(alpha)))
    cost = (settling + 0.02 * itae + 0.5 * max(0.0, overshoot - 1.0)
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
            return 1e6
        try:
            gains = PidGains.from_vector(v)
        except PidError:
            return 1e6
        for ig in (1.0, *robust_gains):
            for delay in (0, *robust_delays):
                rho = spectral_radius(model, gains, ig, delay)
                limit = rho_max if delay == 0 else rho_delay_max
                if rho > limit:
                    return 1e3 + 1e3 * (rho - limit)
        total = sum(w * step_cost(model, gains, s)["cost"] for s, w in zip(steps_deg, step_weights))
        if delayed_step_weight and worst_delay:
            total += delayed_step_weight * step_cost(
                model, gains, steps_deg[0], delay_samples=worst_delay)["cost"]
        return float(total)

    de = differential_evolution(cost, list(bounds), seed=seed, popsize=popsize,
                                maxiter=maxiter, tol=1e-6, polish=False)
    nm = minimize(cost, de.x, method="Nelder-Mead", options={"maxfev": 200})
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
        for ig in (0.8, 1.0, 1.2)
        for d in (0, 1, 2, 3)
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
        name=name, kind="pid", onnx_file=f"{name}.onnx", regressor=PID_SPEC,
        architecture={"type": "linear", "layers": [{"size": 1, "activation": "linear"}]},
        training=training,
        description="Velocity-form PID on theta with set-point weight; baseline.",
    )
    path = write_sidecar(sidecar, out_dir / f"{name}.json")
    if evaluate:
        from rfl_inverse_controller.policy.exported import OnnxPolicy
        from rfl_inverse_controller.training.preview import closed_loop_metrics

        policy = OnnxPolicy(path)
        metrics = {
            "source": "offline closed loop (simulate_closed_loop == lock-step graph), Euler, 10 V",
            "scenarios": closed_loop_metrics(policy, PID_SPEC, model),
        }
        sidecar = Sidecar(**{**sidecar.__dict__, "metrics": metrics})
        path = write_sidecar(sidecar, path)
    return path
