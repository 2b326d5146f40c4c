"""One ``rfl hil`` run as data: the request, and the plan its one check makes of it.

:class:`HilRequest` holds every input of a run. :meth:`HilRequest.resolve` checks all of
them before any node starts and loads what the run needs (:class:`HilPlan`); both layouts
(:mod:`rfl_msgs_tools.hil.inprocess`, :mod:`rfl_msgs_tools.hil.processes`) run from a plan.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rfl_inverse_controller.policy.exported import OnnxPolicy, Sidecar, resolve_controller
from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.node_parameters import NodeFiles, read_node_parameters
from rfl_msgs_tools.hil.options import MODE_LOCKSTEP, MODES, LoopOptions
from rfl_plant_sim.plant.model import PlantModel, load_model_file, paper_model_path
from rfl_reference.scenarios import Scenario, load_scenario

__all__ = ["HilPlan", "HilRequest"]


@dataclass(frozen=True)
class HilRequest:
    """Every input of one ``rfl hil`` run.

    Attributes
    ----------
    controller
        Shipped controller name (``lqr``, ``C5`` ...) or path of its sidecar ``.json``.
    scenario
        Reference scenario name (``step`` ...).
    mode
        ``lockstep`` or ``realtime`` (:data:`rfl_msgs_tools.hil.options.MODES`).
    out
        Bag directory to create; it must not exist.
    duration_s
        Run length, s; None for the scenario's length.
    params_file
        ROS 2 parameter file for the graph's nodes, or None.
    scenarios_file
        Scenario YAML, or None for the shipped scenarios.
    model_file
        Plant model YAML, or None for the paper model.
    compression
        Bag compression: ``none`` or ``zstd``.
    alpha_limit_rad
        The plant's alpha safety limit, rad (0 disables; None keeps the plant's parameter).
    loop
        Layout, executor, tick source, QoS, SCHED_FIFO and inference backend.
    stats_json
        Where to write the loop statistics as JSON, or None.
    """

    controller: str
    scenario: str
    mode: str
    out: str | Path
    duration_s: float | None = None
    params_file: str | Path | None = None
    scenarios_file: str | Path | None = None
    model_file: str | Path | None = None
    compression: str = "none"
    alpha_limit_rad: float | None = None
    loop: LoopOptions = field(default_factory=LoopOptions)
    stats_json: str | Path | None = None

    def resolve(self) -> HilPlan:
        """Check every input and load what the run needs; nothing has started yet.

        Raises
        ------
        HilError, PolicyError, ScenarioError, ModelFileError, ParameterError
            An unknown loop option or mode, an existing ``out``, a controller that does not
            resolve or whose ONNX file does not match its sidecar, an unknown scenario, a bad
            model file, a duration without a sample, or a bad parameter file.
        """
        self.loop.check()
        if self.mode not in MODES:
            raise HilError(f"mode must be one of {MODES}, got {self.mode!r}")
        out = Path(self.out)
        if out.exists():
            raise HilError(f"{out}: already exists; choose a new bag directory")
        sidecar_path = resolve_controller(self.controller)
        sidecar = OnnxPolicy(sidecar_path).sidecar  # checks the ONNX file against its sidecar
        scenario = load_scenario(self.scenario, self.scenarios_file)
        model_path = str(self.model_file or paper_model_path())
        model = load_model_file(model_path)
        duration = scenario.duration_s if self.duration_s is None else float(self.duration_s)
        n_samples = int(round(duration / model.dt))
        if n_samples < 1:
            raise HilError(f"duration {duration} s holds no sample of {model.dt} s")
        files = self.loop.apply(read_node_parameters(self.params_file))
        return HilPlan(
            request=self, out=out, sidecar_path=sidecar_path, sidecar=sidecar,
            scenario=scenario, model_path=model_path, model=model, duration_s=duration,
            n_samples=n_samples, files=files,
        )


@dataclass(frozen=True)
class HilPlan:
    """A checked :class:`HilRequest` with what it names loaded.

    Attributes
    ----------
    request
        The request.
    out
        The bag directory to create.
    sidecar_path, sidecar
        The controller's sidecar file and its content (its ONNX file matches it).
    scenario
        The reference scenario.
    model_path, model
        The plant model file and the model (its ``dt`` is the sample period, s).
    duration_s
        Run length, s.
    n_samples
        Samples in the run (at least 1).
    files
        ``{node: parameters}`` from the parameter file, with the loop options applied.
    """

    request: HilRequest
    out: Path
    sidecar_path: Path
    sidecar: Sidecar
    scenario: Scenario
    model_path: str
    model: PlantModel
    duration_s: float
    n_samples: int
    files: NodeFiles

    @property
    def mode(self) -> str:
        """``lockstep`` or ``realtime``."""
        return self.request.mode

    @property
    def lockstep(self) -> bool:
        """Whether the run is in lock-step."""
        return self.request.mode == MODE_LOCKSTEP

    @property
    def loop(self) -> LoopOptions:
        """The loop options."""
        return self.request.loop

    @property
    def preview_s(self) -> float:
        """The reference preview the controller needs, s: its regressor's lead in samples."""
        return self.sidecar.regressor.max_lead * self.model.dt

    def describe(self) -> str:
        """``controller/scenario mode for D s -> bag``, the line ``rfl hil`` starts with."""
        return (f"running {self.sidecar.name}/{self.scenario.name} {self.mode} for "
                f"{self.duration_s:g} s -> {self.out}")

    def summary_fields(self) -> dict[str, Any]:
        """The run's identity as :class:`~rfl_msgs_tools.hil.summary.HilSummary` names it."""
        return {"bag": str(self.out), "controller": self.sidecar.name,
                "scenario": self.scenario.name, "mode": self.mode}
