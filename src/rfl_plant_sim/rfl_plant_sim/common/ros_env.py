"""The ROS environment of a process: the bench's isolation defaults, and the line that states it.

Launchers (``rfl hil``, the launch files) keep discovery on this host and use a ROS domain of
their own unless the user chose otherwise (:func:`isolate`, :func:`isolated_environment`):
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` when unset, and a free domain
(:func:`rfl_plant_sim.common.ros_domain.claim_domain`) when ``ROS_DOMAIN_ID`` is unset (unless
the user starts some of the graph's nodes: those are on the default domain 0). A node
process started alone logs its domain and discovery range once (:func:`log_ros_environment`),
so that a node that cannot see its peers says why. docs/security.md explains the choices.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Mapping, MutableMapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from rfl_plant_sim.common.ros_domain import (
    PICKED_DOMAINS,
    DomainClaim,
    claim_domain,
    requested_domain,
)

__all__ = [
    "DOMAIN_VARIABLE",
    "LOCALHOST",
    "RANGE_VARIABLE",
    "RMW_DEFAULT_DOMAIN",
    "RMW_DEFAULT_RANGE",
    "RosIsolation",
    "claim_process_environment",
    "isolate",
    "isolated_environment",
    "log_ros_environment",
    "ros_environment_line",
]

DOMAIN_VARIABLE = "ROS_DOMAIN_ID"
RANGE_VARIABLE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
#: The discovery range the launchers set when the user set none: this host only.
LOCALHOST = "LOCALHOST"
#: The domain of a process whose ``ROS_DOMAIN_ID`` is unset.
RMW_DEFAULT_DOMAIN = 0
#: The range the RMW uses when ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is unset (ROS 2 Jazzy and
#: later), unless the deprecated ``ROS_LOCALHOST_ONLY=1`` is set.
RMW_DEFAULT_RANGE = "SUBNET"


def _discovery_range(environ: Mapping[str, str]) -> tuple[str, str]:
    """The discovery range in effect and where it comes from."""
    value = environ.get(RANGE_VARIABLE, "").strip()
    if value:
        return value.upper(), RANGE_VARIABLE
    if environ.get("ROS_LOCALHOST_ONLY", "").strip() == "1":
        return LOCALHOST, "ROS_LOCALHOST_ONLY=1"
    return RMW_DEFAULT_RANGE, f"{RANGE_VARIABLE} unset"


def ros_environment_line(domain_id: int, environ: Mapping[str, str] | None = None) -> str:
    """``ROS domain 42 (ROS_DOMAIN_ID), discovery range LOCALHOST (...)``, plus the static
    peers and the security mode when set.

    Parameters
    ----------
    domain_id
        The process's domain (its rclpy context's).
    environ
        The process's environment; None for ``os.environ``.
    """
    environ = os.environ if environ is None else environ
    domain_from = DOMAIN_VARIABLE if environ.get(DOMAIN_VARIABLE, "").strip() else (
        f"{DOMAIN_VARIABLE} unset")
    value, range_from = _discovery_range(environ)
    line = f"ROS domain {domain_id} ({domain_from}), discovery range {value} ({range_from})"
    peers = environ.get("ROS_STATIC_PEERS", "").strip()
    if peers:
        line += f", static peers {peers}"
    if environ.get("ROS_SECURITY_ENABLE", "").strip().lower() == "true":
        strategy = environ.get("ROS_SECURITY_STRATEGY", "").strip() or "Permissive"
        line += f", security on ({strategy})"
    return line


def log_ros_environment(node: Any) -> None:
    """Log :func:`ros_environment_line` of ``node``'s context once, at INFO."""
    node.get_logger().info(ros_environment_line(int(node.context.get_domain_id())))


@dataclass
class RosIsolation:
    """A launcher's ROS environment.

    Attributes
    ----------
    claim
        Its domain (the lock held until :meth:`release`).
    discovery_range
        The discovery range in effect.
    env
        The variables to set for the launcher's nodes (those the user did not set).
    user_domain
        Whether the user set ``ROS_DOMAIN_ID`` (False: picked, or the RMW default 0).
    """

    claim: DomainClaim
    discovery_range: str
    env: dict[str, str]
    user_domain: bool = True

    @property
    def domain(self) -> int:
        """The ROS domain ID."""
        return self.claim.domain

    def line(self) -> str:
        """One line for the launcher's log: the domain, why, and the discovery range."""
        claim = self.claim
        if claim.picked:
            where = f"picked, free on this host; set {DOMAIN_VARIABLE} to choose"
        else:
            where = DOMAIN_VARIABLE if self.user_domain else f"{DOMAIN_VARIABLE} unset: the default"
            if claim.by_caller:
                where += f"; claimed for this run by its caller (pid {claim.holder})"
            elif claim.lock is None:
                holder = f" (pid {claim.holder})" if claim.holder else ""
                where += f"; also used by another launcher{holder}, whose nodes this run will see"
        source = "set by the launcher" if RANGE_VARIABLE in self.env else RANGE_VARIABLE
        return (f"ROS domain {claim.domain} ({where}), discovery range {self.discovery_range} "
                f"({source})")

    def release(self) -> None:
        """Drop the domain's lock."""
        self.claim.release()


def isolate(
    environ: Mapping[str, str] | None = None,
    pick_domain: bool = True,
    candidates: Iterable[int] = PICKED_DOMAINS,
) -> RosIsolation:
    """The isolation of a launcher started with ``environ`` (None: ``os.environ``), which is
    not changed.

    Parameters
    ----------
    environ
        The launcher's environment.
    pick_domain
        Pick a free domain when ``ROS_DOMAIN_ID`` is unset. False for a launcher whose graph
        includes nodes the user starts (an outside controller): it stays on the RMW's default
        domain 0, where those nodes are unless told otherwise.
    candidates
        The domains to pick from, in order.

    Raises
    ------
    RosDomainError
        A bad ``ROS_DOMAIN_ID``, or no free domain to pick.
    """
    environ = os.environ if environ is None else environ
    env: dict[str, str] = {}
    if not environ.get(RANGE_VARIABLE, "").strip():
        env[RANGE_VARIABLE] = LOCALHOST
    requested = requested_domain(environ)
    user_domain = requested is not None
    if requested is None and not pick_domain:
        requested = RMW_DEFAULT_DOMAIN
    claim = claim_domain(requested, candidates, environ=environ)
    if claim.picked:
        env[DOMAIN_VARIABLE] = str(claim.domain)
    value, _ = _discovery_range({**environ, **env})
    return RosIsolation(claim, value, env, user_domain)


@contextmanager
def isolated_environment(
    environ: MutableMapping[str, str] | None = None, pick_domain: bool = True
) -> Iterator[RosIsolation]:
    """:func:`isolate`, applied to ``environ`` (None: ``os.environ``) for the ``with`` block.

    The variables it sets are removed again on exit and the domain's lock is dropped, so a
    program that runs several launches (a campaign) starts each one from the user's
    environment. rclpy contexts and child processes created inside the block get the domain.
    """
    environ = os.environ if environ is None else environ
    isolation = isolate(environ, pick_domain)
    saved = {key: environ.get(key) for key in isolation.env}
    environ.update(isolation.env)
    try:
        yield isolation
    finally:
        for key, value in saved.items():
            if value is None:
                environ.pop(key, None)
            else:
                environ[key] = value
        isolation.release()


def claim_process_environment(
    environ: MutableMapping[str, str] | None = None,
    candidates: Iterable[int] = PICKED_DOMAINS,
) -> RosIsolation:
    """:func:`isolate` applied to ``environ`` (None: ``os.environ``) for the rest of the process:
    a benchmark or a test run on a free domain of this host, discovery kept on the host.

    The domain's lock is held until :meth:`RosIsolation.release` or the process exits; rclpy
    contexts and child processes created afterwards get the domain. A ``ROS_DOMAIN_ID``
    already set is kept (remove it first to pick one in any case).
    """
    environ = os.environ if environ is None else environ
    isolation = isolate(environ, candidates=candidates)
    environ.update(isolation.env)
    return isolation
