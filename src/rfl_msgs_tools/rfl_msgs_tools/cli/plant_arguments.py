"""The plant arguments of ``rfl hil`` and ``rfl sim``: which plant profile, drawn with which seed.

Both commands build their plant the same way (the plant node's ``profile`` and
``profile_seed`` parameters; docs/profiles.md), so a lock-step run and the offline simulation
with the same profile and seed give the same trajectories.
"""

from __future__ import annotations

import argparse
from typing import Any

from rfl_msgs_tools.cli.limits import limited
from rfl_plant_sim.common.bounds import MAX_SEED

__all__ = ["add_profile_arguments", "profile_fields"]


def add_profile_arguments(parser: argparse.ArgumentParser, default: str | None) -> None:
    """Add ``--profile`` and ``--profile-seed``.

    Parameters
    ----------
    parser
        The command's parser.
    default
        The profile when ``--profile`` is not given; None leaves the plant node's parameter
        (``nominal`` unless a ``--params`` file sets it).
    """
    shown = default or "the plant's parameter, nominal"
    parser.add_argument("--profile", default=default, metavar="NAME|PATH",
                        help="plant profile: nominal, realistic, uncertain or a YAML path "
                        f"(docs/profiles.md; default {shown})")
    limited(parser, "--profile-seed", type=int, default=None, metavar="S", low=0,
            high=MAX_SEED, help="seed of the measurement noise and of the plant drawn from a "
            "random profile (default: a fresh one, printed)")


def profile_fields(args: Any) -> dict[str, Any]:
    """The :class:`~rfl_msgs_tools.hil.request.HilRequest` fields of these arguments."""
    return {"profile": args.profile, "profile_seed": args.profile_seed}
