"""Warm start of specialized inverse learning: imitate an exported controller on its own loop.

:func:`teacher_dataset` runs the teacher (default ``P50``) through
:func:`~rfl_inverse_controller.training.rollout.rollout` on random steps and records the
regressor of :func:`~rfl_inverse_controller.training.rollout.specialized_spec` with the
teacher's clamped voltages; :func:`fit_teacher` fits the network to them (Adam, then L-BFGS on
the mean squared voltage error, V²).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.exported import load_policy
from rfl_inverse_controller.policy.mlp import MlpWeights
from rfl_inverse_controller.policy.onnx_graph import read_layered_graph
from rfl_inverse_controller.training.rollout import (
    Episodes,
    TorchMlp,
    initial_state,
    lbfgs_optimizer,
    rollout,
    torch_float64,
)
from rfl_inverse_controller.training.specialized_recipe import SpecializedError
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel

__all__ = [
    "fit_teacher",
    "project_on_margins",
    "teacher_dataset",
    "weights_of_exported",
    "widen_inputs",
]

FloatArray = NDArray[np.float64]
#: Samples per Adam step of the warm start.
ADAM_BATCH = 4096
#: Adam steps between two progress lines.
ADAM_REPORT_EVERY = 200
#: The L-BFGS of the warm start: iterations per round, history, and its tolerances.
LBFGS_MAX_ITER = 500
LBFGS_HISTORY = 50
LBFGS_TOLERANCE_GRAD = 1e-12
LBFGS_TOLERANCE_CHANGE = 1e-15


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
    torch = torch_float64()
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
    torch = torch_float64()
    Xt, Yt = torch.tensor(X), torch.tensor(Y)
    opt = torch.optim.Adam(net.params, lr=float(warm["adam_lr"]))
    for i in range(int(warm["adam_steps"])):
        pick = torch.tensor(rng.integers(0, X.shape[0], ADAM_BATCH))
        mse = (net(Xt[pick]) - Yt[pick]).pow(2).mean()
        opt.zero_grad()
        mse.backward()
        opt.step()
        if i % ADAM_REPORT_EVERY == ADAM_REPORT_EVERY - 1:
            progress(f"warm start adam {i + 1}: mse {float(mse.detach()):.3e} V^2")
    sub = torch.tensor(rng.choice(X.shape[0], min(int(warm["lbfgs_samples"]), X.shape[0]),
                                  replace=False))
    Xs, Ys = Xt[sub], Yt[sub]
    lbfgs = lbfgs_optimizer(net.params, max_iter=LBFGS_MAX_ITER, history=LBFGS_HISTORY,
                            tolerance_grad=LBFGS_TOLERANCE_GRAD,
                            tolerance_change=LBFGS_TOLERANCE_CHANGE)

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


def weights_of_exported(onnx_path: str | Path) -> MlpWeights:
    """The :class:`MlpWeights` of an exported MLP (``mapminmax`` in, dense layers, out).

    The graph's input ``x * s + c`` is ``mapminmax`` over ``[lo, lo + 2 / s]`` with
    ``lo = -(c + 1) / s``; its output ``(y + 1) * a + b`` is ``mapminmax_reverse`` over
    ``[b, b + 2 a]``. Training from it continues where that controller's training ended.
    """
    graph = read_layered_graph(onnx_path)
    ops = [e.op for e in graph.input_affine]
    out_ops = [op for op, _ in graph.output_affine]
    if ops != ["Mul", "Add"] or out_ops != ["Add", "Mul", "Add"] or \
            graph.output_affine[0][1] != 1.0:
        raise SpecializedError(f"{onnx_path}: not an exported mapminmax MLP (input {ops}, "
                               f"output {out_ops})")
    s, c = graph.input_affine[0].const, graph.input_affine[1].const
    lo = -(c + 1.0) / s
    a, b = graph.output_affine[1][1], graph.output_affine[2][1]
    acts = {"Sigmoid": "logsig", "Identity": "linear"}
    return MlpWeights(weights=tuple(layer.weight for layer in graph.layers),
                      biases=tuple(layer.bias for layer in graph.layers),
                      activations=tuple(acts[layer.activation] for layer in graph.layers),
                      input_min=lo, input_max=lo + 2.0 / s, output_min=b, output_max=b + 2.0 * a)


def widen_inputs(weights: MlpWeights, source: Sequence[str], target: Sequence[str],
                 half_ranges: Sequence[float]) -> MlpWeights:
    """``weights`` of a network on the regressor labels ``source``, re-laid on the labels
    ``target`` (a superset): the old inputs keep their weights and ranges, each new input
    gets zero weights and the ``mapminmax`` range ``±half_ranges[i]`` (its units).

    The widened network computes exactly the old one, so training from it starts at the
    source controller's closed loop and may then learn to use the new inputs (for example
    more reference preview).
    """
    missing = [label for label in source if label not in target]
    if missing:
        raise SpecializedError(f"inputs {missing} of the warm start are not in the recipe's "
                               f"regressor {list(target)}")
    if len(half_ranges) != len(target):
        raise SpecializedError(f"{len(half_ranges)} input ranges for {len(target)} inputs")
    where = [list(target).index(label) for label in source]
    first = np.zeros((weights.weights[0].shape[0], len(target)))
    first[:, where] = weights.weights[0]
    hi = np.asarray(half_ranges, dtype=float)
    lo = -hi
    lo[where], hi[where] = weights.input_min, weights.input_max
    return MlpWeights(weights=(first, *weights.weights[1:]), biases=weights.biases,
                      activations=weights.activations, input_min=lo, input_max=hi,
                      output_min=weights.output_min, output_max=weights.output_max)


def project_on_margins(net: TorchMlp, X: FloatArray, Y: FloatArray, penalty: Any,
                       projection: Mapping[str, Any], rng: np.random.Generator,
                       progress: Callable[[str], None]) -> float:
    """Move ``net`` into the margin bound while it keeps imitating ``Y`` (its source's own
    voltages along its closed loop): L-BFGS on ``MSE + weight x penalty`` over
    ``projection.samples`` rows, ``projection.rounds`` rounds. Returns the final MSE (V²).

    ``penalty`` is a :class:`~rfl_inverse_controller.training.margin_penalty.MarginPenalty`.
    The large-signal behaviour (what the imitation keeps) and the small-signal margins (what
    the bound changes) are nearly separate, so the closed-loop training then starts inside
    the bound.
    """
    torch = torch_float64()
    sub = rng.choice(X.shape[0], min(int(projection["samples"]), X.shape[0]), replace=False)
    Xs, Ys = torch.tensor(X[sub]), torch.tensor(Y[sub])
    weight = float(projection["weight"])
    lbfgs = lbfgs_optimizer(net.params, max_iter=LBFGS_MAX_ITER // 5, history=LBFGS_HISTORY)
    parts: dict[str, float] = {}

    def closure():  # type: ignore[no-untyped-def]
        lbfgs.zero_grad()
        mse = (net(Xs) - Ys).pow(2).mean()
        bound, info = penalty(net)
        value = mse + weight * bound
        value.backward()
        parts.update(mse=float(mse.detach()), penalty=float(bound.detach()), **info)
        return value

    for i in range(int(projection["rounds"])):
        lbfgs.step(closure)
        progress(f"margin projection {i + 1}: mse {parts['mse']:.3e} V^2, penalty "
                 f"{parts['penalty']:.3e}, min |1+L| {parts['min_modulus']:.3f}")
    return parts["mse"]
