"""Node processes that end with the launcher that started them.

Linux delivers a chosen signal to a process when the thread that started it ends
(``prctl(PR_SET_PDEATHSIG)``). ``rfl hil`` sets it in each child between fork and exec
(``rfl_msgs_tools.hil.children``). ``ros2 launch`` does not, so the launch files name their own
process in :data:`LAUNCHER_VARIABLE` for the nodes they start, and every node main calls
:func:`end_with_launcher` first: a launch killed with ``kill -9`` then takes its nodes with it
(SIGTERM, which the nodes treat like SIGINT: a recorder closes its bag). A node whose launcher
is already gone by then exits at once. Without the variable nothing changes, so a node started
from a shell outlives the shell as before.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Mapping

__all__ = ["LAUNCHER_VARIABLE", "end_with_launcher", "set_parent_death_signal"]

#: The environment variable holding the pid of the launcher a node must not outlive.
LAUNCHER_VARIABLE = "RFL_LAUNCHER_PID"
#: Linux ``prctl`` option: the signal a process gets when the thread that started it ends.
_PR_SET_PDEATHSIG = 1
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """Ask the kernel for ``sig`` when this process's parent ends; False off Linux."""
    if _LIBC is None:
        return False
    return _LIBC.prctl(_PR_SET_PDEATHSIG, int(sig)) == 0


def end_with_launcher(environ: Mapping[str, str] | None = None) -> None:
    """SIGTERM this process when the launcher named in :data:`LAUNCHER_VARIABLE` (its parent)
    ends; exit now when it already has. Nothing without the variable, or off Linux.
    """
    value = (os.environ if environ is None else environ).get(LAUNCHER_VARIABLE, "")
    if not value.strip().isdigit() or not set_parent_death_signal():
        return
    if os.getppid() != int(value):  # the launcher died before the signal was set
        os._exit(1)
