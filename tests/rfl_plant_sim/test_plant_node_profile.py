"""The plant node builds its plant from a profile and a seed, as ``rfl sim`` does."""

from __future__ import annotations

import math

import numpy as np
import pytest
from std_msgs.msg import Float64

from rfl_plant_sim.common.cdr import parse_joint_state
from rfl_plant_sim.plant.profile import ProfileError, load_profile

pytestmark = pytest.mark.graph  # builds rclpy nodes (no DDS traffic is needed)


def make_plant(context, **params):
    from rclpy.parameter import Parameter

    from rfl_plant_sim.plant_node import PlantNode

    defaults = {"autostart": False, "mode": "lockstep", "stats_period_s": 0.0}
    overrides = [Parameter(k, value=v) for k, v in {**defaults, **params}.items()]
    plant = PlantNode(context=context, parameter_overrides=overrides)
    positions: list[list[float]] = []
    plant.pub_state.publish = (  # type: ignore[method-assign]
        lambda data: positions.append(list(parse_joint_state(data).position)))
    plant.positions = positions  # type: ignore[attr-defined]
    return plant


def test_default_is_the_nominal_plant_with_a_fresh_seed(context) -> None:
    plant = make_plant(context)
    try:
        assert plant.profile.name == "nominal" and not plant.sim.spec.has_effects
        assert plant.profile_seed >= 0 and plant.sim.spec.noise_seed == plant.profile_seed
    finally:
        plant.destroy_node()


def test_realistic_profile_quantises_theta(context) -> None:
    plant = make_plant(context, profile="realistic", profile_seed=4)
    try:
        q = 360 / 4096
        assert plant.sim.spec.theta_quantization_deg == q and plant.sim.saturation_v == 10.0
        plant.start()
        for _ in range(200):
            plant._on_voltage(Float64(data=3.0))
        theta_deg = math.degrees(plant.positions[-1][0])
        assert theta_deg != 0.0 and abs(theta_deg / q - round(theta_deg / q)) < 1e-6
    finally:
        plant.destroy_node()


def test_random_profile_draws_the_plant_of_its_seed(context) -> None:
    plant = make_plant(context, profile="uncertain", profile_seed=3)
    try:
        u = load_profile("uncertain")
        concrete, spec = u.realise(u.load_model(), 3)
        assert plant.profile == concrete and not plant.profile.is_random
        np.testing.assert_array_equal(plant.sim.model.A, spec.model.A)
        assert plant.sim.spec.input_delay_samples == spec.input_delay_samples
        assert plant.sim.spec.noise_seed == 3
    finally:
        plant.destroy_node()


def test_a_bad_profile_is_one_line(context, tmp_path) -> None:
    with pytest.raises(ProfileError, match="realistc: not a shipped profile"):
        make_plant(context, profile="realistc")
    bad = tmp_path / "bad.yaml"
    bad.write_text("actuator:\n  deadzone_v: -1\n")
    with pytest.raises(ProfileError, match="actuator.deadzone_v"):
        make_plant(context, profile=str(bad))


def test_a_profile_of_modal_parameters_draws_the_plant_of_its_seed(context, tmp_path) -> None:
    """A profile written from data (a normal over modal parameters) builds the node's plant."""
    from rfl_plant_sim.plant.parametric import ModalNormal, ModalParameters
    from rfl_plant_sim.plant.profile import ModelSection, PlantProfile, save_profile

    mean = ModalParameters(("real", "pair", "real"),
                           (-0.0744, -7.86, 22.5, -34.1, 1.52, 1.34, 0.60, -3.04, 0.001, -2.73,
                            0.89, 2.51), 0.002, "euler")
    cov = np.diag(np.abs(mean.values) * 1e-3 + 1e-6) ** 2
    path = save_profile(PlantProfile("rig", model=ModelSection(parameters=ModalNormal(
        mean, tuple(map(tuple, cov)), 0.99))), tmp_path / "rig.yaml")
    plant = make_plant(context, profile=str(path), profile_seed=5)
    try:
        prof = load_profile(path)
        concrete, spec = prof.realise(prof.load_model(), 5)
        assert plant.profile == concrete and concrete.model.parameters != prof.model.parameters
        np.testing.assert_array_equal(plant.sim.model.A, spec.model.A)
        np.testing.assert_array_equal(plant.sim.model.C, spec.model.C)
        assert not np.allclose(plant.sim.model.A, prof.load_model().A)  # drawn, not the mean
    finally:
        plant.destroy_node()
