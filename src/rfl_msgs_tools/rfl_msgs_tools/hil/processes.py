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
    from rclpy.node import Node
    from std_msgs.msg import String

    from rfl_msgs_tools.recorder_node import RecorderNode
    from rfl_plant_sim.common.qos import start_qos, stats_qos
    from rfl_plant_sim.common.realtime import freeze_gc
    from rfl_plant_sim.common.wire import (
        CLOCK_TOPIC,
        CONTROLLER_STATS_TOPIC,
        JOINT_STATES_TOPIC,
        LOOP_STATS_TOPIC,
        PLANT_START_TOPIC,
        REFERENCE_TOPIC,
        VOLTAGE_TOPIC,
        relative,
    )
    from rfl_reference.reference_node import ReferenceNode

    lockstep, files, external, ns = plan.lockstep, plan.files, plan.external, plan.namespace
    procs: list[Any] = []
    latest: dict[str, Any] = {"plant": None, "controller": None, "final": None}
    with (scratch_dir("hil") as tmp,
          GraphSession(plan.loop, ns) as session):
        session.on_close(lambda: stop_children(reversed(procs)))
        recorder = session.create_node(
            RecorderNode, RECORDER,
            {**settings.recorder_settings(plan), "wait_for_commands": True}, files,
        )
        session.on_close(recorder.close)
        reference = session.create_node(ReferenceNode, REFERENCE,
                                        settings.reference_settings(plan), files)
        monitor = session.track(Node(MONITOR_NODE, context=session.context, namespace=ns))

        def on_plant(msg: String) -> None:
            data = json.loads(msg.data)
            latest["plant"] = data
            if data.get("final"):
                latest["final"] = data

        def on_controller(msg: String) -> None:
            latest["controller"] = json.loads(msg.data)

        monitor.create_subscription(String, relative(LOOP_STATS_TOPIC), on_plant, stats_qos())
        monitor.create_subscription(String, relative(CONTROLLER_STATS_TOPIC), on_controller,
                                    stats_qos())
        start_pub = monitor.create_publisher(String, relative(PLANT_START_TOPIC), start_qos())
        session.add(recorder, reference, monitor)

        ours = Path(tmp) / "params.yaml"
        live_counts = Path(tmp) / "live_view_counts.json"
        ours.write_text(yaml.safe_dump(_child_parameters(plan, live_counts)))
        if external is None:
            procs.append(spawn_node_module("rfl_inverse_controller.controller_node", [ours], ns))
        procs.append(spawn_node_module("rfl_plant_sim.plant_node", [ours], ns))
        live_proc = None
        if plan.request.live_port is not None:  # rfl hil --live: Foxglove in its own process
            live_proc = spawn_node_module("rfl_msgs_tools.live_view_node", [ours], ns)
            procs.append(live_proc)
        expected = [
            (JOINT_STATES_TOPIC, CHILD_PUBLISHERS, settings.state_subscribers(lockstep)),
            (VOLTAGE_TOPIC, CHILD_PUBLISHERS, settings.COMMAND_SUBSCRIBERS),
        ]
        if lockstep:
            expected.append((CLOCK_TOPIC, CHILD_PUBLISHERS, settings.CLOCK_SUBSCRIBERS))
        peers = [
            Peer(f"subscribers of {topic_in(ns, REFERENCE_TOPIC)}",
                 reference.pub.get_subscription_count, settings.REFERENCE_SUBSCRIBERS),
            Peer(f"subscribers of {topic_in(ns, PLANT_START_TOPIC)}",
                 start_pub.get_subscription_count, START_SUBSCRIBERS),
        ]
        for topic, npub, nsub in expected:
            peers += [
                Peer(f"publishers of {topic_in(ns, topic)}",
                     lambda t=topic: monitor.count_publishers(relative(t)), npub),
                Peer(f"subscribers of {topic_in(ns, topic)}",
                     lambda t=topic: monitor.count_subscribers(relative(t)), nsub),
            ]

        def check_children(when: str) -> None:
            for p in procs:
                if p.poll() is not None:
                    # a lifecycle shutdown ends its process: its event may still be on the way
                    session.spin_while(lambda: recorder.stop_from_outside is None,
                                       STOP_EVENT_WAIT_S if p.returncode == 0 else 0.0)
                    if recorder.stop_from_outside is not None:
                        return  # the run ends on it (below)
                    raise HilError(f"a node process exited {when} with code {p.returncode}")

        # A loaded host may take many seconds to start a Python process: the connection's
        # timeout counts from the moment the node processes' nodes are in the graph.
        children = [PLANT] if external is not None else [CONTROLLER, PLANT]
        session.wait_until_connected(
            lambda: nodes_in_graph(monitor, ns, children), lambda: check_children("at start"),
            STARTUP_TIMEOUT_S,
            lambda timeout_s: f"the node processes did not start within {timeout_s:g} s",
        )
        managed = plan.request.managed
        lifecycle = None
        if managed:  # configure both, activate the controller; the plant's activation starts
            lifecycle = LifecycleClients(monitor, [PLANT] if external else [CONTROLLER, PLANT])
            steps = [(PLANT, CONFIGURE)] if external else [
                (CONTROLLER, CONFIGURE), (PLANT, CONFIGURE), (CONTROLLER, ACTIVATE)]
            for name, step in steps:
                lifecycle.change(name, step, session.spin_once,
                                 lambda: check_children("at start"))

        if external is None:
            session.wait_until_connected(lambda: peers_connected(peers),
                                         lambda: check_children("at start"))
        else:
            if on_start is not None:
                on_start(waiting_line(external, plan.namespace))
            proc = start_external(external) if external.command is not None else None
            if proc is not None:
                session.on_close(lambda: stop_external(proc))

            def check_start() -> None:
                check_children("at start")
                check_started(proc)

            session.wait_until_connected(
                lambda: peers_connected(peers), check_start, external.wait_s,
                lambda timeout_s: not_connected(peers, timeout_s),
            )
        freeze_gc()
        t_start = time.monotonic()
        t_end = t_start
        if not session.stopped and on_start is not None:
            own = "plant and controller in their own processes" if external is None else (
                "plant in its own process")
            on_start(f"{plan.describe()} ({own})")
        if lifecycle is not None and not session.stopped:
            lifecycle.change(PLANT, ACTIVATE, session.spin_once,
                             lambda: check_children("at start"))
        last_request = math.inf if managed else -math.inf  # managed: activated, not requested
        last_count, last_change = -1, t_start
        while (not session.stopped and latest["final"] is None
               and recorder.stop_from_outside is None):
            now = time.monotonic()
            count = recorder.counts.get(JOINT_STATES_TOPIC, 0)
            if count == 0:  # not started: the plant waits while a second node commands
                check_sole_commander(monitor)
            if count == 0 and now - last_request >= START_RETRY_S:
                start_pub.publish(String(data="start"))
                last_request = now
            session.spin_once()
            check_one_publisher(recorder, lockstep)
            if count != last_count:
                last_count, last_change = count, now
            elif count > 0 and lockstep and now - last_change > STALL_TIMEOUT_S:
                raise HilFault(
                    f"lock-step stalled after {count} samples: no progress for "
                    f"{STALL_TIMEOUT_S:g} s (is the controller alive?)"
                )
            check_children("during the run")
        t_end = time.monotonic()
        if recorder.stop_from_outside is not None and latest["final"] is None:
            stop_children(reversed(procs))  # stopped from outside: no sample after it
            session.spin_while(lambda: latest["final"] is None, DRAIN_TIMEOUT_S)
        final = latest["final"] or latest["plant"] or {}
        node_stops = {PLANT: final.get("stopped_by")}
        wait_for_stop_event(session.spin_while, recorder, node_stops)
        cut_short = recorder.stop_from_outside is not None  # its last samples got no command
        samples = int(final.get("samples", 0))
        session.spin_while(
            lambda: recorder.counts.get(JOINT_STATES_TOPIC, 0) < samples
            or (lockstep and not cut_short and recorder.counts.get(VOLTAGE_TOPIC, 0) < samples),
            DRAIN_TIMEOUT_S,
        )
        if external is None:  # an outside controller publishes no statistics
            session.spin_while(
                lambda: (latest["controller"] or {}).get("commands_sent", 0) < samples
                and not session.stopped and not cut_short,
                CONTROLLER_REPORT_WAIT_S,
            )
        stats = {"plant": final, "controller": latest["controller"], "layout": LAYOUT_MULTI,
                 "recorder_refused": recorder.foreign_messages}
        faults = final.get("faults") or {}
        interrupted = session.stopped
        changes = changes_of_run(recorder, node_stops)
        live_view = None
        if live_proc is not None:  # the run is over: the view closes (2 s at most), says what
            stop_children([live_proc])  # its clients did
            live_view = _read_counts(live_counts)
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
