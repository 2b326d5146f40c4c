"""``rfl hil --managed`` over services: a transition whose request or answer is lost is asked
again or found done by the node's state, never waited on until the hang detector.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest

import rfl_msgs_tools.hil.lifecycle as lifecycle
from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.lifecycle import LifecycleClients


class _Future:
    def __init__(self) -> None:
        self._result = None

    def done(self) -> bool:
        return self._result is not None

    def result(self):
        return self._result


class _Node:
    """A lifecycle node behind fake ``change_state`` / ``get_state`` services that lose the
    first ``lose`` transition requests (no answer ever comes) and then follow the transitions.
    """

    def __init__(self, lose: int, answer_lost: bool = False) -> None:
        self.state, self.lose, self.answer_lost = 1, lose, answer_lost
        self.requests = 0

    def create_client(self, srv_type, name: str):
        if name.endswith("change_state"):
            return SimpleNamespace(service_is_ready=lambda: True, call_async=self._change)
        return SimpleNamespace(service_is_ready=lambda: True, call_async=self._get)

    def _change(self, request) -> _Future:
        self.requests += 1
        future = _Future()
        if self.requests <= self.lose:
            if self.answer_lost:  # the node took the transition, its answer is lost
                self.state = {"configure": 2, "activate": 3}[request.transition.label]
            return future
        moves = {("configure", 1): 2, ("activate", 2): 3}
        goal = moves.get((request.transition.label, self.state))
        if goal is not None:
            self.state = goal
        future._result = SimpleNamespace(success=goal is not None)
        return future

    def _get(self, _request) -> _Future:
        future = _Future()
        future._result = SimpleNamespace(current_state=SimpleNamespace(id=self.state))
        return future


@pytest.fixture(autouse=True)
def quick_resend(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(lifecycle, "RESEND_S", 0.01)


def _drive(node: _Node, *labels: str, timeout_s: float = 30.0) -> None:
    clients = LifecycleClients(node, ["rfl_plant"])
    for label in labels:
        clients.change("rfl_plant", label, lambda: None, lambda: None, timeout_s)


def test_a_lost_request_is_sent_again() -> None:
    node = _Node(lose=2)
    _drive(node, "configure", "activate")
    assert node.state == 3 and node.requests == 4


def test_a_lost_answer_is_found_done_in_the_nodes_state() -> None:
    node = _Node(lose=1, answer_lost=True)
    _drive(node, "configure")
    assert node.state == 2 and node.requests == 1  # not asked twice


def test_a_refused_transition_is_an_error() -> None:
    node = _Node(lose=0)
    node.state = 3  # active: configure is no transition of it
    with pytest.raises(HilError, match="rfl_plant: configure failed"):
        _drive(node, "configure")


def test_no_answer_at_all_ends_at_the_hang_detector() -> None:
    node = _Node(lose=10**9)
    with pytest.raises(HilError, match="no answer to 'configure' within 0.2 s"):
        _drive(node, "configure", timeout_s=0.2)
