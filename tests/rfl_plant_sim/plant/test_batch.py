"""BatchPlant follows the plant's stepping rule, written out here independently, to the bit.

PlantSimulator is a BatchPlant of one plant, so the reference below is the rule itself
(docs/conventions.md, Sample timing; docs/profiles.md, Stepping order), not the simulator: plain
Python lists for the delay lines, one plant at a time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rfl_plant_sim.plant.batch import FRICTION_SMOOTHING_DEG_S, BatchPlant, PlantSpec
from rfl_plant_sim.plant.model import load_model_file, paper_model_path


class ReferencePlant:
    """The stepping rule on one plant (the test's own implementation)."""

    def __init__(self, spec: PlantSpec) -> None:
        m = spec.model
        self.Ad, bd = m.discrete(spec.integrator or m.discretization)
        self.bd, self.A, self.b, self.C = bd[:, 0], m.A, m.B[:, 0], m.C
        self.x = np.zeros(m.order) if spec.initial_state is None else np.array(spec.initial_state)
        self.u_prev = 0.0  # published: the amplifier voltage applied over the last sample
        self.u_eff = 0.0  # what drove the state over the last sample
        self.amplifier: list[float] = []  # v(0), v(1), ...
        self.truth: list[tuple[np.ndarray, np.ndarray]] = []  # (y, ydot) of samples 0, 1, ...
        self.k = 0
        self.spec = spec
        self.rng = np.random.default_rng(spec.noise_seed)

    def _true(self) -> tuple[np.ndarray, np.ndarray]:
        return self.C @ self.x, self.C @ (self.A @ self.x + self.b * self.u_eff)

    def measure(self) -> tuple[float, float, float, float]:
        s = self.spec
        if len(self.truth) == self.k:
            self.truth.append(self._true())
        y, ydot = self.truth[max(self.k - s.measurement_delay_samples, 0)]
        std = (s.theta_noise_std_deg, s.alpha_noise_std_deg)
        if max(std) > 0:
            y = y + self.rng.normal(0.0, std[0] if std[0] == std[1] else np.array(std), size=2)
        q = (s.theta_quantization_deg, s.alpha_quantization_deg)
        y = np.array([np.round(v / qi) * qi if qi > 0 else v for v, qi in zip(y, q)])
        return y[0], y[1], ydot[0], ydot[1]

    def step(self, u: float) -> None:
        s = self.spec
        limit = s.saturation_v
        self.amplifier.append(min(max(u, -limit), limit) if math.isfinite(u) else 0.0)
        d = s.input_delay_samples
        v = self.amplifier[self.k - d] if self.k >= d else 0.0
        w = 0.0 if abs(v) <= s.deadzone_v else v - s.deadzone_v * np.sign(v)
        if s.coulomb_friction_v or s.viscous_friction_v_per_deg_s:
            rate = self._true()[1][0]
            w = (w - s.coulomb_friction_v * np.tanh(rate / FRICTION_SMOOTHING_DEG_S)
                 - s.viscous_friction_v_per_deg_s * rate)
        self.x = self.Ad @ self.x + self.bd * w
        self.u_prev, self.u_eff = v, w
        self.k += 1


@pytest.fixture(scope="module")
def model():
    return load_model_file(paper_model_path())


def _specs(model):
    faster = model.__class__(**{**model.__dict__, "A": model.A * 1.1})
    return [
        PlantSpec(model),
        PlantSpec(model, saturation_v=5.0, theta_noise_std_deg=0.02, alpha_noise_std_deg=0.02,
                  noise_seed=3),
        PlantSpec(faster, theta_quantization_deg=360 / 4096, alpha_quantization_deg=360 / 4096,
                  integrator="zoh"),
        PlantSpec(model, theta_noise_std_deg=0.01, alpha_noise_std_deg=0.01, noise_seed=4,
                  theta_quantization_deg=0.01, alpha_quantization_deg=0.01,
                  initial_state=np.array([0.1, -0.2, 0.05, 0.0])),
    ]


def _effects(model):
    """Each effect alone, then all of them together on one plant."""
    return [
        PlantSpec(model, deadzone_v=0.4),
        PlantSpec(model, coulomb_friction_v=0.3),
        PlantSpec(model, viscous_friction_v_per_deg_s=0.002),
        PlantSpec(model, input_delay_samples=3),
        PlantSpec(model, measurement_delay_samples=2, theta_noise_std_deg=0.01,
                  alpha_noise_std_deg=0.01, noise_seed=8),
        PlantSpec(model, theta_noise_std_deg=0.02, alpha_noise_std_deg=0.05, noise_seed=5),
        PlantSpec(model, theta_quantization_deg=360 / 4096, alpha_quantization_deg=0.0),
        PlantSpec(model, 6.0, np.array([0.05, 0.1, -0.02, 0.03]), integrator="zoh",
                  deadzone_v=0.2, coulomb_friction_v=0.3, viscous_friction_v_per_deg_s=0.001,
                  input_delay_samples=2, measurement_delay_samples=1,
                  theta_quantization_deg=360 / 4096, alpha_quantization_deg=0.0005,
                  theta_noise_std_deg=0.01, alpha_noise_std_deg=0.03, noise_seed=11),
    ]


def _run_against_reference(specs, samples: int = 4000) -> BatchPlant:
    batch = BatchPlant(specs)
    serial = [ReferencePlant(s) for s in specs]
    commands = np.random.default_rng(0).normal(0.0, 8.0, size=(samples, len(specs)))
    commands[100, -1] = np.nan  # a non-finite command applies 0 V
    for u in commands:
        y, ydot = batch.measure()
        for i, ref in enumerate(serial):
            assert (y[i, 0], y[i, 1], ydot[i, 0], ydot[i, 1]) == ref.measure(), (i, batch.k)
            assert batch.u_prev_v[i] == ref.u_prev
            ref.step(float(u[i]))
        batch.step(u)
    assert batch.k == samples
    assert batch.non_finite_commands[-1] == 1
    assert np.all(batch.saturated_commands > 0)
    return batch


@pytest.mark.parametrize("single", [False, True])
def test_batch_follows_the_rule_bit_for_bit(model, single: bool) -> None:
    _run_against_reference(_specs(model)[:1] if single else _specs(model), 5000)


@pytest.mark.parametrize("which", range(8))
def test_each_effect_alone_follows_the_rule(model, which: int) -> None:
    """One plant (the scalar path) with one effect, or all of them (the last)."""
    _run_against_reference([_effects(model)[which]])


def test_a_batch_of_every_effect_follows_the_rule(model) -> None:
    _run_against_reference(_specs(model) + _effects(model))


def test_a_batch_where_every_plant_is_noisy_and_quantised_follows_the_rule(model) -> None:
    """The whole-batch paths of noise and quantisation (no plant left out), with and
    without the other effects.
    """
    sensors = {"theta_quantization_deg": 360 / 4096, "alpha_quantization_deg": 0.0005,
               "theta_noise_std_deg": 0.01, "alpha_noise_std_deg": 0.03}
    specs = [PlantSpec(model, noise_seed=i, **sensors) for i in range(3)]
    _run_against_reference(specs)
    _run_against_reference(specs + [PlantSpec(model, noise_seed=9, input_delay_samples=2,
                                              **sensors)])


def test_batch_equals_its_plants_one_by_one(model) -> None:
    specs = _specs(model) + _effects(model)
    batch = BatchPlant(specs)
    singles = [BatchPlant([s]) for s in specs]
    commands = np.random.default_rng(1).normal(0.0, 6.0, size=(2000, len(specs)))
    for u in commands:
        y, ydot = batch.measure()
        applied = batch.step(u)
        for i, one in enumerate(singles):
            y1, ydot1 = one.measure()
            assert np.array_equal(y[i], y1[0]) and np.array_equal(ydot[i], ydot1[0])
            assert one.step_one(float(u[i])) == applied[i]
            assert np.array_equal(batch.x[i], one.x[0])


def test_delays_shift_by_whole_samples(model) -> None:
    """Input delay 2: 0 V over samples 0-1, then v(0); measurement delay 2: sample 0 three
    times, then sample 1.
    """
    delayed = BatchPlant([PlantSpec(model, input_delay_samples=2)])
    assert [delayed.step_one(v) for v in (1.0, 2.0, 3.0, 4.0)] == [0.0, 0.0, 1.0, 2.0]
    assert delayed.u_prev_v[0] == 2.0
    late = BatchPlant([PlantSpec(model, measurement_delay_samples=2)])
    exact = BatchPlant([PlantSpec(model)])
    truth, seen = [], []
    for _ in range(4):
        truth.append(exact.measure()[0][0].copy())
        seen.append(late.measure()[0][0].copy())
        exact.step_one(5.0)
        late.step_one(5.0)
    np.testing.assert_array_equal(seen, [truth[0], truth[0], truth[0], truth[1]])


def test_deadzone_and_friction(model) -> None:
    plant = BatchPlant([PlantSpec(model, deadzone_v=0.5)])
    plant.step_one(0.4)
    np.testing.assert_array_equal(plant.x, np.zeros((1, 4)))  # within the deadzone
    assert plant.u_prev_v[0] == 0.4  # the amplifier's voltage is what the plant publishes
    moving = BatchPlant([PlantSpec(model, coulomb_friction_v=0.3)])
    free = BatchPlant([PlantSpec(model)])
    for _ in range(200):
        moving.step_one(2.0)
        free.step_one(2.0)
    assert 0 < moving.measure()[0][0, 0] < free.measure()[0][0, 0]  # friction slows the base


def test_equal_channel_noise_draws_what_one_std_drew(model) -> None:
    plant = BatchPlant([PlantSpec(model, theta_noise_std_deg=0.1, alpha_noise_std_deg=0.1,
                                  noise_seed=7)])
    expected = np.random.default_rng(7).normal(0.0, 0.1, size=(5, 2))
    got = np.array([plant.measure()[0][0] for _ in range(5)])
    np.testing.assert_array_equal(got, expected)  # the state is zero: y is the noise


def test_reset_replays_the_same_noise(model) -> None:
    batch = BatchPlant(_specs(model) + _effects(model))
    first = []
    for _ in range(3):
        first.append(batch.measure()[0].copy())
        batch.step(np.full(batch.size, 3.0))
    batch.reset()
    again = []
    for _ in range(3):
        again.append(batch.measure()[0].copy())
        batch.step(np.full(batch.size, 3.0))
    np.testing.assert_array_equal(np.array(first), np.array(again))


def test_saturation_and_non_finite_commands(model) -> None:
    batch = BatchPlant([PlantSpec(model, saturation_v=2.0), PlantSpec(model)])
    np.testing.assert_array_equal(batch.step(np.array([5.0, -np.inf])), [2.0, 0.0])
    np.testing.assert_array_equal(batch.u_prev_v, [2.0, 0.0])


@pytest.mark.parametrize("bad, pattern", [
    ({"saturation_v": 0.0}, "plant 0: saturation_v must be positive"),
    ({"theta_noise_std_deg": -1.0}, "plant 0: theta_noise_std_deg must be >= 0"),
    ({"deadzone_v": math.nan}, "plant 0: deadzone_v must be >= 0"),
    ({"input_delay_samples": 1.5}, "plant 0: input_delay_samples must be a whole number"),
    ({"measurement_delay_samples": -1}, "plant 0: measurement_delay_samples must be a whole"),
    ({"initial_state": np.zeros(3)}, "plant 0: initial_state must hold 4"),
])
def test_bad_settings_name_the_field(model, bad, pattern) -> None:
    with pytest.raises(ValueError, match=pattern):
        BatchPlant([PlantSpec(model, **bad)])


def test_one_order_and_dt(model) -> None:
    other = model.__class__(**{**model.__dict__, "dt": 0.001})
    with pytest.raises(ValueError, match="one order and one dt"):
        BatchPlant([PlantSpec(model), PlantSpec(other)])
