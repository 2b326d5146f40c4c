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

__all__ = ["fit_teacher", "teacher_dataset"]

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
