"""The identification core: subspace + output-error, order selection."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from rfl_msgs_tools.analysis.identification import (
    IdentificationError,
    IdentificationResult,
    discrete_to_continuous,
    fit_percent,
    identify,
)
from rfl_plant_sim.plant.model import (
    PlantModel,
    discretize,
    load_model_file,
    paper_model_path,
    save_model_file,
)

DT = 0.002
NOISE_DEG = 0.01


def square_voltage(
    n: int, dt: float, rng: np.random.Generator, amplitude: float = 3.0,
    hold: tuple[float, float] = (0.05, 0.5),
) -> np.ndarray:
    """Pseudo-random binary square voltage: +-amplitude V, each level held U(hold) s.

    A random binary square wave rather than uniform levels: with uniform levels in [-3, 3] V and
    0.05-1 s holds, alpha moves so little (std ~0.065 deg) that 0.01 deg of noise caps its fit
    near 84 %. This signal gives noise floors of about 99.8 % (theta) and 93 % (alpha).
    """
    u = np.empty(n)
    k = 0
    while k < n:
        h = max(1, int(round(rng.uniform(*hold) / dt)))
        u[k : k + h] = amplitude * rng.choice((-1.0, 1.0))
        k += h
    return u


def simulate(model: PlantModel, u: np.ndarray, rng: np.random.Generator | None = None,
             sigma: float = 0.0) -> np.ndarray:
    """Plain discrete simulation from x = 0 with the model's own integrator; y in deg."""
    Ad, Bd = model.discrete()
    x = np.zeros(model.order)
    y = np.empty((u.shape[0], 2))
    for k, uk in enumerate(u):
        y[k] = model.C @ x
        x = Ad @ x + Bd[:, 0] * uk
    if sigma:
        assert rng is not None
        y = y + sigma * rng.standard_normal(y.shape)
    return y


def pole_errors(estimated: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Pairwise-matched relative pole errors |p_hat - p| / max(|p|, 0.2 rad/s)."""
    cost = np.abs(estimated[:, None] - true[None, :]) / np.maximum(np.abs(true[None, :]), 0.2)
    rows, cols = linear_sum_assignment(cost)
    assert len(rows) == len(true)
    return cost[rows, cols]


# --------------------------------------------------------------------------------------------
# The 120 s paper-model case, identified once for the module
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_case() -> dict:
    """120 s of the paper model (Euler, 0.01 deg noise), identified once at orders 2-6."""
    model = load_model_file(paper_model_path())
    assert model.discretization == "euler" and model.dt == DT
    rng = np.random.default_rng(20240601)
    n = int(round(120.0 / DT))
    u = square_voltage(n, DT, rng)
    y = simulate(model, u, rng, NOISE_DEG)
    lines: list[str] = []
    t0 = time.perf_counter()
    result = identify(u, y, DT, orders=range(2, 7), split=0.7, progress=lines.append)
    seconds = time.perf_counter() - t0
    y_val = y[result.n_identification :]
    floor = 100.0 * (1.0 - NOISE_DEG / y_val.std(axis=0))
    return {"model": model, "u": u, "y": y, "result": result, "seconds": seconds,
            "lines": lines, "floor": floor}


def test_paper_order4_reaches_noise_floor(paper_case) -> None:
    """Order 4 reaches the noise floor in free run; one-step adds nothing (white noise)."""
    res = paper_case["result"].order(4)
    floor = paper_case["floor"]
    assert floor[0] > 99.5 and floor[1] > 92.0  # the excitation is rich enough
    assert res.fit_free_run_pct["theta"] >= 99.0
    assert res.fit_free_run_pct["alpha"] >= 90.0
    assert res.fit_free_run_pct["theta"] >= floor[0] - 0.05
    assert res.fit_free_run_pct["alpha"] >= floor[1] - 0.5
    # white measurement noise only: the innovation predictor adds nothing
    for k in ("theta", "alpha"):
        assert abs(res.fit_one_step_pct[k] - res.fit_free_run_pct[k]) < 0.2


def test_paper_order4_poles_and_dc_gain(paper_case) -> None:
    """Order 4 has the plant's poles (1 %) and theta DC gain (1 %), basis-free."""
    true = paper_case["model"]
    res = paper_case["result"].order(4)
    errors = pole_errors(res.poles, true.poles())
    assert np.all(errors < 0.01), errors
    assert abs(res.dc_gain[0] / true.dc_gain()[0] - 1.0) < 0.01
    assert res.poles.dtype == np.complex128 and res.poles.shape == (4,)
    assert res.model.discretization == "euler" and res.model.dt == DT
    # the Euler model's discrete poles are 1 + dt p
    Ad, _ = res.model.discrete()
    disc = np.sort_complex(np.linalg.eigvals(Ad))
    assert np.allclose(disc, np.sort_complex(1.0 + DT * res.poles), atol=1e-12)


def test_paper_low_orders_fit_worse_and_order4_selected(paper_case) -> None:
    """Orders 2 and 3 fit visibly worse, 5 and 6 no better: order 4 is selected."""
    result = paper_case["result"]
    fit4 = result.order(4).fit_free_run_pct
    for n in (2, 3):
        fit = result.order(n).fit_free_run_pct
        assert fit["theta"] < fit4["theta"] - 0.5, (n, fit)
        assert fit["alpha"] < fit4["alpha"] - 10.0, (n, fit)
    for n in (5, 6):  # over-modelling buys nothing
        fit = result.order(n).fit_free_run_pct
        assert abs(fit["theta"] - fit4["theta"]) < 0.1
        assert abs(fit["alpha"] - fit4["alpha"]) < 0.5
    assert result.selected_order == 4
    assert result.selected.n == 4
    assert result.selection_reason.startswith("order 4")
    mdl = {r.n: r.mdl for r in result.orders}
    assert min(mdl, key=mdl.get) == 4


def test_paper_criteria_are_consistent(paper_case) -> None:
    """FPE, AIC and MDL follow from one V = det(E^T E / N) with d = 3 n."""
    result = paper_case["result"]
    N = result.n_identification
    assert N == int(0.7 * result.n_samples) and N + result.n_validation == result.n_samples
    for r in result.orders:
        d = r.n_params
        assert d == 3 * r.n
        log_v = (r.aic - 2 * d) / N
        assert r.mdl == pytest.approx(N * log_v + d * math.log(N), rel=1e-12)
        assert r.fpe == pytest.approx(math.exp(log_v) * (1 + d / N) / (1 - d / N), rel=1e-9)
        # V = det of the residual covariance <= (trace / 2)^2 = (MSE / 2)^2
        assert math.exp(log_v) <= (r.mse / 2) ** 2 * (1 + 1e-9)
    assert result.order(4).mse < 3 * 2 * NOISE_DEG**2  # both outputs at the noise level


def test_paper_runtime_progress_and_arrays(paper_case) -> None:
    """Wall time, one progress line per order, validation arrays for a plot."""
    result = paper_case["result"]
    # Speed is a benchmark (bench/), not a test: only the bookkeeping of the timings is checked.
    assert 0.0 < result.seconds <= paper_case["seconds"]
    assert sum(r.seconds for r in result.orders) <= result.seconds
    lines = paper_case["lines"]
    assert len(lines) == 5
    for n, line in zip(range(2, 7), lines):
        assert line.startswith(f"order {n}:") and "theta" in line and line.endswith(" s")
    res = result.order(4)
    n_val = result.n_validation
    for arr in (res.y_val, res.y_val_free_run, res.y_val_one_step):
        assert arr.shape == (n_val, 2)
    assert res.t_val.shape == (n_val,)
    assert res.t_val[0] == pytest.approx(result.n_identification * DT)
    assert np.array_equal(res.y_val, paper_case["y"][result.n_identification :])
    recomputed = fit_percent(res.y_val, res.y_val_free_run)
    assert recomputed[0] == pytest.approx(res.fit_free_run_pct["theta"])
    assert recomputed[1] == pytest.approx(res.fit_free_run_pct["alpha"])


def test_paper_to_dict_is_json_ready(paper_case) -> None:
    """to_dict() has the documented keys, serialises to JSON and holds no time series."""
    result: IdentificationResult = paper_case["result"]
    d = result.to_dict()
    text = json.dumps(d)
    assert len(text) < 50_000  # no time series inside
    assert d["selected_order"] == 4
    assert d["discretization"] == "euler" and d["dt"] == DT and d["split"] == 0.7
    assert d["n_samples"] == 60_000
    assert len(d["singular_values"]) == 2 * result.horizon
    assert d["singular_values"][3] > 10.0 * d["singular_values"][4]  # a gap after n = 4
    assert [o["n"] for o in d["orders"]] == [2, 3, 4, 5, 6]
    o4 = d["orders"][2]
    assert set(o4) == {"n", "fit_free_run_pct", "fit_one_step_pct", "mse", "fpe", "aic", "mdl",
                       "model", "poles", "dc_gain", "uncertainty"}
    assert set(o4["model"]) == {"A", "B", "C", "D", "dt"}
    assert set(o4["fit_free_run_pct"]) == {"theta", "alpha"}
    assert len(o4["poles"]) == 4 and all(len(p) == 2 for p in o4["poles"])
    assert np.array(o4["model"]["A"]).shape == (4, 4)
    assert o4["dc_gain"][0] == pytest.approx(result.order(4).dc_gain[0])


def test_identified_model_file_round_trip(paper_case, tmp_path) -> None:
    """The identified model survives the plant's model-file format."""
    model = paper_case["result"].selected.model
    path = save_model_file(model, tmp_path / "identified.yaml", comment="identified, order 4")
    back = load_model_file(path)
    assert back.discretization == "euler" and back.dt == DT
    assert np.allclose(np.sort_complex(back.poles()), np.sort_complex(model.poles()), rtol=1e-12)
    assert np.allclose(back.dc_gain(), model.dc_gain(), rtol=1e-12)


# --------------------------------------------------------------------------------------------
# Small exact cases
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("discretization", ["euler", "zoh"])
@pytest.mark.parametrize(
    "A",
    [[[0.0, 1.0], [-100.0, -6.0]],  # -3 +- 9.54j
     [[-1.5, 0.0], [0.0, -20.0]]],  # two real poles
    ids=["complex_pair", "real_poles"],
)
def test_noise_free_second_order_recovers_poles(A, discretization) -> None:
    """Noise-free data of a known 2nd-order model give its poles to 1e-8."""
    true = PlantModel(A=A, B=[[0.5], [10.0]], C=[[2.0, 0.1], [0.3, 0.05]], D=[[0.0], [0.0]],
                      dt=DT, discretization=discretization)
    rng = np.random.default_rng(7)
    u = square_voltage(5000, DT, rng)
    y = simulate(true, u)
    result = identify(u, y, DT, orders=[2], discretization=discretization)
    res = result.orders[0]
    assert result.selected_order == 2
    assert res.model.discretization == discretization
    assert np.all(pole_errors(res.poles, true.poles()) < 1e-8)
    assert np.allclose(res.dc_gain, true.dc_gain(), rtol=1e-8)
    for k in ("theta", "alpha"):
        assert res.fit_free_run_pct[k] > 99.9999
        assert res.fit_one_step_pct[k] > 99.9999


def test_euler_round_trip_continuous_discrete() -> None:
    """Euler: continuous -> discrete -> continuous is exact; poles map as 1 + dt p."""
    rng = np.random.default_rng(1)
    A = rng.standard_normal((5, 5)) * 10.0
    B = rng.standard_normal((5, 1))
    Ad, Bd = discretize(A, B, DT, "euler")
    assert np.allclose(Ad, np.eye(5) + DT * A, rtol=0, atol=1e-15)
    Ac, Bc = discrete_to_continuous(Ad, Bd, DT, "euler")
    assert np.allclose(Ac, A, rtol=1e-12, atol=1e-11)
    assert np.allclose(Bc, B, rtol=1e-12, atol=1e-14)
    # discrete -> continuous -> discrete is exact too
    Ad2, Bd2 = discretize(Ac, Bc, DT, "euler")
    assert np.allclose(Ad2, Ad, rtol=0, atol=1e-15) and np.allclose(Bd2, Bd, rtol=0, atol=1e-17)
    # the paper model: Euler poles map as 1 + dt p
    paper = load_model_file(paper_model_path())
    Ad, Bd = paper.discrete()
    Ac, Bc = discrete_to_continuous(Ad, Bd, paper.dt, "euler")
    assert np.allclose(np.sort_complex(np.linalg.eigvals(Ac)), np.sort_complex(paper.poles()))


def test_zoh_round_trip_and_negative_real_pole() -> None:
    """ZOH: logm inverts expm; a negative real discrete pole has no continuous model."""
    paper = load_model_file(paper_model_path())
    Ad, Bd = discretize(paper.A, paper.B, DT, "zoh")
    Ac, Bc = discrete_to_continuous(Ad, Bd, DT, "zoh")
    assert np.allclose(Ac, paper.A, rtol=1e-9, atol=1e-8)
    assert np.allclose(Bc, paper.B, rtol=1e-9, atol=1e-9)
    with pytest.raises(IdentificationError, match="negative real"):
        discrete_to_continuous(np.diag([0.5, -0.3]), np.ones((2, 1)), DT, "zoh")


def test_too_little_data_raises_with_numbers() -> None:
    """Too short a record, or too short a horizon, raises with the numbers."""
    rng = np.random.default_rng(3)
    u = square_voltage(300, DT, rng)
    y = simulate(load_model_file(paper_model_path()), u)
    with pytest.raises(IdentificationError) as info:
        identify(u, y, DT, orders=[4])
    message = str(info.value)
    assert "300 samples" in message and "order 4" in message and "horizon 40" in message
    assert isinstance(info.value, ValueError)
    # enough samples overall but a horizon too short for the order
    u = square_voltage(20000, DT, rng)
    y = simulate(load_model_file(paper_model_path()), u)
    with pytest.raises(IdentificationError, match="order 6 needs horizon"):
        identify(u, y, DT, orders=[6], horizon=3)


def test_bad_arguments_raise() -> None:
    """Malformed arguments raise IdentificationError."""
    u = np.zeros(1000)
    with pytest.raises(IdentificationError, match="shape"):
        identify(u, np.zeros((1000, 3)), DT)
    with pytest.raises(IdentificationError, match="split"):
        identify(u, np.zeros((1000, 2)), DT, split=1.0)
    with pytest.raises(IdentificationError, match="discretization"):
        identify(u, np.zeros((1000, 2)), DT, discretization="tustin")
    with pytest.raises(IdentificationError, match="constant"):
        identify(u, np.zeros((1000, 2)), DT, orders=[2], horizon=10)


def test_fit_percent_values() -> None:
    """Fit = 100 (1 - ||y - yhat|| / ||y - mean y||) on hand-checkable cases."""
    y = np.column_stack([np.sin(np.linspace(0, 10, 500)), np.cos(np.linspace(0, 10, 500))])
    assert np.allclose(fit_percent(y, y), [100.0, 100.0])
    assert np.allclose(fit_percent(y, np.tile(y.mean(axis=0), (500, 1))), [0.0, 0.0])
    assert np.allclose(fit_percent(y, 0.9 * y + 0.1 * y.mean(axis=0)), [90.0, 90.0])
