"""``rfl bag info``, ``rfl bag play`` and ``rfl bag repair``: named and behaving like
``ros2 bag info`` / ``ros2 bag play`` where they overlap (docs/bags.md has the mapping).
"""

from __future__ import annotations

import argparse
import datetime
from pathlib import Path
from typing import Any

from rfl_msgs_tools.cli.limits import limited
from rfl_msgs_tools.cli.output import write_json
from rfl_plant_sim.common.bounds import MAX_DURATION_S
from rfl_plant_sim.common.exit_codes import EXIT_INTERRUPTED, EXIT_OK

__all__ = ["REPAIRED_SUFFIX", "add_parser"]

#: ``rfl bag repair BAG`` writes ``BAG`` + this unless ``--output`` says otherwise.
REPAIRED_SUFFIX = "_repaired"
#: ``rfl bag play --clock`` without a value publishes /clock at this rate, Hz (ros2 bag play's).
DEFAULT_CLOCK_HZ = 40.0
#: ``--wait-for-all-acked`` default here, ms (ros2 bag play's is -1, no wait: a player that
#: exits at once can take its last messages with it).
DEFAULT_WAIT_FOR_ACKED_MS = 5000
#: ``--wait-for-all-acked 0`` waits "forever": this long, s.
FOREVER_S = 1e6
#: The fastest ``rfl bag play --rate``, times the recorded speed.
MAX_RATE = 1000.0
#: The highest ``rfl bag play --clock`` rate, Hz.
MAX_CLOCK_HZ = 1000.0
#: Width of the labels of ``rfl bag info`` (``ros2 bag info``'s 19 columns).
LABEL = 19


def add_parser(sub: Any) -> None:
    """Add ``bag info``, ``bag play`` and ``bag repair`` to the subcommands ``sub``."""
    from rfl_msgs_tools.bag.info import INFO_SORTS

    bag = sub.add_parser("bag", help="bag utilities (like ros2 bag)").add_subparsers(
        dest="bag_command", required=True, metavar="BAGCOMMAND"
    )
    p = bag.add_parser("info", help="topics, types, counts, QoS, provenance, integrity")
    p.add_argument("bag_path", metavar="bag")
    p.add_argument("-s", "--storage", choices=("mcap",), default="mcap")
    p.add_argument("-t", "--topic-name", action="store_true", help="only the topic names")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="also each topic's offered QoS and the integrity of each chunk")
    p.add_argument("--sort", choices=INFO_SORTS, default="name")
    p.add_argument("--json", default=None, help="also write the summary as JSON")
    p.set_defaults(func=_cmd_info)

    p = bag.add_parser("play", help="replay a bag (ros2 bag play's options)")
    p.add_argument("bag_path", metavar="bag")
    p.add_argument("-s", "--storage", choices=("mcap",), default="mcap")
    limited(p, "-r", "--rate", type=float, default=1.0, low=0.0, low_open=True,
            high=MAX_RATE, help="playback speed factor")
    p.add_argument("--topics", nargs="+", default=[], metavar="topic",
                   help="only these topics (default: all)")
    p.add_argument("--exclude-topics", nargs="+", default=[], metavar="topic")
    p.add_argument("-l", "--loop", action="store_true", help="start again at the end")
    limited(p, "--clock", type=float, nargs="?", const=DEFAULT_CLOCK_HZ, default=None,
            metavar="HZ", low=0.0, low_open=True, high=MAX_CLOCK_HZ, unit="Hz",
            help=f"publish /clock at HZ (default {DEFAULT_CLOCK_HZ:g}); the bag's /clock is "
            "then not played")
    seconds = {"low": 0.0, "high": MAX_DURATION_S, "unit": "s"}
    limited(p, "-d", "--delay", type=float, default=0.0,
            help="wait this long before playing, each loop, s", **seconds)
    limited(p, "--wait-for-subscribers", type=float, default=None, metavar="SECONDS",
            help="wait this long at most for a matched subscriber on every played topic before "
            "playing (default: the player node's wait_for_subscribers_s)", **seconds)
    limited(p, "--start-offset", type=float, default=0.0,
            help="start this many seconds into the bag", **seconds)
    limited(p, "--playback-duration", type=float, default=-1.0, low=-MAX_DURATION_S,
            high=MAX_DURATION_S, unit="s",
            help="play this many seconds of the bag (negative: all)")
    limited(p, "--wait-for-all-acked", type=int, default=DEFAULT_WAIT_FOR_ACKED_MS,
            metavar="TIMEOUT", low=0, high=int(MAX_DURATION_S * 1000), unit="ms",
            help="ms to wait for every subscriber to acknowledge every message at the end "
            f"(default {DEFAULT_WAIT_FOR_ACKED_MS}; 0 = until they all did)")
    p.set_defaults(func=_cmd_play)

    p = bag.add_parser("repair", help="a closed bag from every chunk that verifies")
    p.add_argument("bag_path", metavar="bag")
    p.add_argument("-o", "--output", "--out", dest="output", default=None,
                   help="new bag (default: BAG_repaired)")
    p.set_defaults(func=_cmd_repair)


# -- info ------------------------------------------------------------------------------------
def _size(n_bytes: int) -> str:
    """``3.2 MiB`` (``ros2 bag info``'s format)."""
    size, units = float(n_bytes), ("B", "KiB", "MiB", "GiB", "TiB")
    index = 0
    while size >= 1024 and index < len(units) - 1:
        size /= 1024
        index += 1
    return f"{size:.0f} {units[index]}" if index == 0 else f"{size:.1f} {units[index]}"


def _time(ns: int) -> str:
    """``Dec 16 2026 21:46:23.000000000 (1797...000)`` (``ros2 bag info``'s format)."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    moment = datetime.datetime.fromtimestamp(sec)
    return f"{moment:%b %e %Y %H:%M:%S}.{nsec:09d} ({sec}.{nsec:09d})"


def _topics(info: Any, sort: str) -> list[tuple[str, dict[str, Any]]]:
    key = {"name": lambda t: t[0], "type": lambda t: t[1]["type"],
           "count": lambda t: t[1]["count"]}[sort]
    return sorted(info.topics.items(), key=key)


def _qos_text(profile: dict[str, Any]) -> str:
    return (f"{profile.get('reliability')}, {profile.get('durability')}, "
            f"{profile.get('history')} depth {profile.get('depth')}")


def _print_info(info: Any, args: argparse.Namespace) -> None:
    topics = _topics(info, args.sort)
    if args.topic_name and not args.verbose:
        for name, _meta in topics:
            print(name)
        return
    pad = " " * LABEL
    lines = [
        f"{'Files:':<{LABEL}}{(chr(10) + pad).join(info.files)}",
        f"{'Bag size:':<{LABEL}}{_size(info.size_bytes)}",
        f"{'Storage id:':<{LABEL}}{info.storage}",
        f"{'ROS Distro:':<{LABEL}}{info.ros_distro}",
        f"{'Duration:':<{LABEL}}{info.duration_s:.9f}s",
        f"{'Start:':<{LABEL}}{_time(info.start_ns)}",
        f"{'End:':<{LABEL}}{_time(info.end_ns)}",
        f"{'Messages:':<{LABEL}}{info.message_count}",
    ]
    rows = [f"Topic: {name} | Type: {meta['type']} | Count: {meta['count']} | "
            "Serialization Format: cdr" for name, meta in topics]
    lines.append(f"{'Topic information:':<{LABEL}}{(chr(10) + pad).join(rows)}")
    if args.verbose:
        for name, meta in topics:
            offers = meta["offered_qos_profiles"]
            text = "; ".join(_qos_text(q) for q in offers) if offers else "none recorded"
            lines.append(f"{pad}{name} offered QoS: {text}")
    custom = [f"{k}: {v}" for k, v in sorted(info.custom_data.items())]
    lines.append(f"{'Custom data:':<{LABEL}}{(chr(10) + pad).join(custom) or 'none'}")
    for check in info.integrity():
        verdict = "damaged" if check["damaged"] or check["problems"] else "intact"
        lines.append(
            f"{'Integrity:':<{LABEL}}{check['file']}: {verdict}; {check['chunks']} chunks, "
            f"{check['chunks_verified']} verified by CRC, {check['chunks_unverified']} without "
            f"CRC; summary CRC {check['summary_crc']}, data CRC {check['data_crc']}")
        if args.verbose:
            for damaged in check["damaged"]:
                lines.append(f"{pad}{damaged['chunk']}: {damaged['problem']}")
    print("\n".join(lines))


def _cmd_info(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bag import BagError, bag_info

    info = bag_info(args.bag_path)
    if args.json:
        write_json(args.json, info.to_dict())
    _print_info(info, args)
    damage = info.damage
    if damage is not None:
        raise BagError(f"{damage}; 'rfl bag repair {args.bag_path}' keeps what verifies")
    return EXIT_OK


# -- play ------------------------------------------------------------------------------------
def _player_parameters(args: argparse.Namespace) -> dict[str, Any]:
    """The player node's parameters for ``rfl bag play``'s flags."""
    wait_ms = int(args.wait_for_all_acked)
    return {
        "bag": str(args.bag_path),
        "rate": float(args.rate),
        "topics": list(args.topics) or [""],
        "exclude_topics": list(args.exclude_topics) or [""],
        "loop": bool(args.loop),
        "clock_hz": float(args.clock or 0.0),
        "start_offset_s": float(args.start_offset),
        "delay_s": float(args.delay),
        "playback_duration_s": float(args.playback_duration),
        "wait_for_acked_s": FOREVER_S if wait_ms == 0 else wait_ms / 1000.0,
        **({} if args.wait_for_subscribers is None
           else {"wait_for_subscribers_s": float(args.wait_for_subscribers)}),
    }


def _cmd_play(args: argparse.Namespace) -> int:
    import signal

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from rfl_msgs_tools.bag import BagError
    from rfl_msgs_tools.hil.stop_latch import STOP_SIGNALS
    from rfl_msgs_tools.player_node import PlayerNode
    from rfl_plant_sim.common.node_main import init_rclpy

    if not Path(args.bag_path).exists():
        raise BagError(f"{args.bag_path}: bag not found")
    settings = _player_parameters(args)
    context = rclpy.Context()
    init_rclpy(context=context)
    stopped: list[int] = []
    previous = {s: signal.signal(s, lambda signum, _frame: stopped.append(signum))
                for s in STOP_SIGNALS}
    node = executor = None
    try:
        node = PlayerNode(context=context,
                          parameter_overrides=[Parameter(k, value=v) for k, v in settings.items()])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        while not stopped and not node.done:
            executor.spin_once(timeout_sec=0.05)
        node.close()
    finally:
        if node is not None:
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown(context=context)
        for s, handler in previous.items():
            signal.signal(s, handler)
    return EXIT_INTERRUPTED if stopped else EXIT_OK


# -- repair ----------------------------------------------------------------------------------
def _cmd_repair(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bag import repair_bag

    out = args.output or f"{str(args.bag_path).rstrip('/')}{REPAIRED_SUFFIX}"
    path, counts = repair_bag(args.bag_path, out)
    print(f"recovered {sum(counts.values())} messages into {path}: {counts}")
    return EXIT_OK
