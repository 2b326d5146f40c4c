"""``rfl campaign``, ``rfl report`` and ``rfl demo``: controllers x scenarios through the graph,
and the HTML report of the result.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rfl_msgs_tools.cli.limits import limited
from rfl_plant_sim.common.bounds import MAX_PLANTS, MAX_SEED, MAX_WORKERS
from rfl_plant_sim.common.exit_codes import EXIT_OK

__all__ = ["DEMO_OUT", "add_parser"]

#: Where ``rfl demo`` writes unless ``--out`` says otherwise.
DEMO_OUT = "results/demo"
#: Plants of the demo's Monte-Carlo (plus the corners of the profile).
DEMO_PLANTS = 200


def add_parser(sub: Any) -> None:
    """Add ``campaign``, ``report`` and ``demo`` to the subcommands ``sub``."""
    p = sub.add_parser("campaign", help="controllers x scenarios through the lock-step graph")
    p.add_argument("--out", required=True)
    p.add_argument("--controllers", nargs="+", default=[])
    p.add_argument("--external", action="append", default=[], metavar="NAME=CMD",
                   help="an outside controller, started by CMD for each run "
                   "(docs/external_controller.md); repeatable")
    p.add_argument("--scenarios", nargs="+", default=None)
    where = p.add_mutually_exclusive_group()
    limited(where, "--workers", type=int, default=None, metavar="N", low=1, high=MAX_WORKERS,
            help="run the runs on a local cluster of N worker processes (docs/scale_out.md)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run the runs on the Dask cluster at ADDRESS (tcp://host:8786)")
    _robust_arguments(p, None)
    p.set_defaults(func=_cmd_campaign)

    p = sub.add_parser("report", help="one self-contained HTML page of a campaign folder")
    p.add_argument("folder")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("demo", help="the campaign over the shipped defaults, with the report")
    p.add_argument("--out", default=DEMO_OUT)
    p.add_argument("--controllers", nargs="+", default=None)
    p.add_argument("--scenarios", nargs="+", default=None)
    limited(p, "--workers", type=int, default=None, metavar="N", low=1, high=MAX_WORKERS,
            help="graph runs and Monte-Carlo on a local cluster of N worker processes "
            "(default: one per core)")
    _robust_arguments(p, DEMO_PLANTS)
    p.set_defaults(func=_cmd_demo)


def _robust_arguments(p: Any, plants: int | None) -> None:
    """``--monte-carlo N``, ``--profile`` and ``--seed`` of the robust evaluation."""
    limited(p, "--monte-carlo", type=int, default=plants, metavar="N", low=1, high=MAX_PLANTS,
            help="also evaluate the exported controllers over N plants drawn from --profile "
            f"and its corners (default: {plants or 'not'})")
    p.add_argument("--profile", default="uncertain", help="plant profile of the Monte-Carlo")
    limited(p, "--seed", type=int, default=0, help="Monte-Carlo seed", low=0, high=MAX_SEED)


def _externals(specs: list[str]) -> dict[str, str]:
    """``--external NAME=CMD`` arguments as ``{NAME: CMD}``."""
    from rfl_msgs_tools.hil.errors import HilError
    from rfl_msgs_tools.hil.external import parse_external

    externals: dict[str, str] = {}
    for spec in specs:
        name, command = parse_external(spec)
        if command is None:
            raise HilError(f"--external {spec}: a campaign needs NAME=CMD, the command that "
                           "starts the controller for each run")
        if name in externals:
            raise HilError(f"--external {spec}: {name} is given twice")
        externals[name] = command
    return externals


def _cmd_campaign(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.campaign.campaign import run_campaign
    from rfl_msgs_tools.hil.errors import HilError
    from rfl_reference.scenarios import PAPER_SCENARIOS

    externals = _externals(args.external)
    if not args.controllers and not externals:
        raise HilError("give the controllers to run: --controllers NAME ..., "
                       "--external NAME=CMD, or both")
    run_campaign(args.out, args.controllers, args.scenarios or PAPER_SCENARIOS,
                 workers=args.workers, scheduler=args.scheduler, externals=externals,
                 monte_carlo=args.monte_carlo, profile=args.profile, seed=args.seed)
    print((Path(args.out) / "tables.md").read_text())
    return EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.present.report import render_report

    print(f"wrote {render_report(args.folder)}")
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.campaign.demo import run_demo

    run_demo(Path(args.out), controllers=args.controllers, scenarios=args.scenarios,
             monte_carlo=args.monte_carlo, profile=args.profile, seed=args.seed,
             workers=args.workers)
    return EXIT_OK
