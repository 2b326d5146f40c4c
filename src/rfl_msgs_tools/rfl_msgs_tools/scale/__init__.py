"""Scale-out: run independent tasks serially, on a local cluster, or on a cluster of machines.

:func:`~rfl_msgs_tools.scale.tasks.run_tasks` runs one function over a list of tasks and
returns the results in task order: in this process, on an embedded Dask cluster of worker
processes (``workers=N``), or on a running Dask cluster (``scheduler=ADDRESS``).
:mod:`rfl_msgs_tools.scale.ros_env` gives each task that starts a ROS graph the environment
in which it claims a free domain of its host. Nothing here imports ROS; docs/scale_out.md
describes the set-up on several machines.
"""

from rfl_msgs_tools.scale.ros_env import task_environment, task_ros_env
from rfl_msgs_tools.scale.tasks import ScaleError, TaskError, check_placement, run_tasks

__all__ = [
    "ScaleError",
    "TaskError",
    "check_placement",
    "run_tasks",
    "task_environment",
    "task_ros_env",
]
