"""The regressor window: ordering (paper eq. 13), streaming == batch, preview."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from rfl_inverse_controller.policy.regressor import (
    PAPER_REGRESSOR,
    BatchRegressorWindow,
    RegressorError,
    RegressorSpec,
    RegressorWindow,
    build_regressor_matrix,
)

DT = 0.002


def test_paper_spec_is_eq13_in_order() -> None:
    assert PAPER_REGRESSOR.labels == [
        "theta_ref(k)", "theta(k-1)", "theta(k-2)", "alpha(k-1)", "alpha(k-2)",
        "theta_dot(k-1)", "theta_dot(k-2)", "alpha_dot(k-1)", "u(k-1)", "u(k-2)", "u(k-3)",
    ]
    assert PAPER_REGRESSOR.max_lag == 3 and PAPER_REGRESSOR.max_lead == 0


def _signals(n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {s: rng.normal(size=n) for s in
            ("theta", "alpha", "theta_dot", "alpha_dot", "u", "theta_ref")}


def _stream(spec: RegressorSpec, sig: dict[str, np.ndarray]) -> list[np.ndarray]:
    window = RegressorWindow(spec, DT)
    n = sig["theta"].size
    rows = []
    for k in range(n - spec.max_lead):
        window.push(
            sig["theta"][k], sig["alpha"][k], sig["theta_dot"][k], sig["alpha_dot"][k],
            sig["u"][k - 1] if k else 0.0, sig["theta_ref"][k : k + spec.max_lead + 1],
        )
        rows.append(window.vector())
    return rows


@pytest.mark.parametrize(
    "terms",
    [
        None,
        ["theta_ref@-5", "theta_ref@0", "theta@0", "u@1", "u@4", "alpha_dot@0", "e_int@0"],
    ],
)
def test_streaming_window_equals_batch_builder(terms) -> None:
    spec = PAPER_REGRESSOR if terms is None else RegressorSpec.parse(terms)
    sig = _signals(60, np.random.default_rng(3))
    X, target, k = build_regressor_matrix(spec, sig, DT)
    rows = _stream(spec, sig)
    assert_array_equal(np.array([rows[i] for i in k]), X)
    assert_array_equal(target, sig["u"][k])


@pytest.mark.parametrize("terms", [None, ["theta_ref@-3", "theta@0", "u@1", "u@5", "e_int@0"]])
def test_a_batch_window_is_its_loops_windows_with_skipped_samples(terms) -> None:
    """Each loop of a batch sees what a window of its own sees when its bad samples (not
    accepted) are left out: its history neither ages nor takes them; the first sample a loop
    accepts fills its ages, however late it comes.
    """
    spec = PAPER_REGRESSOR if terms is None else RegressorSpec.parse(terms)
    rng = np.random.default_rng(5)
    size, samples, lead = 4, 40, spec.max_lead
    y, ydot = rng.normal(size=(2, samples, size, 2))
    u_prev = rng.normal(size=(samples, size))
    ref = rng.normal(size=(size, samples + lead))
    accept = rng.random((samples, size)) > 0.3
    accept[:6, 3] = False  # loop 3 starts late
    accept[10:14] = True  # a stretch where every loop takes its samples
    batch = BatchRegressorWindow(spec, DT, size)
    alone = [RegressorWindow(spec, DT) for _ in range(size)]
    for k in range(samples):
        preview = ref[:, k : k + lead + 1]
        batch.push(y[k], ydot[k], u_prev[k], preview, accept=accept[k])
        got = batch.vectors()
        for i, window in enumerate(alone):
            if accept[k, i]:
                window.push(*y[k, i], *ydot[k, i], u_prev[k, i], preview[i])
            if window.samples_seen:
                assert_array_equal(got[i], window.vector(), err_msg=f"loop {i}, sample {k}")
    assert_array_equal(batch.counts, accept.sum(axis=0))


def test_window_values_by_hand() -> None:
    spec = RegressorSpec.parse(["theta@0", "theta@2", "u@1", "u@2", "theta_ref@-1"])
    w = RegressorWindow(spec, DT)
    w.push(1.0, 0, 0, 0, 0.0, [10.0, 11.0])   # k = 0, u(-1) = 0
    w.push(2.0, 0, 0, 0, 0.5, [11.0, 12.0])   # k = 1, u(0) = 0.5
    w.push(3.0, 0, 0, 0, 0.7, [12.0, 13.0])   # k = 2, u(1) = 0.7
    assert_array_equal(w.vector(), [3.0, 1.0, 0.7, 0.5, 13.0])


def test_history_is_padded_with_the_first_sample() -> None:
    w = RegressorWindow(PAPER_REGRESSOR, DT)
    w.push(4.0, 1.0, 2.0, 3.0, 0.0, [5.0])
    assert_array_equal(w.vector(), [5.0, 4.0, 4.0, 1.0, 1.0, 2.0, 2.0, 3.0, 0.0, 0.0, 0.0])


def test_e_int_accumulates_the_error() -> None:
    w = RegressorWindow(RegressorSpec.parse(["e_int@0"]), DT)
    for _ in range(10):
        w.push(1.0, 0, 0, 0, 0, [3.0])
    assert w.vector()[0] == pytest.approx(10 * 2.0 * DT)


@pytest.mark.parametrize(
    ("terms", "message"),
    [(["u@0"], "u needs delay"), (["theta@-1"], "only theta_ref"), (["omega@1"], "unknown")],
)
def test_invalid_terms(terms, message) -> None:
    with pytest.raises(RegressorError, match=message):
        RegressorSpec.parse(terms)


def test_sidecar_round_trip_checks_units_and_length() -> None:
    d = PAPER_REGRESSOR.to_dict()
    assert RegressorSpec.from_dict(d) == PAPER_REGRESSOR
    d["terms"][0]["unit"] = "rad"
    with pytest.raises(RegressorError, match="must be in deg"):
        RegressorSpec.from_dict(d)
    with pytest.raises(RegressorError, match="declares length 3"):
        RegressorSpec.from_dict({**PAPER_REGRESSOR.to_dict(), "length": 3})


def test_batch_builder_rejects_non_finite_and_short_data() -> None:
    sig = _signals(10, np.random.default_rng(0))
    sig["alpha"][4] = np.nan
    with pytest.raises(RegressorError, match="alpha holds non-finite"):
        build_regressor_matrix(PAPER_REGRESSOR, sig, DT)
    with pytest.raises(RegressorError, match="too few"):
        build_regressor_matrix(PAPER_REGRESSOR, _signals(3, np.random.default_rng(0)), DT)
