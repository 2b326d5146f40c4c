"""Robust closed-loop training: the specialized loss over sampled plants, plus a margin bound.

The recipe's ``robust`` section turns :func:`~rfl_inverse_controller.training.specialized.
train_specialized` into domain-randomised training over a plant profile (docs/profiles.md):

- **rows**: every training episode on the nominal plant (scored with the recipe's loss, so the
  nominal goal stays the target), then every episode again on ``plants_per_episode`` plants
  drawn from the profile, then the ``corner_pairs`` episodes on every corner of the profile
  (scored with the ``robust.loss`` overrides, a looser settling target). All rows step
  together in one :func:`~rfl_inverse_controller.training.rollout.rollout` over
  :class:`~rfl_inverse_controller.training.rollout.RolloutPlants`;
- **loss**: ``nominal + robust.weight x perturbed + margins.weight x``
  :class:`~rfl_inverse_controller.training.margin_penalty.MarginPenalty` (the nominal loop's
  distance to the critical point, which bounds its gain and phase margins);
- **score** of a round (:func:`robust_score`): the exported network on the three scenarios on
  the nominal plant (goal points), its nominal margins, and every corner of the profile
  (acceptance criteria, plateaus within the robust goal); the best round is kept.

The plants of the rows and of the score are drawn once, from ``robust.seed``: the loss is a
fixed function of the weights, as L-BFGS needs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.loop.batched import scenarios_metrics
from rfl_inverse_controller.loop.linearise import build_linear_loop
from rfl_inverse_controller.loop.margins import loop_margins
from rfl_inverse_controller.policy.batch import BatchPolicy
from rfl_inverse_controller.policy.jacobian import controller_jacobian
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_inverse_controller.training.margin_penalty import operating_regressors
from rfl_inverse_controller.training.rollout import (
    Episodes,
    RolloutPlants,
    initial_state,
)
from rfl_plant_sim.plant.model import PlantModel
from rfl_plant_sim.plant.profile import PlantProfile, load_profile
from rfl_reference.scenarios import PAPER_SCENARIOS
from rfl_reference.tracking.criteria import MARGIN_GOAL, ROBUST_GOAL

__all__ = ["RobustRows", "build_rows", "margin_check", "robust_score", "rollout_plants"]

FloatArray = NDArray[np.float64]


def rollout_plants(profiles: Sequence[PlantProfile], model: PlantModel, samples: int,
                   rng: np.random.Generator, quantization_as_noise: bool = False
                   ) -> RolloutPlants:
    """The :class:`RolloutPlants` of concrete profiles on ``model``, noise drawn from ``rng``.

    With ``quantization_as_noise`` the encoders' rounding is replaced by its additive model,
    a fixed uniform error in ``±q/2`` per sample: rounding makes the loss piecewise constant
    in the weights, and L-BFGS's line search then stalls (measured: no progress after four
    rounds), while the additive error keeps it smooth and the controller still sees an
    error of the size the encoders make.
    """
    specs = [p.plant_spec(model) for p in profiles]
    noise_std = np.array([[s.theta_noise_std_deg, s.alpha_noise_std_deg] for s in specs])
    quantization = np.array([[s.theta_quantization_deg, s.alpha_quantization_deg]
                             for s in specs], dtype=np.float64)
    noise = None
    if np.any(noise_std > 0):
        noise = rng.standard_normal((len(specs), samples, 2)) * noise_std[:, None, :]
    if quantization_as_noise and np.any(quantization > 0):
        rounding = rng.uniform(-0.5, 0.5, (len(specs), samples, 2)) * quantization[:, None, :]
        noise = rounding if noise is None else noise + rounding
        quantization = np.zeros_like(quantization)
    return RolloutPlants(
        models=tuple(s.model for s in specs),
        saturation_v=np.array([s.saturation_v for s in specs], dtype=np.float64),
        deadzone_v=np.array([s.deadzone_v for s in specs], dtype=np.float64),
        coulomb_friction_v=np.array([s.coulomb_friction_v for s in specs], dtype=np.float64),
        viscous_friction_v_per_deg_s=np.array(
            [s.viscous_friction_v_per_deg_s for s in specs], dtype=np.float64),
        input_delay_samples=np.array([s.input_delay_samples for s in specs], dtype=np.int64),
        measurement_delay_samples=np.array([s.measurement_delay_samples for s in specs],
                                           dtype=np.int64),
        quantization_deg=quantization,
        noise_deg=noise,
    )


@dataclass(frozen=True)
class RobustRows:
    """The rows of one robust rollout: the nominal episodes first, then the perturbed ones.

    ``plants`` has ``nominal.R.shape[0] + perturbed.R.shape[0]`` rows; ``x0``, ``u0`` the rest
    state and voltage of each row on its own plant.
    """

    plants: RolloutPlants
    nominal: Episodes
    perturbed: Episodes
    x0: FloatArray
    u0: FloatArray


def _take(ep: Episodes, pairs: Sequence[tuple[float, float]], lead: int) -> Episodes:
    """Episodes of ``pairs`` shaped as ``ep`` (same step sample and length)."""
    p = np.asarray(pairs, dtype=np.float64).reshape(-1, 2)
    R = np.empty((p.shape[0], ep.n + lead))
    R[:, : ep.k_step] = p[:, :1]
    R[:, ep.k_step:] = p[:, 1:]
    return Episodes(p[:, 0].copy(), p[:, 1].copy(), R, ep.k_step, ep.n)


def build_rows(model: PlantModel, robust: Mapping[str, Any], train_ep: Episodes,
               lead: int) -> RobustRows:
    """The rows of the module docstring, drawn from ``robust.seed``."""
    rng = np.random.default_rng(int(robust["seed"]))
    profile = load_profile(str(robust["profile"]))
    nominal_profile = load_profile("nominal")
    pairs = list(zip(train_ep.r0.tolist(), train_ep.r1.tolist()))
    drawn = [profile.sample(rng) for _ in range(int(robust["plants_per_episode"]) * len(pairs))]
    corner_pairs = [tuple(map(float, p)) for p in robust.get("corner_pairs_deg", [])]
    corners = profile.corners() if corner_pairs else []
    perturbed_pairs = pairs * int(robust["plants_per_episode"]) + corner_pairs * len(corners)
    perturbed_profiles = drawn + [c for c in corners for _ in corner_pairs]
    perturbed = _take(train_ep, perturbed_pairs, lead)
    profiles = [nominal_profile] * len(pairs) + perturbed_profiles
    plants = rollout_plants(profiles, model, train_ep.n, rng, quantization_as_noise=True)
    x0 = np.empty((len(profiles), model.order))
    u0 = np.empty(len(profiles))
    r0 = np.concatenate([train_ep.r0, perturbed.r0])
    for i, plant_model in enumerate(plants.models):
        x0[i : i + 1], u0[i : i + 1] = initial_state(plant_model, r0[i : i + 1])
    return RobustRows(plants, train_ep, perturbed, x0, u0)


def margin_check(policy: Any, spec: RegressorSpec, model: PlantModel,
                 levels_deg: Sequence[float]) -> dict[str, Any]:
    """The exported controller's nominal margins at rest on each level, the smallest of each.

    ``gain_margin_db`` (None: unbounded), ``phase_margin_deg``, ``stability_margin`` and
    ``meets``: at least :data:`MARGIN_GOAL` at every level.
    """
    worst: dict[str, Any] = {"gain_margin_db": None, "phase_margin_deg": None,
                             "stability_margin": None}
    meets = True
    for phi in operating_regressors(model, spec, levels_deg):
        J, _method, _check = controller_jacobian(policy, phi)
        m = loop_margins(build_linear_loop(model, spec, J))
        gm, pm = m["gain_margin_db"], m["phase_margin_deg"]
        meets &= (gm is None or gm >= MARGIN_GOAL["gain_margin_db"]) and \
            pm is not None and pm >= MARGIN_GOAL["phase_margin_deg"]
        for key in worst:
            value = m[key]
            if value is not None and (worst[key] is None or value < worst[key]):
                worst[key] = value
    return {**worst, "meets": bool(meets)}


def robust_score(policy: Any, spec: RegressorSpec, model: PlantModel,
                 corners: Sequence[PlantProfile],
                 scenarios: Sequence[str] = PAPER_SCENARIOS) -> dict[str, Any]:
    """The exported controller on every corner plant, all ``scenarios`` (one batched loop).

    Returns ``criteria_met`` (corner x scenario runs meeting the acceptance criteria),
    ``plateaus_in_goal`` (plateaus within :data:`ROBUST_GOAL`'s settling and overshoot),
    ``plateaus`` (their number) and ``worst_settling_s`` (None: a plateau never settles).
    """
    batch = BatchPolicy(policy.onnx_path)
    specs = [c.plant_spec(model) for c in corners]
    met = in_goal = plateaus = 0
    worst = 0.0
    for runs in scenarios_metrics(batch, spec, specs, scenarios, model.dt).values():
        for m in runs:
            met += bool(m.meets_criteria["all"])
            for step in m.steps:
                plateaus += 1
                ts = step.settling_time_s
                ok = ts is not None and ts <= ROBUST_GOAL["settling_time_s"] and \
                    step.overshoot_pct <= ROBUST_GOAL["overshoot_pct"]
                in_goal += ok
                worst = float("inf") if ts is None else max(worst, ts)
    return {"criteria_met": met, "runs": len(specs) * len(scenarios),
            "plateaus_in_goal": in_goal, "plateaus": plateaus,
            "worst_settling_s": None if worst == float("inf") else worst}
