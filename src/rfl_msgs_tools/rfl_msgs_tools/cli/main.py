"""The ``rfl`` command: run the HIL graph, simulate offline, and analyse bags.

Every subcommand reports bad input as one line ``rfl: error: ...`` on stderr with exit code 2
and no traceback; ``--debug`` shows the traceback. Exit codes (docs/conventions.md, Exit codes
and errors): 0 done, 1 a fault at run time (a lock-step controller that went silent, a second
publisher of commands, a stalled lock-step: :class:`~rfl_plant_sim.common.errors.RunFaultError`)
or an internal error (a bug: any error that is not the packages' own ``RflError`` or the
OS's ``OSError``; both one line), 2 bad input (nothing was run), 3 a run the
plant stopped at its alpha safety limit, 4 an ``rfl sim`` closed loop that diverged, 130
interrupted by SIGINT or SIGTERM (the bag is closed).

Each command group is a module of this package with ``add_parser(subparsers)`` and its
handlers: :mod:`.run`, :mod:`.bench`, :mod:`.bag`, :mod:`.analysis`, :mod:`.design`,
:mod:`.train` and :mod:`.campaign`.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

from rfl_msgs_tools.cli import analysis, bag, bench, campaign, commission, design, run, train
from rfl_msgs_tools.cli.interrupts import interrupt_handler
from rfl_msgs_tools.cli.limits import check_limits
from rfl_msgs_tools.hil.scratch import sweep_dead
from rfl_msgs_tools.hil.stop_latch import STOP_SIGNALS
from rfl_plant_sim.common.errors import RflError, RunFaultError
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT, EXIT_FAULT, EXIT_INTERRUPTED

__all__ = ["BAD_INPUT_ERRORS", "COMMAND_GROUPS", "build_parser", "main"]

#: The command groups, in the order ``rfl --help`` lists their commands.
COMMAND_GROUPS = (run, bench, bag, analysis, design, train, campaign, commission)
#: Errors that are bad input: one line, exit 2. :class:`RflError` is the packages' own (each
#: reader of a user's file turns what its library raises into one); ``OSError`` is the OS's
#: about the user's paths. Anything else is a bug: "internal error", exit 1.
BAD_INPUT_ERRORS: tuple[type[BaseException], ...] = (RflError, OSError)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rfl`` and its subcommands."""
    parser = argparse.ArgumentParser(prog="rfl", description=__doc__.splitlines()[0])
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in COMMAND_GROUPS:
        group.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rfl``; returns the exit code.

    SIGINT and SIGTERM interrupt a command, even when the process inherited them ignored (a
    background job of a script): one line, exit 130. ``rfl hil`` runs handle both themselves
    and close their bag first.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    sweep_dead()  # what killed runs of any kind left in the temp folder (hil.scratch)
    in_main_thread = threading.current_thread() is threading.main_thread()
    # SIGINT too: a process started in the background of a script inherits it ignored
    previous = ({s: signal.signal(s, interrupt_handler) for s in STOP_SIGNALS}
                if in_main_thread else {})
    try:
        check_limits(args)  # every numeric option within its stated limit, before any work
        return int(args.func(args))
    except KeyboardInterrupt as exc:
        print(f"rfl: interrupted{f': {exc}' if str(exc) else ''}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except RunFaultError as exc:  # the run ran and failed: one line, exit 1
        if args.debug:
            raise
        print(f"rfl: error: {_first_line(exc)}", file=sys.stderr)
        return EXIT_FAULT
    except (*BAD_INPUT_ERRORS, *_rclpy_input_errors()) as exc:
        if args.debug:
            raise
        print(f"rfl: error: {_first_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:  # a bug: one line, no traceback, and said to be one
        if args.debug:
            raise
        text = str(exc).splitlines()[0] if str(exc) else ""
        print(f"rfl: internal error: {exc.__class__.__name__}{': ' + text if text else ''} "
              f"(a bug in rfl; rerun with --debug for the traceback)", file=sys.stderr)
        return EXIT_FAULT
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _first_line(exc: BaseException) -> str:
    """The first line of ``exc``'s message, or its class name without one."""
    return str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__


def _rclpy_input_errors() -> tuple[type[BaseException], ...]:
    """Rclpy's parameter errors (a wrong type in a --params file), if rclpy is loaded."""
    module = sys.modules.get("rclpy.exceptions")
    return (module.ParameterException,) if module is not None else ()


if __name__ == "__main__":
    sys.exit(main())
