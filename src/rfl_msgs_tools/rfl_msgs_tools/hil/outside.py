"""What changed an ``rfl hil`` run from outside, the same in both layouts.

The recorder receives the graph's own announcements of parameter changes and lifecycle
transitions (:mod:`rfl_msgs_tools.graph_events`); the first transition out of the active state
of the plant or the controller (``ros2 lifecycle set /rfl_plant deactivate``, a shutdown) ends
the run at once: the plant stops stepping, the bag is closed with the event in it, the summary
names it and ``rfl hil`` exits with
:data:`~rfl_plant_sim.common.exit_codes.EXIT_STOPPED_FROM_OUTSIDE`.

The managed nodes also keep their own record (``stopped_by``,
:class:`~rfl_plant_sim.common.managed_node.ManagedNode`; the plant sends it in its final loop
statistics). When a node's record says a transition stopped it, the run waits for the event to
reach the recorder (:func:`wait_for_stop_event`), and a stop the recorder never received (a
node process that ended before its event went out) is still named
(:func:`changes_of_run`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from rfl_msgs_tools.graph_events import GraphChange

__all__ = ["STOP_EVENT_WAIT_S", "changes_of_run", "wait_for_stop_event"]

#: How long a run whose node says a transition stopped it waits for the event's message, s.
STOP_EVENT_WAIT_S = 5.0


def wait_for_stop_event(
    spin_while: Callable[[Callable[[], bool], float], None],
    recorder: Any,
    node_stops: Mapping[str, str | None],
) -> None:
    """Spin until the recorder holds a stopping transition, if a node's own record has one.

    Parameters
    ----------
    spin_while
        ``spin_while(condition, timeout_s)`` of the run's session.
    recorder
        The run's recorder node.
    node_stops
        ``{node name: its stopped_by}`` (None: not stopped by a transition).
    """
    if any(node_stops.values()):
        spin_while(lambda: recorder.stop_from_outside is None, STOP_EVENT_WAIT_S)


def changes_of_run(recorder: Any, node_stops: Mapping[str, str | None]) -> list[GraphChange]:
    """The run's changes: the recorder's, plus a node's own stopping transition the recorder
    did not receive (``/rfl_plant: shutdown (the node's record; its transition event did not
    reach the recorder)``).
    """
    changes = list(recorder.changes)
    if recorder.stop_from_outside is None:
        for node, stopped_by in node_stops.items():
            if stopped_by:
                changes.append(GraphChange(
                    f"/{node}", "transition",
                    f"{stopped_by} (the node's record; its transition event did not reach the "
                    "recorder)", 0, stops_run=True))
    return changes
