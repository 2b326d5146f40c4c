"""The errors of the scale-out layer: bad arguments, and a task that failed on every attempt."""

from __future__ import annotations

from rfl_plant_sim.common.errors import RflError

__all__ = ["ScaleError", "TaskError"]


class ScaleError(RflError):
    """Bad scale-out arguments (workers, scheduler address, retries, a ROS domain), one line."""


class TaskError(ScaleError):
    """A task failed on its first attempt and on every retry; the message names the task.

    Attributes
    ----------
    index
        The task's position in the task list.
    name
        The task's name.
    """

    def __init__(self, message: str, index: int, name: str) -> None:
        super().__init__(message)
        self.index = index
        self.name = name
