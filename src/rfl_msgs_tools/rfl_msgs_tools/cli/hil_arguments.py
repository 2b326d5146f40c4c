"""The ``rfl hil`` arguments that say which controller closes the loop and where the graph runs.

``--controller NAME`` runs ``rfl hil``'s controller node with an exported controller;
``--external NAME[=CMD]`` runs none and waits for an outside node speaking the lock-step protocol
(docs/external_controller.md), started by ``rfl hil`` when ``CMD`` is given. ``--namespace NS``
puts every node of the run into a ROS namespace.
"""

from __future__ import annotations

import argparse
from typing import Any

from rfl_msgs_tools.cli.limits import limited
from rfl_msgs_tools.hil.external import EXTERNAL_WAIT_S, ExternalController, parse_external
from rfl_plant_sim.common.bounds import MAX_DURATION_S, MAX_EXTERNAL_WAIT_S

__all__ = ["add_controller_arguments", "add_namespace_argument", "controller_fields"]


def add_controller_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--controller`` | ``--external`` (one of them is required), ``--external-wait`` and
    ``--preview``.
    """
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--controller", help="shipped name (lqr, C5, ...) or path")
    which.add_argument("--external", metavar="NAME[=CMD]",
                       help="no controller node: wait for an outside controller node (named "
                       "NAME in the summary); with =CMD, rfl hil starts CMD and ends it after "
                       "the run (docs/external_controller.md)")
    limited(parser, "--external-wait", type=float, default=EXTERNAL_WAIT_S, metavar="S",
            low=0.0, low_open=True, high=MAX_EXTERNAL_WAIT_S, unit="s",
            help="how long to wait for the outside controller to connect, s "
            f"(default {EXTERNAL_WAIT_S:g})")
    limited(parser, "--preview", type=float, default=None, metavar="S", low=0.0,
            high=MAX_DURATION_S, unit="s",
            help="reference preview, s (default: what the controller's sidecar needs; 0 for an "
            "outside controller; at most 500 samples, docs/conventions.md)")


def add_namespace_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--namespace``."""
    parser.add_argument("--namespace", default="", metavar="NS",
                        help="ROS namespace of every node (/rig1: topics /rig1/rfl/..., "
                        "/rig1/clock); default none (/rfl/..., /clock)")


def controller_fields(args: Any) -> dict[str, Any]:
    """The :class:`~rfl_msgs_tools.hil.request.HilRequest` fields of these arguments.

    Raises
    ------
    HilError
        ``--external`` is not ``NAME`` or ``NAME=CMD``.
    """
    fields: dict[str, Any] = {"preview_s": args.preview, "namespace": args.namespace}
    if args.external is None:
        return {**fields, "controller": args.controller}
    name, command = parse_external(args.external)
    return {**fields, "controller": name,
            "external": ExternalController(command=command, wait_s=args.external_wait)}
