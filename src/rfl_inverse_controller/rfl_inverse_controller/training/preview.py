"""Neural inverse model with reference preview (SPEC §5, issue 7): an inverse model that works.

The paper's one-step inverse (eq. 13) cannot work on this plant: the θ channel is
non-minimum-phase (C·B < 0, right-half-plane zeros), so the exact one-step inverse is unstable.
The *h-step* inverse is well behaved. If the voltage is constant over ``[k, k+h)``,

    θ(k+h) = C₀ Ad^h x(k) + g_h u(k),        g_h = C₀ Σ_{j<h} Ad^j Bd,

and the state is a linear function of the published window, ``x(k) = M⁻¹ [y(k); ẏ(k) − C B
u(k−1)]`` with ``M = [C; C A]`` of full rank (SPEC §1; the rates are from the left). So

    u(k) = (θ(k+h) − C₀ Ad^h x(k)) / g_h = F(θ(k+h), θ(k), α(k), θ̇(k), α̇(k), u(k−1))

is an exact, *linear* map from "the θ I want h samples from now" and the measured window to the
voltage. An MLP learns F **from plant data**; in closed loop the desired future θ is the
reference. With |u| ≤ 10 V the map that the saturated plant inverts is ``sat(F)``: a desired θ
beyond what 10 V reaches in h samples maps to the limit. This module makes the data, trains the
MLP with Levenberg-Marquardt (:func:`~rfl_inverse_controller.training.lm.train_lm`) and exports
``P<h>.onnx`` + ``P<h>.json`` (kind ``mlp_preview``).

Training data (:class:`PreviewRecipe`, :func:`preview_voltage`, :func:`preview_dataset`)
---------------------------------------------------------------------------------------
* Open-loop simulation of the plant with the plant's own stepping code
  (:func:`~rfl_inverse_controller.training.data.open_loop_record`, Euler by default).
* Excitation on the preview's time scale: a random step voltage made of *long* holds of
  ``h .. long_hold_max·h`` samples and, with probability ``short_prob``, *short* holds of
  ``1 .. h−1`` samples between them (they excite the flexible mode and make u(k−1) differ from
  u(k) at the start of the next long hold). A level is ±10 V (the saturation, probability
  ``sat_prob``), uniform in ±``small_v`` (slow motion near rest, probability ``small_prob``) or
  uniform in ±``amplitude_v``.
* Samples: only the k at which the applied voltage stays constant over ``[k, k+h)``, so that
  θ(k+h) is exactly determined by the window and u(k) (the relation above holds to round-off;
  :func:`predictive_inverse_weights` checks it). The regressor's desired-θ entry is the
  plant's own θ(k+h); the target is the applied u(k).
* Saturation samples: every kept sample with |u(k)| = 10 V is copied ``sat_copies`` times with
  the desired θ pushed beyond θ(k+h) by δ ~ U(0, ``sat_extra_deg``) in the direction of u, with
  the same target ±10 V: what the saturated plant does for a target it cannot reach in h
  samples. These are the only samples whose desired θ is not one the plant reached.

Preview and horizon
-------------------
The network is trained for horizon h (desired θ at k+h). In closed loop the controller's
regressor term is ``theta_ref@-p``: the reference p ≤ h samples ahead is fed as the desired
θ(k+h). ``p = h`` is the literal inverse; but the plant then starts moving h samples before a
reference step, and with h ≥ 25 it leaves the ±2 % band of the plateau before the step, so a
plateau followed by a step never "settles" by SPEC §6 (measured: 0.35° at h = 25, 0.8° at
h = 50 against a 0.2° band of a 10° plateau). ``p < h`` adds a pure delay of h − p samples.
The choice is recorded in the sidecar (``training.horizon_samples``, ``training.preview_samples``).

Shipped: ``P50`` = h 50 (0.1 s), p 12, one hidden layer of 10 logsig units, 400 s of data,
seed 0 (``rfl train-preview --horizon 50 --settling-bound``). h was chosen by closed-loop
results: h = 10-20 rings (the model-based h-step inverse takes 4.8 s, or never settles, on
variable_periodic_step), h = 25 raises
|alpha| and is the most sensitive to a ±20 % input-gain error, h = 75-150 are slower to settle;
C5-like (12, 2), 5, 10 and 20 hidden units all give the same closed loop to within 0.01 s.

Voltage limit: the 30° steps of ``variable_periodic_step`` cannot settle in 2 s with
|u| <= 10 V. :func:`minimum_settling_time` (an LP over all voltage sequences) gives 2.058 s
without preview and 2.034 s with 12 samples of it for the -10 -> 20° step; P50 takes 2.054 s.
With 200 samples of preview the bound is 1.944 s, and the closed-loop trained ``S200``
(:mod:`~rfl_inverse_controller.training.specialized`) settles that step in 1.986 s.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import Sidecar, write_sidecar
from rfl_inverse_controller.policy.mlp import MlpWeights
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.policy.regressor import RegressorSpec, build_regressor_matrix
from rfl_inverse_controller.training.data import array_hash, open_loop_record
from rfl_plant_sim.plant.model import PlantModel
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import PAPER_SCENARIOS, load_scenario
from rfl_reference.tracking.criteria import GOAL

__all__ = [
    "LQR_IAE_REFERENCE",
    "PREVIEW_KIND",
    "PreviewData",
    "PreviewRecipe",
    "closed_loop_metrics",
    "constant_ahead",
    "goal_check",
    "goal_metrics_record",
    "minimum_settling_time",
    "mlp_architecture",
    "predictive_inverse_weights",
    "preview_dataset",
    "preview_name",
    "preview_spec",
    "preview_voltage",
    "train_preview",
]

FloatArray = NDArray[np.float64]

PREVIEW_KIND = "mlp_preview"
SATURATION_V = 10.0


#: IAE of the shipped LQR (load_policy('lqr')) on the default scenarios, deg*s (measured).
LQR_IAE_REFERENCE: dict[str, float] = {
    "step": 15.04,
    "variable_periodic_step": 117.28,
    "constant_periodic_step": 172.94,
}

_MEASURED = ("theta@0", "alpha@0", "theta_dot@0", "alpha_dot@0", "u@1")


def preview_spec(preview: int) -> RegressorSpec:
    """``[theta_ref(k+p), theta(k), alpha(k), theta_dot(k), alpha_dot(k), u(k-1)]``."""
    if isinstance(preview, bool) or not isinstance(preview, int) or preview < 0:
        raise ValueError(f"preview must be a whole number of samples >= 0, got {preview!r}")
    return RegressorSpec.parse([f"theta_ref@{-preview}", *_MEASURED])


def preview_name(horizon: int) -> str:
    """The shipped name of the preview model of horizon ``h``: ``P<h>``."""
    return f"P{int(horizon)}"


# --------------------------------------------------------------------------------------------
# the model-based map the MLP learns (for checks and comparison; the MLP never sees it)
# --------------------------------------------------------------------------------------------


def predictive_inverse_weights(model: PlantModel, horizon: int) -> tuple[FloatArray, float]:
    """Weights ``w`` (6,) with ``u(k) = w · phi(k)`` for the regressor of :func:`preview_spec`.

    ``phi = [θ_des(k+h), θ(k), α(k), θ̇(k), α̇(k), u(k−1)]``; returns ``(w, g_h)``. This is the
    exact h-step inverse of the model when u is constant over ``[k, k+h)``.
    """
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1 sample, got {horizon}")
    A, B, C = model.A, model.B, model.C
    Ad, Bd = model.discrete()
    M = np.vstack([C, C @ A])
    Minv = np.linalg.inv(M)
    acc = np.zeros_like(Bd)
    power = np.eye(model.order)
    for _ in range(horizon):
        acc += power @ Bd
        power = Ad @ power
    g = float((C[0] @ acc)[0])
    state = -(C[0] @ power @ Minv) / g  # acts on [θ, α, θ̇ − CB₀u, α̇ − CB₁u]
    cb = (C @ B).ravel()
    u_prev = -float(state[2] * cb[0] + state[3] * cb[1])
    return np.concatenate([[1.0 / g], state, [u_prev]]), g


# --------------------------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PreviewRecipe:
    """How the preview training set is made (recorded in the sidecar; see module docstring).

    Hold lengths are in multiples of the horizon h; voltages in V; angles in deg.
    """

    horizon: int = 50
    duration_s: float = 400.0
    long_hold_max: float = 2.0
    short_prob: float = 0.5
    sat_prob: float = 0.2
    small_prob: float = 0.3
    small_v: float = 2.0
    amplitude_v: float = SATURATION_V
    sat_copies: int = 1
    sat_extra_deg: float = 45.0
    seed: int = 0
    integrator: str = "euler"

    def __post_init__(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"horizon must be a positive number of samples, got {self.horizon!r}")
        if not self.duration_s > 0:
            raise ValueError(f"duration_s must be positive, got {self.duration_s}")
        if not self.long_hold_max >= 1.0:
            raise ValueError(f"long_hold_max must be >= 1 (holds >= h), got {self.long_hold_max}")
        for name in ("short_prob", "sat_prob", "small_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.sat_prob + self.small_prob > 1.0:
            raise ValueError("sat_prob + small_prob must not exceed 1")
        if not 0 < self.amplitude_v <= SATURATION_V or not 0 < self.small_v <= SATURATION_V:
            raise ValueError(f"voltages must be in (0, {SATURATION_V}] V")
        if self.sat_copies < 0 or self.sat_extra_deg < 0:
            raise ValueError("sat_copies and sat_extra_deg must be >= 0")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


def preview_voltage(recipe: PreviewRecipe, dt_s: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """The excitation ``u(0..N-1)`` (V) and a mask of the samples that start a long hold.

    Long holds last ``h .. long_hold_max h`` samples; each is preceded, with probability
    ``short_prob``, by a short hold of ``1 .. h-1`` samples. Levels: ±10 V with probability
    ``sat_prob``, uniform in ±small_v with ``small_prob``, else uniform in ±amplitude_v.
    """
    rng = np.random.default_rng(recipe.seed)
    h = recipe.horizon
    n = int(round(recipe.duration_s / dt_s))
    u = np.empty(n)
    long_start = np.zeros(n, dtype=bool)
    long_max = max(int(math.floor(recipe.long_hold_max * h)), h)

    def level() -> float:
        r = rng.uniform()
        if r < recipe.sat_prob:
            return float(rng.choice([-SATURATION_V, SATURATION_V]))
        if r < recipe.sat_prob + recipe.small_prob:
            return float(rng.uniform(-recipe.small_v, recipe.small_v))
        return float(rng.uniform(-recipe.amplitude_v, recipe.amplitude_v))

    k = 0
    while k < n:
        if h > 1 and rng.uniform() < recipe.short_prob:
            length = int(rng.integers(1, h))
            u[k : k + length] = level()
            k += length
            if k >= n:
                break
        length = int(rng.integers(h, long_max + 1))
        u[k : k + length] = level()
        long_start[k] = True
        k += length
    return u, long_start


@dataclass(frozen=True)
class PreviewData:
    """A preview training set: regressors ``X`` (M, 6) in :func:`preview_spec` order, targets."""

    X: FloatArray
    y: FloatArray
    k: NDArray[np.int64]
    n_exact: int
    n_switch: int
    n_saturation: int
    hash: str
    excitation_hash: str

    def summary(self) -> dict[str, Any]:
        """Counts and hash, for the sidecar."""
        return {
            "samples": int(self.X.shape[0]),
            "exact_samples": self.n_exact,
            "switch_samples": self.n_switch,
            "saturation_samples": self.n_saturation,
            "hash": self.hash,
            "excitation_hash": self.excitation_hash,
        }


def constant_ahead(u: FloatArray, horizon: int) -> NDArray[np.bool_]:
    """``mask[k]``: ``u`` is constant over ``[k, k + horizon)`` (and k + horizon < N)."""
    n = u.size
    # remaining[k] = number of samples from k to the end of k's constant run
    remaining = np.empty(n, dtype=np.int64)
    remaining[-1] = 1
    for i in range(n - 2, -1, -1):
        remaining[i] = remaining[i + 1] + 1 if u[i] == u[i + 1] else 1
    mask = remaining >= horizon
    mask[max(n - horizon, 0) :] = False
    return mask


def preview_dataset(model: PlantModel, recipe: PreviewRecipe) -> PreviewData:
    """Simulate the excitation open loop and build ``(X, y)`` (see the module docstring)."""
    h = recipe.horizon
    u_cmd, _ = preview_voltage(recipe, model.dt)
    record = open_loop_record(model, u_cmd, integrator=recipe.integrator)
    applied = np.clip(u_cmd, -SATURATION_V, SATURATION_V)
    X, target, ks = build_regressor_matrix(
        preview_spec(h),
        {
            "theta": record.theta_deg,
            "alpha": record.alpha_deg,
            "theta_dot": record.theta_rate_deg_s,
            "alpha_dot": record.alpha_rate_deg_s,
            "u": applied,
            "theta_ref": record.theta_deg,  # the desired θ(k+h) is the plant's own θ(k+h)
        },
        model.dt,
    )
    keep = constant_ahead(applied, h)[ks] & (ks >= 1)
    X, target, ks = X[keep], target[keep], ks[keep]
    n_switch = int(np.count_nonzero(X[:, 5] != target))
    rng = np.random.default_rng(recipe.seed + 1)
    sat = np.flatnonzero(np.abs(target) >= SATURATION_V)
    parts_x, parts_y, parts_k = [X], [target], [ks]
    for _ in range(recipe.sat_copies):
        Xs = X[sat].copy()
        Xs[:, 0] += np.sign(target[sat]) * rng.uniform(0.0, recipe.sat_extra_deg, sat.size)
        parts_x.append(Xs)
        parts_y.append(target[sat].copy())
        parts_k.append(ks[sat].copy())
    Xa = np.concatenate(parts_x)
    ya = np.concatenate(parts_y)
    return PreviewData(
        X=Xa,
        y=ya,
        k=np.concatenate(parts_k),
        n_exact=int(X.shape[0]),
        n_switch=n_switch,
        n_saturation=int(Xa.shape[0] - X.shape[0]),
        hash=array_hash(Xa, ya),
        excitation_hash=array_hash(u_cmd),
    )


# --------------------------------------------------------------------------------------------
# closed-loop evaluation and the goal of issue 7
# --------------------------------------------------------------------------------------------


def closed_loop_metrics(
    policy: Callable[[FloatArray], float],
    spec: RegressorSpec,
    model: PlantModel,
    scenarios: Sequence[str] = PAPER_SCENARIOS,
    saturation_v: float = SATURATION_V,
) -> dict[str, dict[str, Any]]:
    """SPEC §6 metrics of offline closed-loop runs (== the lock-step graph), per scenario.

    Each entry holds ``settling_time_s`` (worst plateau, None if one never settles),
    ``overshoot_pct``, ``ess_deg``, ``alpha_peak_deg``, ``iae``, ``rmse_deg``, ``itae``,
    ``u_max_v`` (largest |command|) and the per-step settling times.
    """
    from rfl_reference.tracking.metrics import compute_metrics

    out: dict[str, dict[str, Any]] = {}
    for name in scenarios:
        rec = simulate_closed_loop(
            PlantSimulator(model, saturation_v=saturation_v), policy, spec, load_scenario(name)
        )
        m = compute_metrics(rec.t_s, rec.theta_deg, rec.alpha_deg, rec.ref_deg, model.dt)
        d = m.to_dict()
        out[name] = {
            "settling_time_s": d["settling_time_s"],
            "overshoot_pct": d["overshoot_pct"],
            "ess_deg": d["ess_deg"],
            "alpha_peak_deg": d["alpha_peak_deg"],
            "alpha_range_deg": [d["alpha_min_deg"], d["alpha_max_deg"]],
            "iae": d["iae"],
            "rmse_deg": d["rmse_deg"],
            "itae": d["itae"],
            "u_max_v": float(np.max(np.abs(rec.command_v))),
            "step_settling_s": [s["settling_time_s"] for s in d["steps"]],
        }
    return out


def goal_check(
    metrics: Mapping[str, Mapping[str, Any]],
    lqr_iae: Mapping[str, float] | None = None,
    goal: Mapping[str, float] = GOAL,
) -> dict[str, dict[str, bool]]:
    """Per scenario, which points of the issue-7 goal hold (``all`` = every one)."""
    lqr_iae = LQR_IAE_REFERENCE if lqr_iae is None else lqr_iae
    out: dict[str, dict[str, bool]] = {}
    for name, m in metrics.items():
        ts = m["settling_time_s"]
        checks = {
            "settling": ts is not None and ts <= goal["settling_time_s"],
            "overshoot": m["overshoot_pct"] <= goal["overshoot_pct"],
            "ess": abs(m["ess_deg"]) <= goal["ess_deg"],
            "alpha": m["alpha_peak_deg"] < goal["alpha_peak_deg"],
        }
        if name in lqr_iae:
            checks["iae"] = m["iae"] <= goal["iae_ratio_to_lqr"] * lqr_iae[name]
        checks["all"] = all(checks.values())
        out[name] = checks
    return out


def goal_metrics_record(runs: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The sidecar's ``metrics``: the offline runs of :func:`closed_loop_metrics` and their goal
    check.
    """
    return {
        "source": "offline closed loop (simulate_closed_loop == lock-step graph), Euler, 10 V",
        "scenarios": dict(runs),
        "lqr_iae": dict(LQR_IAE_REFERENCE),
        "goal": dict(GOAL),
        "goal_check": goal_check(runs),
    }


def mlp_architecture(hidden: Sequence[int]) -> dict[str, Any]:
    """The sidecar's ``architecture`` of a logsig MLP with a linear output."""
    return {
        "type": "mlp",
        "hidden": list(hidden),
        "activations": ["logsig"] * len(hidden) + ["purelin"],
        "normalisation": "mapminmax [-1, 1] on inputs and output, inside the ONNX graph",
    }


def minimum_settling_time(
    model: PlantModel,
    r_from_deg: float,
    r_to_deg: float,
    band_before_deg: float,
    preview_samples: int = 0,
    saturation_v: float = SATURATION_V,
    tail_s: float = 1.5,
    t_max_s: float = 4.0,
) -> float:
    """Lower bound on the ±2 % settling time of a step for *any* controller with |u| <= limit.

    The plant starts at rest at ``r_from_deg``; the voltage may leave its holding value
    ``preview_samples`` samples before the step (what a controller with that much preview can
    do) as long as theta stays within ``band_before_deg`` of ``r_from_deg`` until the step (the
    previous plateau's band, else that plateau would not settle). The smallest whole number of
    samples T after which theta can stay within ±2 % of ``r_to_deg`` for ``tail_s`` is found by
    bisection over linear-programming feasibility problems (scipy HiGHS); returns T in s.
    """
    from scipy.optimize import linprog

    Ad, Bd = model.discrete()
    c0 = model.C[0]
    dc = float(model.dc_gain()[0])
    u_eq = r_from_deg / dc
    x0 = -np.linalg.solve(model.A, model.B[:, 0] * u_eq)
    band = 0.02 * abs(r_to_deg - r_from_deg)
    pre = int(preview_samples)
    n_tail = int(round(tail_s / model.dt))

    def feasible(n_settle: int) -> bool:
        n_u = pre + n_settle + n_tail
        free = np.empty(n_u + 1)
        impulse = np.zeros(n_u + 1)
        xf = x0.copy()
        xi = Bd[:, 0].copy()
        for k in range(n_u + 1):
            free[k] = c0 @ xf
            xf = Ad @ xf
            if k < n_u:
                impulse[k + 1] = c0 @ xi
                xi = Ad @ xi
        rows, lo, hi = [], [], []
        for k in list(range(1, pre)) + list(range(pre + n_settle, n_u + 1)):
            row = np.zeros(n_u)
            row[:k] = impulse[k:0:-1]
            centre, width = (r_from_deg, band_before_deg) if k < pre else (r_to_deg, band)
            rows.append(row)
            lo.append(centre - width - free[k])
            hi.append(centre + width - free[k])
        G = np.array(rows)
        res = linprog(
            np.zeros(n_u), A_ub=np.vstack([G, -G]), b_ub=np.concatenate([hi, -np.array(lo)]),
            bounds=[(-saturation_v, saturation_v)] * n_u, method="highs",
        )
        return bool(res.status == 0)

    lo_n, hi_n = 0, int(round(t_max_s / model.dt))
    if not feasible(hi_n):
        return math.inf
    while hi_n - lo_n > 1:
        mid = (lo_n + hi_n) // 2
        if feasible(mid):
            hi_n = mid
        else:
            lo_n = mid
    return hi_n * model.dt


def _settling_bounds(
    model: PlantModel, runs: Mapping[str, Mapping[str, Any]], preview: int
) -> dict[str, Any]:
    """:func:`minimum_settling_time` of the slowest step of each scenario missing the goal."""
    out: dict[str, Any] = {}
    for name, m in runs.items():
        ts = m["settling_time_s"]
        if ts is not None and ts <= GOAL["settling_time_s"]:
            continue
        levels = _step_levels(name)
        times = [math.inf if t is None else t for t in m["step_settling_s"]]
        i = int(np.argmax(times))
        # the plateau before the first step is no plateau (SPEC §6): no band applies there
        band_before = 0.02 * abs(levels[i] - levels[i - 1]) if i >= 1 else 1e3
        r_from, r_to = levels[i], levels[i + 1]
        bound = minimum_settling_time(model, r_from, r_to, band_before, preview)
        out[name] = {
            "step": [r_from, r_to],
            "achieved_s": times[i],
            "lower_bound_s": bound,
            "note": "no controller with |u| <= 10 V and this preview settles this step faster",
        }
    return out


def _step_levels(scenario: str) -> list[float]:
    """The reference levels of a scenario in order (the level before each step, then after)."""
    sc = load_scenario(scenario)
    n = int(round(sc.duration_s / 0.002))
    r = np.array([sc.value_at_ns(k * 2_000_000) for k in range(n)])
    idx = np.flatnonzero(np.diff(r) != 0) + 1
    return [float(r[0])] + [float(r[i]) for i in idx]


# --------------------------------------------------------------------------------------------
# training and export
# --------------------------------------------------------------------------------------------


def train_preview(
    model: PlantModel,
    out_dir: str | Path,
    horizon: int = 50,
    preview: int | None = None,
    hidden: Sequence[int] = (10,),
    seed: int = 0,
    recipe: PreviewRecipe | None = None,
    epochs: int = 300,
    name: str | None = None,
    evaluate: bool = True,
    settling_bound: bool = False,
    progress: Callable[[str], None] | None = None,
    num_threads: int = 1,
) -> Path:
    """Train ``P<h>`` and write ``DIR/P<h>.onnx``, ``DIR/P<h>.json`` and ``DIR/P<h>.log.jsonl``.

    Parameters
    ----------
    horizon
        h, samples: the network maps (desired θ(k+h), window) -> u(k).
    preview
        p, samples of reference preview the deployed controller reads as the desired θ(k+h)
        (default ``min(h, 12)``: the plant then leaves the previous plateau by about 0.1° before
        a step, half of the tightest ±2 % band of the scenarios; see the module docstring).
    hidden
        Hidden ``logsig`` layer sizes.
    seed
        Seed of the LM split and initial weights; the data use ``recipe.seed``.
    evaluate
        Run the three default scenarios offline and put the metrics and the goal check in the
        sidecar.
    settling_bound
        For every scenario that misses the settling goal, also record the
        :func:`minimum_settling_time` of its slowest step with the same preview (slow: minutes).
    """
    from rfl_inverse_controller.training.lm import LMConfig, train_lm

    start = time.perf_counter()
    recipe = recipe or PreviewRecipe(horizon=horizon)
    if recipe.horizon != horizon:
        raise ValueError(f"recipe horizon {recipe.horizon} != horizon {horizon}")
    preview = min(horizon, 12) if preview is None else int(preview)
    if not 0 <= preview <= horizon:
        raise ValueError(f"preview must be in [0, horizon={horizon}], got {preview}")
    name = name or preview_name(horizon)
    data = preview_dataset(model, recipe)
    config = LMConfig(goal=1e-12, min_grad=1e-10, epochs=epochs, max_fail=6,
                      num_threads=num_threads)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / f"{name}.log.jsonl"
    with log_path.open("w") as log_file:

        def report(log) -> None:  # type: ignore[no-untyped-def]
            log_file.write(json.dumps(log.to_dict()) + "\n")
            if progress:
                progress(f"{name} epoch {log.epoch:3d}: train {log.train_mse:.3e} "
                         f"val {log.val_mse:.3e} mu {log.mu:.1e}")

        result = train_lm(data.X, data.y, tuple(hidden), seed=seed, config=config,
                          progress=report)
    weights: MlpWeights = result.weights
    spec = preview_spec(preview)
    exact_w, g_h = predictive_inverse_weights(model, horizon)
    training: dict[str, Any] = {
        "algorithm": "Levenberg-Marquardt (MATLAB trainlm semantics), float64",
        "horizon_samples": horizon,
        "preview_samples": preview,
        "horizon_s": horizon * model.dt,
        "preview_s": preview * model.dt,
        "target": (
            "u(k) = applied voltage; input 0 = desired theta(k+h) (in training the plant's own "
            "theta(k+h)); only samples with u constant over [k, k+h), plus saturation copies"
        ),
        "closed_loop_input_0": f"theta_ref(k+{preview}) read as the desired theta(k+{horizon})",
        "model": model.name,
        "data": {
            **recipe.to_dict(),
            **data.summary(),
            "generator": "rfl_inverse_controller.training.preview.preview_dataset",
        },
        "seed": seed,
        "g_h_deg_per_v": g_h,
        "model_based_weights": exact_w.tolist(),
        "wall_s": None,
        **result.to_dict(),
    }
    export_onnx(weights, out_dir / f"{name}.onnx", name=name)
    metrics: dict[str, Any] = {}
    if evaluate:
        from rfl_inverse_controller.policy.exported import OnnxPolicy

        tmp = Sidecar(name=name, kind=PREVIEW_KIND, onnx_file=f"{name}.onnx", regressor=spec)
        sidecar_path = write_sidecar(tmp, out_dir / f"{name}.json")
        policy = OnnxPolicy(sidecar_path)
        runs = closed_loop_metrics(policy, spec, model)
        metrics = goal_metrics_record(runs)
        if settling_bound:
            metrics["settling_lower_bound"] = _settling_bounds(model, runs, preview)
    training["wall_s"] = round(time.perf_counter() - start, 1)
    sidecar = Sidecar(
        name=name,
        kind=PREVIEW_KIND,
        onnx_file=f"{name}.onnx",
        regressor=spec,
        architecture=mlp_architecture(hidden),
        training=training,
        metrics=metrics,
        description=(
            f"Neural inverse model with reference preview: u(k) = N(theta_des(k+{horizon}), "
            f"theta, alpha, theta_dot, alpha_dot at k, u(k-1)), learned from open-loop plant "
            f"data; in closed loop theta_des = theta_ref(k+{preview})."
        ),
    )
    return write_sidecar(sidecar, out_dir / f"{name}.json")
