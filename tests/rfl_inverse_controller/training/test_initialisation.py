"""Tests of rfl_inverse_controller.training.initialisation: Nguyen-Widrow and rands weights."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from rfl_inverse_controller.policy.mlp import ARCHITECTURES, MlpError
from rfl_inverse_controller.training.initialisation import (
    LOGSIG_ACTIVE_RANGE,
    NGUYEN_WIDROW_FACTOR,
    init_weights,
)

N_REGRESSOR = 11  # paper eq. (13)


@pytest.mark.parametrize("name", sorted(ARCHITECTURES))
def test_init_shapes_and_determinism(name: str) -> None:
    hidden = ARCHITECTURES[name]
    a = init_weights(N_REGRESSOR, hidden, np.random.default_rng(11))
    b = init_weights(N_REGRESSOR, hidden, np.random.default_rng(11))
    assert a.hidden == hidden
    assert a.activations == ("logsig",) * len(hidden) + ("linear",)
    for wa, wb in zip(a.weights, b.weights):
        assert_array_equal(wa, wb)
    # rands output layer: uniform in [-1, 1]
    assert np.all(np.abs(a.weights[-1]) <= 1.0) and abs(a.biases[-1][0]) <= 1.0


def test_init_nguyen_widrow_magnitudes() -> None:
    n_in, hidden = N_REGRESSOR, (20, 10)
    net = init_weights(n_in, hidden, np.random.default_rng(5))
    half = 0.5 * (LOGSIG_ACTIVE_RANGE[1] - LOGSIG_ACTIVE_RANGE[0])
    # layer 1, inputs in [-1, 1]: row norm = 4 * 0.7 * s^(1/r), biases 4*wMag*linspace*sign
    mag1 = NGUYEN_WIDROW_FACTOR * hidden[0] ** (1 / n_in)
    assert_allclose(np.linalg.norm(net.weights[0], axis=1), half * mag1, rtol=1e-13)
    expected_b1 = half * mag1 * np.linspace(-1, 1, hidden[0]) * np.sign(net.weights[0][:, 0])
    assert_allclose(net.biases[0], expected_b1, rtol=1e-13)
    # layer 2, inputs (logsig outputs) in [0, 1]: weights doubled, bias shifted by -W 1/2
    mag2 = NGUYEN_WIDROW_FACTOR * hidden[1] ** (1 / hidden[0])
    w2 = net.weights[1]
    assert_allclose(np.linalg.norm(w2, axis=1), 2 * half * mag2, rtol=1e-13)
    base_b2 = half * mag2 * np.linspace(-1, 1, hidden[1]) * np.sign(w2[:, 0])
    assert_allclose(net.biases[1], base_b2 - 0.5 * w2.sum(axis=1), rtol=1e-12, atol=1e-12)


def test_init_zero_weights_for_constant_inputs() -> None:
    lo = np.array([0.0, 1.0, -2.0])
    hi = np.array([1.0, 1.0, 2.0])
    net = init_weights(3, (5,), np.random.default_rng(0), input_min=lo, input_max=hi)
    assert_array_equal(net.weights[0][:, 1], 0.0)
    assert np.all(net.weights[0][:, [0, 2]] != 0.0)
    mag = NGUYEN_WIDROW_FACTOR * 5 ** (1 / 2)  # r = 2 varying inputs
    assert_allclose(np.linalg.norm(net.weights[0], axis=1), 4 * mag, rtol=1e-13)


@pytest.mark.parametrize(
    ("n_in", "hidden", "message"),
    [(0, (3,), "n_in"), (3, (0,), "hidden"), (3, (2.5,), "hidden")],
)
def test_init_rejects_bad_sizes(n_in: int, hidden: tuple[int, ...], message: str) -> None:
    with pytest.raises(MlpError, match=message):
        init_weights(n_in, hidden, np.random.default_rng(0))
