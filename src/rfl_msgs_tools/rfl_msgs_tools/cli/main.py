"""The ``rfl`` command: run the HIL graph, simulate offline, and analyse bags.

Every subcommand reports bad input as one line ``rfl: error: ...`` on stderr with exit code 2
and no traceback; ``--debug`` shows the traceback. Exit codes: 0 done, 1 unexpected internal
error (also one line), 2 bad input or a failed run (a lock-step controller that went silent),
3 a run the plant stopped at its alpha safety limit, 130 interrupted (the bag is closed).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["main"]

EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_SAFETY_STOP = 3
EXIT_INTERRUPTED = 130


def _write_json(path: str | None, data: dict[str, Any]) -> None:
    text = json.dumps(data, indent=2, allow_nan=False)
    if path is None or path == "-":
        print(text)
    else:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text + "\n")


def _cmd_hil(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.hil.inprocess import run_hil
    from rfl_msgs_tools.hil.processes import loop_options

    summary = run_hil(
        controller=args.controller,
        scenario=args.scenario,
        mode=args.mode,
        out=args.out,
        duration_s=args.duration,
        params_file=args.params,
        scenarios_file=args.scenarios_file,
        model_file=args.model,
        compression=args.compression,
        alpha_limit_rad=args.alpha_limit,
        on_start=lambda line: print(f"rfl hil: {line}", file=sys.stderr, flush=True),
        loop=loop_options(args),
        stats_json=args.stats_json,
    )
    print(summary.line())
    if args.summary_json:
        _write_json(args.summary_json, summary.to_dict())
    if summary.fault:
        return EXIT_SAFETY_STOP
    return EXIT_INTERRUPTED if summary.interrupted else 0


def _cmd_sim(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from rfl_inverse_controller.loop.simulate import simulate_closed_loop
    from rfl_inverse_controller.policy.exported import load_policy
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path
    from rfl_plant_sim.plant.simulator import PlantSimulator
    from rfl_reference.scenarios import load_scenario

    policy = load_policy(args.controller)
    scenario = load_scenario(args.scenario, args.scenarios_file)
    plant = PlantSimulator(load_model_file(args.model or paper_model_path()))
    start = time.perf_counter()
    record = simulate_closed_loop(plant, policy, policy.regressor, scenario, args.duration)
    wall = time.perf_counter() - start
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        out,
        **{k: getattr(record, k) for k in (
            "t_s", "theta_deg", "alpha_deg", "theta_rate_deg_s", "alpha_rate_deg_s",
            "u_prev_v", "command_v", "ref_deg")},
    )
    rmse = float(np.sqrt(np.mean((record.ref_deg - record.theta_deg) ** 2)))
    print(
        f"{policy.name}/{scenario.name} offline: {record.n_samples} samples in {wall:.2f} s "
        f"({record.n_samples * plant.dt / wall:.0f}x real time), theta RMSE {rmse:.3f} deg "
        f"-> {out}"
    )
    return 0


def _cmd_bag_info(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bag.io import bag_info

    info = bag_info(args.bag)
    if args.json:
        _write_json(args.json, info.to_dict())
        return 0
    print(f"bag:      {info.path}\nstorage:  {info.storage}\nduration: {info.duration_s:.3f} s")
    for topic, meta in info.topics.items():
        print(f"  {topic:<22} {meta['type']:<28} {meta['count']:>8} messages")
    return 0


def _cmd_bag_repair(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bag.io import repair_bag

    out = args.out or f"{str(args.bag).rstrip('/')}_repaired"
    path, counts = repair_bag(args.bag, out)
    print(f"recovered {sum(counts.values())} messages into {path}: {counts}")
    return 0


def _cmd_metrics(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bag.io import read_run
    from rfl_reference.tracking.metrics import compute_metrics

    record = read_run(args.bag, require_reference=True)
    m = compute_metrics(
        record.t_s, record.theta_deg, record.alpha_deg, record.ref_deg, args.dt
    )
    data = m.to_dict()
    if args.json:
        _write_json(args.json, data)
    print(
        f"{args.bag}: RMSE {m.rmse_deg:.3f} deg, IAE {m.iae:.3f}, ITAE {m.itae:.3f}, "
        f"overshoot {m.overshoot_pct:.2f} %, settling "
        + (f"{m.settling_time_s:.3f} s" if m.settling_time_s is not None else "never")
        + f", e_ss {m.ess_deg:.4f} deg, alpha [{m.alpha_min_deg:.2f}, {m.alpha_max_deg:.2f}]"
        + f" deg, criteria {'met' if m.meets_criteria['all'] else 'not met'}"
    )
    return 0


def _cmd_design_lqr(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.design.lqr import export_lqr
    from rfl_inverse_controller.policy.exported import models_dir
    from rfl_plant_sim.common.paths import package_data_dir

    config = args.config or package_data_dir("rfl_inverse_controller", "config") / "lqr.yaml"
    path = export_lqr(config, args.out or models_dir())
    print(f"wrote {path} and {path.with_suffix('.onnx')}")
    return 0


def _cmd_design_pid(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.design.pid import export_pid
    from rfl_inverse_controller.policy.exported import models_dir
    from rfl_plant_sim.common.paths import package_data_dir

    config = args.config or package_data_dir("rfl_inverse_controller", "config") / "pid.yaml"
    path = export_pid(config, args.out or models_dir(), tune=args.tune)
    side = json.loads(path.read_text())
    step = side["metrics"]["scenarios"]["step"]
    print(f"wrote {path} and {path.with_suffix('.onnx')} (gains {side['training']['gains']}; "
          f"step settling {step['settling_time_s']} s, overshoot {step['overshoot_pct']:.2f} %)")
    return 0


def _cmd_train_preview(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.policy.exported import models_dir
    from rfl_inverse_controller.training.preview import PreviewRecipe, train_preview
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    hidden = tuple(int(v) for v in args.hidden.split(",") if v.strip())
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
    return 0


def _cmd_train_specialized(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.policy.exported import models_dir
    from rfl_inverse_controller.training.specialized import (
        load_specialized_recipe,
        train_specialized,
    )
    from rfl_plant_sim.common.paths import package_data_dir
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    config = args.config or package_data_dir("rfl_inverse_controller", "config") / \
        "specialized.yaml"
    recipe = load_specialized_recipe(config)
    model = load_model_file(args.model or recipe.model_file or paper_model_path())
    path = train_specialized(model, args.out or models_dir(), recipe,
                             progress=lambda line: print(line, flush=True))
    side = json.loads(path.read_text())
    checks = side["metrics"]["goal_check"]
    worst = {k: v["settling_time_s"] for k, v in side["metrics"]["scenarios"].items()}
    print(f"wrote {path}: worst settling {worst} s, goal met on "
          f"{[k for k, v in checks.items() if v['all']]}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.policy.mlp import ARCHITECTURES
    from rfl_inverse_controller.training.data import DataRecipe
    from rfl_inverse_controller.training.pipeline import make_paper_dataset, train_architecture
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    archs = list(ARCHITECTURES) if args.all else [args.arch]
    unknown = [a for a in archs if a not in ARCHITECTURES]
    if unknown:
        raise ValueError(f"unknown architecture {unknown[0]!r}; known: {', '.join(ARCHITECTURES)}")
    if not (args.data_seconds > 0):
        raise ValueError(f"--data-seconds must be positive, got {args.data_seconds}")
    model = load_model_file(args.model or paper_model_path())
    if args.data_bag:
        from rfl_inverse_controller.policy.regressor import PAPER_SPEC
        from rfl_inverse_controller.training.data import inverse_training_set
        from rfl_msgs_tools.bag.io import read_run

        record = read_run(args.data_bag)
        # Train on the voltage the plant applied; the last sample's is not in the bag.
        record = record.replace(command_v=record.applied_v).head(record.n_samples - 1)
        recipe = DataRecipe(kind=f"bag:{args.data_bag}", duration_s=record.n_samples * model.dt,
                            seed=args.seed)
        print(f"training data from {args.data_bag}: {record.n_samples} samples", flush=True)
        data = inverse_training_set(record, PAPER_SPEC, model.dt)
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
    return 0


def _cmd_bibo(args: argparse.Namespace) -> int:
    import numpy as np

    from rfl_msgs_tools.analysis.bibo import fit_bibo
    from rfl_msgs_tools.bag.io import read_run

    record = read_run(args.bag, require_reference=True)
    ok = np.isfinite(record.ref_deg)
    result = fit_bibo(record.ref_deg[ok], record.theta_deg[ok], args.dt, na=args.na,
                      nb=args.nb, delay=args.delay)
    data = result.to_dict()
    if args.json:
        _write_json(args.json, data)
    if args.plot:
        from rfl_msgs_tools.present.plots import plot_poles

        plot_poles(result.poles, args.plot, title=str(args.bag))
    mags = ", ".join(f"{m:.4f}" for m in result.pole_magnitudes)
    print(
        f"{args.bag}: G(z) fit {result.fit_pct:.2f} %, |p| = {mags} -> "
        + ("BIBO stable" if result.bibo_stable else "NOT BIBO stable")
    )
    return 0


def _parse_orders(text: str) -> list[int]:
    """``2-6`` or ``2,4,5`` -> a list of model orders."""
    try:
        if "-" in text:
            low, high = (int(v) for v in text.split("-", 1))
            orders = list(range(low, high + 1))
        else:
            orders = [int(v) for v in text.split(",")]
    except ValueError as exc:
        raise ValueError(f"--orders must look like 2-6 or 2,4, got {text!r}") from exc
    if not orders or min(orders) < 1:
        raise ValueError(f"--orders must name positive orders, got {text!r}")
    return orders


def _cmd_excite(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.training.data import (
        open_loop_record,
        pseudo_random_square_voltage,
        random_step_voltage,
    )
    from rfl_msgs_tools.bag.io import record_to_bag
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    model = load_model_file(args.model or paper_model_path())
    if args.signal == "prbs":
        u = pseudo_random_square_voltage(args.seconds, model.dt, seed=args.seed)
    else:
        u = random_step_voltage(args.seconds, model.dt, seed=args.seed)
    record = open_loop_record(model, u, noise_std_deg=args.noise_deg, noise_seed=args.seed)
    path = record_to_bag(record, args.out, compression=args.compression)
    if args.arrays:
        import numpy as np

        from rfl_inverse_controller.policy.regressor import PAPER_SPEC
        from rfl_inverse_controller.training.data import inverse_training_set

        X, target = inverse_training_set(record, PAPER_SPEC, model.dt)
        np.savez_compressed(
            args.arrays, t_s=record.t_s, theta_deg=record.theta_deg,
            alpha_deg=record.alpha_deg, theta_rate_deg_s=record.theta_rate_deg_s,
            alpha_rate_deg_s=record.alpha_rate_deg_s, voltage_v=record.command_v,
            paper_regressor=X, paper_target_v=target,
            paper_regressor_labels=np.array(PAPER_SPEC.labels),
        )
        print(f"arrays (signals and the eq. 13 regressor, {X.shape[0]} rows) -> {args.arrays}")
    print(f"{args.signal}: {record.n_samples} samples ({args.seconds:g} s), noise "
          f"{args.noise_deg:g} deg, seed {args.seed} -> {path}")
    return 0


def _cmd_identify(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from rfl_msgs_tools.analysis.identification import identify
    from rfl_msgs_tools.bag.io import read_run
    from rfl_plant_sim.plant.model import save_model_file

    record = read_run(args.bag)
    u = record.applied_v[:-1]
    y = np.column_stack([record.theta_deg, record.alpha_deg])[:-1]
    dt = float(np.median(np.diff(record.t_s)))
    start = time.perf_counter()
    result = identify(u, y, dt, orders=_parse_orders(args.orders), split=args.split,
                      discretization=args.discretization,
                      progress=lambda line: print(line, flush=True))
    data = result.to_dict()
    data["bag"] = str(args.bag)
    data["seconds"] = round(time.perf_counter() - start, 2)
    if args.json:
        _write_json(args.json, data)
    chosen = next(o for o in result.orders if o.n == result.selected_order)
    if args.model_out:
        save_model_file(chosen.model, args.model_out,
                        comment=f"identified from {args.bag} (order {chosen.n}) by rfl identify")
    if args.plot:
        from rfl_msgs_tools.present.plots import plot_identification

        plot_identification(result, args.plot)
    print(f"selected order {result.selected_order}: {result.selection_reason}")
    return 0


def _cmd_campaign(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.campaign.campaign import run_campaign
    from rfl_reference.scenarios import PAPER_SCENARIOS

    run_campaign(args.out, args.controllers, args.scenarios or PAPER_SCENARIOS)
    print((Path(args.out) / "tables.md").read_text())
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.present.report import render_report

    print(f"wrote {render_report(args.folder)}")
    return 0


def _parse_sweep_values(items: Sequence[str] | None) -> dict[str, list[float]]:
    """``["delay=0,1,2", "noise=0,0.2"]`` -> ``{"delay": [0, 1, 2], "noise": [0, 0.2]}``."""
    out: dict[str, list[float]] = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = [float(v) for v in text.split(",") if v.strip()]
        except ValueError as exc:
            raise ValueError(f"--values must look like delay=0,1,2, got {item!r}") from exc
    return out


def _cmd_robustness(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.analysis.robustness import run_robustness
    from rfl_plant_sim.plant.model import load_model_file

    result = run_robustness(
        args.controllers,
        scenario=args.scenario,
        sweeps=args.sweeps,
        values=_parse_sweep_values(args.values),
        model=load_model_file(args.model) if args.model else None,
        duration_s=args.duration,
        noise_seed=args.noise_seed,
        linear=not args.no_linear,
        scenarios_file=args.scenarios_file,
        progress=not args.quiet,
    )
    paths = result.write(args.out, plots=not args.no_plots)
    print(result.tables()[0][0])
    for row in result.tables()[0][2]:
        print("  " + " | ".join(row))
    print(f"wrote {paths['json']}, {paths['markdown']} and {len(paths['figures'])} figures")
    return 0


def _cmd_certificate(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.analysis.certificate import certificate_record
    from rfl_plant_sim.plant.model import load_model_file

    data = certificate_record(
        args.controller,
        theta_ref_deg=args.theta_ref,
        include_origin=args.origin,
        model=load_model_file(args.model) if args.model else None,
        delay_samples=args.delay,
        jacobian=args.jacobian,
        saturation_v=args.saturation,
    )
    print(data["summary"])
    if "origin" in data:
        print(data["origin"]["summary"])
    for note in data["notes"]:
        print(f"  note: {note}")
    if args.json:
        _write_json(args.json, data)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.campaign.demo import run_demo

    run_demo(Path(args.out), controllers=args.controllers, scenarios=args.scenarios)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rfl`` and its subcommands."""
    parser = argparse.ArgumentParser(prog="rfl", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("hil", help="run plant, reference, controller and recorder into a bag")
    p.add_argument("--controller", required=True, help="shipped name (lqr, C5, ...) or path")
    p.add_argument("--scenario", required=True, help="step, variable_periodic_step, ...")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    p.add_argument("--params", default=None, help="ROS 2 parameter YAML for the nodes")
    p.add_argument("--scenarios-file", default=None, help="scenario YAML (default: shipped)")
    p.add_argument("--model", default=None, help="plant model YAML (default: paper model)")
    p.add_argument("--compression", choices=("none", "zstd"), default="none")
    p.add_argument("--summary-json", default=None, help="also write the summary as JSON")
    p.add_argument("--alpha-limit", type=float, default=None, metavar="RAD",
                   help="plant's |alpha| safety stop, rad (default 0.15, paper eq. 17; 0 disables)")
    p.add_argument("--out", required=True, help="bag directory to create")
    p.set_defaults(func=_cmd_hil)
    from rfl_msgs_tools.hil.processes import (
        add_loop_arguments,  # issue 5: layout, executor, QoS, ...
    )

    add_loop_arguments(p)
    from rfl_msgs_tools.bench.suite import add_bench_parser  # issue 5: rfl bench

    add_bench_parser(sub)

    p = sub.add_parser("sim", help="offline closed-loop simulation (no ROS), same code as the graph")
    p.add_argument("--controller", required=True)
    p.add_argument("--scenario", required=True)
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--scenarios-file", default=None)
    p.add_argument("--model", default=None)
    p.add_argument("--out", required=True, help="output .npz file")
    p.set_defaults(func=_cmd_sim)

    bag = sub.add_parser("bag", help="bag utilities").add_subparsers(
        dest="bag_command", required=True, metavar="BAGCOMMAND"
    )
    p = bag.add_parser("info", help="topics, types, counts, duration")
    p.add_argument("bag")
    p.add_argument("--json", default=None)
    p.set_defaults(func=_cmd_bag_info)
    p = bag.add_parser("repair", help="recover the finished chunks of an unclosed bag")
    p.add_argument("bag")
    p.add_argument("--out", default=None, help="new bag (default: BAG_repaired)")
    p.set_defaults(func=_cmd_bag_repair)

    p = sub.add_parser("metrics", help="tracking metrics of a closed-loop bag (SPEC section 6)")
    p.add_argument("bag")
    p.add_argument("--json", default=None, help="write the metrics JSON here")
    p.add_argument("--dt", type=float, default=0.002, help="sample period, s")
    p.set_defaults(func=_cmd_metrics)

    p = sub.add_parser("train", help="train the paper's inverse models C1-C6 (LM) to ONNX")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--arch", help="C1 ... C6 (paper Table 2)")
    group.add_argument("--all", action="store_true", help="all six architectures")
    p.add_argument("--data-seconds", type=float, default=1000.0)
    p.add_argument("--data-bag", default=None,
                   help="train on a recorded open-loop bag instead (e.g. from rfl excite)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", default=None, help="plant model YAML (default: paper model)")
    p.add_argument("--out", required=True, help="folder for NAME.onnx + NAME.json")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("excite", help="open-loop excitation bag of the plant (identification data)")
    p.add_argument("--signal", choices=("prbs", "random_step"), default="prbs",
                   help="pseudo-random square voltage (paper 2.3) or the 2 s random steps (2.4)")
    p.add_argument("--seconds", type=float, default=120.0)
    p.add_argument("--noise-deg", type=float, default=0.01, help="measurement noise sigma, deg")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", default=None)
    p.add_argument("--compression", choices=("none", "zstd"), default="zstd")
    p.add_argument("--arrays", default=None, help="also save the signals and regressor (.npz)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_cmd_excite)

    p = sub.add_parser("identify", help="prediction-error identification of orders 2-6 from a bag")
    p.add_argument("bag")
    p.add_argument("--json", default=None)
    p.add_argument("--orders", default="2-6")
    p.add_argument("--split", type=float, default=0.7, help="identification fraction (time)")
    p.add_argument("--discretization", choices=("euler", "zoh"), default="euler")
    p.add_argument("--model-out", default=None, help="write the selected model (plant format)")
    p.add_argument("--plot", default=None, help="validation PNG, measured vs simulated")
    p.set_defaults(func=_cmd_identify)

    p = sub.add_parser("bibo", help="fit G(z) theta_ref -> theta of a closed-loop bag")
    p.add_argument("bag")
    p.add_argument("--json", default=None)
    p.add_argument("--plot", default=None, help="unit-circle pole plot PNG")
    p.add_argument("--na", type=int, default=2)
    p.add_argument("--nb", type=int, default=1)
    p.add_argument("--delay", type=int, default=1)
    p.add_argument("--dt", type=float, default=0.002)
    p.set_defaults(func=_cmd_bibo)

    p = sub.add_parser("design-lqr", help="design the LQR baseline and export ONNX + sidecar")
    p.add_argument("--config", default=None, help="LQR YAML (default: shipped lqr.yaml)")
    p.add_argument("--out", default=None, help="folder (default: the shipped models folder)")
    p.set_defaults(func=_cmd_design_lqr)

    p = sub.add_parser("design-pid", help="export the PID baseline (anti-windup) as ONNX + sidecar")
    p.add_argument("--config", default=None, help="PID YAML (default: shipped pid.yaml)")
    p.add_argument("--out", default=None, help="folder (default: the shipped models folder)")
    p.add_argument("--tune", action="store_true",
                   help="re-tune the gains offline (minutes) instead of using the YAML's")
    p.set_defaults(func=_cmd_design_pid)

    p = sub.add_parser("train-preview",
                       help="train the preview inverse model P<h> (LM) from plant data to ONNX")
    p.add_argument("--horizon", type=int, required=True, help="h, samples (desired theta(k+h))")
    p.add_argument("--preview", type=int, default=None,
                   help="reference preview p <= h fed as the desired theta (default min(h, 12))")
    p.add_argument("--hidden", default="10", help="hidden logsig layer sizes, e.g. 10 or 12,2")
    p.add_argument("--seed", type=int, default=0, help="seed of the data and of the training")
    p.add_argument("--data-seconds", type=float, default=400.0)
    p.add_argument("--epochs", type=int, default=300)
    p.add_argument("--model", default=None, help="plant model file (default: the paper model)")
    p.add_argument("--settling-bound", action="store_true",
                   help="also record the LP minimum settling time of steps missing the goal")
    p.add_argument("--out", default=None, help="folder (default: the shipped models folder)")
    p.set_defaults(func=_cmd_train_preview)

    p = sub.add_parser("train-specialized",
                       help="train a preview MLP in closed loop through the plant model to ONNX")
    p.add_argument("--config", default=None,
                   help="recipe YAML (default: the shipped specialized.yaml)")
    p.add_argument("--model", default=None, help="plant model file (default: the recipe's)")
    p.add_argument("--out", default=None, help="folder (default: the shipped models folder)")
    p.set_defaults(func=_cmd_train_specialized)

    p = sub.add_parser("campaign", help="controllers x scenarios through the lock-step graph")
    p.add_argument("--out", required=True)
    p.add_argument("--controllers", nargs="+", required=True)
    p.add_argument("--scenarios", nargs="+", default=None)
    p.set_defaults(func=_cmd_campaign)

    p = sub.add_parser("report", help="one self-contained HTML page of a campaign folder")
    p.add_argument("folder")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("robustness", help="sweeps of plant perturbations for fixed controllers")
    p.add_argument("--controllers", nargs="+", required=True, help="shipped names or paths")
    p.add_argument("--out", required=True, help="folder for robustness.json, .md and PNGs")
    p.add_argument("--scenario", default="step")
    p.add_argument("--scenarios-file", default=None)
    p.add_argument("--sweeps", nargs="+", default=None,
                   help="flex_frequency flex_damping input_gain noise delay saturation (all)")
    p.add_argument("--values", action="append", default=None, metavar="SWEEP=V1,V2",
                   help="override a sweep's values, e.g. delay=0,1,2,3,4 (repeatable)")
    p.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    p.add_argument("--model", default=None, help="nominal plant model YAML (default: paper)")
    p.add_argument("--noise-seed", type=int, default=0)
    p.add_argument("--no-linear", action="store_true", help="skip the per-point certificate")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_robustness)

    p = sub.add_parser("certificate", help="local stability certificate of a controller")
    p.add_argument("--controller", required=True, help="shipped name or path")
    p.add_argument("--theta-ref", type=float, default=20.0,
                   help="operating point: the constant reference, deg (step final value)")
    p.add_argument("--origin", action="store_true", help="also certify at theta_ref = 0")
    p.add_argument("--delay", type=int, default=0, help="computation delay, samples")
    p.add_argument("--jacobian", choices=("auto", "analytic", "fd"), default="auto")
    p.add_argument("--saturation", type=float, default=10.0, help="amplifier limit, V")
    p.add_argument("--model", default=None, help="plant model YAML (default: paper model)")
    p.add_argument("--json", default=None, help="write the certificate JSON here (- = stdout)")
    p.set_defaults(func=_cmd_certificate)

    p = sub.add_parser("demo", help="the campaign over the shipped defaults, with the report")
    p.add_argument("--out", default="results/demo")
    p.add_argument("--controllers", nargs="+", default=None)
    p.add_argument("--scenarios", nargs="+", default=None)
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rfl``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print("rfl: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ValueError, OSError, RuntimeError, KeyError, *_rclpy_input_errors()) as exc:
        if args.debug:
            raise
        message = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        print(f"rfl: error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:  # a bug, or input nobody validated: still one line, no traceback
        if args.debug:
            raise
        text = str(exc).splitlines()[0] if str(exc) else ""
        print(f"rfl: error: unexpected {exc.__class__.__name__}{': ' + text if text else ''} "
              f"(rerun with --debug for the traceback)", file=sys.stderr)
        return EXIT_INTERNAL


def _rclpy_input_errors() -> tuple[type[BaseException], ...]:
    """Rclpy's parameter errors (a wrong type in a --params file), if rclpy is loaded."""
    module = sys.modules.get("rclpy.exceptions")
    return (module.ParameterException,) if module is not None else ()


if __name__ == "__main__":
    sys.exit(main())
