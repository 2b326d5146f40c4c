"""An outside controller in an ``rfl hil`` run: its name, the command that starts it, its process.

``rfl hil --external NAME[=CMD]`` runs plant, reference and recorder and no controller node of
its own: a node of the user's that speaks the lock-step protocol (docs/external_controller.md)
closes the loop. Without ``CMD`` the user starts it; with ``CMD`` ``rfl hil`` starts it once
its own nodes exist (in its own process group, with this process's environment, so the same
``ROS_DOMAIN_ID``; SIGTERM if ``rfl hil`` dies) and ends it after the run: SIGINT to the group,
then SIGTERM (a process started with SIGINT ignored, e.g. from a background job of a script),
then SIGKILL, :data:`STOP_TIMEOUT_S` apart. Either way the run starts only once the outside
controller is connected, at most :attr:`ExternalController.wait_s` later.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from rfl_msgs_tools.hil.children import END_WITH_PARENT
from rfl_msgs_tools.hil.errors import HilError

__all__ = [
    "EXTERNAL_KIND",
    "EXTERNAL_WAIT_S",
    "STOP_TIMEOUT_S",
    "ExternalController",
    "Peer",
    "check_started",
    "not_connected",
    "parse_external",
    "peers_connected",
    "start_external",
    "stop_external",
    "waiting_line",
]

#: How long ``rfl hil`` waits for an outside controller to connect, s (a cold Python node
#: process takes a few seconds to import rclpy and numpy on a loaded 2-core machine).
EXTERNAL_WAIT_S = 60.0
#: How long a started outside controller gets to exit after SIGINT before SIGKILL, s.
STOP_TIMEOUT_S = 10.0
#: The controller kind a campaign records for an outside controller.
EXTERNAL_KIND = "external"
#: An outside controller's name: it names the campaign folder of its runs.
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class ExternalController:
    """The controller of a run is an outside node, not ``rfl hil``'s controller node.

    Attributes
    ----------
    command
        The command line that starts it (split as a POSIX shell would, not run through a
        shell), or None when the user starts it.
    wait_s
        How long to wait for it to connect before the run fails, s.
    """

    command: str | None = None
    wait_s: float = EXTERNAL_WAIT_S

    def check(self) -> None:
        """Raise :class:`HilError` on an empty or unbalanced command or a bad wait."""
        if not self.wait_s > 0:
            raise HilError(f"the wait for the outside controller must be > 0 s, got {self.wait_s}")
        if self.command is not None:
            self.argv()

    def argv(self) -> list[str]:
        """The command as an argument list.

        Raises
        ------
        HilError
            The command is empty or its quotes do not balance.
        """
        try:
            argv = shlex.split(self.command or "")
        except ValueError as exc:
            raise HilError(f"outside controller command {self.command!r}: {exc}") from exc
        if not argv:
            raise HilError("the outside controller's command is empty")
        return argv


@dataclass(frozen=True)
class Peer:
    """One match the run waits for before it starts.

    Attributes
    ----------
    what
        What is counted, for the error line (``subscribers of /rig1/rfl/joint_states``).
    count
        The current count.
    needed
        The count the run needs.
    """

    what: str
    count: Callable[[], int]
    needed: int


def peers_connected(peers: Sequence[Peer]) -> bool:
    """Whether every peer count reached what the run needs."""
    return all(peer.count() >= peer.needed for peer in peers)


def not_connected(peers: Sequence[Peer], timeout_s: float) -> str:
    """The one error line of an outside controller that did not connect in ``timeout_s`` s."""
    short = [f"{peer.what} {peer.count()} of {peer.needed}" for peer in peers
             if peer.count() < peer.needed]
    return (f"no outside controller connected within {timeout_s:g} s ({'; '.join(short)}): "
            "start a node that subscribes rfl/joint_states and rfl/reference and publishes "
            "rfl/voltage in the run's namespace and ROS domain (docs/external_controller.md)")


def waiting_line(controller: ExternalController, namespace: str) -> str:
    """The line ``rfl hil`` prints before it waits for the outside controller."""
    who = "the outside controller it started" if controller.command else "an outside controller"
    return (f"waiting up to {controller.wait_s:g} s for {who} on {namespace}/rfl/joint_states "
            f"-> {namespace}/rfl/voltage (docs/external_controller.md)")


def check_started(proc: subprocess.Popen | None) -> None:
    """Raise :class:`HilError` when a started outside controller already exited."""
    if proc is not None and proc.poll() is not None:
        raise HilError(f"the outside controller's command exited with code {proc.returncode} "
                       "before it connected")


def parse_external(spec: str) -> tuple[str, str | None]:
    """``NAME`` or ``NAME=CMD`` as ``(name, command or None)``.

    Raises
    ------
    HilError
        The name is empty or not a plain name (letters, digits, ``_ . -``), or ``CMD`` is
        empty.
    """
    name, sep, command = spec.partition("=")
    name = name.strip()
    if not _NAME.match(name):
        raise HilError(
            f"outside controller {spec!r}: give NAME or NAME=CMD, NAME made of letters, digits "
            "and _ . - (it names the run)"
        )
    if sep and not command.strip():
        raise HilError(f"outside controller {spec!r}: the command after '=' is empty")
    return name, (command.strip() if sep else None)


def _prepare_outside_child() -> None:  # pragma: no cover - runs in the child before exec
    """SIGINT at its default in the outside controller (a shell's background job, ``rfl hil
    ... &``, would hand it on ignored: :func:`stop_external`'s SIGINT would not reach it), and
    the child ends with its parent.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    if END_WITH_PARENT is not None:
        END_WITH_PARENT()


def start_external(controller: ExternalController) -> subprocess.Popen:
    """Start the outside controller's command in a process group of its own, SIGINT at its
    default.

    Raises
    ------
    HilError
        The command does not start (not found, not executable).
    """
    argv = controller.argv()
    try:
        return subprocess.Popen(argv, stdin=subprocess.DEVNULL, start_new_session=True,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"},
                                preexec_fn=_prepare_outside_child)
    except OSError as exc:
        raise HilError(f"outside controller command {argv[0]!r} did not start: {exc}") from exc


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:
        pass


def stop_external(proc: subprocess.Popen, timeout_s: float = STOP_TIMEOUT_S) -> int:
    """End a started outside controller and its children: SIGINT to its process group, then
    SIGTERM, then SIGKILL, ``timeout_s`` s apart; its exit code.
    """
    for sig in (signal.SIGINT, signal.SIGTERM):
        if proc.poll() is not None:
            break
        _signal_group(proc, sig)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            continue
    if proc.poll() is None:
        _signal_group(proc, signal.SIGKILL)
        proc.wait()
    return int(proc.returncode)
