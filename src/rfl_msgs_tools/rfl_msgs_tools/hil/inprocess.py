"""The ``single`` layout of ``rfl hil``: plant, reference, controller and recorder in this process.

With an outside controller (:mod:`rfl_msgs_tools.hil.external`) no controller node runs: the run
waits until the outside node is connected, then starts. The four nodes live on one executor
(rclpy's EventsExecutor by default, driven by ``spin_once`` loops: docs/realtime.md) and talk over
DDS like separate processes would; in real time the plant's tick runs from the same loop on
absolute deadlines (:func:`rfl_plant_sim.common.realtime.drive_plant`).

Faults: after a signal the plant stops stepping and the recorder takes every sample published
before it, then the bag is closed (standard readers open it). In lock-step the plant's
controller-silence watchdog (``watchdog_s``, 1 s) ends a run whose controller went silent:
:class:`~rfl_msgs_tools.hil.errors.HilFault` with the plant's message, the bag closed and
readable up to that sample; a first command that never comes ends it after
:data:`~rfl_msgs_tools.hil.session.STALL_TIMEOUT_S`. A run stopped by the plant's alpha limit
returns a summary with ``fault`` set. With ``managed`` the run drives the plant's and the
controller's lifecycle (:mod:`rfl_msgs_tools.hil.lifecycle`): the plant's activation starts it.
With ``--live`` the live view (:mod:`rfl_msgs_tools.live_view_node`) joins the executor.
A transition out of the active state of the plant or the controller from outside (deactivate,
shutdown) ends the run at once (:mod:`rfl_msgs_tools.hil.outside`); the plant's statistics
of the run are the ones it kept when it ended (a shut down plant has destroyed its topics).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rfl_msgs_tools.hil import settings
from rfl_msgs_tools.hil.errors import HilFault
from rfl_msgs_tools.hil.external import (
    Peer,
    check_started,
    not_connected,
    peers_connected,
    start_external,
    stop_external,
    waiting_line,
)
from rfl_msgs_tools.hil.lifecycle import ACTIVATE, CONFIGURE, transition
from rfl_msgs_tools.hil.namespace import topic_in
from rfl_msgs_tools.hil.node_parameters import (
    CONTROLLER,
    LIVE_VIEW,
    PLANT,
    RECORDER,
    REFERENCE,
)
from rfl_msgs_tools.hil.one_publisher import check_one_publisher, check_sole_commander
from rfl_msgs_tools.hil.outside import changes_of_run, wait_for_stop_event
from rfl_msgs_tools.hil.request import HilPlan
from rfl_msgs_tools.hil.session import (
    DRAIN_TIMEOUT_S,
    SPIN_TIMEOUT_S,
    STALL_TIMEOUT_S,
    GraphSession,
)
from rfl_msgs_tools.hil.summary import ERROR_FAULTS, HilSummary, summarize_run

__all__ = ["run_in_process"]


def _complete(future: Any) -> None:
    if not future.done():
        future.set_result(True)


def _external_peers(plan: HilPlan, plant: Any, reference: Any) -> list[Peer]:
    """What an outside controller's run waits for: the outside node subscribed to the samples
    and the reference (with the recorder), and the plant's commands subscription matched its
    publisher (the recorder's too: it takes the samples only then, ``wait_for_commands``).
    """
    from rfl_plant_sim.common.wire import JOINT_STATES_TOPIC, REFERENCE_TOPIC, VOLTAGE_TOPIC

    ns = plan.namespace
    return [
        Peer(f"subscribers of {topic_in(ns, JOINT_STATES_TOPIC)}",
             plant.pub_state.get_subscription_count, settings.state_subscribers(plan.lockstep)),
        Peer(f"subscribers of {topic_in(ns, REFERENCE_TOPIC)}",
             reference.pub.get_subscription_count, settings.REFERENCE_SUBSCRIBERS),
        Peer(f"publishers of {topic_in(ns, VOLTAGE_TOPIC)}",
             plant.sub_voltage.get_publisher_count, 1),
    ]


def _published(plant: Any) -> int:
    """Samples the plant published in the run, also after a cleanup or shutdown."""
    if plant.started:
        return int(plant.samples_published)
    return int((plant.final_stats or {}).get("samples", 0))


def _check_first_command(plan: HilPlan, plant: Any, waited_s: float) -> None:
    """Fail a lock-step run whose sample 0 got no command for :data:`STALL_TIMEOUT_S`."""
    if plan.lockstep and not plant.supervisor.armed and waited_s > STALL_TIMEOUT_S:
        who = "the outside controller" if plan.external is not None else "the controller"
        raise HilFault(f"lock-step stalled at sample 0: {who} sent no command within "
                       f"{STALL_TIMEOUT_S:g} s (docs/external_controller.md, Timing)")


@dataclass
class _Graph:
    """The nodes of one in-process run (``live`` with ``--live``, ``ctrl`` unless an outside
    controller closes the loop).
    """

    recorder: Any
    reference: Any
    plant: Any
    ctrl: Any = None
    live: Any = None

    @property
    def nodes(self) -> list[Any]:
        """Every node, in the order they join the executor."""
        return [n for n in (self.recorder, self.live, self.reference, self.ctrl, self.plant)
                if n is not None]


def _build(session: GraphSession, plan: HilPlan) -> _Graph:
    """Create the run's nodes on ``session`` (configured, and the controller activated, when
    the run is managed) and add them to its executor.
    """
    from rfl_inverse_controller.controller_node import ControllerNode
    from rfl_msgs_tools.recorder_node import RecorderNode
    from rfl_plant_sim.plant_node import PlantNode
    from rfl_reference.reference_node import ReferenceNode

    files = plan.files
    recorder = session.create_node(RecorderNode, RECORDER, settings.recorder_settings(plan),
                                   files)
    session.on_close(recorder.close)
    live = None
    if plan.request.live_port is not None:  # rfl hil --live: Foxglove next to the graph
        from rfl_msgs_tools.live_view_node import LiveViewNode

        live = session.create_node(LiveViewNode, LIVE_VIEW, settings.live_view_settings(plan),
                                   files)
        session.on_close(live.close)
    reference = session.create_node(ReferenceNode, REFERENCE,
                                    settings.reference_settings(plan), files)
    ctrl = None
    if plan.external is None:
        ctrl = session.create_node(ControllerNode, CONTROLLER,
                                   settings.controller_settings(plan), files)
    plant = session.create_node(PlantNode, PLANT, settings.plant_settings(plan), files)
    if plan.request.managed:  # configure both, activate the controller; the plant's
        # activation starts the run
        for node, step in ((ctrl, CONFIGURE), (plant, CONFIGURE), (ctrl, ACTIVATE)):
            if node is not None:
                transition(node, step)
    graph = _Graph(recorder=recorder, reference=reference, plant=plant, ctrl=ctrl, live=live)
    session.add(*graph.nodes)
    return graph


def _connect(session: GraphSession, plan: HilPlan, graph: _Graph,
             on_start: Callable[[str], None] | None) -> None:
    """Wait until every publisher of the run has its subscribers (with an outside controller:
    start its command, and wait for it within its timeout too).
    """
    plant, reference, ctrl, external = graph.plant, graph.reference, graph.ctrl, plan.external
    expected = [(plant.pub_state, settings.state_subscribers(plan.lockstep)),
                (reference.pub, settings.REFERENCE_SUBSCRIBERS)]
    if ctrl is not None:
        expected.append((ctrl.pub, settings.COMMAND_SUBSCRIBERS))
    if plant.pub_clock is not None:
        expected.append((plant.pub_clock, settings.CLOCK_SUBSCRIBERS))

    def ours_connected() -> bool:
        return all(pub.get_subscription_count() >= n for pub, n in expected)

    if external is None:
        session.wait_until_connected(ours_connected)
        return
    if on_start is not None:
        on_start(waiting_line(external, plan.namespace))
    proc = start_external(external) if external.command is not None else None
    if proc is not None:
        session.on_close(lambda: stop_external(proc))
    peers = _external_peers(plan, plant, reference)
    session.wait_until_connected(
        lambda: ours_connected() and peers_connected(peers),
        lambda: check_started(proc), external.wait_s,
        lambda timeout_s: not_connected(peers, timeout_s),
    )


def _run_over(session: GraphSession, plan: HilPlan, graph: _Graph) -> Any:
    """A future the run's loop waits on: completed by the plant's end, a stop signal, a second
    publisher of commands (lock-step) or a transition from outside.
    """
    from rclpy.task import Future

    run_over = Future()
    graph.plant.finished_future.add_done_callback(lambda _f: _complete(run_over))
    session.on_stop(lambda: _complete(run_over))
    if plan.lockstep:  # a second publisher ends a lock-step run; real time runs on
        graph.recorder.on_first_foreign(lambda: _complete(run_over))
    graph.recorder.on_stop_from_outside(lambda: _complete(run_over))  # deactivate, shutdown
    return run_over


def _step_until_over(session: GraphSession, plan: HilPlan, graph: _Graph, run_over: Any,
                     t_start: float) -> None:
    """Spin until the run is over; a lock-step run whose samples stop coming is a fault."""
    from rfl_plant_sim.common.realtime import drive_plant

    plant, recorder, lockstep = graph.plant, graph.recorder, plan.lockstep

    def over() -> bool:
        return session.stopped or run_over.done()

    if not lockstep:  # real time: the plant's deadline loop (or its timer) drives the run
        drive_plant(session.executor, plant, over, busy_wait_s=plant.busy_wait_s)
    check_one_publisher(recorder, lockstep)
    last_k, last_change = -1, t_start
    while not over():
        session.executor.spin_until_future_complete(run_over, timeout_sec=SPIN_TIMEOUT_S)
        check_one_publisher(recorder, lockstep)
        now = time.monotonic()
        if plant.sim.k != last_k:
            last_k, last_change = plant.sim.k, now
        elif lockstep and not math.isfinite(plant.supervisor.watchdog_s) and (
            now - last_change > STALL_TIMEOUT_S
        ):
            raise HilFault(
                f"lock-step stalled at sample {plant.sim.k}: no command for "
                f"{STALL_TIMEOUT_S:g} s (is the controller alive?)"
            )
        else:
            _check_first_command(plan, plant, now - last_change)


def run_in_process(plan: HilPlan, on_start: Callable[[str], None] | None = None) -> HilSummary:
    """Run ``plan`` with every node in this process; see the module docstring.

    Parameters
    ----------
    plan
        The checked run.
    on_start
        Called with one line when the plant starts stepping (and, with an outside controller,
        with one before the wait for it).

    Raises
    ------
    HilError
        The graph (or the outside controller) did not connect, the lock-step stalled, or the
        plant's watchdog ended it.
    """
    from rfl_plant_sim.common.realtime import freeze_gc
    from rfl_plant_sim.common.wire import JOINT_STATES_TOPIC, VOLTAGE_TOPIC

    lockstep = plan.lockstep
    with GraphSession(plan.loop, plan.namespace) as session:
        graph = _build(session, plan)
        recorder, live, ctrl, plant = graph.recorder, graph.live, graph.ctrl, graph.plant
        _connect(session, plan, graph, on_start)
        freeze_gc()  # no full collection of the start-up objects inside the loop
        t_start = time.monotonic()
        if not session.stopped:
            check_sole_commander(recorder)
            if plan.request.managed:
                transition(plant, ACTIVATE)  # starts now: the peers are connected
            else:
                plant.start()
            if on_start is not None:
                on_start(plan.describe())
        _step_until_over(session, plan, graph, _run_over(session, plan, graph), t_start)
        wall = time.monotonic() - t_start
        plant.halt()  # after a signal: no sample after it; the recorder takes all before it
        node_stops = {n.get_name(): n.stopped_by for n in (plant, ctrl) if n is not None}
        wait_for_stop_event(session.spin_while, recorder, node_stops)
        changes = changes_of_run(recorder, node_stops)
        stopped = any(c.stops_run for c in changes)
        if plant.run.fault_kind in ERROR_FAULTS and not stopped:
            raise HilFault(plant.run.fault)  # the bag is closed on the way out, readable up to it
        # lock-step: every command the plant took or refused is in the bag before it closes
        want_volts = plant.run.commands_received + plant.run.excess_commands if lockstep else 0
        session.spin_while_progressing(
            lambda: recorder.counts.get(JOINT_STATES_TOPIC, 0) < _published(plant)
            or recorder.counts.get(VOLTAGE_TOPIC, 0) < want_volts,
            recorder.messages_taken, DRAIN_TIMEOUT_S,
        )
        late = plant.run.late_commands
        interrupted = session.stopped
        live_counts = None
        if live is not None:  # the run is over: the view takes the plant's final statistics,
            # then its clients go, whatever they do
            session.spin_while(lambda: plant.final_stats is not None
                               and not live.final_stats_seen, DRAIN_TIMEOUT_S)
            live.close()
            live_counts = live.client_counts()
        # one snapshot of the plant's fault counts, now, for the summary and its statistics
        # alike (its final statistics may predate a refusal that came after its last sample)
        faults = plant.fault_counts()
        plant_stats = {**(plant.final_stats or plant.loop_summary(final=True)), "faults": faults}
        stats = {"plant": plant_stats,
                 "controller": ctrl.compute_stats() if ctrl is not None else None,
                 "recorder_refused": recorder.foreign_messages}
    return summarize_run(plan, wall, late, interrupted, faults, stats,
                         live_view=live_counts, changes=changes)
