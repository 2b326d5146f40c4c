"""``rfl bag info`` and ``rfl bag repair``."""

from __future__ import annotations

import argparse
from typing import Any

from rfl_msgs_tools.cli.output import write_json
from rfl_plant_sim.common.exit_codes import EXIT_OK

__all__ = ["REPAIRED_SUFFIX", "add_parser"]

#: ``rfl bag repair BAG`` writes ``BAG`` + this unless ``--out`` says otherwise.
REPAIRED_SUFFIX = "_repaired"


def add_parser(sub: Any) -> None:
    """Add ``bag info`` and ``bag repair`` to the subcommands ``sub``."""
    bag = sub.add_parser("bag", help="bag utilities").add_subparsers(
        dest="bag_command", required=True, metavar="BAGCOMMAND"
    )
    p = bag.add_parser("info", help="topics, types, counts, duration")
    p.add_argument("bag")
    p.add_argument("--json", default=None)
    p.set_defaults(func=_cmd_info)
    p = bag.add_parser("repair", help="recover the finished chunks of an unclosed bag")
    p.add_argument("bag")
    p.add_argument("--out", default=None, help="new bag (default: BAG_repaired)")
    p.set_defaults(func=_cmd_repair)


def _cmd_info(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bag import bag_info

    info = bag_info(args.bag)
    if args.json:
        write_json(args.json, info.to_dict())
        return EXIT_OK
    print(f"bag:      {info.path}\nstorage:  {info.storage}\nduration: {info.duration_s:.3f} s")
    for topic, meta in info.topics.items():
        print(f"  {topic:<22} {meta['type']:<28} {meta['count']:>8} messages")
    return EXIT_OK


def _cmd_repair(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bag import repair_bag

    out = args.out or f"{str(args.bag).rstrip('/')}{REPAIRED_SUFFIX}"
    path, counts = repair_bag(args.bag, out)
    print(f"recovered {sum(counts.values())} messages into {path}: {counts}")
    return EXIT_OK
