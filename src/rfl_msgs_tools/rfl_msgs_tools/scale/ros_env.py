"""The ROS environment of a task that starts a ROS graph: a free domain of its host, claimed there.

Tasks that run at the same time on one host must not discover each other's nodes, nor any
other ROS 2 work of that host: a leftover subscriber would satisfy another plant's
``min_subscribers``, a foreign controller would feed it commands. A task's ``rfl hil``
therefore starts with ``ROS_DOMAIN_ID`` unset and claims a free domain of the host it runs on,
by the lock files and the port probe every launcher uses
(:func:`rfl_plant_sim.common.ros_domain.claim_domain`); discovery stays on the host
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless the caller set another range. No ROS
import: the values are only environment variables for the task's processes.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

from rfl_plant_sim.common.ros_env import DOMAIN_VARIABLE, LOCALHOST, RANGE_VARIABLE

__all__ = ["LOCAL_DISCOVERY_RANGE", "task_environment", "task_ros_env"]

#: The discovery range a task gets unless the caller's environment names one.
LOCAL_DISCOVERY_RANGE = LOCALHOST


def task_ros_env(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The ROS variables the caller hands to its tasks: the discovery range only.

    Parameters
    ----------
    environ
        The caller's environment (None: ``os.environ``); its
        ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is kept when set.
    """
    environ = os.environ if environ is None else environ
    discovery = environ.get(RANGE_VARIABLE, "").strip() or LOCAL_DISCOVERY_RANGE
    return {RANGE_VARIABLE: discovery}


def task_environment(ros_env: Mapping[str, str],
                     environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The whole environment of a task's process on the host that runs it.

    Parameters
    ----------
    ros_env
        The task's variables (:func:`task_ros_env`).
    environ
        The worker's environment (None: ``os.environ``). Its ``ROS_DOMAIN_ID`` is dropped,
        so that the task's launcher claims a domain free on this host.
    """
    environ = os.environ if environ is None else environ
    env = {**environ, **ros_env}
    env.pop(DOMAIN_VARIABLE, None)
    return env
