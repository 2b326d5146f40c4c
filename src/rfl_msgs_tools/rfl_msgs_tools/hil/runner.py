"""``rfl hil``: run plant, reference, controller and recorder as one ROS 2 graph into a bag.

:func:`run_hil` checks a :class:`~rfl_msgs_tools.hil.request.HilRequest` once
(:meth:`~rfl_msgs_tools.hil.request.HilRequest.resolve`), then runs it in the layout its loop
options name: every node in this process (:mod:`rfl_msgs_tools.hil.inprocess`) or plant and
controller as processes of their own (:mod:`rfl_msgs_tools.hil.processes`);
:mod:`rfl_msgs_tools.hil.options` describes both. With an outside controller
(:mod:`rfl_msgs_tools.hil.external`) no controller node runs and the run waits for the outside
node; with a namespace (:mod:`rfl_msgs_tools.hil.namespace`) every node runs in it. The run keeps
discovery on this host and takes a free ROS domain unless the user set them, or starts the
outside controller (:func:`rfl_plant_sim.common.ros_env.isolated_environment`,
docs/security.md). SIGINT and
SIGTERM end the run early, also while it starts (:mod:`rfl_msgs_tools.hil.stop_latch`); the
bag is closed either way. A lock-step run whose controller went silent raises
:class:`~rfl_msgs_tools.hil.errors.HilFault` with the plant's watchdog message (exit 1); a run the
plant's alpha limit stopped returns a summary with ``fault`` set; one stopped from outside (a
lifecycle transition of the plant or the controller) returns a summary with ``stopped_by`` set
(:mod:`rfl_msgs_tools.hil.outside`).
"""

from __future__ import annotations

from collections.abc import Callable

from rfl_msgs_tools.hil.errors import HilFault
from rfl_msgs_tools.hil.inprocess import run_in_process
from rfl_msgs_tools.hil.options import LAYOUT_MULTI, LAYOUT_SINGLE
from rfl_msgs_tools.hil.processes import run_in_processes
from rfl_msgs_tools.hil.request import HilPlan, HilRequest
from rfl_msgs_tools.hil.stop_latch import StopLatch
from rfl_msgs_tools.hil.summary import HilSummary, write_stats_json
from rfl_plant_sim.common.ros_env import isolated_environment

__all__ = ["LAYOUT_RUNNERS", "check_complete", "run_hil"]

#: How each layout runs a plan.
LAYOUT_RUNNERS: dict[str, Callable[[HilPlan, Callable[[str], None] | None], HilSummary]] = {
    LAYOUT_SINGLE: run_in_process,
    LAYOUT_MULTI: run_in_processes,
}


def check_complete(plan: HilPlan, summary: HilSummary) -> None:
    """Raise :class:`HilFault` for a run whose bag lacks samples the plant published (its final
    statistics say how many), or that ended before its last sample with no cause: no signal,
    no stop from outside and no plant fault. Such a run is not the run asked for, and must not
    look like it (the bag is closed and kept).
    """
    plant = (summary.stats or {}).get("plant") or {}
    stepped = plant.get("samples")
    if plant.get("final") and stepped is not None and summary.samples < int(stepped):
        raise HilFault(
            f"the bag {plan.out} holds {summary.samples} of the {int(stepped)} samples the plant "
            "published: the recorder fell behind by more than its queue or stopped taking "
            "messages (an overloaded host); the bag is closed and kept")
    if summary.interrupted or summary.stopped_by is not None or summary.fault is not None:
        return
    if stepped is not None and int(stepped) < plan.n_samples:
        raise HilFault(f"the run ended after {int(stepped)} of {plan.n_samples} samples with no "
                       f"signal, stop or fault; its bag {plan.out} holds the samples up to it")


def run_hil(
    request: HilRequest,
    progress: Callable[[str], None] | None = None,
    on_start: Callable[[str], None] | None = None,
) -> HilSummary:
    """Run the graph and record the request's bag; see the module docstring.

    Parameters
    ----------
    request
        The run.
    progress
        Called with the summary line at the end.
    on_start
        Called with one line when the plant starts stepping, with one before the graph starts
        (its ROS domain and discovery range), and, with an outside controller, with one before
        the wait for it.

    Raises
    ------
    HilError, PolicyError, ScenarioError, ModelFileError, ParameterError, BagError
        Bad input (checked before the graph starts) or a graph that fails to connect or stalls.
    HilFault
        A run that failed once started (watchdog, second publisher in lock-step, stall), or
        one that ended early for no cause (:func:`check_complete`).
    RosDomainError
        A bad ``ROS_DOMAIN_ID``, or no free domain on this host.
    KeyboardInterrupt
        SIGINT or SIGTERM before the graph started or after it ended (one during the run
        ends it: the summary says ``interrupted``).
    """
    with StopLatch() as latch:  # a signal while the run starts: it starts stopped
        plan = request.resolve()
        latch.check()
        # an outside controller the user starts is on the user's domain, not on a picked one
        users_node = plan.external is not None and plan.external.command is None
        with isolated_environment(pick_domain=not users_node) as isolation:
            if on_start is not None:
                on_start(isolation.line())
            summary = LAYOUT_RUNNERS[plan.loop.layout](plan, on_start)
    check_complete(plan, summary)
    write_stats_json(request.stats_json, summary)
    if progress:
        progress(summary.line())
    return summary
