"""The graph tests' own rclpy node: one context of its own, spun on a daemon thread.

Each test that needs a node in the test process (an observer, a stand-in controller, an
intruder, a lifecycle client) subclasses :class:`SpunNode`: it creates its subscriptions and
publishers on :attr:`node` after ``super().__init__``, then calls :meth:`start`.
"""

from __future__ import annotations

import threading

#: How long :meth:`SpunNode.close` waits for the spin thread, s.
JOIN_TIMEOUT_S = 5.0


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

    def close(self) -> None:
        """Stop the thread, destroy the node and shut its context down."""
        import rclpy

        self._running = False
        if self._thread is not None:
            self._thread.join(JOIN_TIMEOUT_S)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
