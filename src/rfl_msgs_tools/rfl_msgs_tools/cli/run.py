"""``rfl hil`` and ``rfl sim``: a run through the ROS 2 graph, or the same loop offline."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from rfl_msgs_tools.cli.limits import limited
from rfl_msgs_tools.cli.output import npz_path, write_json, write_npz
from rfl_plant_sim.common.bounds import MAX_PORT
from rfl_plant_sim.common.exit_codes import (
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_SAFETY_STOP,
    EXIT_STOPPED_FROM_OUTSIDE,
)
from rfl_plant_sim.plant.limits import ALPHA_LIMIT_RAD

__all__ = ["SIM_SIGNALS", "add_parser"]

#: The signals of a run that ``rfl sim`` saves (``RunRecord`` fields, analysis units).
SIM_SIGNALS = ("t_s", "theta_deg", "alpha_deg", "theta_rate_deg_s", "alpha_rate_deg_s",
               "u_prev_v", "command_v", "ref_deg")


def add_parser(sub: Any) -> None:
    """Add ``hil`` and ``sim`` to the subcommands ``sub``."""
    from rfl_msgs_tools.cli.hil_arguments import add_controller_arguments, add_namespace_argument
    from rfl_msgs_tools.cli.loop_arguments import add_loop_arguments
    from rfl_msgs_tools.cli.plant_arguments import add_profile_arguments
    from rfl_msgs_tools.hil.options import MODE_LOCKSTEP, MODES
    from rfl_msgs_tools.live import DEFAULT_PORT

    p = sub.add_parser("hil", help="run plant, reference, controller and recorder into a bag")
    add_controller_arguments(p)
    p.add_argument("--scenario", required=True, help="step, variable_periodic_step, ...")
    p.add_argument("--mode", choices=MODES, default=MODE_LOCKSTEP)
    p.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    p.add_argument("--params", default=None, help="ROS 2 parameter YAML for the nodes")
    p.add_argument("--scenarios-file", default=None, help="scenario YAML (default: shipped)")
    p.add_argument("--model", default=None, help="plant model YAML (default: paper model)")
    p.add_argument("--compression", choices=("none", "zstd"), default="none")
    p.add_argument("--summary-json", default=None, help="also write the summary as JSON")
    limited(p, "--alpha-limit", type=float, default=None, metavar="RAD", low=0.0,
            high=math.pi, unit="rad",
            help=f"plant's |alpha| safety stop, rad (default {ALPHA_LIMIT_RAD:g}, paper eq. 17; "
            "0 disables)")
    p.add_argument("--out", required=True, help="bag directory to create")
    p.add_argument("--record-topic", action="append", default=[], metavar="TOPIC",
                   help="also record TOPIC, of any standard ROS 2 type (repeatable; docs/bags.md)")
    p.add_argument("--managed", action="store_true",
                   help="drive the plant's and the controller's lifecycle (configure, activate) "
                   "instead of letting them start by themselves; the same run")
    p.add_argument("--live", action="store_true",
                   help="serve the run to Foxglove while it runs (ws://127.0.0.1:PORT; "
                   "docs/live_view.md)")
    limited(p, "--live-port", type=int, default=DEFAULT_PORT, metavar="PORT", low=0,
            high=MAX_PORT,
            help=f"TCP port of the live view with --live (default {DEFAULT_PORT})")
    p.set_defaults(func=_cmd_hil)
    add_profile_arguments(p, default=None)
    add_namespace_argument(p)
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
    add_profile_arguments(p, default="nominal")


def _cmd_hil(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.cli.hil_arguments import controller_fields
    from rfl_msgs_tools.cli.loop_arguments import loop_options
    from rfl_msgs_tools.cli.plant_arguments import profile_fields
    from rfl_msgs_tools.hil.request import HilRequest
    from rfl_msgs_tools.hil.runner import run_hil

    request = HilRequest(
        **controller_fields(args),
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
        record_topics=tuple(args.record_topic),
        managed=args.managed,
        live_port=args.live_port if args.live else None,
        **profile_fields(args),
    )
    summary = run_hil(
        request, on_start=lambda line: print(f"rfl hil: {line}", file=sys.stderr, flush=True)
    )
    print(summary.line())
    if args.summary_json:
        write_json(args.summary_json, summary.to_dict())
    if summary.stopped_by:
        return EXIT_STOPPED_FROM_OUTSIDE
    if summary.fault:
        return EXIT_SAFETY_STOP
    return EXIT_INTERRUPTED if summary.interrupted else EXIT_OK


def _cmd_sim(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    import numpy as np

    from rfl_inverse_controller.loop.divergence import find_divergence
    from rfl_inverse_controller.loop.sim_request import SimRequest
    from rfl_plant_sim.common.files import check_output_path

    check_output_path(npz_path(args.out), "--out")
    plan = SimRequest(controller=args.controller, scenario=args.scenario,
                      duration_s=args.duration, scenarios_file=args.scenarios_file,
                      model_file=args.model, profile=args.profile,
                      profile_seed=args.profile_seed).resolve()
    policy, scenario = plan.policy, plan.scenario
    if args.profile != "nominal":
        print(f"rfl sim: plant {plan.profile.describe()}; profile_seed {plan.seed}",
              file=sys.stderr)
    start = time.perf_counter()
    record = plan.run()
    wall = time.perf_counter() - start
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_npz(out, {k: getattr(record, k) for k in SIM_SIGNALS})
    diverged = find_divergence(record)
    if diverged is not None:  # no tracking error of inf or NaN (docs/conventions.md)
        print(f"{policy.name}/{scenario.name} offline: {diverged.line()}; {record.n_samples} "
              f"samples -> {out}")
        return EXIT_DIVERGED
    rmse = float(np.sqrt(np.mean((record.ref_deg - record.theta_deg) ** 2)))
    print(
        f"{policy.name}/{scenario.name} offline: {record.n_samples} samples in {wall:.2f} s "
        f"({record.n_samples * plan.dt_s / wall:.0f}x real time), theta RMSE {rmse:.3f} deg "
        f"-> {out}"
    )
    return EXIT_OK
