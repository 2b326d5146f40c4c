"""Neural inverse model with reference preview, ``P<h>``: an inverse model that works.

The network learns the h-step inverse of the plant from open-loop data
(:mod:`~rfl_inverse_controller.training.preview_data`); in closed loop the desired future θ is
the reference. This module trains the MLP with Levenberg-Marquardt
(:func:`~rfl_inverse_controller.training.lm.train_lm`) and exports ``P<h>.onnx`` + ``P<h>.json``
(kind ``mlp_preview``), with the offline closed-loop metrics and goal check
(:mod:`~rfl_inverse_controller.loop.offline_metrics`) in the sidecar.

Preview and horizon
-------------------
The network is trained for horizon h (desired θ at k+h). In closed loop the controller's
regressor term is ``theta_ref@-p``: the reference p ≤ h samples ahead is fed as the desired
θ(k+h). ``p = h`` is the literal inverse; but the plant then starts moving h samples before a
reference step, and with h ≥ 25 it leaves the ±2 % band of the plateau before the step, so a
plateau followed by a step never "settles" by docs/metrics.md (measured: 0.35° at h = 25, 0.8°
at h = 50 against a 0.2° band of a 10° plateau). ``p < h`` adds a pure delay of h − p samples.
The choice is recorded in the sidecar (``training.horizon_samples``, ``training.preview_samples``).

Shipped: ``P50`` = h 50 (0.1 s), p 12, one hidden layer of 10 logsig units, 400 s of data,
seed 0 (``rfl train-preview --horizon 50 --settling-bound``). h was chosen by closed-loop
results: h = 10-20 rings (the model-based h-step inverse takes 4.8 s, or never settles, on
variable_periodic_step), h = 25 raises
|alpha| and is the most sensitive to a ±20 % input-gain error, h = 75-150 are slower to settle;
C5-like (12, 2), 5, 10 and 20 hidden units all give the same closed loop to within 0.01 s.

Voltage limit: the 30° steps of ``variable_periodic_step`` cannot settle in 2 s with
|u| <= 10 V. :func:`~rfl_inverse_controller.training.settling_bound.minimum_settling_time` (an
LP over all voltage sequences) gives 2.058 s without preview and 2.034 s with 12 samples of it
for the -10 -> 20° step; P50 takes 2.054 s. With 200 samples of preview the bound is 1.944 s,
and the closed-loop trained ``S200`` (:mod:`~rfl_inverse_controller.training.specialized`)
settles that step in 1.986 s.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rfl_inverse_controller.loop.offline_metrics import closed_loop_metrics, goal_metrics_record
from rfl_inverse_controller.policy.exported import Sidecar, write_sidecar
from rfl_inverse_controller.policy.mlp import MlpWeights, mlp_architecture
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.training.preview_data import (
    PreviewError,
    PreviewRecipe,
    predictive_inverse_weights,
    preview_dataset,
    preview_spec,
)
from rfl_inverse_controller.training.settling_bound import settling_bounds
from rfl_plant_sim.plant.model import PlantModel

__all__ = ["DEFAULT_PREVIEW_SAMPLES", "PREVIEW_KIND", "preview_name", "train_preview"]

PREVIEW_KIND = "mlp_preview"
#: Largest default preview p, samples (see :func:`train_preview`).
DEFAULT_PREVIEW_SAMPLES = 12
#: Levenberg-Marquardt performance goal and gradient floor of the preview training (the data
#: are exact, so training runs until the validation stop or the epoch limit).
LM_GOAL = 1e-12
LM_MIN_GRAD = 1e-10


def preview_name(horizon: int) -> str:
    """The shipped name of the preview model of horizon ``h``: ``P<h>``."""
    return f"P{int(horizon)}"


def _training_record(model: PlantModel, recipe: PreviewRecipe, data: Any, horizon: int,
                     preview: int, seed: int, result: Any) -> dict[str, Any]:
    """The sidecar's ``training``: the algorithm, horizon and preview, the data, the model-based
    weights and what LM reported (``wall_s`` filled in at the end).
    """
    exact_w, g_h = predictive_inverse_weights(model, horizon)
    return {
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
            "generator": "rfl_inverse_controller.training.preview_data.preview_dataset",
        },
        "seed": seed,
        "g_h_deg_per_v": g_h,
        "model_based_weights": exact_w.tolist(),
        "wall_s": None,
        **result.to_dict(),
    }


def _offline_metrics(model: PlantModel, out_dir: Path, name: str, spec: Any, preview: int,
                     settling_bound: bool) -> dict[str, Any]:
    """The sidecar's ``metrics``: the exported network (``out_dir/name.onnx``, a provisional
    sidecar beside it) run offline on the default scenarios, with the LP settling bound of the
    scenarios that miss the goal when ``settling_bound``.
    """
    from rfl_inverse_controller.policy.exported import OnnxPolicy

    tmp = Sidecar(name=name, kind=PREVIEW_KIND, onnx_file=f"{name}.onnx", regressor=spec)
    policy = OnnxPolicy(write_sidecar(tmp, out_dir / f"{name}.json"))
    runs = closed_loop_metrics(policy, spec, model)
    metrics = goal_metrics_record(runs)
    if settling_bound:
        metrics["settling_lower_bound"] = settling_bounds(model, runs, preview)
    return metrics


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
        raise PreviewError(f"recipe horizon {recipe.horizon} != horizon {horizon}")
    preview = min(horizon, DEFAULT_PREVIEW_SAMPLES) if preview is None else int(preview)
    if not 0 <= preview <= horizon:
        raise PreviewError(f"preview must be in [0, horizon={horizon}], got {preview}")
    name = name or preview_name(horizon)
    data = preview_dataset(model, recipe)
    config = LMConfig(goal=LM_GOAL, min_grad=LM_MIN_GRAD, epochs=epochs, num_threads=num_threads)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / f"{name}.log.jsonl"
    with log_path.open("w") as log_file:

        def report(log) -> None:  # type: ignore[no-untyped-def]
            log_file.write(json.dumps(log.to_dict()) + "\n")
            if progress:
                progress(log.progress_line(name))

        result = train_lm(data.X, data.y, tuple(hidden), seed=seed, config=config,
                          progress=report)
    weights: MlpWeights = result.weights
    spec = preview_spec(preview)
    training = _training_record(model, recipe, data, horizon, preview, seed, result)
    export_onnx(weights, out_dir / f"{name}.onnx", name=name)
    metrics = (_offline_metrics(model, out_dir, name, spec, preview, settling_bound)
               if evaluate else {})
    training["wall_s"] = round(time.perf_counter() - start, 1)
    sidecar = Sidecar(
        name=name, kind=PREVIEW_KIND, onnx_file=f"{name}.onnx", regressor=spec,
        architecture=mlp_architecture(hidden), training=training, metrics=metrics,
        description=(
            f"Neural inverse model with reference preview: u(k) = N(theta_des(k+{horizon}), "
            f"theta, alpha, theta_dot, alpha_dot at k, u(k-1)), learned from open-loop plant "
            f"data; in closed loop theta_des = theta_ref(k+{preview})."
        ),
    )
    return write_sidecar(sidecar, out_dir / f"{name}.json")
