"""One ``rfl sim`` run as data: the request, and the plan its one check makes of it.

As for ``rfl hil`` (``rfl_msgs_tools.hil.request``): :meth:`SimRequest.resolve` checks every
input and loads what the run needs before the closed loop starts; :meth:`SimPlan.run` runs it
(:func:`~rfl_inverse_controller.loop.simulate.simulate_closed_loop`, the graph's rule). No ROS,
no files written.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import OnnxPolicy, load_policy
from rfl_plant_sim.common.bounds import check_seed
from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.plant.batch import PlantSpec
from rfl_plant_sim.plant.profile import PlantProfile, load_profile, run_seed
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import Scenario, load_scenario

__all__ = ["SimPlan", "SimRequest"]


@dataclass(frozen=True)
class SimRequest:
    """Every input of one offline closed-loop run.

    Attributes
    ----------
    controller
        Shipped controller name (``lqr``, ``C5`` ...) or path of its sidecar ``.json``.
    scenario
        Reference scenario name (``step`` ...).
    duration_s
        Run length, s; None for the scenario's length.
    scenarios_file
        Scenario YAML, or None for the shipped scenarios.
    model_file
        Plant model YAML, or None for the profile's model (the paper model by default).
    profile
        Plant profile, a shipped name or a path (docs/profiles.md).
    profile_seed
        The seed of the plant drawn from a random profile and of its noise; None or negative
        for a fresh one (:func:`~rfl_plant_sim.plant.profile.run_seed`, as the plant node's).
    """

    controller: str | Path
    scenario: str
    duration_s: float | None = None
    scenarios_file: str | Path | None = None
    model_file: str | Path | None = None
    profile: str | Path = "nominal"
    profile_seed: int | None = None

    def resolve(self) -> SimPlan:
        """Check every input and load what the run needs; nothing has run yet.

        Raises
        ------
        PolicyError, ScenarioError, ModelFileError, ProfileError, LimitError
            A controller that does not resolve or whose ONNX file does not match its sidecar,
            an unknown scenario or a duration without a sample or beyond the samples a run
            held in memory may have, a bad model file or plant profile, a seed out of range.
        """
        policy = load_policy(self.controller)
        scenario = load_scenario(self.scenario, self.scenarios_file)
        profile = load_profile(str(self.profile))
        if self.profile_seed is not None and self.profile_seed >= 0:
            check_seed("profile seed", self.profile_seed)
        seed = run_seed(self.profile_seed)
        concrete, spec = profile.realise(profile.load_model(self.model_file), seed)
        n_samples = scenario.sample_count(spec.model.dt, self.duration_s)
        return SimPlan(request=self, policy=policy, scenario=scenario, profile=concrete,
                       spec=spec, seed=seed, n_samples=n_samples)


@dataclass(frozen=True)
class SimPlan:
    """A checked :class:`SimRequest` with what it names loaded.

    Attributes
    ----------
    request
        The request.
    policy
        The controller (its ONNX file matches its sidecar).
    scenario
        The reference scenario.
    profile
        The concrete plant profile (drawn from a random one with ``seed``).
    spec
        The plant's :class:`~rfl_plant_sim.plant.batch.PlantSpec` (its model's ``dt`` is the
        sample period, s).
    seed
        The run's profile seed (logged, so the run can be repeated).
    n_samples
        Samples in the run (at least 1).
    """

    request: SimRequest
    policy: OnnxPolicy
    scenario: Scenario
    profile: PlantProfile
    spec: PlantSpec
    seed: int
    n_samples: int

    @property
    def dt_s(self) -> float:
        """The sample period, s."""
        return float(self.spec.model.dt)

    def run(self) -> RunRecord:
        """The closed loop, offline: the graph's plant stepping, window and policy."""
        return simulate_closed_loop(PlantSimulator.from_spec(self.spec), self.policy,
                                    self.policy.regressor, self.scenario, self.request.duration_s)
