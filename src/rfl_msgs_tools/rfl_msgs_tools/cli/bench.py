"""``rfl bench``: real time, lock-step, offline and inference benchmarks
(:func:`rfl_msgs_tools.bench.suite.run_bench`).
"""

from __future__ import annotations

import argparse
from typing import Any

from rfl_plant_sim.common.exit_codes import EXIT_OK

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Add ``bench`` to the subcommands ``sub``."""
    from rfl_msgs_tools.bench.suite import (
        DEFAULT_COMPARE_ROUNDS,
        DEFAULT_COMPARE_S,
        DEFAULT_DOCS,
        DEFAULT_INFERENCE_CALLS,
        DEFAULT_LOCKSTEP_S,
        DEFAULT_OUT_DIR,
        DEFAULT_REALTIME_S,
        DEFAULT_ROUNDS,
    )
    from rfl_plant_sim.common.realtime import DEFAULT_RT_PRIORITY

    p = sub.add_parser("bench", help="real time, lock-step, offline and inference benchmarks")
    p.add_argument("--out", default=DEFAULT_OUT_DIR, help="folder for results.json")
    p.add_argument("--docs", default=DEFAULT_DOCS, help="Markdown table ('' to skip)")
    p.add_argument("--realtime-seconds", type=float, default=DEFAULT_REALTIME_S)
    p.add_argument("--lockstep-seconds", type=float, default=DEFAULT_LOCKSTEP_S)
    p.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS,
                   help="repetitions for the medians")
    p.add_argument("--compare", action="store_true",
                   help="also measure the real-time loop variants side by side")
    p.add_argument("--compare-seconds", type=float, default=DEFAULT_COMPARE_S)
    p.add_argument("--compare-rounds", type=int, default=DEFAULT_COMPARE_ROUNDS)
    p.add_argument("--rt-priority", nargs="?", type=int, const=DEFAULT_RT_PRIORITY, default=0,
                   metavar="PRIO",
                   help=f"run the bench under SCHED_FIFO (default priority {DEFAULT_RT_PRIORITY})"
                   "; the compare adds SCHED_FIFO variants anyway")
    p.add_argument("--compare-all-fifo", action="store_true",
                   help="run every compared variant with SCHED_FIFO (shields them from load)")
    p.add_argument("--inference-calls", type=int, default=DEFAULT_INFERENCE_CALLS)
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bench.render import summary_line
    from rfl_msgs_tools.bench.suite import run_bench

    results = run_bench(
        out_dir=args.out, docs=args.docs or None, realtime_s=args.realtime_seconds,
        lockstep_s=args.lockstep_seconds, rounds=args.rounds, compare=args.compare,
        compare_s=args.compare_seconds, compare_rounds=args.compare_rounds,
        rt_priority=args.rt_priority, inference_calls=args.inference_calls,
        compare_all_fifo=args.compare_all_fifo,
        progress=lambda line: print(f"rfl bench: {line}", flush=True),
    )
    print(summary_line(results, args.out))
    return EXIT_OK
