"""A ROS domain of a launcher's own on this host: a lock file per domain, and a port probe.

A launcher (``rfl hil``, the launch files) that is not told a domain (``ROS_DOMAIN_ID`` unset)
claims one with :func:`claim_domain`: the first domain of :data:`PICKED_DOMAINS` whose lock file
it can take (:class:`~rfl_plant_sim.common.host_lock.HostLock`, under :func:`runtime_dir`) and
on which no DDS participant of this host answers (:func:`participants_on`). The lock is held
until the launcher exits, ``kill -9`` included, so two launchers started at the same moment
get different domains; the probe skips domains that other ROS programs use (another user's
included, whose lock files live elsewhere). A launcher told a domain takes that domain's lock
too when it is free, so that launchers picking a domain keep off it; when it is not free the
claim says which launcher holds it, or that its caller does (a test, a campaign or a script that
claimed the domain for the run it starts). docs/security.md gives the reasons; no ROS import.
"""

from __future__ import annotations

import errno
import os
import socket
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.host_lock import HostLock, lock_holder

__all__ = [
    "PICKED_DOMAINS",
    "PROBED_PARTICIPANTS",
    "ROS_DOMAIN_ID_MAX",
    "DomainClaim",
    "RosDomainError",
    "claim_domain",
    "domain_lock_path",
    "is_ancestor",
    "participants_on",
    "requested_domain",
    "runtime_dir",
]

#: The largest domain ID Fast DDS accepts on Linux (its port formula), inclusive from 0.
ROS_DOMAIN_ID_MAX = 232
#: The domains a launcher picks from, lowest first: away from 0 (every ROS tool's default) and
#: the small IDs people choose by hand, and at most 101, so that their ports (7400 + 250·domain
#: ...) stay below Linux's ephemeral port range (32768-60999), where any program's outgoing
#: socket may hold them.
PICKED_DOMAINS = range(50, 102)
#: Participants per domain whose unicast discovery port :func:`participants_on` tries.
PROBED_PARTICIPANTS = 8
#: The RTPS port formula (DDSI-RTPS 9.6.1.1: PB + DG·domain + d1 + PG·participant), the
#: defaults Fast DDS and Cyclone DDS use.
_PORT_BASE, _DOMAIN_GAIN, _PARTICIPANT_GAIN, _UNICAST_OFFSET = 7400, 250, 2, 10
#: The folder, under the runtime folder, of the domain lock files.
_LOCK_FOLDER = "rfl/ros_domains"


class RosDomainError(RflError):
    """A bad ``ROS_DOMAIN_ID``, or no domain left to pick."""


def runtime_dir(environ: Mapping[str, str] | None = None) -> Path:
    """The user's runtime folder: ``$XDG_RUNTIME_DIR``, else ``TMPDIR/rfl-UID`` (mode 0700)."""
    environ = os.environ if environ is None else environ
    xdg = environ.get("XDG_RUNTIME_DIR", "").strip()
    if xdg and Path(xdg).is_dir():
        return Path(xdg)
    return Path(tempfile.gettempdir()) / f"rfl-{os.getuid()}"


def domain_lock_path(domain: int, environ: Mapping[str, str] | None = None) -> Path:
    """The lock file of ``domain`` (its folder is created, private to the user)."""
    folder = runtime_dir(environ) / _LOCK_FOLDER
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    return folder / f"domain_{domain}.lock"


def requested_domain(environ: Mapping[str, str] | None = None) -> int | None:
    """``ROS_DOMAIN_ID`` of ``environ`` (None: ``os.environ``) as an int, None when unset.

    Raises
    ------
    RosDomainError
        It is set but is not an integer 0-232.
    """
    environ = os.environ if environ is None else environ
    text = environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return None
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= ROS_DOMAIN_ID_MAX:
        raise RosDomainError(
            f"ROS_DOMAIN_ID must be an integer 0-{ROS_DOMAIN_ID_MAX}, got {text!r}"
        )
    return value


def _port_busy(port: int) -> bool:
    """Whether a UDP socket of this host is bound to ``port``."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(("0.0.0.0", port))
        except OSError as exc:
            return exc.errno == errno.EADDRINUSE
    return False


def participants_on(domain: int, participants: int = PROBED_PARTICIPANTS) -> bool:
    """Whether a DDS participant of this host uses ``domain``.

    A participant binds the unicast discovery port of its participant ID,
    ``7400 + 250·domain + 10 + 2·id``, taking the lowest free ID; this tries the ports of IDs
    ``0 … participants-1``. It sees every RTPS program with the default ports (any user's),
    not participants started at the same moment (the lock files cover those between
    launchers).
    """
    base = _PORT_BASE + _DOMAIN_GAIN * domain + _UNICAST_OFFSET
    return any(_port_busy(base + _PARTICIPANT_GAIN * i) for i in range(participants))


def _parent_pid(pid: int) -> int | None:
    """The parent of process ``pid`` from ``/proc`` (None where it cannot be read)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # pid (comm) state ppid ...: comm may hold spaces and parentheses, so split after the last ')'
    fields = stat[stat.rfind(")") + 2:].split()
    return int(fields[1]) if len(fields) > 1 and fields[1].isdigit() else None


def is_ancestor(pid: int, of: int | None = None) -> bool:
    """Whether process ``pid`` is a parent, grandparent, ... of process ``of`` (None: this one).

    Follows ``/proc``; where it is missing only the direct parent of this process is known.
    """
    current = os.getpid() if of is None else of
    if not Path("/proc").is_dir():
        return of is None and pid == os.getppid()
    seen: set[int] = set()
    while current > 1 and current not in seen:
        seen.add(current)
        parent = _parent_pid(current)
        if parent is None:
            return False
        if parent == pid:
            return True
        current = parent
    return False


@dataclass
class DomainClaim:
    """The domain of one launcher.

    Attributes
    ----------
    domain
        The ROS domain ID.
    picked
        True when :func:`claim_domain` chose it (``ROS_DOMAIN_ID`` was unset).
    lock
        The domain's lock, held by this process; None when another launcher holds it (only
        for a domain the user set).
    holder
        The pid of the launcher holding the lock when this process could not take it.
    by_caller
        The holder is an ancestor of this process: a test, a campaign or a script that claimed
        the domain for the run it started, so no other launcher is on it.
    """

    domain: int
    picked: bool
    lock: HostLock | None = None
    holder: int | None = None
    by_caller: bool = False

    def release(self) -> None:
        """Drop the domain's lock (idempotent)."""
        if self.lock is not None:
            self.lock.release()


def claim_domain(
    requested: int | None,
    candidates: Iterable[int] = PICKED_DOMAINS,
    environ: Mapping[str, str] | None = None,
) -> DomainClaim:
    """The domain of a launcher: ``requested``, or the first free one of ``candidates``.

    Parameters
    ----------
    requested
        The domain the user set (:func:`requested_domain`), or None to pick one.
    candidates
        The domains to pick from, in order.
    environ
        Where :func:`runtime_dir` looks (None: ``os.environ``).

    Returns
    -------
    DomainClaim
        Its lock held by this process until :meth:`DomainClaim.release` or exit.

    Raises
    ------
    RosDomainError
        Every candidate is locked by a launcher or has participants on it.
    """
    if requested is not None:
        path = domain_lock_path(requested, environ)
        lock = HostLock.try_acquire(path)
        holder = None if lock else lock_holder(path)
        return DomainClaim(requested, False, lock, holder,
                           by_caller=holder is not None and is_ancestor(holder))
    tried = list(candidates)
    for domain in tried:
        lock = HostLock.try_acquire(domain_lock_path(domain, environ))
        if lock is None:
            continue
        if participants_on(domain):
            lock.release()
            continue
        return DomainClaim(domain, True, lock)
    span = f"{tried[0]}-{tried[-1]}" if tried else "none"
    raise RosDomainError(
        f"no free ROS domain in {span} on this host (each is locked by a running launcher or "
        "has DDS participants): set ROS_DOMAIN_ID"
    )
