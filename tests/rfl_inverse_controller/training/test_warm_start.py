"""Warm starts from an exported controller: widening a network to a larger regressor."""

from __future__ import annotations

import numpy as np
import pytest

from rfl_inverse_controller.policy.exported import load_policy
from rfl_inverse_controller.training.specialized_recipe import SpecializedError
from rfl_inverse_controller.training.warm_start import weights_of_exported, widen_inputs


def test_widened_p50_computes_p50_and_learns_from_the_new_inputs() -> None:
    p50 = load_policy("P50")
    weights = weights_of_exported(p50.onnx_path)
    source = p50.regressor.labels
    target = ["theta_ref(k+0)", *source[:1], "theta_ref(k+200)", *source[1:]]
    half = [30.0] * len(target)
    wide = widen_inputs(weights, source, target, half)
    rng = np.random.default_rng(0)
    x = rng.uniform(-20.0, 20.0, (256, len(source)))
    x_wide = np.insert(x, [0, 1], rng.uniform(-20.0, 20.0, (256, 2)), axis=1)
    assert np.allclose(np.ravel(wide.forward(x_wide)), np.ravel(weights.forward(x)),
                       atol=1e-12)
    assert list(wide.input_max[[0, 2]]) == [30.0, 30.0]  # the new inputs' ranges
    assert np.all(wide.weights[0][:, [0, 2]] == 0.0)


def test_an_input_the_recipe_lacks_is_refused() -> None:
    p50 = load_policy("P50")
    weights = weights_of_exported(p50.onnx_path)
    labels = p50.regressor.labels
    with pytest.raises(SpecializedError, match="are not in the recipe's regressor"):
        widen_inputs(weights, labels, labels[1:], [1.0] * (len(labels) - 1))
