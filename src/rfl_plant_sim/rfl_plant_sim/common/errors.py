"""The one base class of every error the RFL packages raise for bad input.

Each package has its own subclass (``ModelFileError``, ``ScenarioError``, ``PolicyError``,
``BagError`` ...) whose message names the bad file, field or value in one line. The ``rfl``
command and the node mains catch :class:`RflError` and print that line (exit code 2,
:mod:`rfl_plant_sim.common.exit_codes`); ``--debug`` or ``RFL_DEBUG=1`` shows the traceback.
"""

from __future__ import annotations

__all__ = ["RflError", "RunFaultError"]


class RflError(ValueError):
    """Bad input to an RFL tool: a file, a field, a parameter or an argument.

    A ``ValueError`` subclass, so callers that catch ``ValueError`` keep working.
    """


class RunFaultError(RflError):
    """A run that started and then failed at run time (one line, exit code 1, ``EXIT_FAULT``):
    the lock-step watchdog (the controller went silent), a second publisher of commands, a
    lock-step stall. Not bad input: the run ran, its bag holds it up to the fault.
    """
