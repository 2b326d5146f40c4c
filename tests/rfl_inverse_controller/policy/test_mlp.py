"""Tests of rfl_inverse_controller.policy.mlp: mapminmax, MlpWeights and the forward pass."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from rfl_inverse_controller.policy.mlp import (
    ARCHITECTURES,
    MlpError,
    MlpWeights,
    logsig,
    mapminmax,
    mapminmax_ranges,
    mapminmax_reverse,
)
from rfl_inverse_controller.training.initialisation import init_weights

EXACT = 1e-15
ROUND_TRIP = 1e-12
N_REGRESSOR = 11  # paper eq. (13)


def _tiny_net() -> MlpWeights:
    """Two inputs, one logsig unit, linear output: small enough to evaluate by hand."""
    return MlpWeights(
        weights=(np.array([[1.0, -2.0]]), np.array([[3.0]])),
        biases=(np.array([0.5]), np.array([-1.0])),
        activations=("logsig", "linear"),
        input_min=np.array([0.0, -1.0]),
        input_max=np.array([2.0, 3.0]),
        output_min=-1.5,
        output_max=1.5,
    )


def _valid_kwargs() -> dict[str, object]:
    net = _tiny_net()
    return {
        "weights": net.weights,
        "biases": net.biases,
        "activations": net.activations,
        "input_min": net.input_min,
        "input_max": net.input_max,
        "output_min": net.output_min,
        "output_max": net.output_max,
    }


# ------------------------------------------------------------------------------ architectures
def test_architectures_are_table_2() -> None:
    assert ARCHITECTURES == {
        "C1": (15,),
        "C2": (20,),
        "C3": (20, 10),
        "C4": (25, 15),
        "C5": (12, 2),
        "C6": (30, 20),
    }


# ------------------------------------------------------------------------------ mapminmax
def test_mapminmax_matches_matlab_documentation_example() -> None:
    # MATLAB doc: x1 = [1 2 4; 1 1 1; 3 2 2; 0 0 0] (rows = variables) -> y1 below.
    x1 = np.array([[1, 2, 4], [1, 1, 1], [3, 2, 2], [0, 0, 0]], dtype=float).T
    lo, hi = mapminmax_ranges(x1)
    y1 = mapminmax(x1, lo, hi)
    expected = np.array(
        [[-1, -1 / 3, 1], [-1, -1, -1], [1, -1, -1], [-1, -1, -1]], dtype=float
    ).T
    assert_allclose(y1, expected, rtol=0, atol=EXACT)
    # applying the same settings to new data (MATLAB doc: x2 = [5 2 3; 1 1 1; 6 7 3; 0 0 0])
    x2 = np.array([[5, 2, 3], [1, 1, 1], [6, 7, 3], [0, 0, 0]], dtype=float).T
    expected2 = np.array([[5 / 3, -1 / 3, 1 / 3], [-1, -1, -1], [7, 9, 1], [-1, -1, -1]]).T
    assert_allclose(mapminmax(x2, lo, hi), expected2, rtol=0, atol=1e-14)


def test_mapminmax_constant_row_maps_to_minus_one_and_reverses_to_its_value() -> None:
    x = np.array([[2.5, -1.0], [2.5, 3.0], [2.5, 1.0]])
    lo, hi = mapminmax_ranges(x)
    y = mapminmax(x, lo, hi)
    assert_array_equal(y[:, 0], -1.0)
    assert_allclose(y[:, 1], [-1.0, 1.0, 0.0], atol=EXACT)
    # MATLAB replaces the zero range by 1 in 'apply': off-range values move by 2 per unit
    assert_allclose(mapminmax(np.array([[3.0, 1.0]]), lo, hi)[0, 0], 0.0, atol=EXACT)
    # 'reverse' uses the true (zero) range: everything maps back to the constant
    assert_array_equal(mapminmax_reverse(np.array([[-1.0, 0.0], [0.7, 0.0]]), lo, hi)[:, 0], 2.5)


@pytest.mark.parametrize("shape", [(50, 1), (200, 11), (7, 3)])
def test_mapminmax_round_trip(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    x = rng.normal(scale=10.0, size=shape) + rng.normal(size=shape[1])
    lo, hi = mapminmax_ranges(x)
    y = mapminmax(x, lo, hi)
    assert_allclose(y.min(axis=0), -1.0, atol=EXACT)
    assert_allclose(y.max(axis=0), 1.0, atol=EXACT)
    assert_allclose(mapminmax_reverse(y, lo, hi), x, rtol=0, atol=ROUND_TRIP * np.abs(x).max())


def test_mapminmax_ranges_rejects_bad_data() -> None:
    with pytest.raises(MlpError, match="non-finite"):
        mapminmax_ranges(np.array([[1.0], [np.nan]]))
    with pytest.raises(MlpError, match="non-empty"):
        mapminmax_ranges(np.zeros((0, 3)))


def test_logsig_values_and_no_overflow_warning() -> None:
    z = np.array([-1000.0, -1.0, 0.0, 1.0, 1000.0])
    with np.errstate(over="raise", divide="raise", invalid="raise"):
        s = logsig(z)
    assert_allclose(s, [0.0, 1 / (1 + np.e), 0.5, 1 / (1 + np.exp(-1.0)), 1.0], atol=EXACT)


# ------------------------------------------------------------------------------ forward
def test_forward_matches_hand_computation() -> None:
    net = _tiny_net()
    x = np.array([1.5, 0.0])
    xn = np.array([2 * 1.5 / 2 - 1, 2 * (0.0 + 1) / 4 - 1])  # [0.5, -0.5]
    hidden = 1 / (1 + np.exp(-(1.0 * xn[0] - 2.0 * xn[1] + 0.5)))
    yn = 3.0 * hidden - 1.0
    expected = 3.0 * (yn + 1) / 2 - 1.5
    out = net.forward(x)
    assert isinstance(out, float)
    assert out == pytest.approx(expected, abs=EXACT)


def test_forward_batch_and_single_agree() -> None:
    net = init_weights(N_REGRESSOR, ARCHITECTURES["C3"], np.random.default_rng(3))
    x = np.random.default_rng(4).uniform(-1, 1, size=(9, N_REGRESSOR))
    batch = net.forward(x)
    assert isinstance(batch, np.ndarray)
    assert batch.shape == (9,)
    singles = np.array([net.forward(row) for row in x])
    assert_allclose(batch, singles, rtol=0, atol=EXACT)


@pytest.mark.parametrize("shape", [(3,), (2, 3), (2, 11, 1), ()])
def test_forward_rejects_wrong_input_shape(shape: tuple[int, ...]) -> None:
    net = init_weights(N_REGRESSOR, (4,), np.random.default_rng(0))
    with pytest.raises(MlpError, match="forward expects shape"):
        net.forward(np.zeros(shape))


# ------------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"weights": (np.zeros((1, 2)),)}, "1 weight matrices, 2 bias vectors"),
        ({"weights": (np.zeros((1, 3)), np.zeros((1, 1)))}, r"input_min has shape \(2,\)"),
        ({"weights": (np.zeros((2, 2)), np.zeros((1, 1)))}, r"biases\[0\] has shape \(1,\)"),
        ({"weights": (np.zeros((1, 2)), np.zeros((1, 4)))}, r"4 inputs, but layer 0 has 1"),
        ({"weights": (np.zeros(2), np.zeros((1, 1)))}, r"must be 2-D"),
        ({"weights": (np.zeros((1, 2)), np.zeros((2, 1))), "biases": (np.zeros(1), np.zeros(2))},
         r"output layer must have 1 unit"),
        ({"activations": ("tansig", "linear")}, r"activations\[0\] = 'tansig'"),
        ({"activations": ("logsig", "logsig")}, r"output layer must be 'linear'"),
        ({"input_max": np.array([2.0, -3.0])}, r"input_max < input_min for inputs \[1\]"),
        ({"input_min": np.array([0.0, np.inf])}, "input_min holds non-finite"),
        ({"biases": (np.array([np.nan]), np.zeros(1))}, r"biases\[0\] holds non-finite"),
        ({"output_min": 2.0}, "output_max 1.5 < output_min 2.0"),
        ({"output_max": np.nan}, "not finite"),
        ({"weights": (), "biases": (), "activations": ()}, "at least one layer"),
    ],
)
def test_weights_validation_errors(change: dict[str, object], message: str) -> None:
    kwargs = _valid_kwargs()
    kwargs.update(change)
    with pytest.raises(MlpError, match=message):
        MlpWeights(**kwargs)  # type: ignore[arg-type]


def test_mlp_error_is_value_error() -> None:
    assert issubclass(MlpError, ValueError)


def test_weights_are_frozen_read_only_copies() -> None:
    w0 = np.array([[1.0, -2.0]])
    kwargs = _valid_kwargs()
    kwargs["weights"] = (w0, np.array([[3.0]]))
    net = MlpWeights(**kwargs)  # type: ignore[arg-type]
    w0[0, 0] = 99.0
    assert net.weights[0][0, 0] == 1.0
    with pytest.raises(ValueError):
        net.weights[0][0, 0] = 5.0
    with pytest.raises(AttributeError):
        net.output_min = 0.0  # type: ignore[misc]


def test_properties() -> None:
    net = init_weights(N_REGRESSOR, ARCHITECTURES["C6"], np.random.default_rng(0))
    assert net.n_inputs == N_REGRESSOR
    assert net.hidden == (30, 20)
    assert net.n_params == 11 * 30 + 30 + 30 * 20 + 20 + 20 + 1 == 1001


def test_flat_params_round_trip() -> None:
    net = init_weights(5, (4, 3), np.random.default_rng(1))
    vec = net.flat_params()
    assert vec.shape == (net.n_params,)
    assert_array_equal(vec[:20], net.weights[0].ravel())
    assert_array_equal(vec[20:24], net.biases[0])
    again = net.with_flat_params(vec)
    for a, b in zip(again.weights + again.biases, net.weights + net.biases):
        assert_array_equal(a, b)
    with pytest.raises(MlpError, match=r"expected \(43,\)"):
        net.with_flat_params(vec[:-1])


# ------------------------------------------------------------------------------ serialisation
@pytest.mark.parametrize("name", sorted(ARCHITECTURES))
def test_dict_json_round_trip(name: str, tmp_path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(7)
    lo = rng.uniform(-5, 0, size=N_REGRESSOR)
    net = init_weights(
        N_REGRESSOR, ARCHITECTURES[name], rng, input_min=lo, input_max=lo + 3.0,
        output_min=-1.5, output_max=1.5,
    )
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(net.to_dict(), allow_nan=False))
    again = MlpWeights.from_dict(json.loads(path.read_text()))
    x = rng.uniform(-5, 3, size=(20, N_REGRESSOR))
    assert_array_equal(again.forward(x), net.forward(x))
    assert again.hidden == net.hidden
    assert again.activations == net.activations


def test_from_dict_errors() -> None:
    data = _tiny_net().to_dict()
    with pytest.raises(MlpError, match="lacks key 'biases'"):
        MlpWeights.from_dict({k: v for k, v in data.items() if k != "biases"})
    with pytest.raises(MlpError, match="format_version"):
        MlpWeights.from_dict({**data, "format_version": 99})
    with pytest.raises(MlpError, match="hidden="):
        MlpWeights.from_dict({**data, "hidden": [3]})
    with pytest.raises(MlpError, match="malformed content"):
        MlpWeights.from_dict({**data, "weights": [[[1.0, 2.0], [3.0]], [[1.0]]]})


def test_mlp_module_does_not_import_torch() -> None:
    code = (
        "import sys, rfl_inverse_controller.policy.mlp; "
        "sys.exit(1 if any(m == 'torch' or m.startswith('torch.') for m in sys.modules) else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], check=False, timeout=60)
    assert done.returncode == 0
