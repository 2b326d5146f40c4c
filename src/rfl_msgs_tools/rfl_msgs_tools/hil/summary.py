"""What one ``rfl hil`` run did: the summary built from its bag, and its statistics JSON.

A run changed from outside says so: every parameter change and lifecycle transition the
recorder received during it (:mod:`rfl_msgs_tools.graph_events`) is in ``changes`` and counted
in the summary line; one that stopped it (a transition out of the active state of the plant or
the controller) is ``stopped_by``, named in the line, and ``rfl hil`` exits with
:data:`~rfl_plant_sim.common.exit_codes.EXIT_STOPPED_FROM_OUTSIDE`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rfl_msgs_tools.bag import bag_info, read_run
from rfl_msgs_tools.bag.errors import BagError
from rfl_msgs_tools.graph_events import GraphChange
from rfl_msgs_tools.hil.request import HilPlan
from rfl_plant_sim.common.numeric import json_ready
from rfl_plant_sim.common.wire import JOINT_STATES_TOPIC
from rfl_plant_sim.plant.limits import COMMAND_SANITY_V
from rfl_plant_sim.plant.supervisor import FAULT_FOREIGN_PUBLISHER, FAULT_WATCHDOG

__all__ = ["ERROR_FAULTS", "HilSummary", "summarize_run", "write_stats_json"]

#: The plant's ``fault_kind``s that end a run as an error, not a result: the lock-step
#: watchdog (the controller went silent) and a second publisher sending commands.
ERROR_FAULTS = frozenset({FAULT_WATCHDOG, FAULT_FOREIGN_PUBLISHER})


#: The joint states a record needs (:func:`~rfl_msgs_tools.bag.read_run`).
MIN_RECORD_SAMPLES = 2


@dataclass(frozen=True)
class HilSummary:
    """What one ``rfl hil`` run did.

    Attributes
    ----------
    bag, controller, scenario, mode
        The run's identity.
    samples
        Samples in the bag.
    wall_s
        Wall time of the run from the plant's start, s.
    sim_s
        Simulated time in the bag, s.
    theta_rmse_deg
        RMS of reference minus theta over the bag, deg (NaN without a reference).
    late_commands
        Commands the plant received after their sample's deadline.
    interrupted
        Whether SIGINT or SIGTERM ended the run.
    fault
        The plant's message when its safety supervisor stopped the run, else None.
    watchdog_trips, non_finite_commands
        The plant's fault counters.
    foreign_commands, out_of_range_commands, excess_commands
        Commands the plant refused from a second publisher, commands beyond the sanity bound
        (applied saturated), real-time commands beyond one per sample (dropped).
    stats
        The loop statistics of the plant and the controller.
    live_view
        With ``--live``: what the live view did with its clients (``accepted``, ``refused``,
        ``handshake_timeouts``, ``bad_handshakes``, ``connected``, ``dropped_messages``,
        ``slow_clients_closed``, ``open_at_close``, ``sent`` per channel, ``stop_timed_out``;
        docs/live_view.md, Clients), else None.
    changes
        Every parameter change and lifecycle transition of the run's nodes during the run,
        whoever made it (:meth:`~rfl_msgs_tools.graph_events.GraphChange.to_dict`), in order.
    stopped_by
        The transition that stopped the run (``/rfl_plant: active -> deactivating
        (deactivate)``), else None.
    """

    bag: str
    controller: str
    scenario: str
    mode: str
    samples: int
    wall_s: float
    sim_s: float
    theta_rmse_deg: float
    late_commands: int
    interrupted: bool
    fault: str | None = None
    watchdog_trips: int = 0
    non_finite_commands: int = 0
    foreign_commands: int = 0
    out_of_range_commands: int = 0
    excess_commands: int = 0
    stats: dict[str, Any] | None = None
    live_view: dict[str, Any] | None = None
    changes: tuple[dict[str, Any], ...] = ()
    stopped_by: str | None = None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")

    def line(self) -> str:
        """The one-line summary printed by ``rfl hil``."""
        return (
            f"{self.controller}/{self.scenario} {self.mode}: {self.samples} samples, "
            f"wall {self.wall_s:.2f} s, real-time factor {self.real_time_factor:.1f}x, "
            f"theta RMSE {self.theta_rmse_deg:.3f} deg, late commands {self.late_commands}"
            + (f", watchdog trips {self.watchdog_trips}" if self.watchdog_trips else "")
            + (f", non-finite commands {self.non_finite_commands}"
               if self.non_finite_commands else "")
            + (f", refused commands of another publisher {self.foreign_commands}"
               if self.foreign_commands else "")
            + (f", commands beyond ±{COMMAND_SANITY_V:g} V {self.out_of_range_commands}"
               if self.out_of_range_commands else "")
            + (f", commands beyond one per sample {self.excess_commands}"
               if self.excess_commands else "")
            + _live_view_note(self.live_view)
            + (f", changed from outside {len(self.changes)} times (last "
               f"{self.changes[-1]['node']}: {self.changes[-1]['what']})"
               if self.changes and not self.stopped_by else "")
            + (" (interrupted)" if self.interrupted else "")
            + (f" (stopped from outside: {self.stopped_by})" if self.stopped_by else "")
            + (f" (stopped: {self.fault})" if self.fault else "")
            + f" -> {self.bag}"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {**self.__dict__, "changes": list(self.changes),
                "real_time_factor": self.real_time_factor}


#: The live view's counts the summary line names when non-zero: ``(key, wording)``.
_LIVE_VIEW_NOTES = (
    ("refused", "refused"), ("handshake_timeouts", "timed out in the handshake"),
    ("bad_handshakes", "with a bad handshake"), ("slow_clients_closed", "closed as too slow"),
)


def _live_view_note(counts: Mapping[str, Any] | None) -> str:
    """The summary line's note on the live view's clients: empty when none misbehaved."""
    if not counts:
        return ""
    parts = [f"{int(counts[key])} {text}" for key, text in _LIVE_VIEW_NOTES
             if counts.get(key)]
    clients = f"clients {', '.join(parts)}" if parts else ""
    dropped = (f"messages dropped for slow readers {int(counts['dropped_messages'])}"
               if counts.get("dropped_messages") else "")
    note = "; ".join(x for x in (clients, dropped) if x)
    return f", live view: {note}" if note else ""


def _samples_and_rmse(plan: HilPlan, interrupted: bool) -> tuple[int, float]:
    """The bag's sample count and theta RMSE, deg (NaN without a reference)."""
    try:
        record = read_run(plan.out)
    except BagError:
        if not interrupted:
            raise
        states = int(bag_info(plan.out).topics.get(JOINT_STATES_TOPIC, {}).get("count", 0))
        if states >= MIN_RECORD_SAMPLES:
            raise
        return states, float("nan")
    err = record.ref_deg - record.theta_deg
    rmse = float(np.sqrt(np.nanmean(err**2))) if np.any(np.isfinite(err)) else float("nan")
    return record.n_samples, rmse


def summarize_run(
    plan: HilPlan,
    wall_s: float,
    late_commands: int,
    interrupted: bool,
    faults: Mapping[str, Any],
    stats: dict[str, Any],
    live_view: dict[str, Any] | None = None,
    changes: Sequence[GraphChange] = (),
) -> HilSummary:
    """The summary of a finished run, its samples and tracking error read from its bag.

    Parameters
    ----------
    plan
        The run's plan (identity, sample period).
    wall_s
        Wall time from the plant's start to its end, s.
    late_commands
        The plant's late-command count.
    interrupted
        Whether a signal ended the run.
    faults
        The plant's fault counters (``fault``, ``watchdog_trips``, ``non_finite_commands``).
    stats
        The loop statistics to keep in the summary.
    live_view
        The live view's client counts (``rfl hil --live``), or None.
    changes
        The changes of the run (:func:`rfl_msgs_tools.hil.outside.changes_of_run`); the
        first that stops the run is its ``stopped_by``.

    A run interrupted (or stopped from outside) before its second sample has no record to read:
    its summary counts the samples of the (closed, readable) bag and has no tracking error.
    """
    stopped_by = next((c.line() for c in changes if c.stops_run), None)
    samples, rmse = _samples_and_rmse(plan, interrupted or stopped_by is not None)
    return HilSummary(
        **plan.summary_fields(),
        samples=samples,
        wall_s=wall_s,
        sim_s=samples * plan.model.dt,
        theta_rmse_deg=rmse,
        late_commands=int(late_commands),
        interrupted=interrupted,
        fault=faults.get("fault"),
        watchdog_trips=int(faults.get("watchdog_trips", 0)),
        non_finite_commands=int(faults.get("non_finite_commands", 0)),
        foreign_commands=int(faults.get("foreign_commands", 0)),
        out_of_range_commands=int(faults.get("out_of_range_commands", 0)),
        excess_commands=int(faults.get("excess_commands", 0)),
        stats=stats,
        live_view=live_view,
        changes=tuple(c.to_dict() for c in changes),
        stopped_by=stopped_by,
    )


def write_stats_json(path: str | Path | None, summary: HilSummary) -> None:
    """``rfl hil --stats-json``: the loop statistics of a run, with the run's identity."""
    if path is None:
        return
    data = {
        "bag": summary.bag, "controller": summary.controller, "scenario": summary.scenario,
        "mode": summary.mode, "samples": summary.samples, "wall_s": summary.wall_s,
        "real_time_factor": summary.real_time_factor, **(summary.stats or {}),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # NaN and inf as null (standard JSON); what json cannot hold as text, as before
    text = json.dumps(json_ready(data), indent=2, default=str, allow_nan=False)
    path.write_text(text + "\n")
