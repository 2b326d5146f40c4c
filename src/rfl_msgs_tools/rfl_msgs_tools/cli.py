"""The ``rfl`` command: run the HIL graph, simulate offline, and analyse bags.

Every subcommand reports bad input as one line ``rfl: error: ...`` on stderr with exit code 2
and no traceback; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["main"]

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def _write_json(path: str | None, data: dict[str, Any]) -> None:
    text = json.dumps(data, indent=2, allow_nan=False)
    if path is None or path == "-":
        print(text)
    else:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text + "\n")


def _cmd_hil(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.hil import run_hil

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
    )
    print(summary.line())
    if args.summary_json:
        _write_json(args.summary_json, summary.to_dict())
    return EXIT_INTERRUPTED if summary.interrupted else 0


def _cmd_sim(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from rfl_inverse_controller.closed_loop import simulate_closed_loop
    from rfl_inverse_controller.policy import load_policy
    from rfl_plant_sim.model import load_model_file, paper_model_path
    from rfl_plant_sim.plant import PlantSimulator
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
    from rfl_msgs_tools.bag_io import bag_info

    info = bag_info(args.bag)
    if args.json:
        _write_json(args.json, info.to_dict())
        return 0
    print(f"bag:      {info.path}\nstorage:  {info.storage}\nduration: {info.duration_s:.3f} s")
    for topic, meta in info.topics.items():
        print(f"  {topic:<22} {meta['type']:<28} {meta['count']:>8} messages")
    return 0


def _cmd_bag_repair(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bag_io import repair_bag

    out = args.out or f"{str(args.bag).rstrip('/')}_repaired"
    path, counts = repair_bag(args.bag, out)
    print(f"recovered {sum(counts.values())} messages into {path}: {counts}")
    return 0


def _cmd_metrics(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bag_io import read_run
    from rfl_msgs_tools.metrics import compute_metrics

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
    from rfl_inverse_controller.lqr import export_lqr
    from rfl_inverse_controller.policy import models_dir
    from rfl_plant_sim.paths import package_data_dir

    config = args.config or package_data_dir("rfl_inverse_controller", "config") / "lqr.yaml"
    path = export_lqr(config, args.out or models_dir())
    print(f"wrote {path} and {path.with_suffix('.onnx')}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.demo import run_demo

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
    p.add_argument("--out", required=True, help="bag directory to create")
    p.set_defaults(func=_cmd_hil)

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

    p = sub.add_parser("design-lqr", help="design the LQR baseline and export ONNX + sidecar")
    p.add_argument("--config", default=None, help="LQR YAML (default: shipped lqr.yaml)")
    p.add_argument("--out", default=None, help="folder (default: the shipped models folder)")
    p.set_defaults(func=_cmd_design_lqr)

    p = sub.add_parser("demo", help="lock-step runs, plots and a metrics table")
    p.add_argument("--out", default="results/demo")
    p.add_argument("--controllers", nargs="+", default=["lqr"])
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
    except (ValueError, OSError, RuntimeError, KeyError) as exc:
        if args.debug:
            raise
        message = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        print(f"rfl: error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
