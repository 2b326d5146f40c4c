"""The node-process main of every RFL node, and the small rclpy helpers the nodes share.

:func:`run_node` is the one main; :class:`NodeLifecycle` its signal, start-error and teardown
handling; :func:`init_rclpy` and :func:`use_discovery_profile` the process's rclpy set-up;
:func:`call_when_ready` the start-up handshakes' poll; :func:`destroyed_on_error` the node
classes' constructor guard; :func:`stamp_to_ns` the stamp conversion. Every QoS profile lives
in :mod:`rfl_plant_sim.common.qos`.
"""

from __future__ import annotations

import contextlib
import faulthandler
import functools
import os
import signal
import sys
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT, EXIT_FAULT, EXIT_OK
from rfl_plant_sim.common.files import package_data_dir
from rfl_plant_sim.common.parameters import ParameterSpec
from rfl_plant_sim.common.parent_death import end_with_launcher
from rfl_plant_sim.common.realtime import (
    DEFAULT_BUSY_WAIT_S,
    EXECUTORS,
    drive_plant,
    freeze_gc,
    make_executor,
    try_realtime_priority,
)
from rfl_plant_sim.common.ros_env import log_ros_environment
from rfl_plant_sim.common.wire import NS_PER_S

__all__ = [
    "EXECUTOR_PARAMETER",
    "RT_PRIORITY_PARAMETER",
    "START_ERRORS",
    "TEARDOWN_DEADLINE_S",
    "NodeLifecycle",
    "call_when_ready",
    "destroyed_on_error",
    "init_rclpy",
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
    path = str(package_data_dir("rfl_plant_sim", "config") / DISCOVERY_PROFILE)
    os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = path
    return path


#: How often :func:`call_when_ready` checks its condition, s.
READY_POLL_S = 0.01


def call_when_ready(
    node: Node, ready: Callable[[], bool], then: Callable[[], None]
) -> Any | None:
    """Call ``then()`` once ``ready()`` holds: now, or from a timer polling every
    :data:`READY_POLL_S` that cancels itself (the start-up handshakes of the controller and
    the recorder).

    The timer runs on the steady clock: with ``use_sim_time`` a ROS-time timer would wait for
    ``/clock``, which the plant only publishes once the handshake let this node subscribe to
    joint_states.

    Returns
    -------
    Timer or None
        The polling timer (a lifecycle node destroys it when it deactivates before the
        handshake completed), or None when ``then()`` ran at once.
    """
    if ready():
        then()
        return None

    def poll() -> None:
        if ready():
            timer.cancel()
            then()

    timer = node.create_timer(READY_POLL_S, poll, clock=Clock(clock_type=ClockType.STEADY_TIME))
    return timer


def init_rclpy(args: list[str] | None = None, context: object | None = None) -> None:
    """``rclpy.init`` as every RFL process does it: the discovery profile
    (:func:`use_discovery_profile`) and no rclpy signal handlers (:class:`NodeLifecycle`).
    """
    use_discovery_profile()
    rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)


def destroyed_on_error(init: Callable[..., None]) -> Callable[..., None]:
    """Decorate a node class's ``__init__``: when it raises after the rclpy node exists, the
    node is destroyed before the error leaves. Its caller never got a handle to destroy it,
    and a node left to the cyclic garbage collector (its callbacks refer back to it) is
    finalised at an arbitrary later allocation, inside the middleware, on any thread.
    """

    @functools.wraps(init)
    def wrapper(self: Node, *args: Any, **kwargs: Any) -> None:
        try:
            init(self, *args, **kwargs)
        except BaseException:
            try:
                created = self.handle is not None  # AttributeError: Node.__init__ failed
            except AttributeError:
                created = False
            if created:
                # the constructor's error is the one to report; a half-built node may not
                # destroy cleanly
                with contextlib.suppress(Exception):
                    self.destroy_node()
            raise

    return wrapper


def stamp_to_ns(stamp: object) -> int:
    """builtin_interfaces/Time to integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)  # type: ignore[attr-defined]



#: spin_once timeout of :func:`run_node` outside the plant's deadline loop, s: how quickly a
#: finished node notices it is done.
SPIN_PERIOD_S = 0.1
#: Executor of a node that has no ``executor`` parameter (rclpy's own default).
DEFAULT_EXECUTOR = "single"
#: The highest SCHED_FIFO priority.
MAX_RT_PRIORITY = 99
#: The ``executor`` parameter :func:`run_node` reads (the plant's and the controller's).
EXECUTOR_PARAMETER = ParameterSpec(
    "executor", EXECUTORS[0],
    "Executor of the node's process: events (rclpy EventsExecutor, faster) | single",
    choices=EXECUTORS,
)
#: The ``rt_priority`` parameter :func:`run_node` reads (the plant's and the controller's).
RT_PRIORITY_PARAMETER = ParameterSpec(
    "rt_priority", 0,
    "SCHED_FIFO priority for the process (1..99); 0 = off. Falls back with one log line",
    minimum=0, maximum=MAX_RT_PRIORITY,
)
#: Errors of a node's constructor that are bad input, reported as one line
#: (docs/conventions.md, Exit codes and errors): the packages' own, the OS's, and rclpy's for
#: a parameter or a name. Anything else is a bug: one line too, "internal error", exit 1.
START_ERRORS = (RflError, OSError, ParameterException, NameValidationException)
#: How long a stopping node process may spend in ROS teardown (node destroyed, executor and
#: rclpy shut down, interpreter exit) once its own ``close()`` is done, s. Rarely (the
#: four-node graph: 2 of some 200 whole-graph SIGINTs, one in CI; eight node processes
#: stopped together on a loaded 2-core machine: 4 of 88) one process's ``destroy_node``
#: hangs for good inside ``rcl_node_fini`` with the GIL held: gdb shows rmw_fastrtps's
#: ``destroy_participant`` spinning in Fast DDS 3.2's ``DomainParticipant::set_listener``
#: while a receive thread, handling another participant's leaving endpoints, waits on a mutex
#: in the participant listener's ``on_writer_discovery``/``on_reader_discovery``. Past this
#: deadline the process prints every thread's stack and exits with
#: :data:`~rfl_plant_sim.common.exit_codes.EXIT_FAULT`.
#: Normal teardown of eight node processes signalled at once, loaded machine: under 0.5 s.
TEARDOWN_DEADLINE_S = 5.0


class NodeLifecycle:
    """The fault-handling parts of a node process's main (:func:`run_node`).

    - :meth:`install` (after ``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)``):
      SIGINT and SIGTERM set :attr:`stopped` instead of shutting the context down inside the
      signal (rclpy's handlers), so the node can still take the messages already delivered.
    - :meth:`build`: a constructor error that is bad input (:data:`START_ERRORS`) is logged as
      one line and gives :data:`~rfl_plant_sim.common.exit_codes.EXIT_BAD_INPUT`, no traceback
      (``RFL_DEBUG=1`` re-raises it).
    - :meth:`drain`: after a signal, a node with ``drain(spin)`` (the recorder) keeps spinning
      briefly through ``spin(timeout_s)``.
    - :meth:`release`: the node's own ``close()`` (a recorder closes its bag), then the ROS
      teardown under :data:`TEARDOWN_DEADLINE_S`.
    - :meth:`finish`: restores the signal handlers and exits with ``EXIT_BAD_INPUT`` (start
      failed, or a managed node's last configure failed: its ``start_error``), ``EXIT_FAULT``
      (the node has a non-empty ``fault``, e.g. a lock-step plant whose controller went silent)
      or returns (``EXIT_OK``).
    """

    def __init__(self) -> None:
        self.signals: list[int] = []
        self.code = EXIT_OK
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
        """``factory()``, or None after logging one line: a start error (``EXIT_BAD_INPUT``) or
        an internal error (``EXIT_FAULT``).
        """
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
        except Exception as exc:  # a bug: said to be one, with no traceback unless asked
            if os.environ.get("RFL_DEBUG"):
                raise
            text = str(exc).splitlines()[0] if str(exc) else ""
            name = getattr(factory, "__name__", "rfl")
            rclpy.logging.get_logger(name).fatal(
                f"cannot start: internal error: {type(exc).__name__}{': ' + text if text else ''}"
                " (a bug; RFL_DEBUG=1 for the traceback)")
            self.code = EXIT_FAULT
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
        if getattr(node, "start_error", None) is not None:
            self.code = self.code or EXIT_BAD_INPUT
        if getattr(node, "fault", None):
            self.code = self.code or EXIT_FAULT
        if self.code:
            sys.exit(self.code)


def _parameter(node: Node, name: str, default: Any) -> Any:
    """The node's parameter ``name``, or ``default`` when the node does not declare it."""
    return node.get_parameter(name).value if node.has_parameter(name) else default


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> None:
    """The main of every RFL node process: init, build, spin, tear down, exit code.

    - The node's ``executor`` parameter picks the executor (:data:`DEFAULT_EXECUTOR` for a
      node without one); a positive ``rt_priority`` parameter asks for SCHED_FIFO.
    - A node with ``next_deadline`` (the plant) is ticked by
      :func:`rfl_plant_sim.common.realtime.drive_plant`; every other node is spun.
    - SIGINT, SIGTERM or an rclpy shutdown stop the loop; so does a true ``done`` attribute
      (a player at the end of its bag, a plant with ``shutdown_when_done``, a lifecycle node
      after its ``shutdown`` transition), so a launch file's shutdown-on-exit fires.
    - Signals, start errors, draining, the teardown deadline and the exit code:
      :class:`NodeLifecycle` (docs/conventions.md, Exit codes and errors).

    Parameters
    ----------
    factory
        Builds the node (its class); called once rclpy is initialised.
    args
        The process's command line (``--ros-args ...``), or None for ``sys.argv``.
    """
    end_with_launcher()  # started by a launch file: do not outlive it
    init_rclpy(args)
    life = NodeLifecycle().install()
    node = None
    executor = None
    try:
        node = life.build(factory)
        if node is None:  # a start error, logged as one line: EXIT_BAD_INPUT (finally below)
            return
        log_ros_environment(node)  # the domain and discovery range it runs on, once
        priority = int(_parameter(node, RT_PRIORITY_PARAMETER.name, 0))
        if priority > 0:
            try_realtime_priority(priority, node.get_logger().info)
        executor = make_executor(str(_parameter(node, EXECUTOR_PARAMETER.name, DEFAULT_EXECUTOR)))
        executor.add_node(node)
        freeze_gc()

        def stop() -> bool:
            return not rclpy.ok() or life.stopped or bool(getattr(node, "done", False))

        if hasattr(node, "next_deadline"):
            while not stop():
                if getattr(node, "started", True):  # a lifecycle plant has its busy wait only
                    busy = float(getattr(node, "busy_wait_s", DEFAULT_BUSY_WAIT_S))  # configured
                    drive_plant(executor, node, stop, busy_wait_s=busy)
                if not stop():  # not started yet (its start is a callback: spin_once returns
                    # right after it), or finished but kept alive (shutdown_when_done false)
                    executor.spin_once(timeout_sec=SPIN_PERIOD_S)
        else:
            while not stop():
                executor.spin_once(timeout_sec=SPIN_PERIOD_S)
        life.drain(node, lambda timeout_s: executor.spin_once(timeout_sec=timeout_s))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        life.release(node, executor)
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown()
        life.finish(node)  # EXIT_BAD_INPUT after a start error, EXIT_FAULT after a node fault
