"""``rfl hil`` and ``rfl sim``: a run through the ROS 2 graph, or the same loop offline."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from rfl_msgs_tools.cli.output import write_json, write_npz
from rfl_plant_sim.common.exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_SAFETY_STOP
from rfl_plant_sim.plant.limits import ALPHA_LIMIT_RAD

__all__ = ["SIM_SIGNALS", "add_parser"]

#: The signals of a run that ``rfl sim`` saves (``RunRecord`` fields, analysis units).
SIM_SIGNALS = ("t_s", "theta_deg", "alpha_deg", "theta_rate_deg_s", "alpha_rate_deg_s",
               "u_prev_v", "command_v", "ref_deg")


def add_parser(sub: Any) -> None:
    """Add ``hil`` and ``sim`` to the subcommands ``sub``."""
    from rfl_msgs_tools.cli.loop_arguments import add_loop_arguments
    from rfl_msgs_tools.hil.options import MODE_LOCKSTEP, MODES

    p = sub.add_parser("hil", help="run plant, reference, controller and recorder into a bag")
    p.add_argument("--controller", required=True, help="shipped name (lqr, C5, ...) or path")
    p.add_argument("--scenario", required=True, help="step, variable_periodic_step, ...")
    p.add_argument("--mode", choices=MODES, default=MODE_LOCKSTEP)
    p.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    p.add_argument("--params", default=None, help="ROS 2 parameter YAML for the nodes")
    p.add_argument("--scenarios-file", default=None, help="scenario YAML (default: shipped)")
    p.add_argument("--model", default=None, help="plant model YAML (default: paper model)")
    p.add_argument("--compression", choices=("none", "zstd"), default="none")
    p.add_argument("--summary-json", default=None, help="also write the summary as JSON")
    p.add_argument("--alpha-limit", type=float, default=None, metavar="RAD",
                   help=f"plant's |alpha| safety stop, rad (default {ALPHA_LIMIT_RAD:g}, paper "
                   "eq. 17; 0 disables)")
    p.add_argument("--out", required=True, help="bag directory to create")
    p.set_defaults(func=_cmd_hil)
    add_loop_arguments(p)

    p = sub.add_parser("sim",
                       help="offline closed-loop simulation (no ROS), same code as the graph")
    p.add_argument("--controller", required=True)
    p.add_argument("--scenario", required=True)
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--scenarios-file", default=None)
    p.add_argument("--model", default=None)
    p.add_argument("--out", required=True, help="output .npz file")
    p.set_defaults(func=_cmd_sim)


def _cmd_hil(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.cli.loop_arguments import loop_options
    from rfl_msgs_tools.hil.request import HilRequest
    from rfl_msgs_tools.hil.runner import run_hil

    request = HilRequest(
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
        loop=loop_options(args),
        stats_json=args.stats_json,
    )
    summary = run_hil(
        request, on_start=lambda line: print(f"rfl hil: {line}", file=sys.stderr, flush=True)
    )
    print(summary.line())
    if args.summary_json:
        write_json(args.summary_json, summary.to_dict())
    if summary.fault:
        return EXIT_SAFETY_STOP
    return EXIT_INTERRUPTED if summary.interrupted else EXIT_OK


def _cmd_sim(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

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
    write_npz(out, {k: getattr(record, k) for k in SIM_SIGNALS})
    rmse = float(np.sqrt(np.mean((record.ref_deg - record.theta_deg) ** 2)))
    print(
        f"{policy.name}/{scenario.name} offline: {record.n_samples} samples in {wall:.2f} s "
        f"({record.n_samples * plant.dt / wall:.0f}x real time), theta RMSE {rmse:.3f} deg "
        f"-> {out}"
    )
    return EXIT_OK
