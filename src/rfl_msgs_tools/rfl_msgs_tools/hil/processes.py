"""The ``multi`` layout of ``rfl hil``: plant and controller as processes of their own.

The plant and the controller run as ``python -m rfl_plant_sim.plant_node`` and ``python -m
rfl_inverse_controller.controller_node`` (the executables ``ros2 run`` starts) with one
parameter file written for the run: the user's file, then ``rfl hil``'s settings. The reference
node and the recorder run in this process, with a monitor node that asks the plant to start
and collects the loop statistics both processes publish. Lock-step works the same way (the
handshake runs over DDS). docs/realtime.md compares the layouts. With an outside controller
(:mod:`rfl_msgs_tools.hil.external`) only the plant is a process of ``rfl hil``'s; the run waits
until the outside node is connected. In a namespace every node, the processes' too, runs in it.
With ``--live`` the live view (:mod:`rfl_msgs_tools.live_view_node`) is a process too.
With ``managed`` the monitor drives the processes' lifecycle over their ``change_state``
services (:mod:`rfl_msgs_tools.hil.lifecycle`) and the plant's activation starts the run.
A transition out of the active state of the plant or the controller from outside (deactivate,
shutdown) ends the run at once (:mod:`rfl_msgs_tools.hil.outside`): the node processes are
stopped, and a process that ended after its own shutdown is not an error.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from rfl_msgs_tools.hil import settings
from rfl_msgs_tools.hil.children import spawn_node_module, stop_children
from rfl_msgs_tools.hil.errors import HilError, HilFault
from rfl_msgs_tools.hil.external import (
    Peer,
    check_started,
    not_connected,
    peers_connected,
    start_external,
    stop_external,
    waiting_line,
)
from rfl_msgs_tools.hil.lifecycle import ACTIVATE, CONFIGURE, LifecycleClients
from rfl_msgs_tools.hil.namespace import node_key, topic_in
from rfl_msgs_tools.hil.node_parameters import (
    CONTROLLER,
    LIVE_VIEW,
    PLANT,
    RECORDER,
    REFERENCE,
    node_settings,
)
from rfl_msgs_tools.hil.one_publisher import check_one_publisher, check_sole_commander
from rfl_msgs_tools.hil.options import LAYOUT_MULTI
from rfl_msgs_tools.hil.outside import STOP_EVENT_WAIT_S, changes_of_run, wait_for_stop_event
from rfl_msgs_tools.hil.request import HilPlan
from rfl_msgs_tools.hil.scratch import scratch_dir
from rfl_msgs_tools.hil.session import DRAIN_TIMEOUT_S, STALL_TIMEOUT_S, GraphSession
from rfl_msgs_tools.hil.summary import ERROR_FAULTS, HilSummary, summarize_run

__all__ = ["run_in_processes"]

#: Re-send the start request this often until the first sample arrives, s.
START_RETRY_S = 0.5
#: The controller reports once per stats period: wait this long for its last report, s.
CONTROLLER_REPORT_WAIT_S = 1.5
#: The node in this process that starts the plant and collects the statistics.
MONITOR_NODE = "rfl_hil_monitor"
#: Publishers of each topic besides this process's own: the plant or the controller.
CHILD_PUBLISHERS = 1
#: Subscribers of the start request: the plant.
START_SUBSCRIBERS = 1
#: Give up when the node processes' nodes are not in the graph within this time, s: a Python
#: process of the bench takes about a second to start on an idle host, many more on a loaded one.
STARTUP_TIMEOUT_S = 120.0


def nodes_in_graph(monitor: Any, namespace: str, names: list[str]) -> bool:
    """Whether ``monitor``'s view of the graph holds the nodes ``names`` in ``namespace``."""
    seen = {(ns.rstrip("/"), name) for name, ns in monitor.get_node_names_and_namespaces()}
    return all((namespace.rstrip("/"), name) in seen for name in names)


def _child_parameters(plan: HilPlan, live_counts: Path | None = None) -> dict[str, Any]:
    """The parameter file of the plant and controller processes (keys for any namespace); the
    live view's too, which writes its client counts to ``live_counts`` as it closes.
    """
    lockstep, files = plan.lockstep, plan.files
    plant = node_settings(PLANT, {
        **settings.plant_settings(plan), "shutdown_when_done": False,
        "min_subscribers": settings.state_subscribers(lockstep),
    }, files)
    out = {node_key(PLANT): {"ros__parameters": plant}}
    if plan.external is None:
        controller = node_settings(CONTROLLER, {
            **settings.controller_settings(plan),
            "min_command_subscribers": settings.COMMAND_SUBSCRIBERS,
        }, files)
        out[node_key(CONTROLLER)] = {"ros__parameters": controller}
    if plan.request.live_port is not None:
        live = node_settings(LIVE_VIEW, {**settings.live_view_settings(plan),
                                         "counts_file": str(live_counts or "")}, files)
        out[node_key(LIVE_VIEW)] = {"ros__parameters": live}
    return out


class _MultiRun:
    """One multi-layout run: the recorder, the reference and a monitor node in this process,
    the plant and the controller (and the live view) as node processes; one method a phase.
    """

    def __init__(self, plan: HilPlan, session: GraphSession, tmp: Path,
                 on_start: Callable[[str], None] | None) -> None:
        from rclpy.node import Node
        from std_msgs.msg import String

        from rfl_msgs_tools.recorder_node import RecorderNode
        from rfl_plant_sim.common.qos import start_qos, stats_qos
        from rfl_plant_sim.common.wire import (
            CONTROLLER_STATS_TOPIC,
            LOOP_STATS_TOPIC,
            PLANT_START_TOPIC,
            relative,
        )
        from rfl_reference.reference_node import ReferenceNode

        self.plan, self.session, self.on_start = plan, session, on_start
        self.procs: list[Any] = []
        self.latest: dict[str, Any] = {"plant": None, "controller": None, "final": None}
        ns, files = plan.namespace, plan.files
        session.on_close(lambda: stop_children(reversed(self.procs)))
        self.recorder = session.create_node(
            RecorderNode, RECORDER,
            {**settings.recorder_settings(plan), "wait_for_commands": True}, files,
        )
        session.on_close(self.recorder.close)
        self.reference = session.create_node(ReferenceNode, REFERENCE,
                                             settings.reference_settings(plan), files)
        self.monitor = monitor = session.track(Node(MONITOR_NODE, context=session.context,
                                                    namespace=ns))
        monitor.create_subscription(String, relative(LOOP_STATS_TOPIC), self._on_plant,
                                    stats_qos())
        monitor.create_subscription(String, relative(CONTROLLER_STATS_TOPIC),
                                    self._on_controller, stats_qos())
        self.start_pub = monitor.create_publisher(String, relative(PLANT_START_TOPIC),
                                                  start_qos())
        session.add(self.recorder, self.reference, monitor)
        self.live_counts = tmp / "live_view_counts.json"
        self.params = tmp / "params.yaml"
        self.live_proc: Any = None

    def _on_plant(self, msg: Any) -> None:
        data = json.loads(msg.data)
        self.latest["plant"] = data
        if data.get("final"):
            self.latest["final"] = data

    def _on_controller(self, msg: Any) -> None:
        self.latest["controller"] = json.loads(msg.data)

    def spawn(self) -> None:
        """Start the node processes with the run's parameters."""
        plan, ns = self.plan, self.plan.namespace
        self.params.write_text(yaml.safe_dump(_child_parameters(plan, self.live_counts)))
        if plan.external is None:
            self.procs.append(spawn_node_module("rfl_inverse_controller.controller_node",
                                                [self.params], ns))
        self.procs.append(spawn_node_module("rfl_plant_sim.plant_node", [self.params], ns))
        if plan.request.live_port is not None:  # rfl hil --live: Foxglove in its own process
            self.live_proc = spawn_node_module("rfl_msgs_tools.live_view_node", [self.params],
                                               ns)
            self.procs.append(self.live_proc)

    def peers(self) -> list[Peer]:
        """What the run waits for before it starts: every topic's publishers and subscribers."""
        from rfl_plant_sim.common.wire import (
            CLOCK_TOPIC,
            JOINT_STATES_TOPIC,
            PLANT_START_TOPIC,
            REFERENCE_TOPIC,
            VOLTAGE_TOPIC,
            relative,
        )

        ns, monitor = self.plan.namespace, self.monitor
        expected = [
            (JOINT_STATES_TOPIC, CHILD_PUBLISHERS, settings.state_subscribers(self.plan.lockstep)),
            (VOLTAGE_TOPIC, CHILD_PUBLISHERS, settings.COMMAND_SUBSCRIBERS),
        ]
        if self.plan.lockstep:
            expected.append((CLOCK_TOPIC, CHILD_PUBLISHERS, settings.CLOCK_SUBSCRIBERS))
        peers = [
            Peer(f"subscribers of {topic_in(ns, REFERENCE_TOPIC)}",
                 self.reference.pub.get_subscription_count, settings.REFERENCE_SUBSCRIBERS),
            Peer(f"subscribers of {topic_in(ns, PLANT_START_TOPIC)}",
                 self.start_pub.get_subscription_count, START_SUBSCRIBERS),
        ]
        for topic, npub, nsub in expected:
            peers += [
                Peer(f"publishers of {topic_in(ns, topic)}",
                     lambda t=topic: monitor.count_publishers(relative(t)), npub),
                Peer(f"subscribers of {topic_in(ns, topic)}",
                     lambda t=topic: monitor.count_subscribers(relative(t)), nsub),
            ]
        return peers

    def check_children(self, when: str) -> None:
        """A node process that exited ends the run: with its lifecycle shutdown (the run's
        stop from outside), or as an error.
        """
        recorder = self.recorder
        for p in self.procs:
            if p.poll() is not None:
                # a lifecycle shutdown ends its process: its event may still be on the way
                self.session.spin_while(lambda: recorder.stop_from_outside is None,
                                        STOP_EVENT_WAIT_S if p.returncode == 0 else 0.0)
                if recorder.stop_from_outside is not None:
                    return  # the run ends on it
                raise HilError(f"a node process exited {when} with code {p.returncode}")

    def connect(self) -> LifecycleClients | None:
        """Wait for the node processes, configure them when managed, then wait for every peer
        (and the outside controller); the lifecycle clients of a managed run.
        """
        plan, session, external = self.plan, self.session, self.plan.external
        def at_start() -> None:
            self.check_children("at start")

        # A loaded host may take many seconds to start a Python process: the connection's
        # timeout counts from the moment the node processes' nodes are in the graph. The live
        # view is one of them: its server is up before the run starts, as in one process.
        managed_nodes = [PLANT] if external is not None else [CONTROLLER, PLANT]
        children = managed_nodes + ([LIVE_VIEW] if self.live_proc is not None else [])
        session.wait_until_connected(
            lambda: nodes_in_graph(self.monitor, plan.namespace, children), at_start,
            STARTUP_TIMEOUT_S,
            lambda timeout_s: f"the node processes did not start within {timeout_s:g} s",
        )
        lifecycle = None
        if plan.request.managed:  # configure both, activate the controller; the plant's
            # activation starts the run
            lifecycle = LifecycleClients(self.monitor, managed_nodes)
            steps = [(PLANT, CONFIGURE)] if external else [
                (CONTROLLER, CONFIGURE), (PLANT, CONFIGURE), (CONTROLLER, ACTIVATE)]
            for name, step in steps:
                lifecycle.change(name, step, session.spin_once, at_start)
        peers = self.peers()
        if external is None:
            session.wait_until_connected(lambda: peers_connected(peers), at_start)
            return lifecycle
        if self.on_start is not None:
            self.on_start(waiting_line(external, plan.namespace))
        proc = start_external(external) if external.command is not None else None
        if proc is not None:
            session.on_close(lambda: stop_external(proc))

        def check_start() -> None:
            at_start()
            check_started(proc)

        session.wait_until_connected(
            lambda: peers_connected(peers), check_start, external.wait_s,
            lambda timeout_s: not_connected(peers, timeout_s),
        )
        return lifecycle

    def step(self, lifecycle: LifecycleClients | None) -> tuple[float, float]:
        """Start the plant (ask it, or activate it when managed) and spin until its final
        statistics, a signal or a stop from outside; the run's start and end, monotonic s.
        """
        from std_msgs.msg import String

        from rfl_plant_sim.common.wire import JOINT_STATES_TOPIC

        plan, session, recorder, latest = self.plan, self.session, self.recorder, self.latest
        t_start = time.monotonic()
        if not session.stopped and self.on_start is not None:
            own = "plant and controller in their own processes" if plan.external is None else (
                "plant in its own process")
            self.on_start(f"{plan.describe()} ({own})")
        if lifecycle is not None and not session.stopped:
            lifecycle.change(PLANT, ACTIVATE, session.spin_once,
                             lambda: self.check_children("at start"))
        # managed: activated, not requested
        last_request = math.inf if plan.request.managed else -math.inf
        last_count, last_change = -1, t_start
        while (not session.stopped and latest["final"] is None
               and recorder.stop_from_outside is None):
            now = time.monotonic()
            count = recorder.counts.get(JOINT_STATES_TOPIC, 0)
            if count == 0:  # not started: the plant waits while a second node commands
                check_sole_commander(self.monitor)
            if count == 0 and now - last_request >= START_RETRY_S:
                self.start_pub.publish(String(data="start"))
                last_request = now
            session.spin_once()
            check_one_publisher(recorder, plan.lockstep)
            if count != last_count:
                last_count, last_change = count, now
            elif count > 0 and plan.lockstep and now - last_change > STALL_TIMEOUT_S:
                raise HilFault(
                    f"lock-step stalled after {count} samples: no progress for "
                    f"{STALL_TIMEOUT_S:g} s (is the controller alive?)"
                )
            self.check_children("during the run")
        return t_start, time.monotonic()

    def drain(self) -> tuple[dict[str, Any], dict[str | None, Any]]:
        """After the run: the plant's final statistics and what stopped its nodes, with every
        sample (and in lock-step every command) of the run in the bag.
        """
        from rfl_plant_sim.common.wire import JOINT_STATES_TOPIC, VOLTAGE_TOPIC

        session, recorder, latest = self.session, self.recorder, self.latest
        if recorder.stop_from_outside is not None and latest["final"] is None:
            stop_children(reversed(self.procs))  # stopped from outside: no sample after it
            session.spin_while(lambda: latest["final"] is None, DRAIN_TIMEOUT_S)
        final = latest["final"] or latest["plant"] or {}
        node_stops = {PLANT: final.get("stopped_by")}
        wait_for_stop_event(session.spin_while, recorder, node_stops)
        cut_short = recorder.stop_from_outside is not None  # its last samples got no command
        samples = int(final.get("samples", 0))
        lockstep = self.plan.lockstep
        session.spin_while_progressing(
            lambda: recorder.counts.get(JOINT_STATES_TOPIC, 0) < samples
            or (lockstep and not cut_short and recorder.counts.get(VOLTAGE_TOPIC, 0) < samples),
            recorder.messages_taken, DRAIN_TIMEOUT_S,
        )
        if self.plan.external is None:  # an outside controller publishes no statistics
            session.spin_while(
                lambda: (latest["controller"] or {}).get("commands_sent", 0) < samples
                and not session.stopped and not cut_short,
                CONTROLLER_REPORT_WAIT_S,
            )
        return final, node_stops


def run_in_processes(
    plan: HilPlan, on_start: Callable[[str], None] | None = None
) -> HilSummary:
    """Run ``plan`` with plant and controller as processes; see the module docstring.

    Parameters
    ----------
    plan
        The checked run.
    on_start
        Called with one line when the graph is connected and the plant is asked to start (and,
        with an outside controller, with one before the wait for it).

    Raises
    ------
    HilError
        The graph (or the outside controller) did not connect, a node process exited, the
        lock-step stalled, or the plant's watchdog ended the run.
    """
    from rfl_plant_sim.common.realtime import freeze_gc

    with (scratch_dir("hil") as tmp,
          GraphSession(plan.loop, plan.namespace) as session):
        run = _MultiRun(plan, session, Path(tmp), on_start)
        run.spawn()
        lifecycle = run.connect()
        freeze_gc()
        t_start, t_end = run.step(lifecycle)
        final, node_stops = run.drain()
        stats = {"plant": final, "controller": run.latest["controller"],
                 "layout": LAYOUT_MULTI, "recorder_refused": run.recorder.foreign_messages}
        faults = final.get("faults") or {}
        interrupted = session.stopped
        changes = changes_of_run(run.recorder, node_stops)
        live_view = None
        if run.live_proc is not None:  # the run is over: the view closes (2 s at most), says
            stop_children([run.live_proc])  # what its clients did
            live_view = _read_counts(run.live_counts)
    if faults.get("fault_kind") in ERROR_FAULTS and not any(c.stops_run for c in changes):
        raise HilFault(str(faults.get("fault")))
    return summarize_run(plan, t_end - t_start, int(final.get("late_commands", 0)), interrupted,
                         faults, stats, live_view=live_view, changes=changes)


def _read_counts(path: Path) -> dict[str, Any] | None:
    """The live view's client counts from its process, or None when it wrote none."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None
