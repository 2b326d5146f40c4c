"""BatchPlant steps every plant as PlantSimulator steps one, to the last bit."""

from __future__ import annotations

import numpy as np
import pytest

from rfl_plant_sim.plant.batch import BatchPlant, PlantSpec
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator


@pytest.fixture(scope="module")
def model():
    return load_model_file(paper_model_path())


def _specs(model):
    faster = model.__class__(**{**model.__dict__, "A": model.A * 1.1})
    return [
        PlantSpec(model),
        PlantSpec(model, saturation_v=5.0, noise_std_deg=0.02, noise_seed=3),
        PlantSpec(faster, quantization_deg=360 / 4096, integrator="zoh"),
        PlantSpec(model, noise_std_deg=0.01, noise_seed=4, quantization_deg=0.01,
                  initial_state=np.array([0.1, -0.2, 0.05, 0.0])),
    ]


def test_batch_equals_serial_simulators_bit_for_bit(model) -> None:
    specs = _specs(model)
    batch = BatchPlant(specs)
    serial = [
        PlantSimulator(s.model, s.saturation_v, s.initial_state, s.noise_std_deg, s.noise_seed,
                       s.quantization_deg, s.integrator)
        for s in specs
    ]
    commands = np.random.default_rng(0).normal(0.0, 8.0, size=(5000, len(specs)))
    commands[100, 1] = np.nan  # a non-finite command applies 0 V in both
    for u in commands:
        y, ydot = batch.measure()
        for i, sim in enumerate(serial):
            theta, alpha, theta_rate, alpha_rate, u_prev = sim.measure_values()
            assert (y[i, 0], y[i, 1], ydot[i, 0], ydot[i, 1]) == (
                theta, alpha, theta_rate, alpha_rate)
            assert batch.u_prev_v[i] == u_prev
            sim.step(float(u[i]))
        batch.step(u)
    assert batch.k == 5000


def test_reset_replays_the_same_noise(model) -> None:
    batch = BatchPlant(_specs(model))
    first = [batch.measure()[0].copy() for _ in range(3)]
    batch.reset()
    again = [batch.measure()[0].copy() for _ in range(3)]
    np.testing.assert_array_equal(np.array(first), np.array(again))


def test_saturation_and_non_finite_commands(model) -> None:
    batch = BatchPlant([PlantSpec(model, saturation_v=2.0), PlantSpec(model)])
    np.testing.assert_array_equal(batch.step(np.array([5.0, -np.inf])), [2.0, 0.0])
    np.testing.assert_array_equal(batch.u_prev_v, [2.0, 0.0])


@pytest.mark.parametrize("bad, pattern", [
    ({"saturation_v": 0.0}, "saturation_v must be positive"),
    ({"noise_std_deg": -1.0}, "noise_std_deg must be >= 0"),
    ({"initial_state": np.zeros(3)}, "plant 0: initial_state must hold 4"),
])
def test_bad_settings_name_the_field(model, bad, pattern) -> None:
    with pytest.raises(ValueError, match=pattern):
        BatchPlant([PlantSpec(model, **bad)])


def test_one_order_and_dt(model) -> None:
    other = model.__class__(**{**model.__dict__, "dt": 0.001})
    with pytest.raises(ValueError, match="one order and one dt"):
        BatchPlant([PlantSpec(model), PlantSpec(other)])
