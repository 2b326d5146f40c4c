"""The launch files' ROS isolation: :func:`rfl_plant_sim.common.ros_env.isolate` as launch actions.

``plant.launch.py`` and ``hil.launch.py`` put :func:`isolation_actions` before their nodes:
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user set a range, a free ROS domain
unless the user set ``ROS_DOMAIN_ID``, and one log line that names both (join the graph from
another shell with that ``ROS_DOMAIN_ID``). The ``ros2 launch`` process holds the domain's lock
until it exits, and names itself in ``RFL_LAUNCHER_PID`` so its nodes end with it
(:mod:`rfl_plant_sim.common.parent_death`). A node that exits ends the launch through
:func:`end_launch_once`: one ``Shutdown`` event per launch, however many nodes exit (launch_ros
raises on a second one once it has shut its ROS adapter down, which a managed launch uses).
``launch`` is imported only when the actions are built.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from rfl_plant_sim.common.parent_death import LAUNCHER_VARIABLE
from rfl_plant_sim.common.ros_env import DOMAIN_VARIABLE, RosIsolation, isolate

__all__ = ["end_launch_once", "isolation_actions"]

#: The launch-context global that marks a launch whose end was asked for.
_ENDING = "rfl_launch_ending"
#: The isolations this process holds (their domain locks stay taken until it exits).
_HELD: list[RosIsolation] = []


def isolation_actions(environ: Mapping[str, str] | None = None) -> list[Any]:
    """``SetEnvironmentVariable`` for each variable :func:`isolate` sets, then one ``LogInfo``.

    Parameters
    ----------
    environ
        The launch's environment; None for ``os.environ``.

    Raises
    ------
    RosDomainError
        A bad ``ROS_DOMAIN_ID``, or no free domain on this host.
    """
    from launch.actions import LogInfo, SetEnvironmentVariable

    isolation = isolate(environ)
    _HELD.append(isolation)
    line = isolation.line()
    if isolation.claim.picked:
        line += f"; other shells join it with {DOMAIN_VARIABLE}={isolation.domain}"
    env = {**isolation.env, LAUNCHER_VARIABLE: str(os.getpid())}  # the nodes end with it
    return [*(SetEnvironmentVariable(name, value) for name, value in env.items()),
            LogInfo(msg=line)]


def end_launch_once(reason: str) -> Any:
    """An action that ends the launch with a ``Shutdown`` event of ``reason``, unless the
    launch is ending already (an earlier call of the same launch, or any other shutdown).

    Put it in every node's ``OnProcessExit`` handler: the first node to exit ends the launch,
    and the nodes that exit after it add no second ``Shutdown``.
    """
    from launch.actions import EmitEvent, OpaqueFunction
    from launch.events import Shutdown

    def emit(context: Any) -> list[Any] | None:
        if context.is_shutdown or context.get_locals_as_dict().get(_ENDING):
            return None
        context.extend_globals({_ENDING: True})
        return [EmitEvent(event=Shutdown(reason=reason))]

    return OpaqueFunction(function=emit)
