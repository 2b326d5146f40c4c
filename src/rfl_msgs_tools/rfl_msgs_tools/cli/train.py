"""Training neural controllers: ``rfl train`` (the paper's C1-C6), ``rfl train-preview`` and
``rfl train-specialized``.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from rfl_msgs_tools.cli.limits import limited
from rfl_plant_sim.common.bounds import MAX_PREVIEW_SAMPLES, MAX_SAMPLES, MAX_SEED
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.exit_codes import EXIT_OK
from rfl_plant_sim.plant.limits import NOMINAL_DT_S

__all__ = [
    "CLOSED_LOOP_RECIPE",
    "MAX_DATA_S",
    "MAX_EPOCHS",
    "MAX_HIDDEN_LAYERS",
    "MAX_HIDDEN_UNITS",
    "PREVIEW_DATA_S",
    "PREVIEW_EPOCHS",
    "PREVIEW_HIDDEN",
    "TRAIN_DATA_S",
    "add_parser",
    "parse_hidden",
]

#: Default length of the generated training data of ``rfl train``, s (the paper's 1000 s).
TRAIN_DATA_S = 1000.0
#: Defaults of ``rfl train-preview``: data length (s), epochs and hidden layer sizes.
PREVIEW_DATA_S = 400.0
PREVIEW_EPOCHS = 300
PREVIEW_HIDDEN = "10"
#: The longest generated training data, s: a record held in memory, at most
#: :data:`~rfl_plant_sim.common.bounds.MAX_SAMPLES` at the paper's 2 ms.
MAX_DATA_S = MAX_SAMPLES * NOMINAL_DT_S
#: The most hidden layers, and units per layer, of ``rfl train-preview --hidden`` (the paper's
#: nets have one or two layers of at most 20 units; the Levenberg-Marquardt Jacobian grows
#: with samples x weights).
MAX_HIDDEN_LAYERS = 4
MAX_HIDDEN_UNITS = 64
#: The most epochs of ``rfl train-preview --epochs``.
MAX_EPOCHS = 100_000
#: The shipped recipe of ``rfl train-specialized`` (``rfl_inverse_controller/config``).
CLOSED_LOOP_RECIPE = "specialized.yaml"
#: Recipes ``--config`` takes by name: the nominal S200 and the robust R200.
SHIPPED_RECIPES = ("specialized", "robust", CLOSED_LOOP_RECIPE, "robust.yaml")


def add_parser(sub: Any) -> None:
    """Add ``train``, ``train-preview`` and ``train-specialized`` to the subcommands ``sub``."""
    p = sub.add_parser("train", help="train the paper's inverse models C1-C6 (LM) to ONNX")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--arch", help="C1 ... C6 (paper Table 2)")
    group.add_argument("--all", action="store_true", help="all six architectures")
    limited(p, "--data-seconds", type=float, default=TRAIN_DATA_S, low=0.0, low_open=True,
            high=MAX_DATA_S, unit="s", help="length of the generated training data, s")
    p.add_argument("--data-bag", default=None,
                   help="train on a recorded open-loop bag instead (e.g. from rfl excite)")
    limited(p, "--seed", type=int, default=0, help="seed of the data and of the training",
            low=0, high=MAX_SEED)
    p.add_argument("--model", default=None, help="plant model YAML (default: paper model)")
    p.add_argument("--out", required=True, help="folder for NAME.onnx + NAME.json")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("train-preview",
                       help="train the preview inverse model P<h> (LM) from plant data to ONNX")
    limited(p, "--horizon", type=int, required=True, low=1, high=MAX_PREVIEW_SAMPLES,
            help="h, samples (desired theta(k+h))")
    limited(p, "--preview", type=int, default=None, low=0, high=MAX_PREVIEW_SAMPLES,
            help="reference preview p <= h fed as the desired theta (default min(h, 12))")
    p.add_argument("--hidden", default=PREVIEW_HIDDEN,
                   help="hidden logsig layer sizes, e.g. 10 or 12,2 (limit: at most "
                   f"{MAX_HIDDEN_LAYERS} layers of 1 to {MAX_HIDDEN_UNITS} units)")
    limited(p, "--seed", type=int, default=0, help="seed of the data and of the training",
            low=0, high=MAX_SEED)
    limited(p, "--data-seconds", type=float, default=PREVIEW_DATA_S, low=0.0, low_open=True,
            high=MAX_DATA_S, unit="s", help="length of the generated training data, s")
    limited(p, "--epochs", type=int, default=PREVIEW_EPOCHS, low=1, high=MAX_EPOCHS,
            help="Levenberg-Marquardt epochs")
    p.add_argument("--model", default=None, help="plant model file (default: the paper model)")
    p.add_argument("--settling-bound", action="store_true",
                   help="also record the LP minimum settling time of steps missing the goal")
    p.add_argument("--out", default=None, help="folder (default: the shipped models folder)")
    p.set_defaults(func=_cmd_preview)

    p = sub.add_parser("train-specialized",
                       help="train a preview MLP in closed loop through the plant model to ONNX")
    p.add_argument("--config", default=None,
                   help="recipe YAML, or a shipped recipe: specialized (S200, the default) "
                        "or robust (R200, over the uncertain plant profile)")
    p.add_argument("--model", default=None, help="plant model file (default: the recipe's)")
    p.add_argument("--out", default=None, help="folder (default: the shipped models folder)")
    p.add_argument("--keep-rounds", default=None, metavar="DIR",
                   help="also export every round's network to DIR (NAME_rNN.onnx + .json), "
                        "e.g. to put the trained family on a front")
    p.set_defaults(func=_cmd_specialized)


def _cmd_train(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.policy.mlp import ARCHITECTURES
    from rfl_inverse_controller.training.data import DataRecipe
    from rfl_inverse_controller.training.pipeline import make_paper_dataset, train_architecture
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    archs = list(ARCHITECTURES) if args.all else [args.arch]
    unknown = [a for a in archs if a not in ARCHITECTURES]
    if unknown:
        raise RflError(f"unknown architecture {unknown[0]!r}; known: {', '.join(ARCHITECTURES)}")
    if not (args.data_seconds > 0):
        raise RflError(f"--data-seconds must be positive, got {args.data_seconds}")
    model = load_model_file(args.model or paper_model_path())
    if args.data_bag:
        from rfl_inverse_controller.policy.regressor import PAPER_REGRESSOR
        from rfl_inverse_controller.training.data import inverse_training_set
        from rfl_msgs_tools.bag import read_run

        record = read_run(args.data_bag)
        # Train on the voltage the plant applied; the last sample's is not in the bag.
        record = record.replace(command_v=record.applied_v).head(record.n_samples - 1)
        recipe = DataRecipe(kind=f"bag:{args.data_bag}", duration_s=record.n_samples * model.dt,
                            seed=args.seed)
        print(f"training data from {args.data_bag}: {record.n_samples} samples", flush=True)
        data = inverse_training_set(record, PAPER_REGRESSOR, model.dt)
    else:
        recipe = DataRecipe(duration_s=args.data_seconds, seed=args.seed)
        print(f"generating {args.data_seconds:g} s of training data (seed {args.seed})",
              flush=True)
        data = make_paper_dataset(model, recipe)
    for arch in archs:
        path = train_architecture(arch, model, recipe, args.out, seed=args.seed, data=data)
        side = json.loads(path.read_text())["training"]
        print(
            f"{arch}: best epoch {side['best_epoch']} of {side['epochs_run']} "
            f"({side['stop_reason']}), MSE train {side['mse_v2']['train']:.4g} / "
            f"validation {side['mse_v2']['validation']:.4g} / test {side['mse_v2']['test']:.4g}"
            f" V^2 -> {path}",
            flush=True,
        )
    return EXIT_OK


def parse_hidden(text: str) -> tuple[int, ...]:
    """``10`` or ``12,2`` -> the hidden layer sizes, checked against their limits.

    Raises
    ------
    RflError
        Not whole numbers, no layer, more than :data:`MAX_HIDDEN_LAYERS` layers, or a layer
        outside 1 ... :data:`MAX_HIDDEN_UNITS` units.
    """
    try:
        sizes = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise RflError(f"--hidden must look like 10 or 12,2, got {text!r}") from None
    if not 1 <= len(sizes) <= MAX_HIDDEN_LAYERS:
        raise RflError(f"--hidden {text}: give 1 to {MAX_HIDDEN_LAYERS} layers "
                       "(docs/conventions.md, Limits)")
    if not all(1 <= n <= MAX_HIDDEN_UNITS for n in sizes):
        raise RflError(f"--hidden {text}: a layer has 1 to {MAX_HIDDEN_UNITS} units "
                       "(docs/conventions.md, Limits)")
    return sizes


def _cmd_preview(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.policy.exported import models_dir
    from rfl_inverse_controller.training.preview import train_preview
    from rfl_inverse_controller.training.preview_data import PreviewRecipe
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    hidden = parse_hidden(args.hidden)
    model = load_model_file(args.model or paper_model_path())
    recipe = PreviewRecipe(horizon=args.horizon, duration_s=args.data_seconds, seed=args.seed)
    path = train_preview(model, args.out or models_dir(), horizon=args.horizon,
                         preview=args.preview, hidden=hidden, seed=args.seed, recipe=recipe,
                         epochs=args.epochs, settling_bound=args.settling_bound)
    side = json.loads(path.read_text())
    checks = side["metrics"]["goal_check"]
    print(f"wrote {path}: MSE validation {side['training']['mse_v2']['validation']:.3g} V^2, "
          f"step settling {side['metrics']['scenarios']['step']['settling_time_s']} s, goal met on "
          f"{[k for k, v in checks.items() if v['all']]}")
    return EXIT_OK


def _cmd_specialized(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.policy.exported import models_dir
    from rfl_inverse_controller.training.specialized import train_specialized
    from rfl_inverse_controller.training.specialized_recipe import load_specialized_recipe
    from rfl_plant_sim.common.files import package_data_dir
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    shipped = package_data_dir("rfl_inverse_controller", "config")
    config = args.config or CLOSED_LOOP_RECIPE
    if config in SHIPPED_RECIPES:
        config = shipped / f"{config}.yaml" if not config.endswith(".yaml") else shipped / config
    recipe = load_specialized_recipe(config)
    model = load_model_file(args.model or recipe.model_file or paper_model_path())
    path = train_specialized(model, args.out or models_dir(), recipe,
                             progress=lambda line: print(line, flush=True),
                             rounds_dir=args.keep_rounds)
    side = json.loads(path.read_text())
    checks = side["metrics"]["goal_check"]
    worst = {k: v["settling_time_s"] for k, v in side["metrics"]["scenarios"].items()}
    print(f"wrote {path}: worst settling {worst} s, goal met on "
          f"{[k for k, v in checks.items() if v['all']]}")
    return EXIT_OK
