"""A launcher's ROS domain: lock files per domain, the port probe, the user's ROS_DOMAIN_ID."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from rfl_plant_sim.common import ros_domain
from rfl_plant_sim.common.host_lock import HostLock, lock_holder
from rfl_plant_sim.common.ros_domain import (
    ROS_DOMAIN_ID_MAX,
    RosDomainError,
    claim_domain,
    domain_lock_path,
    is_ancestor,
    participants_on,
    requested_domain,
    runtime_dir,
)

#: Domains these tests pick from: high, away from the 50-101 that launchers and the graph
#: tests pick from.
CANDIDATES = range(225, 229)
#: They bind and probe these domains' ports of the host: one worker runs them all, in turn.
pytestmark = pytest.mark.xdist_group("ros_domain_ports")


@pytest.fixture
def environ(tmp_path: Path) -> dict[str, str]:
    """An environment whose runtime folder (the lock files) is the test's own."""
    return {"XDG_RUNTIME_DIR": str(tmp_path)}


def _unicast_port(domain: int, participant: int = 0) -> int:
    return 7400 + 250 * domain + 10 + 2 * participant


def _free(domains: range) -> list[int]:
    return [d for d in domains if not participants_on(d)]


def test_the_runtime_folder_is_xdg_or_a_private_temp_folder(tmp_path: Path) -> None:
    assert runtime_dir({"XDG_RUNTIME_DIR": str(tmp_path)}) == tmp_path
    fallback = runtime_dir({"XDG_RUNTIME_DIR": str(tmp_path / "missing")})
    assert fallback.name == f"rfl-{os.getuid()}"
    path = domain_lock_path(7, {"XDG_RUNTIME_DIR": str(tmp_path)})
    assert path == tmp_path / "rfl" / "ros_domains" / "domain_7.lock"
    assert (path.parent.stat().st_mode & 0o777) == 0o700


@pytest.mark.parametrize("text,value", [("", None), ("  ", None), ("0", 0), ("42", 42),
                                        (str(ROS_DOMAIN_ID_MAX), ROS_DOMAIN_ID_MAX)])
def test_the_users_domain(text: str, value: int | None) -> None:
    assert requested_domain({"ROS_DOMAIN_ID": text}) == value


@pytest.mark.parametrize("text", ["abc", "-1", "233", "4.5"])
def test_a_bad_users_domain_is_one_line(text: str) -> None:
    message = rf"ROS_DOMAIN_ID must be an integer 0-232, got '{re.escape(text)}'"
    with pytest.raises(RosDomainError, match=message):
        requested_domain({"ROS_DOMAIN_ID": text})


def test_launchers_get_different_domains_until_one_is_released(environ, monkeypatch) -> None:
    # the lock files alone: the port probe (the next test) would see whatever else this
    # host binds at that moment
    monkeypatch.setattr(ros_domain, "participants_on", lambda domain: False)
    first = claim_domain(None, CANDIDATES, environ)
    second = claim_domain(None, CANDIDATES, environ)
    assert first.picked and second.picked
    assert (first.domain, second.domain) == (CANDIDATES[0], CANDIDATES[1])
    assert lock_holder(domain_lock_path(first.domain, environ)) == os.getpid()
    with pytest.raises(RosDomainError, match="no free ROS domain in 225-225"):
        claim_domain(None, [first.domain], environ)  # held
    first.release()
    third = claim_domain(None, CANDIDATES, environ)
    assert third.domain == CANDIDATES[0]
    second.release()
    third.release()


def test_a_domain_with_a_participant_on_this_host_is_skipped(environ) -> None:
    free = _free(CANDIDATES)
    if len(free) < 2:
        pytest.skip(f"domains {CANDIDATES} are in use on this host")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", _unicast_port(free[0], participant=3)))  # a 4th participant
        assert participants_on(free[0])
        claim = claim_domain(None, free, environ)
    assert claim.domain == free[1]
    claim.release()
    assert not participants_on(free[0])


def test_a_domain_locked_by_another_process_is_skipped_or_named(environ) -> None:
    free = _free(CANDIDATES)
    if len(free) < 2:
        pytest.skip(f"domains {CANDIDATES} are in use on this host")
    path = domain_lock_path(free[0], environ)
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time\nfrom rfl_plant_sim.common.host_lock import HostLock\n"
         f"lock = HostLock.try_acquire({str(path)!r})\nprint(lock is not None, flush=True)\n"
         "time.sleep(60)\n"],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "True"
        picked = claim_domain(None, free, environ)
        assert picked.domain == free[1]
        picked.release()
        told = claim_domain(free[0], free, environ)  # the user set it: kept, holder named
        assert not told.picked and told.domain == free[0]
        assert told.lock is None and told.holder == holder.pid
    finally:
        holder.kill()
        holder.wait()
    # the kernel dropped the dead holder's lock: the domain is free again
    again = claim_domain(free[0], free, environ)
    assert again.lock is not None and again.holder is None
    again.release()


def test_a_domain_its_caller_claimed_is_the_runs_own(environ, tmp_path) -> None:
    """A launcher told a domain that an ancestor holds (a test, a campaign) is on it alone; one
    held by an unrelated process is still named as another launcher's.
    """
    free = _free(CANDIDATES)
    if not free:
        pytest.skip(f"domains {CANDIDATES} are in use on this host")
    caller = claim_domain(None, free, environ)
    script = tmp_path / "child.py"
    script.write_text(
        "import json, sys\n"
        "from rfl_plant_sim.common.ros_domain import claim_domain\n"
        f"claim = claim_domain({caller.domain}, environ={dict(environ)!r})\n"
        "print(json.dumps([claim.by_caller, claim.holder, claim.lock is None]))\n")
    try:
        # a grandchild, through a shell: the whole line of ancestors counts
        out = subprocess.run(["sh", "-c", f"{sys.executable} {script}"], capture_output=True,
                             text=True, check=True).stdout
        assert json.loads(out) == [True, os.getpid(), True]
        assert not is_ancestor(os.getpid())  # this process is not its own ancestor
        assert is_ancestor(os.getppid())
        stranger = subprocess.Popen(["true"])
        assert not is_ancestor(stranger.pid)
        stranger.wait()
    finally:
        caller.release()


def test_no_free_domain_is_one_line(environ) -> None:
    locks = [HostLock.try_acquire(domain_lock_path(d, environ)) for d in CANDIDATES]
    try:
        with pytest.raises(RosDomainError, match="no free ROS domain in 225-228 on this host"):
            claim_domain(None, CANDIDATES, environ)
    finally:
        for lock in locks:
            if lock is not None:
                lock.release()
