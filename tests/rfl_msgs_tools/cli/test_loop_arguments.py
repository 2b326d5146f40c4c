"""`rfl hil`'s loop arguments: their choices are the nodes' own, their defaults LoopOptions'."""

from __future__ import annotations

import argparse

from rfl_inverse_controller.policy.numpy_eval import BACKENDS
from rfl_msgs_tools.cli.loop_arguments import (
    BACKEND_CHOICES,
    RELIABILITY_CHOICES,
    add_loop_arguments,
    loop_options,
)
from rfl_msgs_tools.hil.options import LoopOptions
from rfl_plant_sim.common.qos import RELIABILITIES
from rfl_plant_sim.common.realtime import DEFAULT_RT_PRIORITY


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_loop_arguments(parser)
    return parser.parse_args(list(argv))


def test_choices_are_the_nodes_own() -> None:
    assert BACKEND_CHOICES == BACKENDS
    assert RELIABILITY_CHOICES == RELIABILITIES


def test_defaults_and_values() -> None:
    assert loop_options(_parse()) == LoopOptions()
    opts = loop_options(_parse("--layout", "multi", "--executor", "single", "--tick", "timer",
                               "--qos", "best_effort", "--backend", "numpy", "--rt-priority"))
    assert opts == LoopOptions(layout="multi", executor="single", tick_source="timer",
                               reliability="best_effort", backend="numpy",
                               rt_priority=DEFAULT_RT_PRIORITY)
    opts.check()
    assert _parse("--stats-json", "s.json").stats_json == "s.json"
