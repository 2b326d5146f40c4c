"""The graph tests' own rclpy node: one context of its own, spun on a daemon thread.

Each test that needs a node in the test process (an observer, a stand-in controller, an
intruder, a lifecycle client) subclasses :class:`SpunNode`: it creates its subscriptions and
publishers on :attr:`node` after ``super().__init__``, then calls :meth:`start`.
"""

from __future__ import annotations

import threading
import time

from node_processes import START_TIMEOUT_S

#: How long :meth:`SpunNode.close` waits for the spin thread, s.
JOIN_TIMEOUT_S = 5.0
#: How long one service request waits for its answer before it is sent again, s.
ANSWER_TIMEOUT_S = 5.0
#: Where a lifecycle transition leads (what :meth:`SpunNode.transition` checks after a resend).
TRANSITION_GOALS = {"configure": "inactive", "activate": "active", "deactivate": "inactive",
                    "cleanup": "unconfigured", "shutdown": "finalized"}
#: How long a node that a transition may have ended gets to answer its state, s.
ENDED_TIMEOUT_S = 2 * ANSWER_TIMEOUT_S


class NoAnswer(AssertionError):
    """No request of :meth:`SpunNode.answer` had its answer in time."""


class SpunNode:
    """A node named ``name`` in a context of its own, with its executor; :meth:`start` spins
    it on a daemon thread (``spin_timeout_s`` per turn) until :meth:`close`.
    """

    def __init__(self, name: str, spin_timeout_s: float = 0.05) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.spin_timeout_s = spin_timeout_s
        self._running = False
        self._thread: threading.Thread | None = None
        self._clients: dict[str, object] = {}

    def start(self) -> None:
        """Spin on a daemon thread from now on."""
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def spin_step(self) -> None:
        """One turn of the spin thread: take what came in (a node that also acts on its own,
        on a clock, extends this).
        """
        self.executor.spin_once(timeout_sec=self.spin_timeout_s)

    def _spin(self) -> None:
        while self._running:
            self.spin_step()

    def answer(self, send, timeout_s: float = START_TIMEOUT_S):
        """The answer to the request that ``send()`` makes (it returns the call's future).

        While no answer has come, the request is sent again every :data:`ANSWER_TIMEOUT_S`, for
        up to ``timeout_s``: a DDS service drops its answer while it has not yet matched the
        client's answer reader, and on a loaded host that discovery can lag the client's own
        ``wait_for_service`` by many seconds. The earlier requests stay pending: a node that
        serves its requests late (a loaded run's executor, many seconds behind) answers each of
        them after its resend, and the first answer to come is taken. ``(answer, attempts)``; a
        caller whose request is not idempotent checks what a resent one did.
        """
        end, pending = time.monotonic() + timeout_s, []
        try:
            while time.monotonic() < end:
                pending.append(send())
                deadline = min(end, time.monotonic() + ANSWER_TIMEOUT_S)
                while time.monotonic() < deadline:
                    done = next((f for f in pending if f.done()), None)
                    if done is not None:
                        return done.result(), len(pending)
                    self._wait_a_turn()
        finally:
            for future in pending:
                if not future.done():
                    future.cancel()
        raise NoAnswer(f"no answer to {len(pending)} requests in {timeout_s:g} s")

    def wait_for(self, ready, what: str, timeout_s: float) -> None:
        """Until ``ready()`` holds (spinning meanwhile when no spin thread runs)."""
        deadline = time.monotonic() + timeout_s
        while not ready():
            assert time.monotonic() < deadline, what
            self._wait_a_turn()

    def _wait_a_turn(self) -> None:
        """Let what came in be taken: by the spin thread if it runs, else by spinning here."""
        if self._running:
            time.sleep(0.01)
        else:
            self.executor.spin_once(timeout_sec=0.05)

    def _client(self, srv_type, service: str, timeout_s: float):
        """The node's client of ``service`` (made once, kept: its discovery is done once),
        once the service is there.
        """
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(srv_type, service)
        self.wait_for(client.service_is_ready, f"no {service}", timeout_s)
        return client

    def transition(self, node: str, label: str, timeout_s: float = START_TIMEOUT_S,
                   ends_process: bool = False) -> bool:
        """``ros2 lifecycle set NODE LABEL``: whether the node took it. A resent request that a
        lost answer made necessary is judged by the state the node is in. With ``ends_process``
        (a transition after which the node's process ends, as a deactivate of a ``rfl hil``
        run's node does), a node that refused the resent request and then answers no state
        request within :data:`ENDED_TIMEOUT_S` took the first one and ended: the caller checks
        how it ended.
        """
        from lifecycle_msgs.srv import ChangeState

        client = self._client(ChangeState, f"{node}/change_state", timeout_s)
        request = ChangeState.Request()
        request.transition.label = label
        result, attempts = self.answer(lambda: client.call_async(request), timeout_s)
        if result.success or attempts == 1:
            return bool(result.success)
        try:
            state = self.state(node, ENDED_TIMEOUT_S if ends_process else timeout_s)
        except NoAnswer:
            if ends_process:
                return True
            raise
        return state == TRANSITION_GOALS[label]

    def state(self, node: str, timeout_s: float = START_TIMEOUT_S) -> str:
        """``ros2 lifecycle get NODE``."""
        from lifecycle_msgs.srv import GetState

        client = self._client(GetState, f"{node}/get_state", timeout_s)
        result, _ = self.answer(lambda: client.call_async(GetState.Request()), timeout_s)
        return str(result.current_state.label)

    def set(self, node: str, name: str, value: object,
            timeout_s: float = START_TIMEOUT_S):
        """``ros2 param set NODE NAME VALUE``: the SetParametersResult (setting a value is
        idempotent, so a resent request is the same change).
        """
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient

        client = self._clients.get(node)
        if client is None:
            client = self._clients[node] = AsyncParameterClient(self.node, node)
        assert client.wait_for_services(timeout_sec=timeout_s), f"no {node} parameter services"
        response, _ = self.answer(
            lambda: client.set_parameters([Parameter(name, value=value)]), timeout_s)
        (result,) = response.results
        return result

    def close(self) -> None:
        """Stop the thread, destroy the node and shut its context down."""
        import rclpy

        self._running = False
        if self._thread is not None:
            self._thread.join(JOIN_TIMEOUT_S)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
