"""Tests of rfl_inverse_controller.training.lm: Jacobian, JᵀJ accumulation, trainlm semantics."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose, assert_array_equal

from rfl_inverse_controller.policy.mlp import ARCHITECTURES, MlpWeights, mapminmax
from rfl_inverse_controller.training.initialisation import init_weights
from rfl_inverse_controller.training.lm import (
    STOP_EPOCHS,
    STOP_GOAL,
    STOP_MIN_GRAD,
    STOP_VALIDATION,
    LMConfig,
    LMError,
    TrainResult,
    jtj_flops,
    jtj_jte,
    output_jacobian,
    split_indices,
    torch_forward,
    train_lm,
)


@pytest.fixture(autouse=True, scope="module")
def _one_thread():  # type: ignore[no-untyped-def]
    """Tests are small: one torch thread leaves the second core to other work (restored after)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)

N_REGRESSOR = 11
DOUBLE = 1e-12


def _flat_forward(weights: MlpWeights, x: torch.Tensor):  # type: ignore[no-untyped-def]
    """Independent autograd reference: normalised output as a function of the flat parameters."""
    shapes = [w.shape for w in weights.weights]

    def f(params: torch.Tensor) -> torch.Tensor:
        a = x
        offset = 0
        for (n_out, n_in), act in zip(shapes, weights.activations):
            w = params[offset:offset + n_out * n_in].reshape(n_out, n_in)
            offset += n_out * n_in
            b = params[offset:offset + n_out]
            offset += n_out
            z = a @ w.T + b
            a = 1.0 / (1.0 + torch.exp(-z)) if act == "logsig" else z
        return a[:, 0]

    return f


def _smooth_data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-2.0, 3.0, size=(n, 2))
    y = 1.5 * np.sin(1.2 * x[:, 0]) + 0.3 * x[:, 1] ** 2 - 0.5
    return x, y


# ------------------------------------------------------------------------------ Jacobian
@pytest.mark.parametrize("hidden", [(4,), (5, 3), (3, 2, 2)])
def test_jacobian_matches_autograd(hidden: tuple[int, ...]) -> None:
    weights = init_weights(6, hidden, np.random.default_rng(1))
    x = torch.randn(9, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    y, jac = output_jacobian(weights, x)
    f = _flat_forward(weights, x)
    params = torch.as_tensor(weights.flat_params())
    expected = torch.autograd.functional.jacobian(f, params)
    assert jac.shape == (9, weights.n_params)
    assert_allclose(y.numpy(), f(params).detach().numpy(), rtol=0, atol=DOUBLE)
    assert_allclose(jac.numpy(), expected.numpy(), rtol=0, atol=DOUBLE)


def test_jacobian_with_linear_hidden_layer_matches_autograd() -> None:
    base = init_weights(4, (3, 2), np.random.default_rng(3))
    weights = MlpWeights(
        weights=base.weights, biases=base.biases, activations=("logsig", "linear", "linear"),
        input_min=base.input_min, input_max=base.input_max, output_min=-1.0, output_max=1.0,
    )
    x = torch.randn(5, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(4))
    _, jac = output_jacobian(weights, x)
    expected = torch.autograd.functional.jacobian(
        _flat_forward(weights, x), torch.as_tensor(weights.flat_params())
    )
    assert_allclose(jac.numpy(), expected.numpy(), rtol=0, atol=DOUBLE)


@pytest.mark.parametrize("chunk", [1, 7, 64, 10_000])
def test_chunked_jtj_equals_dense(chunk: int) -> None:
    # C6 on 11 inputs: P = 1001, so the JᵀJ upper-block-triangle path (4 blocks) is exercised
    weights = init_weights(N_REGRESSOR, ARCHITECTURES["C6"], np.random.default_rng(5))
    gen = torch.Generator().manual_seed(6)
    x = torch.rand(150, N_REGRESSOR, dtype=torch.float64, generator=gen) * 2 - 1
    t = torch.rand(150, dtype=torch.float64, generator=gen) * 2 - 1
    jtj, jte, sse = jtj_jte(weights, x, t, chunk=chunk)
    y, jac = output_jacobian(weights, x)
    err = t - y
    scale = float((jac.T @ jac).abs().max())
    assert_allclose(jtj.numpy(), (jac.T @ jac).numpy(), rtol=0, atol=DOUBLE * scale)
    assert_array_equal(jtj.numpy(), jtj.numpy().T)
    assert_allclose(jte.numpy(), (jac.T @ err).numpy(), rtol=0, atol=DOUBLE * scale)
    assert sse == pytest.approx(float(err @ err), rel=DOUBLE)


def test_jtj_flops() -> None:
    assert jtj_flops(1000, 173) == 2 * 1000 * 173**2  # one block: the full GEMM
    # P = 1001 -> 4 column blocks [0, 250, 500, 751, 1001]: upper block triangle only
    edges = [0, 250, 500, 751, 1001]
    expected = sum(2 * 10 * (b - a) * (1001 - a) for a, b in zip(edges[:-1], edges[1:]))
    assert jtj_flops(10, 1001) == expected
    assert 0.5 * 2 * 10 * 1001**2 < expected < 2 * 10 * 1001**2


@pytest.mark.parametrize("name", sorted(ARCHITECTURES))
def test_numpy_forward_equals_torch_model(name: str) -> None:
    rng = np.random.default_rng(8)
    lo = rng.uniform(-10, 0, size=N_REGRESSOR)
    hi = lo + rng.uniform(0.1, 20, size=N_REGRESSOR)
    hi[3] = lo[3]  # a constant input, MATLAB-style normalisation
    weights = init_weights(
        N_REGRESSOR, ARCHITECTURES[name], rng, input_min=lo, input_max=hi,
        output_min=-1.5, output_max=1.5,
    )
    x = rng.uniform(lo - 1, hi + 1, size=(200, N_REGRESSOR))
    assert_allclose(
        torch_forward(weights, x).numpy(), weights.forward(x), rtol=0, atol=DOUBLE
    )


# ------------------------------------------------------------------------------ division
def test_split_sizes_disjoint_and_reproducible() -> None:
    parts = split_indices(1000, (0.85, 0.10, 0.05), np.random.default_rng(3))
    assert [parts[k].size for k in ("train", "validation", "test")] == [850, 100, 50]
    joined = np.concatenate(list(parts.values()))
    assert_array_equal(np.sort(joined), np.arange(1000))
    again = split_indices(1000, (0.85, 0.10, 0.05), np.random.default_rng(3))
    for key in parts:
        assert_array_equal(parts[key], again[key])
        assert np.all(np.diff(parts[key]) > 0)


def test_split_rounds_half_away_from_zero_like_matlab() -> None:
    # N = 30: validation round(3.0) = 3, test round(1.5) = 2 (not banker's 2 -> same), train 25
    parts = split_indices(30, (0.85, 0.10, 0.05), np.random.default_rng(0))
    assert [parts[k].size for k in ("train", "validation", "test")] == [25, 3, 2]
    # N = 50: validation round(5) = 5, test round(2.5) = 3 (banker's rounding would give 2)
    parts = split_indices(50, (0.85, 0.10, 0.05), np.random.default_rng(0))
    assert [parts[k].size for k in ("train", "validation", "test")] == [42, 5, 3]


# ------------------------------------------------------------------------------ training
def test_training_reaches_low_mse_on_smooth_function() -> None:
    x, y = _smooth_data(1500, seed=1)
    result = train_lm(x, y, hidden=(8,), seed=0, config=LMConfig(epochs=150, goal=1e-5))
    assert result.mse_normalised["train"] < 2e-4
    assert result.mse_normalised["validation"] < 2e-4
    assert result.mse_normalised["test"] < 4e-4
    half_range = 0.5 * (y.max() - y.min())
    assert result.mse_v2["validation"] == pytest.approx(
        result.mse_normalised["validation"] * half_range**2, rel=1e-9
    )
    assert result.split_sizes == {"train": 1275, "validation": 150, "test": 75}
    assert len(result.log) == result.epochs_run + 1
    # training performance strictly decreases whenever a step is accepted
    train = [row.train_mse for row in result.log]
    assert all(b <= a for a, b in zip(train, train[1:]))


def test_mu_follows_trainlm_schedule() -> None:
    x, y = _smooth_data(600, seed=2)
    result = train_lm(x, y, hidden=(6,), seed=1, config=LMConfig(epochs=40))
    assert result.log[0].mu == 1e-3
    for prev, row in zip(result.log, result.log[1:]):
        exponent = math.log10(row.mu / prev.mu)
        assert exponent == pytest.approx(round(exponent), abs=1e-9)
        if row.train_mse < prev.train_mse:
            assert round(exponent) >= -1  # x0.1 on success after any number of x10 retries
    # the first update from mu = 1e-3 on a fresh net normally succeeds at once
    assert result.log[1].mu == pytest.approx(1e-4, rel=1e-12)


def test_first_step_equals_dense_levenberg_marquardt() -> None:
    x, y = _smooth_data(300, seed=3)
    seed, hidden, config = 4, (5,), LMConfig(epochs=1)
    result = train_lm(x, y, hidden=hidden, seed=seed, config=config)
    assert result.stop_reason == STOP_EPOCHS and result.epochs_run == 1
    assert result.best_epoch == 1
    # reproduce: the documented RNG order is division, then initial weights; ranges from all data
    rng = np.random.default_rng(seed)
    parts = split_indices(len(y), config.split, rng)
    w0 = init_weights(
        2, hidden, rng, input_min=x.min(0), input_max=x.max(0),
        output_min=y.min(), output_max=y.max(),
    )
    tr = parts["train"]
    xn = torch.as_tensor(mapminmax(x[tr], w0.input_min, w0.input_max))
    tn = torch.as_tensor(mapminmax(y[tr], w0.output_min, w0.output_max))
    f = _flat_forward(w0, xn)
    p0 = torch.as_tensor(w0.flat_params())
    jac = torch.autograd.functional.jacobian(f, p0)
    err = tn - f(p0)
    n = len(tr)
    damped = jac.T @ jac / n + config.mu * torch.eye(len(p0), dtype=torch.float64)
    step = torch.linalg.solve(damped, jac.T @ err / n)
    assert_allclose(result.weights.flat_params(), (p0 + step).numpy(), rtol=0, atol=DOUBLE)
    assert result.log[0].grad_norm == pytest.approx(2 * float(torch.linalg.norm(jac.T @ err)) / n)
    assert result.log[0].train_mse == pytest.approx(float(err @ err) / n, rel=DOUBLE)


def test_early_stopping_returns_best_validation_weights() -> None:
    rng = np.random.default_rng(9)
    x = rng.uniform(-1, 1, size=(160, 2))
    y = np.sin(3 * x[:, 0]) * x[:, 1] + 0.3 * rng.standard_normal(160)  # noisy: overfits
    config = LMConfig(epochs=300, max_fail=6)
    result = train_lm(x, y, hidden=(25,), seed=2, config=config)
    assert result.stop_reason == STOP_VALIDATION
    assert result.log[-1].val_fail == config.max_fail
    assert result.epochs_run - result.best_epoch >= config.max_fail
    val = np.array([row.val_mse for row in result.log])
    assert result.best_epoch == int(np.argmin(val))
    # the returned weights are the best epoch's, not the last epoch's
    idx = result.split_indices["validation"]
    w = result.weights
    xn = mapminmax(x[idx], w.input_min, w.input_max)
    tn = mapminmax(y[idx], w.output_min, w.output_max)
    val_mse = float(np.mean((w.forward_normalised(xn) - tn) ** 2))
    assert val_mse == pytest.approx(result.log[result.best_epoch].val_mse, rel=1e-10)
    assert result.mse_normalised["validation"] == pytest.approx(val_mse, rel=1e-12)
    assert val_mse < result.log[-1].val_mse
    assert result.log[-1].train_mse < result.log[result.best_epoch].train_mse


def test_goal_and_min_grad_stops() -> None:
    x, y = _smooth_data(200, seed=5)
    goal = train_lm(x, y, hidden=(4,), config=LMConfig(goal=0.5))
    assert goal.stop_reason == STOP_GOAL
    assert goal.log[-1].train_mse <= 0.5 < max(row.train_mse for row in goal.log[:-1] or goal.log)
    grad = train_lm(x, y, hidden=(4,), config=LMConfig(min_grad=1e6))
    assert grad.stop_reason == STOP_MIN_GRAD
    assert grad.epochs_run == 0 and grad.best_epoch == 0 and len(grad.log) == 1


def test_raw_performance_scales_by_half_output_range_squared() -> None:
    x, y = _smooth_data(300, seed=6)
    norm = train_lm(x, y, hidden=(4,), seed=3, config=LMConfig(epochs=0))
    raw = train_lm(x, y, hidden=(4,), seed=3, config=LMConfig(epochs=0, performance="raw"))
    scale = (0.5 * (y.max() - y.min())) ** 2
    assert raw.log[0].train_mse == pytest.approx(norm.log[0].train_mse * scale, rel=DOUBLE)
    assert raw.log[0].grad_norm == pytest.approx(norm.log[0].grad_norm * scale, rel=DOUBLE)
    assert raw.log[0].train_mse == pytest.approx(raw.mse_v2["train"], rel=1e-10)


def test_result_independent_of_chunk_size() -> None:
    x, y = _smooth_data(400, seed=7)
    a = train_lm(x, y, hidden=(5, 3), seed=5, config=LMConfig(epochs=8, chunk=37))
    b = train_lm(x, y, hidden=(5, 3), seed=5, config=LMConfig(epochs=8, chunk=100_000))
    assert_allclose(
        [r.train_mse for r in a.log], [r.train_mse for r in b.log], rtol=1e-8, atol=0
    )
    assert_allclose(a.weights.flat_params(), b.weights.flat_params(), rtol=1e-6, atol=1e-9)


def test_no_validation_set_keeps_best_training_epoch() -> None:
    x, y = _smooth_data(200, seed=8)
    result = train_lm(x, y, hidden=(4,), config=LMConfig(epochs=10, split=(0.9, 0.0, 0.1)))
    assert result.split_sizes["validation"] == 0
    assert all(math.isnan(row.val_mse) for row in result.log)
    assert math.isnan(result.mse_v2["validation"])
    assert result.best_epoch == int(np.argmin([row.train_mse for row in result.log]))
    json.dumps(result.to_dict(), allow_nan=False)


def test_normalise_on_train_uses_training_ranges() -> None:
    x, y = _smooth_data(300, seed=9)
    result = train_lm(x, y, hidden=(3,), config=LMConfig(epochs=0, normalise_on="train"))
    tr = result.split_indices["train"]
    assert_array_equal(result.weights.input_min, x[tr].min(axis=0))
    assert result.weights.output_max == y[tr].max()
    all_data = train_lm(x, y, hidden=(3,), config=LMConfig(epochs=0))
    assert_array_equal(all_data.weights.input_max, x.max(axis=0))


def test_progress_and_to_dict() -> None:
    x, y = _smooth_data(200, seed=10)
    rows = []
    result = train_lm(x, y, hidden=ARCHITECTURES["C5"], config=LMConfig(epochs=3),
                      progress=rows.append)
    assert isinstance(result, TrainResult)
    assert tuple(rows) == result.log
    data = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert data["hidden"] == [12, 2]
    assert data["split_sizes"] == result.split_sizes
    assert data["stop_reason"] == result.stop_reason
    assert "split_indices" not in data
    assert len(data["log"]) == len(result.log)
    again = MlpWeights.from_dict(data["weights"])
    assert_array_equal(again.forward(x), result.weights.forward(x))
    assert [r["seconds"] for r in data["log"]] == sorted(r["seconds"] for r in data["log"])


def test_num_threads_restored() -> None:
    before = torch.get_num_threads()
    x, y = _smooth_data(100, seed=11)
    train_lm(x, y, hidden=(2,), config=LMConfig(epochs=1, num_threads=1))
    assert torch.get_num_threads() == before


# ------------------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    ("x", "y", "message"),
    [
        (np.zeros(10), np.zeros(10), r"shape \(N, n_in\)"),
        (np.zeros((10, 2)), np.zeros(9), r"y must have shape \(10,\)"),
        (np.full((10, 2), np.nan), np.zeros(10), "finite"),
        (np.zeros((10, 2)), np.zeros(10), "no training sample"),
    ],
)
def test_train_rejects_bad_data(x: np.ndarray, y: np.ndarray, message: str) -> None:
    config = LMConfig(split=(0.01, 0.5, 0.5)) if "training" in message else LMConfig()
    with pytest.raises(LMError, match=message):
        train_lm(x, y, hidden=(2,), config=config)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mu": 0.0}, {"mu_dec": 1.0}, {"mu_inc": 1.0}, {"mu_max": 1e-4}, {"max_fail": 0},
        {"epochs": -1}, {"goal": -1.0}, {"split": (0.0, 0.5, 0.5)}, {"split": (1.0, 0.0)},
        {"chunk": 0}, {"normalise_on": "test"}, {"performance": "sse"}, {"num_threads": 0},
        {"time_limit_s": 0.0},
    ],
)
def test_config_validation(kwargs: dict[str, object]) -> None:
    with pytest.raises(LMError):
        LMConfig(**kwargs)  # type: ignore[arg-type]


def test_bad_hidden_sizes_raise_lm_error() -> None:
    x, y = _smooth_data(50, seed=12)
    with pytest.raises(LMError, match="hidden"):
        train_lm(x, y, hidden=(0,))
