"""The campaign's runs as tasks for :func:`rfl_msgs_tools.scale.run_tasks`.

One task is one lock-step ``rfl hil`` run of one (controller, scenario) pair, in a process of
its own started on the worker that picked the task; it claims a ROS domain free on that host
and keeps discovery there (:mod:`rfl_msgs_tools.scale.ros_env`), so runs that share a host do
not see each other's nodes nor other ROS 2 work of the host. The process records into a
temporary folder of the worker; the task
returns the bag's files and the run's summary, and the campaign writes the bag into its own
folder (:func:`write_bag`). The worker's machine therefore needs no access to the campaign
folder, only the repository installed (docs/scale_out.md).
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from rfl_msgs_tools.hil.children import END_WITH_PARENT
from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.options import MODE_LOCKSTEP
from rfl_msgs_tools.hil.scratch import scratch_dir
from rfl_msgs_tools.hil.summary import HilSummary
from rfl_msgs_tools.scale.ros_env import task_environment
from rfl_plant_sim.common.exit_codes import EXIT_STOPPED_FROM_OUTSIDE

__all__ = [
    "TIMEOUT_BASE_S",
    "TIMEOUT_PER_SIMULATED_S",
    "HilTask",
    "HilTaskResult",
    "hil_command",
    "run_hil_task",
    "task_timeout_s",
    "write_bag",
]

#: A task's ``rfl hil`` process is killed after this many seconds of wall time ...
TIMEOUT_BASE_S = 120.0
#: ... plus this many per simulated second (a lock-step run is many times faster than that).
TIMEOUT_PER_SIMULATED_S = 10.0


def task_timeout_s(duration_s: float) -> float:
    """Wall-time limit of one task's run, s, for a run of ``duration_s`` simulated seconds."""
    return TIMEOUT_BASE_S + TIMEOUT_PER_SIMULATED_S * float(duration_s)


@dataclass(frozen=True)
class HilTask:
    """One campaign run as a task.

    Attributes
    ----------
    controller
        Shipped controller name or sidecar path, as the campaign was given it.
    scenario
        Scenario name.
    ros_env
        ``ROS_AUTOMATIC_DISCOVERY_RANGE`` of the run's process (its domain it claims itself).
    alpha_limit_rad
        The plant's alpha safety limit, rad (0 disables it).
    timeout_s
        Wall-time limit of the run's process, s.
    external_command
        The command that starts an outside controller named ``controller``, or None for an
        exported controller (docs/external_controller.md).
    """

    controller: str
    scenario: str
    ros_env: Mapping[str, str] = field(default_factory=dict)
    alpha_limit_rad: float = 0.0
    timeout_s: float = TIMEOUT_BASE_S
    external_command: str | None = None

    @property
    def name(self) -> str:
        """``controller/scenario``."""
        return f"{self.controller}/{self.scenario}"


@dataclass(frozen=True)
class HilTaskResult:
    """What a task brings back from its worker.

    Attributes
    ----------
    summary
        The run's summary (``HilSummary.to_dict()``, from ``rfl hil --summary-json``).
    files
        The bag's files, ``{path relative to the bag folder: content}``.
    """

    summary: dict[str, Any]
    files: dict[str, bytes]

    def hil_summary(self, bag: str | Path) -> HilSummary:
        """The run's summary, naming ``bag`` (where the campaign wrote the bag) as its bag."""
        names = {f.name for f in fields(HilSummary)}
        return HilSummary(**{**{k: v for k, v in self.summary.items() if k in names},
                             "bag": str(bag)})


def hil_command(task: HilTask, bag: Path, summary_json: Path) -> list[str]:
    """The ``rfl hil`` command line of ``task``, recording into ``bag``."""
    controller = (["--controller", task.controller] if task.external_command is None
                  else ["--external", f"{task.controller}={task.external_command}"])
    return [
        sys.executable, "-m", "rfl_msgs_tools.cli", "hil",
        *controller, "--scenario", task.scenario, "--mode", MODE_LOCKSTEP,
        "--alpha-limit", repr(float(task.alpha_limit_rad)),
        "--out", str(bag), "--summary-json", str(summary_json),
    ]


def run_hil_task(task: HilTask) -> HilTaskResult:
    """Run ``task``'s ``rfl hil`` in a process of its own and collect its bag.

    Parameters
    ----------
    task
        The run.

    Returns
    -------
    HilTaskResult
        The summary and the bag's files.

    Raises
    ------
    HilError
        ``rfl hil`` exited with a code other than 0 (its last error line), or ran past
        ``task.timeout_s``.
    """
    with scratch_dir("task") as tmp:  # a killed worker's is removed by a later task
        bag, summary_json = Path(tmp) / "bag", Path(tmp) / "summary.json"
        env = task_environment(task.ros_env)
        try:
            proc = subprocess.run(
                hil_command(task, bag, summary_json), env=env, stdin=subprocess.DEVNULL,
                capture_output=True, text=True, timeout=task.timeout_s,
                preexec_fn=END_WITH_PARENT,  # a killed worker ends its run too
            )
        except subprocess.TimeoutExpired as exc:
            raise HilError(f"rfl hil {task.name} did not end within {task.timeout_s:g} s"
                           ) from exc
        if proc.returncode == EXIT_STOPPED_FROM_OUTSIDE and summary_json.exists():
            stopped_by = json.loads(summary_json.read_text()).get("stopped_by")
            raise HilError(f"rfl hil {task.name} was stopped from outside ({stopped_by}): cut "
                           "short, no result to compare")
        if proc.returncode != 0:
            lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
            raise HilError(f"rfl hil {task.name} exited with {proc.returncode}: "
                           f"{lines[-1].strip() if lines else 'no error output'}")
        files = {p.relative_to(bag).as_posix(): p.read_bytes()
                 for p in sorted(bag.rglob("*")) if p.is_file()}
        return HilTaskResult(summary=json.loads(summary_json.read_text()), files=files)


def write_bag(result: HilTaskResult, bag: str | Path) -> Path:
    """Write a task's bag files into the folder ``bag`` (created; it must not exist)."""
    bag = Path(bag)
    bag.mkdir(parents=True)
    for relative, content in result.files.items():
        path = bag / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content)
    return bag
