"""Specialized (closed-loop) inverse learning through the differentiable plant (issue 7, SPEC §5).

The preview inverse model ``P50`` (:mod:`~rfl_inverse_controller.training.preview`) is learned
open loop and settles the 30° steps of ``variable_periodic_step`` in 2.05 s; the LP bound of
:func:`~rfl_inverse_controller.training.preview.minimum_settling_time` says any controller with
|u| <= 10 V needs at least 2.058 s without preview, 1.976 s with 100 samples and 1.944 s with
200 (0.4 s) of it. So the goal of 2 s needs a long preview *and* a nearly time-optimal law. This
module trains such a law: the same kind of MLP (``logsig`` hidden layers, linear output,
``mapminmax`` inside the ONNX graph), fed the reference at several preview offsets, trained in
closed loop ("specialized inverse learning") by back-propagation through time through the
plant model in torch.

1. **Warm start** (:func:`teacher_dataset`, :func:`fit_teacher`): imitate an exported
   controller (default ``P50``) on its own closed loop over random steps: Adam, then L-BFGS on
   the mean squared voltage error.
2. **Closed-loop training** (:func:`rollout`, :func:`closed_loop_loss`): a fixed set of step
   episodes (:func:`step_episodes`), each starting at rest on r0 with the equilibrium voltage,
   r0 held ``pre_s`` then r1 for ``post_s``; L-BFGS on a loss made of the IAE and squared hinge
   penalties on what the goal measures: outside ``band_margin`` x the ±2 % band after
   ``settle_after_s``, leaving ``band_margin`` x ``band_before_deg`` of r0 before the step (the
   previous plateau must stay settled), overshoot beyond ``overshoot_free_pct``, and the mean
   error of the last second. The plant's saturation is a hard clamp in the rollout. For the
   first stage 5 % of the gradient passes a saturated sample (a saturated command still
   learns which way to move); after that the gradient is the true one (0 while saturated), so
   the line search sees the loss it gets. Later stages may tighten the loss (``lbfgs.stages``).
   Each round's network is exported and scored on the three scenarios; the round with the
   most goal points, then the shortest slowest settling, is kept.

The rollout is the plant of :class:`~rfl_plant_sim.plant.simulator.PlantSimulator` written in torch: the
same ``x(k+1) = Ad x(k) + Bd sat(u(k))`` with ``(Ad, Bd) = model.discrete()`` and the same
measurement (rates from the left, ``C (A x(k) + B u(k-1))``). A test holds the two equal to
round-off for the exported network, and the metrics are always computed by
:func:`~rfl_inverse_controller.training.preview.closed_loop_metrics` on the exported ONNX,
i.e. on exactly what the lock-step graph runs.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.exported import Sidecar, load_policy, write_sidecar
from rfl_inverse_controller.policy.mlp import MlpWeights, mapminmax_ranges
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_inverse_controller.training.preview import (
    SATURATION_V,
    closed_loop_metrics,
    goal_check,
    goal_metrics_record,
    mlp_architecture,
)
from rfl_plant_sim.common.yaml_file import read_yaml_mapping
from rfl_plant_sim.plant.model import PlantModel

__all__ = [
    "SPECIALIZED_KIND",
    "SpecializedError",
    "SpecializedRecipe",
    "closed_loop_loss",
    "load_specialized_recipe",
    "rollout",
    "specialized_spec",
    "step_episodes",
    "train_specialized",
]

FloatArray = NDArray[np.float64]
SPECIALIZED_KIND = "mlp_specialized"
_MEASURED = ("theta@0", "alpha@0", "theta_dot@0", "alpha_dot@0", "u@1")


class SpecializedError(ValueError):
    """The specialized-training configuration is invalid."""


@dataclass(frozen=True)
class SpecializedRecipe:
    """Everything :func:`train_specialized` does, as read from ``config/specialized.yaml``.

    Angles in deg, voltages in V, times in s. See the YAML file for what each field means.
    """

    name: str = "S200"
    model_file: str | None = None
    preview_offsets: tuple[int, ...] = (0, 6, 12, 25, 50, 75, 100, 125, 150, 175, 200)
    hidden: tuple[int, ...] = (32, 32)
    seed: int = 0
    warm_start: dict[str, Any] = field(default_factory=lambda: {
        "teacher": "P50", "episodes": 96, "adam_steps": 800, "adam_lr": 3e-3,
        "lbfgs_samples": 60000, "lbfgs_rounds": 6})
    episodes: dict[str, Any] = field(default_factory=lambda: {
        "pre_s": 0.4, "post_s": 3.0, "step_sizes_deg": [10, 15, 20, 25, 30],
        "start_levels_deg": [-20, -10, 0, 10, 20], "level_limit_deg": 22.0,
        "extra_pairs_deg": []})
    loss: dict[str, Any] = field(default_factory=lambda: {
        "settle_after_s": 1.85, "band_margin": 0.7, "band_before_deg": 0.2,
        "overshoot_free_pct": 1.0, "ess_scale_deg": 0.1,
        "weights": {"iae": 10.0, "settle": 20.0, "before": 100.0, "overshoot": 50.0,
                    "ess": 1.0, "du": 1e-3}})
    lbfgs: dict[str, Any] = field(default_factory=lambda: {
        "rounds": 30, "max_iter": 20, "history": 30})
    input_half_ranges: dict[str, float] | None = None

    def __post_init__(self) -> None:
        if self.input_half_ranges is not None:
            need = ("theta_ref", "theta", "alpha", "theta_dot", "alpha_dot", "u")
            bad = [k for k in need if not float(self.input_half_ranges.get(k, 0)) > 0]
            if bad:
                raise SpecializedError(f"input_half_ranges.{bad[0]} must be a positive number")
        offsets = tuple(int(p) for p in self.preview_offsets)
        if not offsets or min(offsets) < 0 or len(set(offsets)) != len(offsets):
            raise SpecializedError(
                f"preview_offsets must be distinct whole numbers >= 0, got {self.preview_offsets}")
        object.__setattr__(self, "preview_offsets", offsets)
        hidden = tuple(int(h) for h in self.hidden)
        if not hidden or min(hidden) < 1:
            raise SpecializedError(f"hidden must list positive layer sizes, got {self.hidden}")
        object.__setattr__(self, "hidden", hidden)
        for section, keys in (
            ("warm_start", ("teacher", "episodes", "adam_steps", "adam_lr", "lbfgs_samples",
                            "lbfgs_rounds")),
            ("episodes", ("pre_s", "post_s", "step_sizes_deg", "start_levels_deg",
                          "level_limit_deg")),
            ("loss", ("settle_after_s", "band_margin", "band_before_deg", "overshoot_free_pct",
                      "ess_scale_deg", "weights")),
            ("lbfgs", ("max_iter", "history")),
        ):
            value = getattr(self, section)
            if not isinstance(value, Mapping):
                raise SpecializedError(f"{section} must be a mapping, got {value!r}")
            missing = [k for k in keys if k not in value]
            if missing:
                raise SpecializedError(f"{section}: missing field '{missing[0]}'")
        w = self.loss["weights"]
        for key in ("iae", "settle", "before", "overshoot", "ess", "du"):
            if key not in w or not float(w[key]) >= 0:
                raise SpecializedError(f"loss.weights.{key} must be a number >= 0")
        post = float(self.episodes["post_s"])
        for st in self.stages():
            settle = float(st["loss"]["settle_after_s"])
            if not (post > 1.0 and post > settle >= 0.0):
                raise SpecializedError(
                    f"episodes.post_s ({post}) must exceed 1 s (the e_ss window) and "
                    f"loss.settle_after_s ({settle})")

    def stages(self) -> list[dict[str, Any]]:
        """The closed-loop training stages: ``lbfgs.stages`` (each ``rounds``, optional
        ``saturation_leak`` and ``loss`` overrides merged onto ``loss``), or one stage of
        ``lbfgs.rounds`` rounds.
        """
        raw = self.lbfgs.get("stages") or [{"rounds": self.lbfgs.get("rounds", 0)}]
        out = []
        for j, st in enumerate(raw):
            if not isinstance(st, Mapping) or not int(st.get("rounds", 0)) >= 1:
                raise SpecializedError(f"lbfgs.stages[{j}] needs rounds >= 1")
            unknown = sorted(set(st) - {"rounds", "saturation_leak", "loss"})
            if unknown:
                raise SpecializedError(f"lbfgs.stages[{j}]: unknown field '{unknown[0]}'")
            loss = {**self.loss, **dict(st.get("loss") or {})}
            if "weights" in (st.get("loss") or {}):
                loss["weights"] = {**self.loss["weights"], **st["loss"]["weights"]}
            out.append({"rounds": int(st["rounds"]),
                        "saturation_leak": float(st.get("saturation_leak", 0.0)),
                        "loss": loss})
        return out

    @property
    def preview(self) -> int:
        """Samples of reference preview the deployed controller needs (the largest offset)."""
        return max(self.preview_offsets)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (recorded in the sidecar)."""
        d = asdict(self)
        d["preview_offsets"] = list(self.preview_offsets)
        d["hidden"] = list(self.hidden)
        return d


def load_specialized_recipe(path: str | Path) -> SpecializedRecipe:
    """Read a :class:`SpecializedRecipe` from YAML; unknown fields are an error."""
    path = Path(path)
    data = read_yaml_mapping(path, "specialized-training configuration", SpecializedError)
    known = set(SpecializedRecipe.__dataclass_fields__)
    unknown = sorted(set(data) - known)
    if unknown:
        raise SpecializedError(f"{path}: unknown field '{unknown[0]}'")
    defaults = SpecializedRecipe()
    merged: dict[str, Any] = {}
    for key, value in data.items():
        default = getattr(defaults, key)
        merged[key] = {**default, **value} if isinstance(default, dict) and \
            isinstance(value, Mapping) else value
    try:
        return SpecializedRecipe(**merged)
    except SpecializedError as exc:
        raise SpecializedError(f"{path}: {exc}") from exc
    except (TypeError, ValueError) as exc:
        raise SpecializedError(f"{path}: {exc}") from exc


def specialized_spec(offsets: Sequence[int]) -> RegressorSpec:
    """``[theta_ref(k+p) for p in offsets], theta, alpha, theta_dot, alpha_dot (k), u(k-1)``."""
    return RegressorSpec.parse([f"theta_ref@{-int(p)}" for p in offsets] + list(_MEASURED))


# --------------------------------------------------------------------------------------------
# episodes and the differentiable closed loop
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Episodes:
    """Step episodes: start level ``r0`` (deg), end level ``r1``, the reference rows ``R``.

    ``R`` has shape (E, n + lead): the reference at samples 0 .. n + lead - 1, r0 up to the step
    sample ``k_step`` and r1 from it.
    """

    r0: FloatArray
    r1: FloatArray
    R: FloatArray
    k_step: int
    n: int


def step_episodes(
    levels: Sequence[tuple[float, float]], pre_s: float, post_s: float, lead: int, dt_s: float
) -> Episodes:
    """Episodes for the given ``(r0, r1)`` pairs (deg)."""
    pairs = np.asarray(levels, dtype=np.float64).reshape(-1, 2)
    k_step = int(round(pre_s / dt_s))
    n = k_step + int(round(post_s / dt_s))
    R = np.empty((pairs.shape[0], n + lead))
    R[:, :k_step] = pairs[:, :1]
    R[:, k_step:] = pairs[:, 1:]
    return Episodes(pairs[:, 0].copy(), pairs[:, 1].copy(), R, k_step, n)


def grid_pairs(episodes: Mapping[str, Any]) -> list[tuple[float, float]]:
    """The ``(r0, r1)`` pairs of a recipe: every start level x step size x sign within limits."""
    limit = float(episodes["level_limit_deg"])
    pairs = []
    for size in episodes["step_sizes_deg"]:
        for sign in (-1.0, 1.0):
            for r0 in episodes["start_levels_deg"]:
                r1 = float(r0) + sign * float(size)
                if abs(r1) <= limit:
                    pairs.append((float(r0), r1))
    pairs += [(float(a), float(b)) for a, b in episodes.get("extra_pairs_deg", [])]
    return pairs


def random_pairs(count: int, rng: np.random.Generator, sizes: tuple[float, float] = (8.0, 32.0),
                 limit: float = 22.0) -> list[tuple[float, float]]:
    """``count`` random steps: |size| uniform in ``sizes``, both levels within ±``limit``."""
    out = []
    while len(out) < count:
        r0 = rng.uniform(-limit, limit)
        r1 = r0 + rng.uniform(*sizes) * rng.choice([-1.0, 1.0])
        if abs(r1) <= limit:
            out.append((r0, r1))
    return out


def _torch():  # type: ignore[no-untyped-def]
    import torch

    torch.set_default_dtype(torch.float64)
    return torch


class TorchMlp:
    """The :class:`MlpWeights` forward pass in torch, with trainable weights (float64)."""

    def __init__(self, weights: MlpWeights) -> None:
        torch = _torch()
        self.params = []
        for w, b in zip(weights.weights, weights.biases):
            self.params += [torch.tensor(np.array(w), requires_grad=True),
                            torch.tensor(np.array(b), requires_grad=True)]
        self.activations = weights.activations
        self.lo = torch.tensor(np.array(weights.input_min))
        self.span = torch.tensor(np.where(weights.input_max == weights.input_min, 1.0,
                                          weights.input_max - weights.input_min))
        self.out_lo, self.out_hi = weights.output_min, weights.output_max
        self.input_min, self.input_max = weights.input_min, weights.input_max

    def __call__(self, phi):  # type: ignore[no-untyped-def]
        torch = _torch()
        z = 2.0 * (phi - self.lo) / self.span - 1.0
        for i, act in enumerate(self.activations):
            z = z @ self.params[2 * i].T + self.params[2 * i + 1]
            if act == "logsig":
                z = torch.sigmoid(z)
        return (self.out_hi - self.out_lo) * (z[:, 0] + 1.0) / 2.0 + self.out_lo

    def weights(self) -> MlpWeights:
        """The current weights as :class:`MlpWeights` (what :func:`export_onnx` takes)."""
        arrays = [p.detach().numpy().copy() for p in self.params]
        return MlpWeights(weights=tuple(arrays[0::2]), biases=tuple(arrays[1::2]),
                          activations=self.activations, input_min=self.input_min,
                          input_max=self.input_max, output_min=self.out_lo,
                          output_max=self.out_hi)


def initial_state(model: PlantModel, r0_deg: FloatArray) -> tuple[FloatArray, FloatArray]:
    """State (E, n) and voltage (E,) of the plant at rest on ``r0_deg`` (equilibrium)."""
    u_eq = np.asarray(r0_deg, dtype=np.float64) / float(model.dc_gain()[0])
    x_unit = -np.linalg.solve(model.A, model.B[:, 0])
    return u_eq[:, None] * x_unit[None, :], u_eq


def rollout(
    model: PlantModel,
    policy: Callable[[Any], Any],
    offsets: Sequence[int],
    R: FloatArray,
    n: int,
    x0: FloatArray,
    u0: FloatArray,
    saturation_v: float = SATURATION_V,
    leak: float = 0.0,
) -> tuple[Any, Any, Any]:
    """Closed loop in torch: returns θ, α (deg) and the commanded u (V), each (E, n).

    ``policy`` maps the (E, L) regressor of :func:`specialized_spec` to (E,) voltages; the plant
    steps as :class:`~rfl_plant_sim.plant.simulator.PlantSimulator` does (Euler or ZOH from
    ``model.discrete()``, saturation ``saturation_v``, rates from the left). ``leak`` > 0 lets
    that fraction of the gradient through a saturated sample (the values stay clamped): a
    saturated command then still learns which way to move.
    """
    torch = _torch()
    Ad, Bd = (torch.tensor(m) for m in model.discrete())
    A, B, C = (torch.tensor(m) for m in (model.A, model.B, model.C))
    bd, b = Bd[:, 0], B[:, 0]
    x, u_prev = torch.tensor(x0), torch.tensor(u0)
    Rt = torch.tensor(R)
    idx = torch.tensor(list(offsets))
    thetas, alphas, commands = [], [], []
    for k in range(n):
        y = x @ C.T
        y_dot = (x @ A.T + u_prev[:, None] * b) @ C.T
        phi = torch.cat([Rt[:, k + idx], y, y_dot, u_prev[:, None]], dim=1)
        u = policy(phi)
        applied = u.clamp(-saturation_v, saturation_v)
        if leak:
            excess = u - applied
            applied = applied + leak * (excess - excess.detach())
        thetas.append(y[:, 0])
        alphas.append(y[:, 1])
        commands.append(u)
        x = x @ Ad.T + applied[:, None] * bd
        u_prev = applied
    return torch.stack(thetas, 1), torch.stack(alphas, 1), torch.stack(commands, 1)


def closed_loop_loss(
    theta: Any, commands: Any, ep: Episodes, loss: Mapping[str, Any], dt_s: float
) -> tuple[Any, dict[str, float]]:
    """The training loss of one rollout and its parts (see the module docstring)."""
    torch = _torch()
    r = torch.tensor(ep.R[:, : ep.n])
    e = r - theta
    step = torch.tensor(np.abs(ep.r1 - ep.r0))[:, None]
    band = 0.02 * step
    margin = float(loss["band_margin"])
    k_settle = ep.k_step + int(round(float(loss["settle_after_s"]) / dt_s))
    before_band = float(loss["band_before_deg"])
    sign = torch.tensor(np.sign(ep.r1 - ep.r0))[:, None]
    r1 = torch.tensor(ep.r1)[:, None]
    n_ess = int(round(1.0 / dt_s))
    parts = {
        "iae": (e.abs() / step).mean(),
        "settle": (torch.relu(e[:, k_settle:].abs() - margin * band) / band).pow(2).mean(),
        "before": (torch.relu(e[:, : ep.k_step].abs() - margin * before_band)
                   / before_band).pow(2).mean(),
        "overshoot": (torch.relu(sign * (theta[:, ep.k_step:] - r1)
                                 - float(loss["overshoot_free_pct"]) / 100.0 * step)
                      / band).pow(2).mean(),
        "ess": (e[:, -n_ess:].mean(1) / float(loss["ess_scale_deg"])).pow(2).mean(),
        "du": (commands[:, 1:] - commands[:, :-1]).pow(2).mean(),
    }
    weights = loss["weights"]
    total = sum(float(weights[k]) * v for k, v in parts.items())
    return total, {k: float(v.detach()) for k, v in parts.items()}


def _lbfgs(params: list[Any], max_iter: int, history: int, **tolerances: float):  # type: ignore[no-untyped-def]
    """Torch L-BFGS with the strong-Wolfe line search and room for every line search.

    torch caps a line search at ``max_eval - evaluations so far``; once that falls below a
    handful, its zoom phase can index past its bracket (IndexError, torch 2.x). With
    ``max_eval = 25 (max_iter + 1)`` every line search keeps its full 25 evaluations.
    """
    torch = _torch()
    return torch.optim.LBFGS(params, lr=1.0, max_iter=max_iter, max_eval=25 * (max_iter + 1),
                             history_size=history, line_search_fn="strong_wolfe", **tolerances)


# --------------------------------------------------------------------------------------------
# warm start
# --------------------------------------------------------------------------------------------


def teacher_dataset(
    model: PlantModel, teacher: str | Path, offsets: Sequence[int], ep: Episodes
) -> tuple[FloatArray, FloatArray]:
    """Regressors of :func:`specialized_spec` and the teacher's clamped voltages along the
    teacher's own closed loop on ``ep``, rows sample-major (the teacher is any exported
    controller whose regressor holds only current measurements, ``u(k-1)`` and reference
    samples).

    The loop is :func:`rollout` (no gradient) with the teacher as its policy, so the warm start
    sees the plant the closed-loop training and the simulator step.
    """
    torch = _torch()
    policy = load_policy(teacher)
    spec = policy.regressor
    if spec.max_lag > 1 or any(t.signal == "u" and t.delay != 1 for t in spec.terms) or \
            any(t.signal not in ("theta", "alpha", "theta_dot", "alpha_dot", "u", "theta_ref")
                or (t.signal != "u" and t.delay > 0) for t in spec.terms):
        raise SpecializedError(
            f"teacher {teacher}: its regressor {spec.labels} is not made of current "
            "measurements, u(k-1) and reference samples")
    first = len(offsets)  # rollout's regressor: the reference samples, then the measurements
    column = {s: first + i for i, s in enumerate(("theta", "alpha", "theta_dot", "alpha_dot", "u"))}
    rows: list[FloatArray] = []

    def teach(phi: Any) -> Any:
        k = len(rows)  # rollout calls the policy once per sample, in order
        row = phi.numpy()
        rows.append(row)
        tphi = np.column_stack([ep.R[:, k - t.delay] if t.signal == "theta_ref"
                                else row[:, column[t.signal]] for t in spec.terms])
        return torch.from_numpy(np.clip(policy.batch(tphi), -SATURATION_V, SATURATION_V))

    x0, u0 = initial_state(model, ep.r0)
    with torch.no_grad():
        _theta, _alpha, commands = rollout(model, teach, offsets, ep.R, ep.n, x0, u0)
    return np.concatenate(rows), commands.numpy().T.reshape(-1)


def fit_teacher(net: TorchMlp, X: FloatArray, Y: FloatArray, warm: Mapping[str, Any],
                rng: np.random.Generator, progress: Callable[[str], None]) -> float:
    """Adam then L-BFGS on the mean squared voltage error; returns the final MSE (V²)."""
    torch = _torch()
    Xt, Yt = torch.tensor(X), torch.tensor(Y)
    opt = torch.optim.Adam(net.params, lr=float(warm["adam_lr"]))
    for i in range(int(warm["adam_steps"])):
        pick = torch.tensor(rng.integers(0, X.shape[0], 4096))
        mse = (net(Xt[pick]) - Yt[pick]).pow(2).mean()
        opt.zero_grad()
        mse.backward()
        opt.step()
        if i % 200 == 199:
            progress(f"warm start adam {i + 1}: mse {float(mse.detach()):.3e} V^2")
    sub = torch.tensor(rng.choice(X.shape[0], min(int(warm["lbfgs_samples"]), X.shape[0]),
                                  replace=False))
    Xs, Ys = Xt[sub], Yt[sub]
    lbfgs = _lbfgs(net.params, max_iter=500, history=50, tolerance_grad=1e-12,
                   tolerance_change=1e-15)

    def closure():  # type: ignore[no-untyped-def]
        lbfgs.zero_grad()
        value = (net(Xs) - Ys).pow(2).mean()
        value.backward()
        return value

    mse_value = float("nan")
    for i in range(int(warm["lbfgs_rounds"])):
        mse_value = float(lbfgs.step(closure).detach())
        progress(f"warm start l-bfgs {i + 1}: mse {mse_value:.3e} V^2")
    return mse_value


# --------------------------------------------------------------------------------------------
# training and export
# --------------------------------------------------------------------------------------------


def _initial_weights(spec: RegressorSpec, hidden: Sequence[int], X: FloatArray,
                     rng: np.random.Generator,
                     half_ranges: Mapping[str, float] | None = None) -> MlpWeights:
    """Uniform ``±1/sqrt(fan_in)`` weights and biases (torch's ``nn.Linear`` law), output
    normalised over ±10 V, inputs over ``±half_ranges[signal]`` or, without them, over the
    ranges of ``X``. (Nguyen-Widrow, the paper's initialisation, starts two 32-unit ``logsig``
    layers deep in saturation: the warm start then stalls at 0.2 V² instead of 5e-4 V².)
    """
    n_in = len(spec)
    if half_ranges is None:
        lo, hi = mapminmax_ranges(X)
    else:
        hi = np.array([float(half_ranges[t.signal]) for t in spec.terms])
        lo = -hi
    sizes = [n_in, *hidden, 1]
    weights, biases = [], []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        bound = 1.0 / np.sqrt(fan_in)
        weights.append(rng.uniform(-bound, bound, (fan_out, fan_in)))
        biases.append(rng.uniform(-bound, bound, fan_out))
    return MlpWeights(weights=tuple(weights), biases=tuple(biases),
                      activations=("logsig",) * len(hidden) + ("linear",), input_min=lo,
                      input_max=hi, output_min=-SATURATION_V, output_max=SATURATION_V)


def train_specialized(
    model: PlantModel,
    out_dir: str | Path,
    recipe: SpecializedRecipe,
    progress: Callable[[str], None] | None = None,
    evaluate: bool = True,
    num_threads: int = 1,
) -> Path:
    """Warm-start, train in closed loop and write ``DIR/NAME.onnx``, ``.json``, ``.log.jsonl``.

    With the default ``num_threads=1`` a run is bit-for-bit repeatable: the shipped recipe
    reproduces the shipped ``S200.onnx`` byte for byte (measured); more torch threads change
    the order of floating-point reductions.

    When ``evaluate`` is set, each round's exported network is run through
    :func:`closed_loop_metrics` and the round with the most goal points, then the shortest
    slowest settling, then the lowest loss is kept; otherwise the round with the lowest loss.
    """
    torch = _torch()
    torch.set_num_threads(int(num_threads))
    torch.manual_seed(recipe.seed)
    say = progress or (lambda _msg: None)
    start = time.perf_counter()
    rng = np.random.default_rng(recipe.seed)
    offsets = recipe.preview_offsets
    spec = specialized_spec(offsets)
    lead = recipe.preview
    dt = model.dt
    ep_cfg = recipe.episodes
    warm = recipe.warm_start
    teacher_ep = step_episodes(random_pairs(int(warm["episodes"]), rng), ep_cfg["pre_s"],
                               ep_cfg["post_s"], lead, dt)
    say(f"warm start: {warm['teacher']} on {teacher_ep.r0.size} random steps")
    X, Y = teacher_dataset(model, str(warm["teacher"]), offsets, teacher_ep)
    net = TorchMlp(_initial_weights(spec, recipe.hidden, X, rng, recipe.input_half_ranges))
    warm_mse = fit_teacher(net, X, Y, warm, rng, say)

    train_ep = step_episodes(grid_pairs(ep_cfg), ep_cfg["pre_s"], ep_cfg["post_s"], lead, dt)
    x0, u0 = initial_state(model, train_ep.r0)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    name = recipe.name
    cfg = recipe.lbfgs
    stages = recipe.stages()

    def new_optimizer():  # type: ignore[no-untyped-def]
        return _lbfgs(net.params, max_iter=int(cfg["max_iter"]), history=int(cfg["history"]))

    opt = new_optimizer()
    last: dict[str, Any] = {}
    stage: dict[str, Any] = stages[0]

    def closure():  # type: ignore[no-untyped-def]
        opt.zero_grad()
        theta, _alpha, commands = rollout(model, net, offsets, train_ep.R, train_ep.n, x0, u0,
                                          leak=float(stage["saturation_leak"]))
        total, parts = closed_loop_loss(theta, commands, train_ep, stage["loss"], dt)
        total.backward()
        last.update(parts, total=float(total.detach()))
        return total

    def score(weights: MlpWeights) -> tuple[tuple[int, float], dict[str, Any]]:
        """(goal points, -slowest settling time) of the exported network: higher is better."""
        # scored from a scratch folder: out_dir keeps its files until the best round is known
        with tempfile.TemporaryDirectory(prefix="rfl_specialized_") as scratch:
            policy = _as_policy(weights, spec, Path(scratch), name)
            runs = closed_loop_metrics(policy, spec, model)
        checks = goal_check(runs)
        times = [np.inf if m["settling_time_s"] is None else m["settling_time_s"]
                 for m in runs.values()]
        return (sum(sum(c.values()) for c in checks.values()), -max(times)), runs

    total_rounds = sum(int(st["rounds"]) for st in stages)
    say(f"closed-loop training: {train_ep.r0.size} episodes of {train_ep.n} samples, "
        f"{total_rounds} l-bfgs rounds in {len(stages)} stage(s)")
    best: tuple[tuple[int, float, float], MlpWeights, dict[str, Any] | None] | None = None
    log_path = out_dir / f"{name}.log.jsonl"
    i = 0
    with log_path.open("w") as log_file:
        for stage_index, stage in enumerate(stages):
            opt = new_optimizer()  # a new loss or gradient: a fresh curvature history
            previous = None
            for _ in range(int(stage["rounds"])):
                i += 1
                value = float(opt.step(closure).detach())
                if previous is not None and abs(previous - value) <= 1e-12 * max(1.0, value):
                    opt = new_optimizer()  # the line search stalled: drop the history
                previous = value
                weights = net.weights()
                entry: dict[str, Any] = {"round": i, "stage": stage_index + 1, "loss": value,
                                         **{k: v for k, v in last.items() if k != "total"},
                                         "wall_s": round(time.perf_counter() - start, 1)}
                runs = None
                points: tuple[int, float] = (0, 0.0)
                if evaluate:
                    points, runs = score(weights)
                    entry["goal_points"] = points[0]
                    entry["worst_settling_s"] = {k: v["settling_time_s"]
                                                 for k, v in runs.items()}
                log_file.write(json.dumps(entry) + "\n")
                log_file.flush()
                say(f"{name} round {i:2d} (stage {stage_index + 1}): loss {value:.5g} "
                    + " ".join(f"{k} {v:.3g}" for k, v in last.items() if k != "total")
                    + (f" | goal points {points[0]}, settling {entry['worst_settling_s']}"
                       if evaluate else ""))
                key = (*points, -value)
                if best is None or key > best[0]:
                    best = (key, weights, runs)
    assert best is not None
    _, weights, runs = best
    export_onnx(weights, out_dir / f"{name}.onnx", name=name)
    metrics: dict[str, Any] = {}
    if evaluate and runs is not None:
        metrics = goal_metrics_record(runs)
    training = {
        "algorithm": ("warm start by imitation of the teacher (Adam, L-BFGS), then L-BFGS on a "
                      "closed-loop loss by back-propagation through time through the plant "
                      "model in torch (float64)"),
        "model": model.name,
        "preview_samples": lead,
        "preview_s": lead * dt,
        "recipe": recipe.to_dict(),
        "warm_start_mse_v2": warm_mse,
        "episodes": [[float(a), float(b)] for a, b in zip(train_ep.r0, train_ep.r1)],
        "log": log_path.name,
        "wall_s": round(time.perf_counter() - start, 1),
    }
    sidecar = Sidecar(
        name=name,
        kind=SPECIALIZED_KIND,
        onnx_file=f"{name}.onnx",
        regressor=spec,
        architecture=mlp_architecture(recipe.hidden),
        training=training,
        metrics=metrics,
        description=(
            f"Neural inverse controller with {lead} samples ({lead * dt:g} s) of reference "
            "preview, trained in closed loop through the plant model (specialized inverse "
            "learning) from a warm start on the preview inverse model."
        ),
    )
    return write_sidecar(sidecar, out_dir / f"{name}.json")


def _as_policy(weights: MlpWeights, spec: RegressorSpec, out_dir: Path, name: str):  # type: ignore[no-untyped-def]
    """The exported form of ``weights`` (ONNX + sidecar in ``out_dir``), loaded as a policy."""
    from rfl_inverse_controller.policy.exported import OnnxPolicy

    export_onnx(weights, out_dir / f"{name}.onnx", name=name)
    side = Sidecar(name=name, kind=SPECIALIZED_KIND, onnx_file=f"{name}.onnx", regressor=spec)
    return OnnxPolicy(write_sidecar(side, out_dir / f"{name}.json"))
