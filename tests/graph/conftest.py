"""Graph tests: each test gets a free ROS domain of its own, claimed as `rfl hil` claims one.

Processes of one test (and DDS participants still shutting down) must not be discovered by the
next test, nor by other ROS 2 work on the host: a leftover subscriber would satisfy a plant's
``min_subscribers`` or a leftover publisher would feed it commands. The domain is one that no
launcher holds and on which no participant of this host answers
(:func:`rfl_plant_sim.common.ros_domain.claim_domain`); this process holds its lock for the
test, so that the ``rfl hil`` it starts is told the domain is its caller's, and other
launchers and test workers keep off it. Recently used domains are tried last. Child processes
and rclpy contexts read ``ROS_DOMAIN_ID`` when they start, so setting it per test isolates
the tests.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from rfl_plant_sim.common.ros_domain import PICKED_DOMAINS, claim_domain

#: Domains of this process's earlier tests, least recently used first.
_recent: list[int] = []


@pytest.fixture(autouse=True)
def own_ros_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A free ROS_DOMAIN_ID of this host for this test, its lock held until the test ends."""
    candidates = [d for d in PICKED_DOMAINS if d not in _recent] + _recent
    claim = claim_domain(None, candidates)
    if claim.domain in _recent:
        _recent.remove(claim.domain)
    _recent.append(claim.domain)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(claim.domain))
    try:
        yield claim.domain
    finally:
        claim.release()
