"""The ``single`` layout of ``rfl hil``: plant, reference, controller and recorder in this process.

The four nodes live on one executor (rclpy's EventsExecutor by default, driven by ``spin_once``
loops: docs/realtime.md) and talk over DDS like separate processes would; in real time the
plant's tick runs from the same loop on absolute deadlines
(:func:`rfl_plant_sim.common.realtime.drive_plant`).

Faults: after a signal the plant stops stepping and the recorder takes every sample published
before it, then the bag is closed (standard readers open it). In lock-step the plant's
controller-silence watchdog (``watchdog_s``, 1 s) ends a run whose controller went silent:
:class:`~rfl_msgs_tools.hil.errors.HilError` with the plant's message, the bag closed and
readable up to that sample. A run stopped by the plant's alpha limit returns a summary with
``fault`` set.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from rfl_msgs_tools.hil import settings
from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.node_parameters import CONTROLLER, PLANT, RECORDER, REFERENCE
from rfl_msgs_tools.hil.request import HilPlan
from rfl_msgs_tools.hil.session import (
    DRAIN_TIMEOUT_S,
    SPIN_TIMEOUT_S,
    STALL_TIMEOUT_S,
    GraphSession,
)
from rfl_msgs_tools.hil.summary import WATCHDOG_FAULT, HilSummary, summarize_run

__all__ = ["run_in_process"]


def _complete(future: Any) -> None:
    if not future.done():
        future.set_result(True)


def run_in_process(plan: HilPlan, on_start: Callable[[str], None] | None = None) -> HilSummary:
    """Run ``plan`` with every node in this process; see the module docstring.

    Parameters
    ----------
    plan
        The checked run.
    on_start
        Called with one line when the plant starts stepping.

    Raises
    ------
    HilError
        The graph did not connect, the lock-step stalled, or the plant's watchdog ended it.
    """
    from rclpy.task import Future

    from rfl_inverse_controller.controller_node import ControllerNode
    from rfl_msgs_tools.recorder_node import RecorderNode
    from rfl_plant_sim.common.realtime import drive_plant, freeze_gc
    from rfl_plant_sim.common.wire import JOINT_STATES_TOPIC, VOLTAGE_TOPIC
    from rfl_plant_sim.plant_node import PlantNode
    from rfl_reference.reference_node import ReferenceNode

    lockstep, files = plan.lockstep, plan.files
    with GraphSession(plan.loop) as session:
        recorder = session.create_node(RecorderNode, RECORDER, settings.recorder_settings(plan),
                                       files)
        session.on_close(recorder.close)
        reference = session.create_node(ReferenceNode, REFERENCE,
                                        settings.reference_settings(plan), files)
        ctrl = session.create_node(ControllerNode, CONTROLLER, settings.controller_settings(plan),
                                   files)
        plant = session.create_node(PlantNode, PLANT, settings.plant_settings(plan), files)
        session.add(recorder, reference, ctrl, plant)

        expected = [
            (plant.pub_state, settings.state_subscribers(lockstep)),
            (reference.pub, settings.REFERENCE_SUBSCRIBERS),
            (ctrl.pub, settings.COMMAND_SUBSCRIBERS),
        ]
        if plant.pub_clock is not None:
            expected.append((plant.pub_clock, settings.CLOCK_SUBSCRIBERS))
        session.wait_until_connected(
            lambda: all(pub.get_subscription_count() >= n for pub, n in expected)
        )

        freeze_gc()  # no full collection of the start-up objects inside the loop
        t_start = time.monotonic()
        if not session.stopped:
            plant.start()
            if on_start is not None:
                on_start(plan.describe())
        last_k, last_change = -1, t_start
        # The loop below waits on this future: the plant's end completes it, and so does a stop
        # signal (a lock-step executor is never idle, so it would not return by itself).
        run_over = Future()
        plant.finished_future.add_done_callback(lambda _f: _complete(run_over))
        session.on_stop(lambda: _complete(run_over))
        if not lockstep:  # real time: the plant's deadline loop (or its timer) drives the run
            drive_plant(session.executor, plant, lambda: session.stopped,
                        busy_wait_s=plant.busy_wait_s)
        while not session.stopped and not plant.finished:
            session.executor.spin_until_future_complete(run_over, timeout_sec=SPIN_TIMEOUT_S)
            now = time.monotonic()
            if plant.sim.k != last_k:
                last_k, last_change = plant.sim.k, now
            elif lockstep and not math.isfinite(plant.supervisor.watchdog_s) and (
                now - last_change > STALL_TIMEOUT_S
            ):
                raise HilError(
                    f"lock-step stalled at sample {plant.sim.k}: no command for "
                    f"{STALL_TIMEOUT_S:g} s (is the controller alive?)"
                )
        wall = time.monotonic() - t_start
        if plant.fault_kind == WATCHDOG_FAULT:
            raise HilError(plant.fault)  # the bag is closed on the way out, readable up to it
        plant.halt()  # after a signal: no sample after it; the recorder takes all before it
        want_volts = plant.sim.k if lockstep else 0
        session.spin_while(
            lambda: recorder.counts.get(JOINT_STATES_TOPIC, 0) < plant.samples_published
            or recorder.counts.get(VOLTAGE_TOPIC, 0) < want_volts,
            DRAIN_TIMEOUT_S,
        )
        late = plant.late_commands
        interrupted = session.stopped
        faults = plant.fault_counts()
        stats = {"plant": plant.loop_summary(final=True), "controller": ctrl.compute_stats()}
    return summarize_run(plan, wall, late, interrupted, faults, stats)
