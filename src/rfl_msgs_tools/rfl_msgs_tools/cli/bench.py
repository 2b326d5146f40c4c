"""``rfl bench``: real time, lock-step, offline and inference benchmarks
(:func:`rfl_msgs_tools.bench.suite.run_bench`).
"""

from __future__ import annotations

import argparse
from typing import Any

from rfl_msgs_tools.cli.limits import limited
from rfl_plant_sim.common.exit_codes import EXIT_OK

__all__ = ["MAX_BENCH_S", "MAX_INFERENCE_CALLS", "MAX_ROUNDS", "add_parser"]

#: The longest run of a benchmark, s (real time: the wall clock; lock-step: simulated).
MAX_BENCH_S = 3600.0
#: The most repetitions of a benchmark.
MAX_ROUNDS = 100
#: The most calls of an inference benchmark.
MAX_INFERENCE_CALLS = 10_000_000


def add_parser(sub: Any) -> None:
    """Add ``bench`` to the subcommands ``sub``."""
    from rfl_msgs_tools.bench.defaults import (
        DEFAULT_CALLBACK_S,
        DEFAULT_COMPARE_ROUNDS,
        DEFAULT_COMPARE_S,
        DEFAULT_DOCS,
        DEFAULT_INFERENCE_CALLS,
        DEFAULT_LOCKSTEP_S,
        DEFAULT_OUT_DIR,
        DEFAULT_REALTIME_S,
        DEFAULT_ROUNDS,
    )
    from rfl_msgs_tools.hil.options import MAX_RT_PRIORITY
    from rfl_plant_sim.common.realtime import DEFAULT_RT_PRIORITY

    p = sub.add_parser("bench", help="real time, lock-step, offline and inference benchmarks")
    p.add_argument("--out", default=DEFAULT_OUT_DIR, help="folder for results.json")
    p.add_argument("--docs", default=DEFAULT_DOCS, help="Markdown table ('' to skip)")
    seconds = {"low": 0.0, "low_open": True, "high": MAX_BENCH_S, "unit": "s"}
    limited(p, "--realtime-seconds", type=float, default=DEFAULT_REALTIME_S,
            help="length of each real-time run, s", **seconds)
    limited(p, "--lockstep-seconds", type=float, default=DEFAULT_LOCKSTEP_S,
            help="simulated length of each lock-step run, s", **seconds)
    limited(p, "--rounds", type=int, default=DEFAULT_ROUNDS, low=1, high=MAX_ROUNDS,
            help="repetitions for the medians")
    p.add_argument("--compare", action="store_true",
                   help="also measure the real-time loop variants side by side")
    limited(p, "--compare-seconds", type=float, default=DEFAULT_COMPARE_S,
            help="length of each compared run, s", **seconds)
    limited(p, "--compare-rounds", type=int, default=DEFAULT_COMPARE_ROUNDS, low=1,
            high=MAX_ROUNDS, help="repetitions of the compare")
    limited(p, "--rt-priority", nargs="?", type=int, const=DEFAULT_RT_PRIORITY, default=0,
            metavar="PRIO", low=0, high=MAX_RT_PRIORITY,
            help=f"run the bench under SCHED_FIFO (default priority {DEFAULT_RT_PRIORITY})"
            "; the compare adds SCHED_FIFO variants anyway")
    p.add_argument("--compare-all-fifo", action="store_true",
                   help="run every compared variant with SCHED_FIFO (shields them from load)")
    limited(p, "--callback-seconds", type=float, default=DEFAULT_CALLBACK_S,
            help="length of each neural controller's real-time run for its callback time, s",
            **seconds)
    limited(p, "--inference-calls", type=int, default=DEFAULT_INFERENCE_CALLS, low=1,
            high=MAX_INFERENCE_CALLS, help="calls of each inference benchmark")
    p.set_defaults(func=_cmd_bench)


def _cmd_bench(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.bench.render import summary_line
    from rfl_msgs_tools.bench.suite import run_bench

    results = run_bench(
        out_dir=args.out, docs=args.docs or None, realtime_s=args.realtime_seconds,
        lockstep_s=args.lockstep_seconds, rounds=args.rounds, compare=args.compare,
        compare_s=args.compare_seconds, compare_rounds=args.compare_rounds,
        rt_priority=args.rt_priority, inference_calls=args.inference_calls,
        compare_all_fifo=args.compare_all_fifo, callback_s=args.callback_seconds,
        progress=lambda line: print(f"rfl bench: {line}", flush=True),
    )
    print(summary_line(results, args.out))
    return EXIT_OK
