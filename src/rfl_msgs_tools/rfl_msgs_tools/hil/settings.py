"""What ``rfl hil`` sets on each node of the graph for a run, in both layouts.

Each function returns the parameters of one node that follow from a :class:`HilPlan`; they win
over the user's parameter file (:func:`rfl_msgs_tools.hil.node_parameters.node_settings`). The
subscriber counts are the handshake the nodes wait for before the first sample
(docs/conventions.md, Lock-step protocol).
"""

from __future__ import annotations

from typing import Any

from rfl_msgs_tools.hil.request import HilPlan

__all__ = [
    "CLOCK_SUBSCRIBERS",
    "COMMAND_SUBSCRIBERS",
    "REFERENCE_SUBSCRIBERS",
    "controller_settings",
    "plant_settings",
    "recorder_settings",
    "reference_settings",
    "state_subscribers",
]

#: Subscribers of the controller's commands: the plant and the recorder.
COMMAND_SUBSCRIBERS = 2
#: Subscribers of the reference: the controller and the recorder.
REFERENCE_SUBSCRIBERS = 2
#: Subscribers of the plant's ``/clock`` in lock-step: the reference and the recorder.
CLOCK_SUBSCRIBERS = 2
#: Subscribers of the plant's joint states in lock-step: the controller and the recorder.
LOCKSTEP_STATE_SUBSCRIBERS = 2
#: In real time the reference follows the joint states' stamps too.
REALTIME_STATE_SUBSCRIBERS = 3


def state_subscribers(lockstep: bool) -> int:
    """Subscribers of ``/rfl/joint_states`` the plant waits for before its first sample."""
    return LOCKSTEP_STATE_SUBSCRIBERS if lockstep else REALTIME_STATE_SUBSCRIBERS


def recorder_settings(plan: HilPlan) -> dict[str, Any]:
    """The recorder writes the plan's bag, on the ``/clock`` stamps in lock-step."""
    return {"output": str(plan.out), "lockstep": plan.lockstep, "use_sim_time": False,
            "clock_source": "clock_topic" if plan.lockstep else "node",
            "compression": plan.request.compression}


def reference_settings(plan: HilPlan) -> dict[str, Any]:
    """The reference plays the plan's scenario with the preview the controller needs."""
    request = plan.request
    return {"scenario": request.scenario, "scenarios_file": str(request.scenarios_file or ""),
            "preview_s": plan.preview_s, "dt_s": plan.model.dt, "mode": plan.mode}


def controller_settings(plan: HilPlan) -> dict[str, Any]:
    """The controller runs the plan's sidecar at the model's sample period."""
    return {"controller": str(plan.sidecar_path), "mode": plan.mode, "dt_s": plan.model.dt}


def plant_settings(plan: HilPlan) -> dict[str, Any]:
    """The plant runs the plan's model for its duration and starts when ``rfl hil`` says."""
    alpha = plan.request.alpha_limit_rad
    return {"model_file": plan.model_path, "mode": plan.mode, "duration_s": plan.duration_s,
            "autostart": False, **({} if alpha is None else {"alpha_limit_rad": alpha})}
