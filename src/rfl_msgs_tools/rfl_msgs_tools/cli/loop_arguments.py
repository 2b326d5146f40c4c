"""The loop arguments of ``rfl hil`` (argparse) and the :class:`LoopOptions` they give.

docs/realtime.md explains each choice and the measurements behind the defaults.
"""

from __future__ import annotations

import argparse
from typing import Any

from rfl_msgs_tools.cli.limits import limited
from rfl_msgs_tools.hil.options import LAYOUTS, MAX_RT_PRIORITY, LoopOptions
from rfl_plant_sim.common.realtime import DEFAULT_RT_PRIORITY, EXECUTORS, TICK_SOURCES

__all__ = ["BACKEND_CHOICES", "RELIABILITY_CHOICES", "add_loop_arguments", "loop_options"]

# The two tuples below repeat ``rfl_inverse_controller.policy.numpy_eval.BACKENDS`` and
# ``rfl_plant_sim.common.qos.RELIABILITIES``: importing those modules loads onnx and rclpy, which
# would slow down every ``rfl`` command, even ``--help``. A test keeps the copies equal.
#: ``--backend`` choices: the controller node's inference backends.
BACKEND_CHOICES = ("auto", "onnxruntime", "numpy")
#: ``--qos`` choices: the reliability of the real-time loop topics.
RELIABILITY_CHOICES = ("reliable", "best_effort")
_DEFAULTS = LoopOptions()


def add_loop_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the loop options of ``rfl hil`` (see :class:`LoopOptions`) and ``--stats-json``."""
    parser.add_argument("--layout", choices=LAYOUTS, default=_DEFAULTS.layout,
                        help="single: all nodes in this process; multi: plant and controller "
                        "in their own processes")
    parser.add_argument("--executor", choices=EXECUTORS, default=_DEFAULTS.executor,
                        help="rclpy EventsExecutor (default) or SingleThreadedExecutor")
    parser.add_argument("--tick", dest="tick_source", choices=TICK_SOURCES, default=None,
                        help="real-time tick: perf_counter deadline loop (default) or rclpy timer")
    parser.add_argument("--qos", dest="reliability", choices=RELIABILITY_CHOICES,
                        default=None, help="reliability of joint_states/voltage in real time")
    parser.add_argument("--backend", choices=BACKEND_CHOICES, default=None,
                        help="controller inference: numpy evaluation of the ONNX weights where "
                        "the graph allows, else onnxruntime (auto, default)")
    limited(parser, "--rt-priority", nargs="?", type=int, const=DEFAULT_RT_PRIORITY,
            default=_DEFAULTS.rt_priority, metavar="PRIO", low=0, high=MAX_RT_PRIORITY,
            help=f"try SCHED_FIFO (default priority {DEFAULT_RT_PRIORITY}) for the plant; 0 = "
            "normal scheduling")
    parser.add_argument("--stats-json", default=None,
                        help="write the loop statistics (rate, period deviation, round trip, "
                        "late/missing commands, controller compute time) as JSON")


def loop_options(args: Any) -> LoopOptions:
    """:class:`LoopOptions` from parsed ``rfl hil`` arguments."""
    return LoopOptions(
        layout=args.layout, executor=args.executor, tick_source=args.tick_source,
        reliability=args.reliability, rt_priority=int(args.rt_priority or 0),
        backend=args.backend,
    )
