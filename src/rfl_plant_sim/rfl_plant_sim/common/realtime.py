"""Real-time helpers shared by the node main and ``rfl hil`` (docs/realtime.md).

- :func:`make_executor`: the EventsExecutor (default, measured faster: docs/realtime.md) or
  rclpy's SingleThreadedExecutor.
- :func:`spin_until_deadline` / :func:`drive_plant`: the plant's tick driven by absolute
  ``time.perf_counter`` deadlines instead of an rclpy timer. Callbacks run (``spin_once`` with a
  timeout) until ``busy_wait_s`` before the deadline, then a short busy wait hits it to a few
  microseconds. This avoids the timer's drift and the executor's wake-up latency.
- :func:`try_realtime_priority`: SCHED_FIFO for the calling thread if the OS allows it, else one
  log line and normal scheduling.

``EventsExecutor.spin()`` busy-loops in this rclpy build, so everything here drives executors
with ``spin_once(timeout_sec=...)``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

from rfl_plant_sim.common.wire import NS_PER_S

__all__ = [
    "DEFAULT_BUSY_WAIT_S",
    "EXECUTORS",
    "TICK_SOURCES",
    "catch_up",
    "current_scheduling",
    "drive_plant",
    "freeze_gc",
    "make_executor",
    "restore_scheduling",
    "spin_until_deadline",
    "try_realtime_priority",
]

#: The choices of the nodes' ``executor`` parameter.
EXECUTORS = ("events", "single")
#: The choices of the plant's ``tick_source`` parameter.
TICK_SOURCES = ("loop", "timer")
#: Default SCHED_FIFO priority of ``--rt-priority`` (1..99; 50 is above kernel threads' default).
DEFAULT_RT_PRIORITY = 50
#: Default busy wait before each deadline, s (the executor's measured wake-up latency).
DEFAULT_BUSY_WAIT_S = 300e-6
#: spin_once timeout while the plant has not started, s.
IDLE_SPIN_S = 0.01


def make_executor(kind: str = "events", context: Any = None) -> Any:
    """A new executor: ``events`` (rclpy.experimental.EventsExecutor) or ``single``."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor must be one of {EXECUTORS}, got {kind!r}")


def try_realtime_priority(
    priority: int = DEFAULT_RT_PRIORITY, log: Callable[[str], None] | None = None
) -> bool:
    """Switch the calling thread to SCHED_FIFO at ``priority``; False (one log line) if refused.

    Threads started afterwards (DDS) inherit the policy. Needs root or CAP_SYS_NICE (or an
    ``rtprio`` limit in /etc/security/limits.conf); containers often refuse it.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (AttributeError, OSError, ValueError) as exc:
        if log is not None:
            log(f"SCHED_FIFO priority {priority} not available ({exc}); normal scheduling")
        return False
    if log is not None:
        log(f"running with SCHED_FIFO priority {priority}")
    return True


def restore_scheduling(saved: tuple[int, Any] | None) -> None:
    """Undo :func:`try_realtime_priority` for the calling thread (``saved``: its return of
    :func:`current_scheduling` from before).
    """
    if saved is None:
        return
    try:
        os.sched_setscheduler(0, saved[0], saved[1])
    except (AttributeError, OSError, ValueError):
        pass


def current_scheduling() -> tuple[int, Any] | None:
    """The calling thread's scheduling policy and parameters (None where unsupported)."""
    try:
        return os.sched_getscheduler(0), os.sched_getparam(0)
    except (AttributeError, OSError):
        return None


def freeze_gc() -> None:
    """Collect once and move every object alive now out of the collector's reach.

    A full (generation 2) collection of the graph's start-up objects takes ~20 ms, measured in
    the loop; after ``gc.freeze()`` the collector only scans what the run itself allocates.
    Call it once the nodes are built, before the first sample.
    """
    import gc

    gc.collect()
    gc.freeze()


def spin_until_deadline(executor: Any, deadline: float, busy_wait_s: float) -> None:
    """Run callbacks until ``time.perf_counter()`` reaches ``deadline``.

    The executor waits with ``spin_once(timeout)`` until ``busy_wait_s`` before the deadline;
    the rest is a busy wait (the executor wakes up late by about that much, measured).
    """
    clock = time.perf_counter
    while True:
        remaining = deadline - clock()
        if remaining <= busy_wait_s:
            break
        executor.spin_once(timeout_sec=remaining - busy_wait_s)
    while clock() < deadline:
        pass


def drive_plant(
    executor: Any,
    plant: Any,
    stop: Callable[[], bool],
    busy_wait_s: float = DEFAULT_BUSY_WAIT_S,
    idle_spin_s: float = IDLE_SPIN_S,
) -> None:
    """Spin ``executor`` and tick a real-time ``plant`` (``tick_source: loop``) on deadlines.

    Returns when ``stop()`` is true or the plant finished. A plant in lock-step or with an rclpy
    timer is just spun.
    """
    while not stop() and not plant.finished:
        deadline = plant.next_deadline() if plant.started else None
        if deadline is None:
            executor.spin_once(timeout_sec=idle_spin_s)
            continue
        spin_until_deadline(executor, deadline, busy_wait_s)
        if stop():
            return
        catch_up(executor, plant, deadline, busy_wait_s)
        plant.on_deadline()


def catch_up(executor: Any, plant: Any, deadline: float, wait_s: float) -> None:
    """Behind schedule by more than a period (after a stall): let callbacks run for up to
    ``wait_s`` so that the controller can answer the previous sample before the next catch-up
    tick, instead of bursting every tick without a command (all late). On schedule it does
    nothing: the plant never waits for a command then.
    """
    clock = time.perf_counter
    period = getattr(plant, "dt_ns", 0) / NS_PER_S
    if period <= 0 or clock() - deadline <= period or getattr(plant, "command_fresh", True):
        return
    end = clock() + wait_s
    while not plant.command_fresh:
        remaining = end - clock()
        if remaining <= 0:
            return
        executor.spin_once(timeout_sec=remaining)
