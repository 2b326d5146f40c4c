"""Small rclpy helpers shared by the RFL nodes (QoS, stamps, the demos' main loop)."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
from collections.abc import Callable

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from rfl_plant_sim.common.wire import QOS_DEPTH

__all__ = [
    "NodeLifecycle",
    "call_when_ready",
    "init_rclpy",
    "rfl_qos",
    "run_node",
    "stamp_to_ns",
    "use_discovery_profile",
]

#: The Fast DDS participant profile of the RFL nodes: faster periodic announcements (see
#: ``config/fastdds_discovery.xml`` and docs/discovery.md).
DISCOVERY_PROFILE = "fastdds_discovery.xml"
#: RMW implementations that read a Fast DDS XML profile.
FASTDDS_RMWS = ("", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")


def use_discovery_profile() -> str | None:
    """Point Fast DDS at the RFL participant profile unless the user configured one.

    Sets ``FASTDDS_DEFAULT_PROFILES_FILE`` in this process's environment (so child processes
    inherit it) when it is unset, the RMW is Fast DDS and no ``DEFAULT_FASTDDS_PROFILES.xml``
    sits in the working directory. Must run before the first ``rclpy.init`` of the process.
    Returns the profile in use by this rule, or None when the user's configuration stands.
    """
    if os.environ.get("RMW_IMPLEMENTATION", "") not in FASTDDS_RMWS:
        return None
    if os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE") or os.path.exists(
        "DEFAULT_FASTDDS_PROFILES.xml"
    ):
        return None
    from rfl_plant_sim.common.paths import package_data_dir

    path = str(package_data_dir("rfl_plant_sim", "config") / DISCOVERY_PROFILE)
    os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = path
    return path


#: How often :func:`call_when_ready` checks its condition, s.
READY_POLL_S = 0.01


def call_when_ready(node: Node, ready: Callable[[], bool], then: Callable[[], None]) -> None:
    """Call ``then()`` once ``ready()`` holds: now, or from a timer polling every
    :data:`READY_POLL_S` that cancels itself (the start-up handshakes of the controller and
    the recorder).

    The timer runs on the steady clock: with ``use_sim_time`` a ROS-time timer would wait for
    ``/clock``, which the plant only publishes once the handshake let this node subscribe to
    joint_states.
    """
    if ready():
        then()
        return

    def poll() -> None:
        if ready():
            timer.cancel()
            then()

    timer = node.create_timer(READY_POLL_S, poll, clock=Clock(clock_type=ClockType.STEADY_TIME))


def init_rclpy(args: list[str] | None = None, context: object | None = None) -> None:
    """``rclpy.init`` as every RFL process does it: the discovery profile
    (:func:`use_discovery_profile`) and no rclpy signal handlers (:class:`NodeLifecycle`).
    """
    use_discovery_profile()
    rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)


def rfl_qos(lockstep: bool) -> QoSProfile:
    """The QoS of every RFL topic: reliable, keep-last ``QOS_DEPTH``.

    In lock-step mode the topics are also transient-local, so a sample published before a
    subscriber finished discovery is still delivered and the handshake cannot stall.
    """
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=QOS_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if lockstep else DurabilityPolicy.VOLATILE,
    )


def stamp_to_ns(stamp: object) -> int:
    """builtin_interfaces/Time to integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)  # type: ignore[attr-defined]


#: spin_once timeout of :func:`run_node`, s: how quickly a finished node notices it is done.
SPIN_PERIOD_S = 0.1


#: Exit code of a node that could not start (bad parameter, model file or sidecar).
EXIT_BAD_INPUT = 2
#: Exit code of a node that ended its run with a fault (a non-empty ``fault`` attribute, e.g. a
#: lock-step plant whose controller went silent).
EXIT_FAULT = 1
#: Errors of a node's constructor that are bad input, reported as one line (issue 6).
START_ERRORS = (ValueError, OSError, KeyError, RuntimeError, ParameterException)
#: How long a stopping node process may spend in ROS teardown (node destroyed, executor and
#: rclpy shut down, interpreter exit) once its own ``close()`` is done, s. Rarely (the
#: four-node graph: 2 of some 200 whole-graph SIGINTs, one in CI; eight node processes
#: stopped together on a loaded 2-core machine: 4 of 88) one process's ``destroy_node``
#: hangs for good inside ``rcl_node_fini`` with the GIL held: gdb shows rmw_fastrtps's
#: ``destroy_participant`` spinning in Fast DDS 3.2's ``DomainParticipant::set_listener``
#: while a receive thread, handling another participant's leaving endpoints, waits on a mutex
#: in the participant listener's ``on_writer_discovery``/``on_reader_discovery``. Past this
#: deadline the process prints every thread's stack and exits with :data:`EXIT_FAULT`.
#: Normal teardown of eight node processes signalled at once, loaded machine: under 0.5 s.
TEARDOWN_DEADLINE_S = 5.0


class NodeLifecycle:
    """The fault-handling parts of a node process's main (issue 6), shared by :func:`run_node`
    and :func:`rfl_plant_sim.common.realtime.run_realtime_node`.

    - :meth:`install` (after ``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)``):
      SIGINT and SIGTERM set :attr:`stopped` instead of shutting the context down inside the
      signal (rclpy's handlers), so the node can still take the messages already delivered.
    - :meth:`build`: a constructor error that is bad input (:data:`START_ERRORS`) is logged as
      one line and gives exit code 2, no traceback (``RFL_DEBUG=1`` re-raises it).
    - :meth:`drain`: after a signal, a node with ``drain(spin)`` (the recorder) keeps spinning
      briefly through ``spin(timeout_s)``.
    - :meth:`release`: the node's own ``close()`` (a recorder closes its bag), then the ROS
      teardown under :data:`TEARDOWN_DEADLINE_S`.
    - :meth:`finish`: restores the signal handlers and exits 2 (start failed), 1 (the node
      has a non-empty ``fault``, e.g. a lock-step plant whose controller went silent) or
      returns (0).
    """

    def __init__(self) -> None:
        self.signals: list[int] = []
        self.code = 0
        self._previous: dict[int, object] = {}

    @property
    def stopped(self) -> bool:
        """True once SIGINT or SIGTERM arrived."""
        return bool(self.signals)

    def install(self) -> NodeLifecycle:
        """Install the SIGINT/SIGTERM flag handlers."""

        def on_signal(signum: int, _frame: object) -> None:
            self.signals.append(signum)

        self._previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def build(self, factory: Callable[[], Node]) -> Node | None:
        """``factory()``, or None after logging a one-line start error (exit code 2)."""
        try:
            return factory()
        except START_ERRORS as exc:
            if os.environ.get("RFL_DEBUG"):
                raise
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            name = getattr(factory, "__name__", "rfl")
            rclpy.logging.get_logger(name).fatal(f"cannot start: {text}")
            self.code = EXIT_BAD_INPUT
            return None

    def drain(self, node: Node | None, spin: Callable[[float], object]) -> None:
        """After a stop signal, let a node with ``drain(spin)`` take its pending messages."""
        drain = getattr(node, "drain", None)
        if self.stopped and callable(drain) and rclpy.ok():
            drain(spin)

    def release(self, node: Node | None, executor: object | None = None) -> None:
        """Tear a node down: its own ``close()`` if it has one, then, under the teardown
        deadline, off the executor and destroyed.

        The deadline is faulthandler's watchdog thread, which needs no GIL (a Python timer could
        not run while ``destroy_node`` blocks in C with the GIL held). It stays armed until the
        process exits, so it also covers rclpy's shutdown and the interpreter's exit: this is
        for process mains only. When it fires, the process prints ``Timeout (0:00:05)!`` and
        every thread's stack and exits 1; what the node recorded was closed before.
        """
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
        faulthandler.dump_traceback_later(TEARDOWN_DEADLINE_S, exit=True)
        if node is None:
            return
        if executor is not None:
            executor.remove_node(node)  # type: ignore[attr-defined]
        node.destroy_node()

    def finish(self, node: Node | None) -> None:
        """Restore the signal handlers; exit non-zero after a start error or a node fault."""
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)  # type: ignore[arg-type]
        self._previous = {}
        if getattr(node, "fault", None):
            self.code = self.code or EXIT_FAULT
        if self.code:
            sys.exit(self.code)


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> None:
    """The ROS 2 demos' main: init, spin, destroy, shutdown on SIGINT, SIGTERM or shutdown.

    A node with a true ``done`` attribute (a player at the end of its bag, a plant with
    ``shutdown_when_done``) ends the process, so a launch file's shutdown-on-exit fires.
    Signals, start errors, draining and exit codes: :class:`NodeLifecycle`.
    """
    init_rclpy(args)
    life = NodeLifecycle().install()
    node = None
    try:
        node = life.build(factory)
        while node is not None and rclpy.ok() and not life.stopped and not getattr(
            node, "done", False
        ):
            rclpy.spin_once(node, timeout_sec=SPIN_PERIOD_S)
        life.drain(node, lambda timeout_s: rclpy.spin_once(node, timeout_sec=timeout_s))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        life.release(node)
        rclpy.try_shutdown()
    life.finish(node)
