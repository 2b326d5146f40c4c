"""The rclpy side of one ``rfl hil`` run, the same in both layouts.

A :class:`GraphSession` owns one rclpy context and one executor (``spin_once`` loops only:
docs/realtime.md), catches SIGINT and SIGTERM (the run stops early and the bag is still
closed; a signal noted while the run started, :mod:`rfl_msgs_tools.hil.stop_latch`, makes it
start stopped), takes SCHED_FIFO when asked and gives it back at the end, since ``rfl hil`` may
run inside another program. On exit it runs the layout's own closing steps (end the child
processes, close the recorder) before it destroys the nodes and the context.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Mapping
from types import TracebackType
from typing import Any

from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.node_parameters import NodeFiles, parameter_overrides
from rfl_msgs_tools.hil.options import LoopOptions
from rfl_msgs_tools.hil.stop_latch import STOP_SIGNALS, take_pending_stop

__all__ = [
    "DISCOVERY_TIMEOUT_S",
    "DRAIN_TIMEOUT_S",
    "SPIN_TIMEOUT_S",
    "STALL_TIMEOUT_S",
    "GraphSession",
]

#: Executor wait per loop iteration, s.
SPIN_TIMEOUT_S = 0.05
#: Give up when the graph does not connect within this time, s.
DISCOVERY_TIMEOUT_S = 20.0
#: In lock-step, give up when no sample advanced for this long, s. Only a backstop for a plant
#: whose watchdog is disabled (``watchdog_s < 0``): the plant's lock-step watchdog (1 s by
#: default) ends a stalled run first, with its own message.
STALL_TIMEOUT_S = 10.0
#: After the plant finished, the recorder drains for as long as it keeps taking messages; it
#: is given up on once it took none for this long, s.
DRAIN_TIMEOUT_S = 5.0


def _log(line: str) -> None:
    print(f"rfl hil: {line}")


class GraphSession:
    """One run's rclpy context, executor, signal handlers and scheduling; a context manager.

    Parameters
    ----------
    loop
        The run's loop options (executor kind, SCHED_FIFO priority).
    namespace
        The ROS namespace of the nodes it builds (``/rig1``), ``""`` for none.
    """

    def __init__(self, loop: LoopOptions, namespace: str = "") -> None:
        self.loop = loop
        self.namespace = namespace
        self.context: Any = None
        self.executor: Any = None
        self.stop_signal: int | None = None
        self._previous: dict[int, Any] = {}
        self._saved_scheduling: Any = None
        self._closers: list[Callable[[], Any]] = []
        self._stoppers: list[Callable[[], Any]] = []
        self._nodes: list[Any] = []
        self._added: list[Any] = []

    @property
    def stopped(self) -> bool:
        """Whether SIGINT or SIGTERM arrived."""
        return self.stop_signal is not None

    def _on_signal(self, signum: int, _frame: object) -> None:
        self.stop_signal = signum
        for stopper in self._stoppers:
            stopper()

    def on_stop(self, stopper: Callable[[], Any]) -> None:
        """Call ``stopper`` from the signal handler when SIGINT or SIGTERM arrives.

        The handler runs between two callbacks of the executor; a stopper completes what the
        run's loop waits for (a future), so that a busy lock-step executor returns at once.
        """
        self._stoppers.append(stopper)

    def __enter__(self) -> GraphSession:
        """Start the context, catch the signals, take SCHED_FIFO if asked, make the executor."""
        import rclpy

        from rfl_plant_sim.common.node_main import init_rclpy
        from rfl_plant_sim.common.realtime import (
            current_scheduling,
            make_executor,
            try_realtime_priority,
        )

        self.context = rclpy.Context()
        init_rclpy(context=self.context)
        self._previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
        self.stop_signal = take_pending_stop()  # one that came while the run started
        self._saved_scheduling = current_scheduling()
        try:
            if self.loop.rt_priority:
                try_realtime_priority(self.loop.rt_priority, _log)
            self.executor = make_executor(self.loop.executor, self.context)
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close the session (see :meth:`close`); exceptions propagate."""
        self.close()

    def on_close(self, closer: Callable[[], Any]) -> None:
        """Call ``closer`` first when the session closes (in the order given)."""
        self._closers.append(closer)

    def track(self, node: Any) -> Any:
        """Destroy ``node`` when the session closes; returns it."""
        self._nodes.append(node)
        return node

    def create_node(
        self, node_class: type, name: str, settings: Mapping[str, Any], files: NodeFiles
    ) -> Any:
        """Build node ``name`` of ``node_class`` in this context and namespace, tracked.

        Its parameters are ``files`` then ``settings``
        (:func:`~rfl_msgs_tools.hil.node_parameters.node_settings`).
        """
        overrides = parameter_overrides(name, settings, files)
        return self.track(node_class(context=self.context, parameter_overrides=overrides,
                                     namespace=self.namespace))

    def add(self, *nodes: Any) -> None:
        """Spin ``nodes`` (tracked too) on the session's executor."""
        for node in nodes:
            if node not in self._nodes:
                self._nodes.append(node)
            self.executor.add_node(node)
            self._added.append(node)

    def spin_once(self) -> None:
        """Run callbacks for at most :data:`SPIN_TIMEOUT_S`."""
        self.executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)

    def spin_while(self, condition: Callable[[], bool], timeout_s: float) -> None:
        """Spin while ``condition()`` holds, for at most ``timeout_s`` s."""
        until = time.monotonic() + timeout_s
        while time.monotonic() < until and condition():
            self.spin_once()

    def spin_while_progressing(
        self, condition: Callable[[], bool], progress: Callable[[], int], stall_s: float
    ) -> None:
        """Spin while ``condition()`` holds and ``progress()`` (a count that only grows) grew
        within the last ``stall_s`` s: a recorder behind on a loaded host drains to its end,
        one that stopped taking messages is given up on.
        """
        last, until = progress(), time.monotonic() + stall_s
        while condition():
            now, count = time.monotonic(), progress()
            if count != last:
                last, until = count, now + stall_s
            elif now >= until:
                return
            self.spin_once()

    def wait_until_connected(
        self,
        connected: Callable[[], bool],
        check: Callable[[], None] | None = None,
        timeout_s: float = DISCOVERY_TIMEOUT_S,
        failure: Callable[[float], str] | None = None,
    ) -> None:
        """Spin until ``connected()`` or a stop signal; ``check()`` runs before each spin.

        Parameters
        ----------
        connected
            Whether the graph is connected.
        check
            Raises when waiting longer is pointless (a node process exited).
        timeout_s
            How long to wait, s.
        failure
            The error line after ``timeout_s`` (it gets ``timeout_s``); None for the default.

        Raises
        ------
        HilError
            Not connected within ``timeout_s``.
        """
        deadline = time.monotonic() + timeout_s
        while not self.stopped and not connected():
            if check is not None:
                check()
            if time.monotonic() > deadline:
                raise HilError(failure(timeout_s) if failure is not None
                               else f"the graph did not connect within {timeout_s:g} s")
            self.spin_once()

    def close(self) -> None:
        """The closing steps, then the nodes, the executor, the context, the signal handlers
        and the scheduling (in this order).
        """
        import rclpy

        from rfl_plant_sim.common.realtime import restore_scheduling

        for closer in self._closers:
            closer()
        for node in self._nodes:
            if node in self._added:
                self.executor.remove_node(node)
            node.destroy_node()
        if self.executor is not None:
            self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        restore_scheduling(self._saved_scheduling)
