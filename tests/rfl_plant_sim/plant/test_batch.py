"""BatchPlant follows the plant's stepping rule, written out here independently, to the bit.

PlantSimulator is a BatchPlant of one plant, so the reference below is the rule itself
(docs/conventions.md, Sample timing), not the simulator.
"""

from __future__ import annotations

import numpy as np
import pytest

from rfl_plant_sim.plant.batch import BatchPlant, PlantSpec
from rfl_plant_sim.plant.model import load_model_file, paper_model_path


class ReferencePlant:
    """The stepping rule on one plant, in plain numpy (the test's own implementation)."""

    def __init__(self, spec: PlantSpec) -> None:
        m = spec.model
        self.Ad, bd = m.discrete(spec.integrator or m.discretization)
        self.bd, self.A, self.b, self.C = bd[:, 0], m.A, m.B[:, 0], m.C
        self.x = np.zeros(m.order) if spec.initial_state is None else np.array(spec.initial_state)
        self.u_prev = 0.0
        self.spec = spec
        self.rng = np.random.default_rng(spec.noise_seed)

    def measure(self) -> tuple[float, float, float, float]:
        y = self.C @ self.x
        ydot = self.C @ (self.A @ self.x + self.b * self.u_prev)
        if self.spec.noise_std_deg > 0:
            y = y + self.rng.normal(0.0, self.spec.noise_std_deg, size=2)
        if self.spec.quantization_deg > 0:
            y = np.round(y / self.spec.quantization_deg) * self.spec.quantization_deg
        return y[0], y[1], ydot[0], ydot[1]

    def step(self, u: float) -> None:
        limit = self.spec.saturation_v
        applied = min(max(u, -limit), limit) if np.isfinite(u) else 0.0
        self.x = self.Ad @ self.x + self.bd * applied
        self.u_prev = applied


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


@pytest.mark.parametrize("single", [False, True])
def test_batch_follows_the_rule_bit_for_bit(model, single: bool) -> None:
    specs = _specs(model)[:1] if single else _specs(model)
    batch = BatchPlant(specs)
    serial = [ReferencePlant(s) for s in specs]
    commands = np.random.default_rng(0).normal(0.0, 8.0, size=(5000, len(specs)))
    commands[100, -1] = np.nan  # a non-finite command applies 0 V
    for u in commands:
        y, ydot = batch.measure()
        for i, ref in enumerate(serial):
            assert (y[i, 0], y[i, 1], ydot[i, 0], ydot[i, 1]) == ref.measure()
            assert batch.u_prev_v[i] == ref.u_prev
            ref.step(float(u[i]))
        batch.step(u)
    assert batch.k == 5000
    assert batch.non_finite_commands[-1] == 1
    assert np.all(batch.saturated_commands > 0)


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
