"""BatchPolicy: the exported controller on (P, L) blocks, with and without torch."""

from __future__ import annotations

import numpy as np
import pytest

from rfl_inverse_controller.policy.batch import BatchPolicy
from rfl_inverse_controller.policy.exported import load_policy

TOLERANCE_V = 1e-9  # as the numpy evaluator's load-time check against onnxruntime


@pytest.mark.parametrize("controller", ["lqr", "P50", "S200", "C4"])
def test_batch_equals_onnxruntime_row_by_row(controller: str) -> None:
    policy = load_policy(controller)
    batch = BatchPolicy(policy.onnx_path)
    phi = np.random.default_rng(0).normal(0.0, 10.0, size=(40, len(policy.sidecar.regressor)))
    want = np.array([float(policy(row)) for row in phi])
    np.testing.assert_allclose(batch(phi), want, rtol=0, atol=TOLERANCE_V)
    np.testing.assert_allclose(batch._numpy(phi), want, rtol=0, atol=TOLERANCE_V)


@pytest.mark.parametrize("controller", ["lqr", "S200"])
def test_a_result_outlives_the_next_call(controller: str) -> None:
    """The layers' buffers are reused per batch size; what a call returned is not one."""
    policy = load_policy(controller)
    batch = BatchPolicy(policy.onnx_path)
    rng = np.random.default_rng(1)
    width = len(policy.sidecar.regressor)
    first_phi, second_phi = rng.normal(0.0, 10.0, (2, 16, width))
    first = batch(first_phi)
    kept = first.copy()
    second = batch(second_phi)
    np.testing.assert_array_equal(first, kept)
    assert not np.array_equal(first, second)
    np.testing.assert_array_equal(batch(first_phi), kept)  # the same block, the same voltages
    assert batch(first_phi[:5]).shape == (5,)  # another batch size: buffers of its own
