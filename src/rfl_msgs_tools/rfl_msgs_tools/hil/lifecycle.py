"""``rfl hil --managed``: the run drives the lifecycle of the plant and the controller.

Both nodes then start unconfigured (their ``managed`` parameter) and ``rfl hil`` takes them
through the transitions a ROS 2 manager would: configure both, activate the controller, wait
until the graph is connected, then activate the plant, which starts the run (instead of
``rfl hil``'s start request). Nodes in this process (the ``single`` layout) are driven through
their own transition methods (:func:`transition`), node processes (``multi``) through their
``change_state`` services (:class:`LifecycleClients`), the service ``ros2 lifecycle set``
calls. Either way the run is the same as without ``--managed``: the same code steps the plant
once it has started (docs/conventions.md, Lifecycle).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

from rfl_msgs_tools.hil.errors import HilError

__all__ = [
    "ACTIVATE", "CONFIGURE", "RESEND_S", "TRANSITION_TIMEOUT_S", "LifecycleClients", "transition",
]

CONFIGURE = "configure"
ACTIVATE = "activate"
#: How long a node process may take to offer its lifecycle services and to answer a
#: transition, s: a hang detector (a cold controller process loads its ONNX model in configure,
#: and on a loaded host that took over 30 s).
TRANSITION_TIMEOUT_S = 120.0


def transition(node: Any, name: str) -> None:
    """Take an in-process lifecycle node through transition ``name`` (``configure`` ...).

    Raises
    ------
    HilError
        The node refused it (its log has the reason; a failed configure's error is quoted).
    """
    from rclpy.lifecycle import TransitionCallbackReturn

    result = getattr(node, f"trigger_{name}")()
    if result != TransitionCallbackReturn.SUCCESS:
        error = getattr(node, "start_error", None)
        detail = f": {str(error).splitlines()[0]}" if error else " (see its log)"
        raise HilError(f"{node.get_name()}: {name} failed{detail}")


#: After this long without an answer to a transition, the node's state is asked: a request or
#: an answer lost while a loaded host's discovery settles is then sent again, or the transition
#: taken as done, s.
RESEND_S = 5.0
#: ``lifecycle_msgs/State`` ids: the state a transition starts from and the one it reaches.
_UNCONFIGURED, _INACTIVE, _ACTIVE = 1, 2, 3
_FROM_TO = {CONFIGURE: (_UNCONFIGURED, _INACTIVE), ACTIVATE: (_INACTIVE, _ACTIVE)}


class LifecycleClients:
    """``change_state`` and ``get_state`` clients of the node processes, on the run's monitor
    node.

    Parameters
    ----------
    node
        The node that calls the services (in the run's namespace).
    names
        The managed nodes' names (``rfl_plant``, ``rfl_controller``).
    """

    def __init__(self, node: Any, names: Iterable[str]) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState

        self._request = ChangeState.Request
        self._state_request = GetState.Request
        self._clients = {name: node.create_client(ChangeState, f"{name}/change_state")
                         for name in names}
        self._state_clients = {name: node.create_client(GetState, f"{name}/get_state")
                               for name in names}

    def change(
        self,
        name: str,
        label: str,
        spin: Callable[[], None],
        check: Callable[[], None],
        timeout_s: float = TRANSITION_TIMEOUT_S,
    ) -> None:
        """Ask node ``name`` for transition ``label`` and wait for its answer.

        Without an answer after :data:`RESEND_S` the node's state decides: the transition's
        goal state is done, its start state (or no answer) sends the request again, a state in
        between waits on.

        Parameters
        ----------
        name, label
            The node and the transition (``configure`` or ``activate``).
        spin
            Runs the caller's executor once (briefly).
        check
            Raises when waiting is pointless (the node's process exited).
        timeout_s
            How long to wait for the service and for the answer, s.

        Raises
        ------
        HilError
            No service within ``timeout_s``, no answer, or the node refused the transition.
        """
        client = self._clients[name]
        deadline = time.monotonic() + timeout_s
        start, goal = _FROM_TO[label]

        def wait(done: Callable[[], bool], what: str, within_s: float | None = None) -> bool:
            """Spin until ``done()``: True; False after ``within_s``; raises at the deadline."""
            until = deadline if within_s is None else min(deadline, time.monotonic() + within_s)
            while not done():
                check()
                now = time.monotonic()
                if now > deadline:
                    raise HilError(f"{name}: {what} within {timeout_s:g} s")
                if now > until:
                    return False
                spin()
            return True

        def send() -> Any:
            request = self._request()
            request.transition.label = label
            return client.call_async(request)

        def state() -> int | None:
            """The node's state id, or None without an answer within :data:`RESEND_S`."""
            asked = self._state_clients[name]
            if not wait(asked.service_is_ready, "no lifecycle service", RESEND_S):
                return None
            future = asked.call_async(self._state_request())
            if not wait(future.done, f"no answer to '{label}'", RESEND_S):
                return None
            return int(future.result().current_state.id)

        wait(client.service_is_ready, "no lifecycle service")
        future, resent = send(), False
        while not wait(future.done, f"no answer to '{label}'", RESEND_S):
            now = state()
            if now == goal:
                return
            if now in (start, None):
                future, resent = send(), True
        if future.result().success or (resent and state() == goal):
            return  # a failed answer to a resent request: the first one may have done it
        raise HilError(f"{name}: {label} failed (see its log)")
