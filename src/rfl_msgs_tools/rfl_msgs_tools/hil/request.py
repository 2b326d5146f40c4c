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
from rfl_msgs_tools.hil.external import ExternalController
from rfl_msgs_tools.hil.namespace import check_namespace
from rfl_msgs_tools.hil.node_parameters import PLANT, NodeFiles, node_settings, read_node_parameters
from rfl_msgs_tools.hil.options import MODE_LOCKSTEP, MODES, LoopOptions
from rfl_msgs_tools.hil.preview import check_preview
from rfl_plant_sim.common.bounds import MAX_PORT, check_seed, sample_count
from rfl_plant_sim.common.files import check_output_path
from rfl_plant_sim.plant.model import PlantModel, paper_model_path
from rfl_plant_sim.plant.profile import PlantProfile, load_profile
from rfl_reference.scenarios import Scenario, load_scenario

__all__ = ["MAX_PORT", "HilPlan", "HilRequest"]

#: The largest TCP port (the live view's).


@dataclass(frozen=True)
class HilRequest:
    """Every input of one ``rfl hil`` run.

    Attributes
    ----------
    controller
        Shipped controller name (``lqr``, ``C5`` ...) or path of its sidecar ``.json``; with
        ``external``, the outside controller's name (it names the run).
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
    external
        None: ``rfl hil``'s controller node runs ``controller``. Else no controller node runs
        and an outside node closes the loop (:mod:`rfl_msgs_tools.hil.external`).
    preview_s
        Reference preview, s; None for what the controller's sidecar needs (0 for an outside
        controller).
    namespace
        ROS namespace of every node of the run (``/rig1``), ``""`` for none
        (:mod:`rfl_msgs_tools.hil.namespace`).
    profile
        Plant profile, a shipped name or a path (docs/profiles.md); None keeps the plant's
        parameter (``nominal`` unless the parameter file sets it).
    profile_seed
        The plant's ``profile_seed`` (noise, and the plant drawn from a random profile); None
        keeps the plant's parameter (a fresh seed unless the parameter file sets it).
    record_topics
        More topics the recorder records (its ``extra_topics``; docs/bags.md).
    managed
        Whether ``rfl hil`` drives the lifecycle of the plant and the controller
        (:mod:`rfl_msgs_tools.hil.lifecycle`); False: they configure and activate themselves.
    live_port
        None: no live view. Else the TCP port of the live view's Foxglove server (0: any free
        port), which runs next to the graph (``rfl_msgs_tools.live_view_node``,
        docs/live_view.md).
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
    external: ExternalController | None = None
    preview_s: float | None = None
    namespace: str = ""
    profile: str | Path | None = None
    profile_seed: int | None = None
    record_topics: tuple[str, ...] = ()
    managed: bool = False
    live_port: int | None = None

    def resolve(self) -> HilPlan:
        """Check every input and load what the run needs; nothing has started yet.

        Raises
        ------
        HilError, PolicyError, ScenarioError, ModelFileError, ParameterError
            An unknown loop option or mode, an existing ``out``, a controller that does not
            resolve or whose ONNX file does not match its sidecar, an unknown scenario, a bad
            model file or plant profile, a duration without a sample or beyond
            :data:`~rfl_plant_sim.common.bounds.MAX_DURATION_S`, a bad parameter file, a bad
            namespace, a live view port beyond 0..65535, a negative preview, one shorter than
            the controller's or longer than the reference queue
            (:func:`~rfl_msgs_tools.hil.preview.check_preview`), an ``out`` that is a dangling
            symlink, or a bad outside controller command.
        """
        self.loop.check()
        if self.mode not in MODES:
            raise HilError(f"mode must be one of {MODES}, got {self.mode!r}")
        namespace = check_namespace(self.namespace)
        out = check_output_path(self.out, "bag directory", HilError)
        if out.exists():
            raise HilError(f"{out}: already exists; choose a new bag directory")
        if self.live_port is not None and not 0 <= int(self.live_port) <= MAX_PORT:
            raise HilError(f"live view port must be in 0..{MAX_PORT}, got {self.live_port}")
        if self.preview_s is not None and not float(self.preview_s) >= 0:
            raise HilError(f"preview must be >= 0 s, got {self.preview_s}")
        sidecar_path: Path | None = None
        sidecar: Sidecar | None = None
        if self.external is None:
            sidecar_path = resolve_controller(self.controller)
            sidecar = OnnxPolicy(sidecar_path).sidecar  # checks the ONNX file against it
        else:
            self.external.check()
        scenario = load_scenario(self.scenario, self.scenarios_file)
        files = self.loop.apply(read_node_parameters(self.params_file))
        named = self.profile
        if named is None:  # the plant's parameter: the file's, else its default
            named = node_settings(PLANT, {}, files).get("profile", "nominal")
        profile = load_profile(str(named))
        model = profile.load_model(self.model_file)
        # what the bag's metadata names as the model: a profile of modal parameters is its own
        own = profile.source if profile.model.parameters is not None else profile.model.file
        model_path = str(self.model_file or own or paper_model_path())
        duration = scenario.duration_s if self.duration_s is None else self.duration_s
        # a graph run streams to its bag: bounded by MAX_DURATION_S, not by a sample count
        n_samples = sample_count("duration", duration, model.dt, HilError, max_samples=None)
        duration = float(duration)
        if self.profile_seed is not None:
            check_seed("profile seed", self.profile_seed, HilError)
        plan = HilPlan(
            request=self, out=out, sidecar_path=sidecar_path, sidecar=sidecar,
            scenario=scenario, model_path=model_path, model=model, duration_s=duration,
            n_samples=n_samples, files=files, namespace=namespace, profile=profile,
        )
        check_preview(plan.preview_s, model.dt, sidecar, sidecar_path)
        return plan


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
        The controller's sidecar file and its content (its ONNX file matches it); None for
        an outside controller.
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
    namespace
        The run's ROS namespace, absolute (``/rig1``), ``""`` for none.
    profile
        The plant profile the plant node will load (as loaded: a random one is drawn by the
        node, from its ``profile_seed``).
    """

    request: HilRequest
    out: Path
    sidecar_path: Path | None
    sidecar: Sidecar | None
    scenario: Scenario
    model_path: str
    model: PlantModel
    duration_s: float
    n_samples: int
    files: NodeFiles
    namespace: str = ""
    profile: PlantProfile | None = None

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
    def external(self) -> ExternalController | None:
        """The outside controller, or None when ``rfl hil``'s controller node runs."""
        return self.request.external

    @property
    def controller_name(self) -> str:
        """The controller's name: its sidecar's, or the outside controller's."""
        return self.sidecar.name if self.sidecar is not None else self.request.controller

    @property
    def preview_s(self) -> float:
        """The reference preview, s: the request's, else the controller's regressor's lead in
        samples (0 for an outside controller).
        """
        if self.request.preview_s is not None:
            return float(self.request.preview_s)
        if self.sidecar is None:
            return 0.0
        return self.sidecar.regressor.max_lead * self.model.dt

    def describe(self) -> str:
        """``controller/scenario mode for D s -> bag``, the line ``rfl hil`` starts with."""
        where = f" in {self.namespace}" if self.namespace else ""
        return (f"running {self.controller_name}/{self.scenario.name} {self.mode}{where} for "
                f"{self.duration_s:g} s -> {self.out}")

    def summary_fields(self) -> dict[str, Any]:
        """The run's identity as :class:`~rfl_msgs_tools.hil.summary.HilSummary` names it."""
        return {"bag": str(self.out), "controller": self.controller_name,
                "scenario": self.scenario.name, "mode": self.mode}
