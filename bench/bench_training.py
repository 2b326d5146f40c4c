"""Benchmark of the training pipeline: LM epoch time per architecture on the full
500 000-sample paper set, the J^T J FLOP rate against a plain float64 matmul measured in the
same run, and the offline closed-loop simulation speed.

Usage: ``.venv/bin/python bench/bench_training.py [--repeats 3]``. Writes
``bench/results_training.json`` and ``docs/benchmarks_training.md``. This is a benchmark, not a
test: run it on an otherwise idle machine and quote medians.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import load_policy, models_dir
from rfl_inverse_controller.policy.mlp import ARCHITECTURES
from rfl_inverse_controller.training.data import DataRecipe
from rfl_inverse_controller.training.initialisation import init_weights
from rfl_inverse_controller.training.lm import jtj_flops, jtj_jte
from rfl_inverse_controller.training.pipeline import make_paper_dataset
from rfl_msgs_tools.bench.goals import GOALS
from rfl_plant_sim.common.markdown import markdown_grid
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]
TRAIN_FRACTION = 0.85
#: Rows of the dense float64 product the J^T J rate is compared with.
MATMUL_ROWS = 25_000
#: Wall time allowed to train all six architectures, s.
TRAINING_GOAL_S = 1800.0


def _matmul_rate(n_params: int, rows: int, repeats: int) -> float:
    """GFLOP/s of a float64 (P x rows) @ (rows x P) product, as J^T J would be done densely."""
    a = torch.randn(rows, n_params, dtype=torch.float64)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        _ = a.T @ a
        times.append(time.perf_counter() - start)
    return 2.0 * rows * n_params * n_params / statistics.median(times) / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    model = load_model_file(paper_model_path())
    X, y = make_paper_dataset(model, DataRecipe())
    n_train = int(round(TRAIN_FRACTION * X.shape[0]))
    lo, hi = X.min(axis=0), X.max(axis=0)
    xn = torch.as_tensor(2 * (X[:n_train] - lo) / np.where(hi > lo, hi - lo, 1) - 1)
    tn = torch.as_tensor(2 * (y[:n_train] - y.min()) / (y.max() - y.min()) - 1)
    rows = []
    for arch, hidden in ARCHITECTURES.items():
        w = init_weights(X.shape[1], hidden, np.random.default_rng(0))
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            jtj_jte(w, xn, tn)
            times.append(time.perf_counter() - start)
        epoch_s = statistics.median(times)
        flops = jtj_flops(n_train, w.n_params)
        rate = flops / epoch_s / 1e9
        mm = _matmul_rate(w.n_params, MATMUL_ROWS, args.repeats)
        sidecar = models_dir() / f"{arch}.json"
        trained = json.loads(sidecar.read_text())["training"] if sidecar.is_file() else {}
        rows.append({
            "arch": arch, "hidden": list(hidden), "n_params": w.n_params,
            "epoch_s": round(epoch_s, 3), "jtj_gflops": round(rate, 1),
            "matmul_gflops": round(mm, 1), "jtj_over_matmul": round(rate / mm, 2),
            "trained_epochs": trained.get("epochs_run"), "trained_wall_s": trained.get("wall_s"),
        })
        print(rows[-1], flush=True)
    policy = load_policy("lqr")
    plant = PlantSimulator(model)
    scenario = load_scenario("step")
    sims = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        simulate_closed_loop(plant, policy, policy.regressor, scenario)
        sims.append(time.perf_counter() - start)
    sim_rt = scenario.duration_s / statistics.median(sims)
    total = sum(r["trained_wall_s"] or 0 for r in rows)
    # J^T J passes only (forward passes and rejected LM steps come on top): a lower bound.
    projected = sum((r["trained_epochs"] or 0) * r["epoch_s"] for r in rows)
    result = {
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                    "python": platform.python_version(), "torch": torch.__version__,
                    "load_average_at_start": os.getloadavg()},
        "data_rows_train": n_train,
        "architectures": rows,
        "total_training_wall_s": total,
        "jtj_time_of_the_trained_epochs_s": round(projected, 1),
        "offline_sim_x_real_time_lqr_step": round(sim_rt, 1),
    }
    (ROOT / "bench" / "results_training.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        "# Training and offline-simulation benchmark",
        "",
        f"`bench/bench_training.py`, {result['machine']['cores']} cores, torch "
        f"{torch.__version__}, load average at start {result['machine']['load_average_at_start']}"
        f"; {n_train} training rows ({TRAIN_FRACTION * 100:g} % of the "
        f"{X.shape[0] * model.dt:g} s paper set); medians of {args.repeats}.",
        "",
        *markdown_grid(
            ("arch", "hidden", "params", "LM epoch [s]", "J^T J [GFLOP/s]", "matmul [GFLOP/s]",
             "ratio", "epochs trained", "training wall [s]"),
            [tuple(str(r[k]) for k in ("arch", "hidden", "n_params", "epoch_s", "jtj_gflops",
                                       "matmul_gflops", "jtj_over_matmul", "trained_epochs",
                                       "trained_wall_s")) for r in rows], "llrrrrrrr"),
    ]
    lines += ["", f"Total wall time to train all six (from the shipped sidecars, measured while "
              f"other jobs loaded the machine): {total:.0f} s (goal ≤ {TRAINING_GOAL_S:g} s). "
              "The J^T J passes "
              f"of the epochs they ran take {projected:.0f} s at this run's epoch times, a lower "
              "bound for an idle re-training.", "",
              f"Offline closed-loop simulation, LQR on the 20 s step: {sim_rt:.0f}× real time "
              f"(goal ≥ {GOALS['offline_x_real_time']:g}×).", ""]
    (ROOT / "docs" / "benchmarks_training.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
