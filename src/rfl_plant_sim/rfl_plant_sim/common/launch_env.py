"""The launch files' ROS isolation: :func:`rfl_plant_sim.common.ros_env.isolate` as launch actions.

``plant.launch.py`` and ``hil.launch.py`` put :func:`isolation_actions` before their nodes:
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user set a range, a free ROS domain
unless the user set ``ROS_DOMAIN_ID``, and one log line that names both (join the graph from
another shell with that ``ROS_DOMAIN_ID``). The ``ros2 launch`` process holds the domain's lock
until it exits, and names itself in ``RFL_LAUNCHER_PID`` so its nodes end with it
(:mod:`rfl_plant_sim.common.parent_death`). ``launch`` is imported only when the actions are built.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

from rfl_plant_sim.common.parent_death import LAUNCHER_VARIABLE
from rfl_plant_sim.common.ros_env import DOMAIN_VARIABLE, RosIsolation, isolate

__all__ = ["isolation_actions"]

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
