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

__all__ = ["ACTIVATE", "CONFIGURE", "TRANSITION_TIMEOUT_S", "LifecycleClients", "transition"]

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


class LifecycleClients:
    """``change_state`` clients of the node processes, on the run's monitor node.

    Parameters
    ----------
    node
        The node that calls the services (in the run's namespace).
    names
        The managed nodes' names (``rfl_plant``, ``rfl_controller``).
    """

    def __init__(self, node: Any, names: Iterable[str]) -> None:
        from lifecycle_msgs.srv import ChangeState

        self._request = ChangeState.Request
        self._clients = {name: node.create_client(ChangeState, f"{name}/change_state")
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

        Parameters
        ----------
        name, label
            The node and the transition (``configure``, ``activate`` ...).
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

        def wait(done: Callable[[], bool], what: str) -> None:
            while not done():
                check()
                if time.monotonic() > deadline:
                    raise HilError(f"{name}: {what} within {timeout_s:g} s")
                spin()

        wait(client.service_is_ready, "no lifecycle service")
        request = self._request()
        request.transition.label = label
        future = client.call_async(request)
        wait(future.done, f"no answer to '{label}'")
        if not future.result().success:
            raise HilError(f"{name}: {label} failed (see its log)")
