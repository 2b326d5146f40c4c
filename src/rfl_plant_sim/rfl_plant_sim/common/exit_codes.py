"""Process exit codes shared by the node mains and the ``rfl`` command (docs/conventions.md)."""

from __future__ import annotations

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_DIVERGED",
    "EXIT_FAULT",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_SAFETY_STOP",
    "EXIT_STOPPED_FROM_OUTSIDE",
]

#: The run or the command finished as asked.
EXIT_OK = 0
#: A fault at run time: a node ended with a fault, or an unexpected error in the command.
EXIT_FAULT = 1
#: Bad input (file, field, parameter or argument): one line on stderr, nothing was run.
EXIT_BAD_INPUT = 2
#: A run ended by the plant's safety supervisor (e.g. the alpha limit).
EXIT_SAFETY_STOP = 3
#: An offline closed loop (``rfl sim``) diverged: its outputs left every plausible bound
#: (:mod:`rfl_inverse_controller.loop.divergence`); the record was written, no metric was.
EXIT_DIVERGED = 4
#: A run stopped or cut short from outside ``rfl hil``: a lifecycle transition of the plant or
#: the controller (deactivate, shutdown) during the run, whoever asked for it; the summary line
#: names it (``stopped from outside: ...``) and the bag holds it.
EXIT_STOPPED_FROM_OUTSIDE = 5
#: Stopped by SIGINT (128 + 2, as shells report it).
EXIT_INTERRUPTED = 130
