"""Specialized (closed-loop) inverse learning through the differentiable plant.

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
   r0 held ``pre_s`` then r1 for ``post_s``; L-BFGS (or, per stage, Adam) on a loss made of
   the IAE and squared hinge penalties on what the goal measures: outside ``band_margin`` x
   the ±2 % band after ``settle_after_s``, leaving ``band_margin`` x ``band_before_deg`` of r0
   before the step (the previous plateau must stay settled), overshoot beyond
   ``overshoot_free_pct``, and the mean error of the last second. The plant's saturation is a
   hard clamp in the rollout. For the first stage 5 % of the gradient passes a saturated
   sample (a saturated command still learns which way to move); after that the gradient is
   the true one (0 while saturated), so the line search sees the loss it gets. Later stages
   may tighten the loss (``lbfgs.stages``).
   Each round's network is exported and scored on the three scenarios; the round with the
   most goal points (the caller's goal; the bench's nominal goal by default), then the
   shortest slowest settling, is kept.

The rollout (:mod:`~rfl_inverse_controller.training.rollout`) is the plant of
:class:`~rfl_plant_sim.plant.simulator.PlantSimulator` written in torch. A test holds the two
equal to round-off for the exported network, and the metrics are always computed by
:func:`~rfl_inverse_controller.loop.offline_metrics.closed_loop_metrics` on the exported
ONNX, i.e. on exactly what the lock-step graph runs. The recipe is
:mod:`~rfl_inverse_controller.training.specialized_recipe`, the warm start
:mod:`~rfl_inverse_controller.training.warm_start`.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.loop.offline_metrics import closed_loop_metrics, goal_metrics_record
from rfl_inverse_controller.policy.exported import Sidecar, load_policy, write_sidecar
from rfl_inverse_controller.policy.mlp import MlpWeights, mapminmax_ranges, mlp_architecture
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_inverse_controller.training.margin_penalty import MarginPenalty
from rfl_inverse_controller.training.robust import build_rows, margin_check, robust_score
from rfl_inverse_controller.training.rollout import (
    Episodes,
    RolloutPlants,
    TorchMlp,
    closed_loop_loss,
    grid_pairs,
    initial_state,
    lbfgs_optimizer,
    random_pairs,
    rollout,
    specialized_spec,
    step_episodes,
    torch_float64,
)
from rfl_inverse_controller.training.specialized_recipe import SpecializedError, SpecializedRecipe
from rfl_inverse_controller.training.warm_start import (
    fit_teacher,
    project_on_margins,
    teacher_dataset,
    weights_of_exported,
    widen_inputs,
)
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel
from rfl_plant_sim.plant.profile import load_profile
from rfl_reference.tracking.criteria import GOAL, LQR_IAE_REFERENCE, goal_check

__all__ = ["CLOSED_LOOP_KIND", "train_specialized"]

FloatArray = NDArray[np.float64]
#: The sidecar ``kind`` of a controller trained in closed loop.
CLOSED_LOOP_KIND = "mlp_specialized"
#: A round whose loss changed by at most this fraction (of max(1, loss)) has stalled: the
#: L-BFGS history is dropped.
STALL_RTOL = 1e-12
#: Goal points a robust round earns for each of its margins, corner criteria, corner plateaus.
ROBUST_POINTS = 3


def _initial_weights(spec: RegressorSpec, hidden: Sequence[int], X: FloatArray,
                     rng: np.random.Generator,
                     half_ranges: Mapping[str, float] | None = None) -> MlpWeights:
    """Uniform ``±1/sqrt(fan_in)`` weights and biases (torch's ``nn.Linear`` law).

    The output is normalised over ±10 V, the inputs over ``±half_ranges[signal]`` or, without
    them, over the ranges of ``X``. (Nguyen-Widrow, the paper's initialisation, starts two
    32-unit ``logsig`` layers deep in saturation: the warm start then stalls at 0.2 V² instead
    of 5e-4 V².)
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


@dataclass
class _Training:
    """What the rounds of one run share: the network, the plants and rows it is trained on,
    the current stage and the parts of the last loss.
    """

    net: TorchMlp
    spec: RegressorSpec
    offsets: Any
    model: PlantModel
    episodes: Episodes
    plants: PlantModel | RolloutPlants
    x0: Any
    u0: Any
    R: Any
    goal: Mapping[str, float]
    lqr_iae: Mapping[str, float]
    robust: Mapping[str, Any] | None = None
    perturbed: Episodes | None = None
    margin: MarginPenalty | None = None
    corners: list[Any] = field(default_factory=list)
    stage: dict[str, Any] = field(default_factory=dict)
    last: dict[str, Any] = field(default_factory=dict)

    def loss(self, opt: Any) -> Any:
        """The closed-loop loss of the current stage, its gradient taken (an optimiser's
        closure): nominal rows, and with ``robust`` the perturbed rows and the margin penalty.
        """
        opt.zero_grad()
        stage, robust, ep = self.stage, self.robust, self.episodes
        theta, _alpha, commands = rollout(self.plants, self.net, self.offsets, self.R,
                                          ep.n, self.x0, self.u0,
                                          leak=float(stage["saturation_leak"]))
        if robust is None:
            total, parts = closed_loop_loss(theta, commands, ep, stage["loss"], self.model.dt)
        else:
            e0 = ep.r0.size
            total, parts = closed_loop_loss(theta[:e0], commands[:e0], ep, stage["loss"],
                                            self.model.dt)
            loose = {**stage["loss"], **dict(robust.get("loss") or {})}
            perturbed, _ = closed_loop_loss(theta[e0:], commands[e0:], self.perturbed, loose,
                                            self.model.dt)
            penalty, margin_info = self.margin(self.net)
            total = total + float(robust["weight"]) * perturbed \
                + float(robust["margins"]["weight"]) * penalty
            parts.update(robust_loss=float(perturbed.detach()),
                         margin_penalty=float(penalty.detach()), **margin_info)
        total.backward()
        self.last.update(parts, total=float(total.detach()))
        return total

    def score(self, weights: MlpWeights, name: str) -> tuple[tuple[int, float, float],
                                                           dict[str, Any], dict[str, Any]]:
        """(goal points, -slowest settling time, -sum of the scenarios' slowest settling times)
        of the exported network (higher is better), its runs, and (robust training) its margins
        and corner runs. The points are those of :attr:`goal` (IAE points against
        :attr:`lqr_iae`, for the scenarios it names).

        A robust round earns ROBUST_POINTS more for each of: the nominal margins, the
        criteria on every corner run, every corner plateau within the robust goal.
        """
        spec, model, robust = self.spec, self.model, self.robust
        extra: dict[str, Any] = {}
        # scored from a scratch folder: out_dir keeps its files until the best round is known
        with tempfile.TemporaryDirectory(prefix="rfl_specialized_") as scratch:
            policy = _as_policy(weights, spec, Path(scratch), name)
            runs = closed_loop_metrics(policy, spec, model)
            checks = goal_check(runs, self.lqr_iae, self.goal)
            times = [np.inf if m["settling_time_s"] is None else m["settling_time_s"]
                     for m in runs.values()]
            points = sum(sum(c.values()) for c in checks.values())
            if robust is not None:
                margins = margin_check(policy, spec, model, robust["margins"]["levels_deg"])
                over = robust_score(policy, spec, model, self.corners)
                extra = {"margins": margins, "corners": over}
                points += ROBUST_POINTS * (int(margins["meets"])
                                           + int(over["criteria_met"] == over["runs"])
                                           + int(over["plateaus_in_goal"] == over["plateaus"]))
        return (points, -max(times), -sum(times)), runs, extra


def _warm_start(model: PlantModel, recipe: SpecializedRecipe, spec: RegressorSpec,
                rng: np.random.Generator, say: Callable[[str], None]) -> tuple[TorchMlp,
                                                                            float | None]:
    """The network training starts from, and its warm start's MSE (V², None without one):
    the weights of ``robust.warm_start_from`` (widened to the recipe's inputs, projected on the
    margins when asked), else an imitation of the recipe's teacher.
    """
    offsets, lead, dt = recipe.preview_offsets, recipe.preview, model.dt
    ep_cfg, warm, robust = recipe.episodes, recipe.warm_start, recipe.robust
    if robust is None or not robust.get("warm_start_from"):
        teacher_ep = step_episodes(random_pairs(int(warm["episodes"]), rng), ep_cfg["pre_s"],
                                   ep_cfg["post_s"], lead, dt)
        say(f"warm start: {warm['teacher']} on {teacher_ep.r0.size} random steps")
        X, Y = teacher_dataset(model, str(warm["teacher"]), offsets, teacher_ep)
        net = TorchMlp(_initial_weights(spec, recipe.hidden, X, rng, recipe.input_half_ranges))
        return net, fit_teacher(net, X, Y, warm, rng, say)
    source = load_policy(str(robust["warm_start_from"]))
    start_weights = weights_of_exported(source.onnx_path)
    if list(start_weights.hidden) != list(recipe.hidden):
        raise SpecializedError(f"robust.warm_start_from: {source.name} has hidden layers "
                               f"{list(start_weights.hidden)}, the recipe {recipe.hidden}")
    if source.regressor.labels != spec.labels:
        try:
            start_weights = widen_inputs(
                start_weights, source.regressor.labels, spec.labels,
                [float(recipe.input_half_ranges[t.signal]) for t in spec.terms])
        except SpecializedError as exc:
            raise SpecializedError(f"robust.warm_start_from: {source.name}: {exc}") from None
        say(f"warm start: the weights of {source.name}, zero on the recipe's other inputs")
    else:
        say(f"warm start: the weights of {source.name}")
    net = TorchMlp(start_weights)
    projection = robust.get("margin_projection")
    if not projection:
        return net, None
    source_ep = step_episodes(random_pairs(int(warm["episodes"]), rng), ep_cfg["pre_s"],
                              ep_cfg["post_s"], lead, dt)
    X, Y = teacher_dataset(model, source.sidecar_path, offsets, source_ep)
    return net, project_on_margins(net, X, Y, MarginPenalty(model, spec, robust["margins"]),
                                   projection, rng, say)


def _training(net: TorchMlp, model: PlantModel, recipe: SpecializedRecipe, spec: RegressorSpec,
              say: Callable[[str], None], goal: Mapping[str, float],
              lqr_iae: Mapping[str, float]) -> _Training:
    """The rows ``net`` is trained on: the recipe's grid of steps on the nominal plant, and
    with ``robust`` the same steps on plants of the profile, with the margin penalty; its
    rounds are scored against ``goal`` (IAE points against ``lqr_iae``).
    """
    ep_cfg, robust = recipe.episodes, recipe.robust
    train_ep = step_episodes(grid_pairs(ep_cfg), ep_cfg["pre_s"], ep_cfg["post_s"],
                             recipe.preview, model.dt)
    x0, u0 = initial_state(model, train_ep.r0)
    run = _Training(net=net, spec=spec, offsets=recipe.preview_offsets, model=model,
                    episodes=train_ep, plants=model, x0=x0, u0=u0, R=train_ep.R,
                    goal=dict(goal), lqr_iae=dict(lqr_iae))
    if robust is not None:
        rows = build_rows(model, robust, train_ep, recipe.preview)
        run.plants, run.x0, run.u0 = rows.plants, rows.x0, rows.u0
        run.R = np.concatenate([rows.nominal.R, rows.perturbed.R])
        run.robust, run.perturbed = robust, rows.perturbed
        run.margin = MarginPenalty(model, spec, robust["margins"])
        run.corners = load_profile(str(robust["profile"])).corners()
        say(f"robust rows: {rows.nominal.r0.size} nominal, {rows.perturbed.r0.size} on plants "
            f"of {robust['profile']} ({len(run.corners)} corners)")
    return run


def _texts(recipe: SpecializedRecipe, stages: Sequence[Mapping[str, Any]],
           dt: float) -> tuple[str, str]:
    """The sidecar's ``training.algorithm`` and ``description`` of a run of ``recipe``."""
    lead, robust = recipe.preview, recipe.robust
    optimisers = " then ".join(dict.fromkeys("Adam" if st["adam"] else "L-BFGS"
                                             for st in stages))
    if robust is None:
        return (("warm start by imitation of the teacher (Adam, L-BFGS), then "
                 f"{optimisers} on a closed-loop loss by back-propagation through time through "
                 "the plant model in torch (float64)"),
                (f"Neural inverse controller with {lead} samples ({lead * dt:g} s) of "
                 "reference preview, trained in closed loop through the plant model "
                 "(specialized inverse learning) from a warm start on the preview inverse "
                 "model."))
    start_from = robust.get("warm_start_from")
    algorithm = ((f"warm start from the weights of {start_from}" if start_from else
                  "warm start by imitation of the teacher (Adam, L-BFGS)")
                 + f", then {optimisers} by back-propagation through time on the "
                 "closed-loop loss "
                 f"over the nominal plant and plants of the profile {robust['profile']} "
                 "(drawn and corners), plus a bound on the nominal loop's distance to -1 "
                 "(docs/robustness.md)")
    description = (f"Robust neural inverse controller with {lead} samples "
                   f"({lead * dt:g} s) of reference preview, trained in closed loop over "
                   f"the nominal plant and the plant profile {robust['profile']}, with a "
                   "bound on its nominal stability margins.")
    return algorithm, description


def _optimizer(run: _Training, lbfgs: Mapping[str, Any]) -> Any:
    """A fresh optimiser of the current stage (Adam, else L-BFGS)."""
    torch = torch_float64()
    if run.stage["adam"] is not None:
        return torch.optim.Adam(run.net.params, lr=run.stage["adam"]["lr"])
    return lbfgs_optimizer(run.net.params, max_iter=int(lbfgs["max_iter"]),
                           history=int(lbfgs["history"]))


def _score_fields(points: tuple[int, float, float], runs: Mapping[str, Any],
                  extra: Mapping[str, Any]) -> dict[str, Any]:
    """A scored round's fields of the log: its goal points, each scenario's slowest settling
    time (s) and the extra scores (margins, corners).
    """
    return {"goal_points": points[0],
            "worst_settling_s": {k: v["settling_time_s"] for k, v in runs.items()}, **extra}


def _start_round(run: _Training, stages: Sequence[dict[str, Any]], log_file: Any,
                 say: Callable[[str], None], name: str, ratio: float) -> tuple[
                     tuple[int, float, float, float], MlpWeights, dict[str, Any],
                     dict[str, Any]]:
    """Round 0: the starting network scored like a round (a candidate, behind any trained
    round that scores the same), and every stage's settle target, the robust rows' too, set to
    ``ratio`` times its slowest settling time (left as it is when the start never settles).
    """
    weights = run.net.weights()
    points, runs, extra = run.score(weights, name)
    slowest = -points[1]
    entry: dict[str, Any] = {"round": 0, **_score_fields(points, runs, extra)}
    if np.isfinite(slowest):
        target = round(ratio * slowest, 4)
        for stage in stages:
            stage["loss"] = {**stage["loss"], "settle_after_s": target}
        if run.robust is not None:
            run.robust = {**run.robust,
                          "loss": {**dict(run.robust.get("loss") or {}), "settle_after_s": target}}
        entry["settle_after_s"] = target
    log_file.write(json.dumps(entry) + "\n")
    log_file.flush()
    say(f"{name} round  0 (the start): goal points {points[0]}, settling "
        f"{entry['worst_settling_s']}"
        + (f" | settle target {entry['settle_after_s']} s" if "settle_after_s" in entry else ""))
    return (*points, -np.inf), weights, runs, extra


def _rounds(run: _Training, recipe: SpecializedRecipe, log_file: Any, start: float,
            say: Callable[[str], None], evaluate: bool, rounds_dir: str | Path | None,
            stop_after_s: float | None, settle_target_of_start: float | None = None,
            ) -> tuple[MlpWeights, dict[str, Any] | None, dict[str, Any]]:
    """The training rounds, stage by stage, each logged to ``log_file``: the weights of the
    best round (most goal points, then shortest slowest settling, then shortest sum of the
    scenarios' slowest settling, then lowest loss; the lowest loss without ``evaluate``), its
    runs and its extra scores. With ``settle_target_of_start`` (and ``evaluate``) the start is
    round 0 (:func:`_start_round`).
    """
    name, stages = recipe.name, recipe.stages()
    best: tuple[tuple[int, float, float, float], MlpWeights, dict[str, Any] | None,
                dict[str, Any]] | None = None
    if evaluate and settle_target_of_start is not None:
        best = _start_round(run, stages, log_file, say, name, float(settle_target_of_start))
    i = 0
    for stage_index, stage in enumerate(stages):
        run.stage = stage
        opt = _optimizer(run, recipe.lbfgs)  # a new loss or gradient: a fresh curvature history
        previous = None
        for _ in range(int(stage["rounds"])):
            if i and stop_after_s is not None and \
                    time.perf_counter() - start > float(stop_after_s):
                say(f"{name}: time budget of {float(stop_after_s):.0f} s spent after "
                    f"{i} round(s)")
                break
            i += 1
            closure = partial(run.loss, opt)  # the optimiser calls it, maybe several times
            if stage["adam"] is None:
                value = float(opt.step(closure).detach())
            else:  # the loss before the round's last step, as L-BFGS reports its first
                for _step in range(stage["adam"]["steps"]):
                    value = float(opt.step(closure).detach())
            if previous is not None and abs(previous - value) <= STALL_RTOL * max(1.0, value):
                opt = _optimizer(run, recipe.lbfgs)  # the line search stalled: drop the history
            previous = value
            weights = run.net.weights()
            if rounds_dir is not None:
                _as_policy(weights, run.spec, Path(rounds_dir), f"{name}_r{i:02d}")
            last = run.last
            entry: dict[str, Any] = {"round": i, "stage": stage_index + 1, "loss": value,
                                     **{k: v for k, v in last.items() if k != "total"},
                                     "wall_s": round(time.perf_counter() - start, 1)}
            runs = None
            extra: dict[str, Any] = {}
            points: tuple[int, float, float] = (0, 0.0, 0.0)
            if evaluate:
                points, runs, extra = run.score(weights, name)
                entry.update(_score_fields(points, runs, extra))
            log_file.write(json.dumps(entry) + "\n")
            log_file.flush()
            say(f"{name} round {i:2d} (stage {stage_index + 1}): loss {value:.5g} "
                + " ".join(f"{k} {v:.3g}" for k, v in last.items() if k != "total")
                + (f" | goal points {points[0]}, settling {entry['worst_settling_s']}"
                   if evaluate else "")
                + "".join(f" | {k} {v}" for k, v in extra.items()))
            key = (*points, -value)
            if best is None or key > best[0]:
                best = (key, weights, runs, extra)
    if best is None:  # every stage has at least one round
        raise SpecializedError("the recipe ran no training round")
    return best[1], best[2], best[3]


def train_specialized(
    model: PlantModel,
    out_dir: str | Path,
    recipe: SpecializedRecipe,
    progress: Callable[[str], None] | None = None,
    evaluate: bool = True,
    num_threads: int = 1,
    rounds_dir: str | Path | None = None,
    stop_after_s: float | None = None,
    goal: Mapping[str, float] = GOAL,
    lqr_iae: Mapping[str, float] = LQR_IAE_REFERENCE,
    settle_target_of_start: float | None = None,
) -> Path:
    """Warm-start, train in closed loop and write ``DIR/NAME.onnx``, ``.json``, ``.log.jsonl``.

    With ``rounds_dir`` every round's network is exported there too, as ``NAME_rNN.onnx`` and
    its sidecar: the trained family, e.g. for a front between nominal and robust settling.

    With the default ``num_threads=1`` a run is bit-for-bit repeatable: the shipped recipe
    reproduces the shipped ``S200.onnx`` byte for byte (measured); more torch threads change
    the order of floating-point reductions.

    With ``stop_after_s`` no new round starts once that many seconds have passed since the
    call (the best round so far is exported): a time budget on a shared machine, where the
    recipe's rounds are the most it runs.

    When ``evaluate`` is set, each round's exported network is run through
    :func:`closed_loop_metrics` and the round with the most points of ``goal`` (the bench's
    nominal goal by default; IAE points against ``lqr_iae``, deg s, for the scenarios it names,
    the shipped LQR's on the paper plant by default), then the shortest slowest settling, then
    the shortest sum of the scenarios' slowest settling, then the lowest loss is kept; otherwise
    the round with the lowest loss. The sidecar's ``metrics`` check the same goal.

    With ``settle_target_of_start`` (a ratio, with ``evaluate``) the starting network is
    scored first, as round 0, and kept if no trained round scores better; every stage then
    asks the ±2 % band from that ratio times the start's slowest settling time on (loss
    ``settle_after_s``, the robust rows' too): a given share more speed than where it starts,
    whatever the plant.
    """
    torch = torch_float64()
    torch.set_num_threads(int(num_threads))
    torch.manual_seed(recipe.seed)
    say = progress or (lambda _msg: None)
    start = time.perf_counter()
    rng = np.random.default_rng(recipe.seed)
    spec = specialized_spec(recipe.preview_offsets)
    net, warm_mse = _warm_start(model, recipe, spec, rng, say)
    run = _training(net, model, recipe, spec, say, goal, lqr_iae)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    name, stages = recipe.name, recipe.stages()
    say(f"closed-loop training: {run.episodes.r0.size} episodes of {run.episodes.n} samples, "
        f"{sum(int(st['rounds']) for st in stages)} l-bfgs rounds in {len(stages)} stage(s)")
    log_path = out_dir / f"{name}.log.jsonl"
    with log_path.open("w") as log_file:
        weights, runs, extra = _rounds(run, recipe, log_file, start, say, evaluate, rounds_dir,
                                       stop_after_s, settle_target_of_start)
    export_onnx(weights, out_dir / f"{name}.onnx", name=name)
    metrics: dict[str, Any] = {}
    if evaluate and runs is not None:
        metrics = {**goal_metrics_record(runs, run.goal, run.lqr_iae), **extra}
    algorithm, description = _texts(recipe, stages, model.dt)
    lead, train_ep = recipe.preview, run.episodes
    training = {
        "algorithm": algorithm,
        "model": model.name,
        "preview_samples": lead,
        "preview_s": lead * model.dt,
        "recipe": recipe.to_dict(),
        "warm_start_mse_v2": warm_mse,
        "episodes": [[float(a), float(b)] for a, b in zip(train_ep.r0, train_ep.r1)],
        "log": log_path.name,
        "wall_s": round(time.perf_counter() - start, 1),
    }
    sidecar = Sidecar(name=name, kind=CLOSED_LOOP_KIND, onnx_file=f"{name}.onnx",
                      regressor=spec, architecture=mlp_architecture(recipe.hidden),
                      training=training, metrics=metrics, description=description)
    return write_sidecar(sidecar, out_dir / f"{name}.json")


def _as_policy(weights: MlpWeights, spec: RegressorSpec, out_dir: Path, name: str):  # type: ignore[no-untyped-def]
    """The exported form of ``weights`` (ONNX + sidecar in ``out_dir``), loaded as a policy."""
    from rfl_inverse_controller.policy.exported import OnnxPolicy

    out_dir.mkdir(parents=True, exist_ok=True)
    export_onnx(weights, out_dir / f"{name}.onnx", name=name)
    side = Sidecar(name=name, kind=CLOSED_LOOP_KIND, onnx_file=f"{name}.onnx", regressor=spec)
    return OnnxPolicy(write_sidecar(side, out_dir / f"{name}.json"))
