"""Train the paper's inverse models C1-C6 (paper §2.4, Table 1-2) and export ONNX + sidecar."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from rfl_inverse_controller.policy.exported import Sidecar, write_sidecar
from rfl_inverse_controller.policy.mlp import ARCHITECTURES, MlpError, mlp_architecture
from rfl_inverse_controller.policy.onnx_export import export_onnx
from rfl_inverse_controller.policy.regressor import PAPER_REGRESSOR, RegressorSpec
from rfl_inverse_controller.training.data import (
    DataRecipe,
    array_hash,
    inverse_training_set,
    open_loop_record,
    random_step_voltage,
)
from rfl_plant_sim.plant.model import PlantModel

__all__ = ["PAPER_TABLE", "make_paper_dataset", "train_architecture"]

#: The paper's table that lists the architectures C1-C6 (recorded in the sidecar).
PAPER_TABLE = 2


def make_paper_dataset(
    model: PlantModel, recipe: DataRecipe, spec: RegressorSpec = PAPER_REGRESSOR
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's open-loop data (random steps, Euler) as inverse-model ``(X, u)``."""
    u = random_step_voltage(recipe.duration_s, model.dt, recipe.hold_s, recipe.low_v,
                            recipe.high_v, recipe.seed)
    record = open_loop_record(model, u, integrator=recipe.integrator)
    return inverse_training_set(record, spec, model.dt)


def train_architecture(
    arch: str,
    model: PlantModel,
    recipe: DataRecipe,
    out_dir: str | Path,
    seed: int = 0,
    data: tuple[np.ndarray, np.ndarray] | None = None,
    progress: Callable[[str], None] | None = None,
    show_progress: bool = True,
) -> Path:
    """Train one of C1-C6 with Levenberg-Marquardt and write ``DIR/<arch>.onnx`` + ``.json``.

    A progress bar shows epoch, train and validation MSE and mu; ``DIR/<arch>.log.jsonl``
    gets one JSON line per epoch.
    """
    from rfl_inverse_controller.training.lm import LMConfig, train_lm

    if arch not in ARCHITECTURES:
        raise MlpError(f"unknown architecture {arch!r}; known: {', '.join(ARCHITECTURES)}")
    X, y = data if data is not None else make_paper_dataset(model, recipe)
    start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / f"{arch}.log.jsonl"
    config = LMConfig()
    bar = tqdm(total=config.epochs, desc=arch, unit="epoch", disable=not show_progress,
               dynamic_ncols=True)

    with log_path.open("w") as log_file:

        def report(log) -> None:  # type: ignore[no-untyped-def]
            log_file.write(json.dumps(log.to_dict()) + "\n")
            log_file.flush()
            bar.update(1)
            bar.set_postfix(train=f"{log.train_mse:.3e}", val=f"{log.val_mse:.3e}",
                            mu=f"{log.mu:.0e}")
            if progress:
                progress(log.progress_line(arch))

        try:
            result = train_lm(X, y, ARCHITECTURES[arch], seed=seed, config=config,
                              progress=report)
        finally:
            bar.close()
    export_onnx(result.weights, out_dir / f"{arch}.onnx", name=arch)
    hidden = ARCHITECTURES[arch]
    sidecar = Sidecar(
        name=arch,
        kind="mlp_inverse",
        onnx_file=f"{arch}.onnx",
        regressor=PAPER_REGRESSOR,
        architecture={**mlp_architecture(hidden), "paper_table": PAPER_TABLE},
        training={
            "algorithm": "Levenberg-Marquardt (MATLAB trainlm semantics)",
            "data": {**recipe.to_dict(), "samples": int(X.shape[0]),
                     "hash": array_hash(X, y)},
            "seed": seed,
            "wall_s": round(time.perf_counter() - start, 1),
            **result.to_dict(),
        },
        description=(
            f"Paper inverse model {arch}: u(k) = N(phi(k)), eq. (13) regressor with "
            "theta(k) replaced by theta_ref(k) in closed loop."
        ),
    )
    return write_sidecar(sidecar, out_dir / f"{arch}.json")
