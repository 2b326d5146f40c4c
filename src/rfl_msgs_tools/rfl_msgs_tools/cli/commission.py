"""``rfl commission BAG... --out DIR``: from a rig's bags to a controller made for that rig."""

from __future__ import annotations

import argparse
from typing import Any

from rfl_msgs_tools.cli.limits import limited
from rfl_plant_sim.common.bounds import MAX_PLANTS
from rfl_plant_sim.common.exit_codes import EXIT_OK

__all__ = ["MAX_BUDGET_MIN", "add_parser"]

#: The longest ``--budget``, minutes (a day).
MAX_BUDGET_MIN = 1440.0


def add_parser(sub: Any) -> None:
    """Add ``commission`` to the subcommands ``sub``."""
    from rfl_msgs_tools.commission import DEFAULT_BUDGET_MIN

    p = sub.add_parser("commission",
                       help="identify a rig from its bags, train a robust controller over the "
                            "identified profile, judge it and write a report")
    p.add_argument("bags", nargs="+", metavar="BAG",
                   help="bags of the rig: the first open-loop one is identified, further "
                        "open-loop ones validate")
    p.add_argument("--out", required=True, help="folder for the controller, profile, JSON, report")
    p.add_argument("--recipe", default=None, metavar="FILE",
                   help="commission recipe YAML (default: the shipped commission.yaml)")
    limited(p, "--budget", type=float, default=DEFAULT_BUDGET_MIN, metavar="MINUTES", low=0.0,
            low_open=True, high=MAX_BUDGET_MIN, unit="min",
            help="time budget; the training's rounds scale with it")
    limited(p, "--plants", type=int, default=None, metavar="N", low=1, high=MAX_PLANTS,
            help="Monte-Carlo plants (default: the recipe's, 1000)")
    p.add_argument("--no-plots", action="store_true", help="no PNG figures")
    p.set_defaults(func=_cmd_commission)


def _cmd_commission(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.commission.pipeline import commission
    from rfl_msgs_tools.commission.recipe import load_commission_recipe
    from rfl_plant_sim.common.files import check_output_path

    check_output_path(args.out, "--out")
    recipe = load_commission_recipe(args.recipe)
    if args.plants is not None:
        recipe = recipe.with_plants(args.plants)
    data = commission(args.bags, args.out, recipe, budget_min=args.budget,
                      progress=lambda line: print(line, flush=True), plots=not args.no_plots)
    v = data["verdict"]
    nom = v["identified_plant"]
    print(f"{data['controller']['name']}: verdict {'met' if v['met'] else 'not met'}; "
          f"identified plant: criteria {nom['criteria_all']}, slowest plateau "
          f"{nom['slowest_plateau_s']} s (LP bound {nom['lp_bound_slowest_s']} s); profile: "
          f"robust goal {v['profile']['robust_goal_met']}")
    return EXIT_OK
