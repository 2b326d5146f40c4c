"""Confidence intervals of what a control engineer reads off an identified model.

From the covariance of the model's modal parameters (:mod:`.covariance`), each quantity ``q``
below is propagated to first order (the delta method), ``var(q) = g^T P g`` with ``g`` the
gradient of ``q`` over the parameters (central differences, steps of 1e-3 standard deviations),
and its interval at confidence ``c`` is ``q +- z std``, ``z = Phi^-1((1 + c) / 2)`` (1.96 at
95 %). The quantities are functions of the model alone:

- every pole: a real pole ``s`` (rad/s), a pair's ``sigma`` and ``omega`` (rad/s), its natural
  frequency ``w_n = |sigma + j omega|`` (rad/s and Hz) and damping ratio ``-sigma / w_n``;
- the flexible mode: the pair with the smallest damping ratio;
- the motor: the slowest real pole (the rigid body's, near 0), the motor's velocity gain (the
  residue of theta at that pole, deg/s per V: theta(s)/V ~ K / (s - p) at low frequency),
  and the next real pole with its time constant ``-1 / p`` (s);
- the DC gains ``-C A^-1 B`` of theta and alpha, deg/V.

Roles (which pair is the flexible mode, which real pole the motor's) are chosen at the estimate
and kept for the derivatives. A model without a pair has no flexible mode, one with fewer than
two real poles no motor pole: those quantities are left out.

The free-run fit's interval (:func:`fit_interval`) covers the fit the model scores on a
repeat of the validation experiment (same input, fresh noise): its spread comes from the
validation noise, through ``||e||^2`` whose variance is the Bartlett long-run variance of
``e_k^2``, plus the parameters' share, ``g^T P g`` with ``g`` the fit's gradient.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rfl_msgs_tools.analysis.identification.covariance import bartlett_long_run, newey_west_lag
from rfl_msgs_tools.analysis.identification.shapes import OUTPUT_NAMES, FloatArray
from rfl_plant_sim.common.numeric import finite_or_none
from rfl_plant_sim.plant.parametric import (
    ModalNormal,
    ModalParameters,
    modal_model,
    parameter_names,
)

__all__ = [
    "DEFAULT_CONFIDENCE",
    "UNITS",
    "Interval",
    "ModelUncertainty",
    "build_uncertainty",
    "central_steps",
    "delta_std",
    "fit_interval",
    "model_quantities",
    "z_value",
]

#: Confidence of the intervals ``rfl identify`` reports by default.
DEFAULT_CONFIDENCE = 0.95

_STEP_IN_STD = 1e-3  # central-difference step of the delta method, in standard deviations
_STEP_FLOOR = 1e-9  # ... at least this, relative to 1 + |value|


def z_value(confidence: float) -> float:
    """``Phi^-1((1 + confidence) / 2)``: the half-width of a two-sided interval in std."""
    from scipy.stats import norm  # here: scipy.stats costs every ``rfl`` start a second

    return float(norm.ppf(0.5 * (1.0 + confidence)))


@dataclass(frozen=True)
class Interval:
    """A quantity, its standard deviation and its two-sided interval.

    Attributes
    ----------
    value, std, low, high
        In ``unit``; ``low, high = value -+ z std``.
    unit
        The unit, e.g. ``rad/s``.
    """

    value: float
    std: float
    low: float
    high: float
    unit: str

    @classmethod
    def normal(cls, value: float, std: float, z: float, unit: str) -> Interval:
        """``value +- z std``."""
        return cls(float(value), float(std), float(value - z * std), float(value + z * std), unit)

    def contains(self, x: float) -> bool:
        """Whether ``low <= x <= high``."""
        return self.low <= x <= self.high

    def to_dict(self) -> dict[str, Any]:
        """``{value, std, low, high, unit}`` (non-finite numbers become None)."""
        return {"value": finite_or_none(self.value), "std": finite_or_none(self.std),
                "low": finite_or_none(self.low), "high": finite_or_none(self.high),
                "unit": self.unit}


#: Units of the named quantities of :func:`model_quantities`.
UNITS = {
    "flex_natural_frequency_rad_s": "rad/s", "flex_natural_frequency_hz": "Hz",
    "flex_damping_ratio": "-", "flex_sigma_rad_s": "rad/s", "flex_omega_rad_s": "rad/s",
    "slow_pole_rad_s": "rad/s", "motor_velocity_gain_deg_s_per_v": "deg/s/V",
    "motor_pole_rad_s": "rad/s", "motor_time_constant_s": "s",
    "dc_gain_theta_deg_per_v": "deg/V", "dc_gain_alpha_deg_per_v": "deg/V",
}


def _blocks(structure: tuple[str, ...]) -> list[tuple[str, int, int]]:
    """``(kind, parameter index, state index)`` per block."""
    out, i, k = [], 0, 0
    for kind in structure:
        out.append((kind, i, k))
        i += 1 if kind == "real" else 2
        k += 1 if kind == "real" else 2
    return out


def model_quantities(
    structure: tuple[str, ...], dt: float, discretization: str, values: FloatArray
) -> Callable[[FloatArray], dict[str, float]]:
    """The named quantities (module docstring) as a function of the parameter vector.

    The roles are fixed from ``values`` (the estimate); the returned function maps any
    parameter vector of the same structure to ``{name: value}``, plus ``pole{i}`` (real) and
    ``sigma{i}, omega{i}, wn{i}_rad_s, zeta{i}`` (pairs) per block.
    """
    blocks = _blocks(structure)
    pairs = [(i, k) for kind, i, k in blocks if kind == "pair"]
    reals = [(i, k) for kind, i, k in blocks if kind == "real"]
    flex = None
    if pairs:
        flex = min(pairs, key=lambda b: -values[b[0]] / math.hypot(values[b[0]], values[b[0] + 1]))
    reals = sorted(reals, key=lambda b: abs(values[b[0]]))

    def quantities(v: FloatArray) -> dict[str, float]:
        out: dict[str, float] = {}
        for kind, i, _ in blocks:
            if kind == "real":
                out[f"pole{i}"] = float(v[i])
            else:
                wn = math.hypot(v[i], v[i + 1])
                out[f"sigma{i}"], out[f"omega{i}"] = float(v[i]), float(v[i + 1])
                out[f"wn{i}_rad_s"], out[f"zeta{i}"] = wn, -float(v[i]) / wn
        if flex is not None:
            i = flex[0]
            wn = math.hypot(v[i], v[i + 1])
            out["flex_natural_frequency_rad_s"] = wn
            out["flex_natural_frequency_hz"] = wn / (2 * math.pi)
            out["flex_damping_ratio"] = -float(v[i]) / wn
            out["flex_sigma_rad_s"], out["flex_omega_rad_s"] = float(v[i]), float(v[i + 1])
        model = modal_model(structure, v, dt, discretization)
        if reals:
            i, k = reals[0]
            out["slow_pole_rad_s"] = float(v[i])
            out["motor_velocity_gain_deg_s_per_v"] = float(model.C[0, k] * model.B[k, 0])
        if len(reals) > 1:
            i, _ = reals[1]
            out["motor_pole_rad_s"] = float(v[i])
            out["motor_time_constant_s"] = -1.0 / float(v[i])
        with np.errstate(divide="ignore", invalid="ignore"):
            try:
                dc = model.dc_gain()
            except np.linalg.LinAlgError:
                dc = np.full(2, np.inf)
        out["dc_gain_theta_deg_per_v"], out["dc_gain_alpha_deg_per_v"] = map(float, dc)
        return out

    return quantities


def central_steps(values: FloatArray, cov: FloatArray) -> FloatArray:
    """The central-difference step per parameter: 1e-3 of its standard deviation, at least
    1e-9 (1 + |value|).
    """
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return np.maximum(_STEP_IN_STD * std, _STEP_FLOOR * (1.0 + np.abs(values)))


def delta_std(
    f: Callable[[FloatArray], dict[str, float]], values: FloatArray, cov: FloatArray
) -> tuple[dict[str, float], dict[str, float]]:
    """Values and first-order standard deviations of every output of ``f`` at ``values``.

    Central differences along each parameter (:func:`central_steps`).
    """
    centre = f(values)
    steps = central_steps(values, cov)
    grads = {k: np.zeros(values.size) for k in centre}
    for j in range(values.size):
        h = steps[j]
        up, down = values.copy(), values.copy()
        up[j] += h
        down[j] -= h
        fu, fd = f(up), f(down)
        for k in centre:
            grads[k][j] = (fu[k] - fd[k]) / (2 * h)
    out = {}
    for k, g in grads.items():
        var = float(g @ cov @ g)
        out[k] = math.sqrt(var) if math.isfinite(var) and var >= 0 else math.nan
    return centre, out


def fit_interval(
    y: FloatArray, yhat: FloatArray, z: float, param_var: FloatArray | None = None
) -> dict[str, Interval]:
    """Interval of the free-run fit per output (module docstring).

    Parameters
    ----------
    y, yhat : ndarray, shape (N, 2)
        Measured and simulated validation outputs, deg.
    z
        Half-width in standard deviations (:func:`z_value`).
    param_var : ndarray, shape (2,), optional
        The parameters' share of the fit's variance per output, %^2.
    """
    e = y - yhat
    se = np.sum(e**2, axis=0)
    sy = np.sum((y - y.mean(axis=0)) ** 2, axis=0)
    sq = e**2 - (e**2).mean(axis=0)
    lag, _, _ = newey_west_lag(e)
    out = {}
    for o, name in enumerate(OUTPUT_NAMES):
        if sy[o] <= 0 or se[o] <= 0:
            out[name] = Interval.normal(math.nan, math.nan, z, "%")
            continue
        var_se = float(bartlett_long_run(sq[:, o : o + 1], lag)[0, 0])
        dfit = -100.0 / (2.0 * math.sqrt(se[o] * sy[o]))
        var = dfit**2 * var_se + (0.0 if param_var is None else float(param_var[o]))
        fit = 100.0 * (1.0 - math.sqrt(se[o] / sy[o]))
        out[name] = Interval.normal(fit, math.sqrt(max(var, 0.0)), z, "%")
    return out


@dataclass(frozen=True)
class ModelUncertainty:
    """The covariance of an identified model's parameters and the intervals it gives.

    Attributes
    ----------
    confidence
        Of the intervals, in (0, 1).
    structure
        ``"real"`` or ``"pair"`` per block of the modal form.
    names
        The parameters, in order (:func:`rfl_plant_sim.plant.parametric.parameter_names`).
    values
        (d,) the estimate, rad/s and deg.
    covariance
        (d, d) its covariance (the sandwich of :mod:`.covariance`, the initial state
        marginalised out).
    naive_std_ratio
        (d,) the sandwich's standard deviation over the textbook ``s^2 (J^T J)^-1`` one, per
        parameter (about 1 for white residuals; above 1 for coloured ones).
    lag, white_lag
        The Newey-West lag and the first lag at which the residuals look white, samples.
    autocorrelation_lag1
        ``{output: rho(1)}`` of the identification residual.
    dt, discretization
        Of the model.
    quantities
        ``{name: Interval}``: the named quantities and every pole's parameters.
    fit_free_run_pct
        ``{output: Interval}`` of the free-run validation fit, %.
    free_run_std
        (Nv, 2) standard deviation of the validation free run from the parameters' covariance
        (delta method), deg: the plot's band.
    """

    confidence: float
    structure: tuple[str, ...]
    names: tuple[str, ...]
    values: FloatArray = field(repr=False)
    covariance: FloatArray = field(repr=False)
    naive_std_ratio: FloatArray = field(repr=False)
    lag: int
    white_lag: int
    autocorrelation_lag1: dict[str, float]
    dt: float
    discretization: str
    quantities: dict[str, Interval]
    fit_free_run_pct: dict[str, Interval]
    free_run_std: FloatArray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)

    @property
    def std(self) -> FloatArray:
        """(d,) standard deviation of each parameter."""
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    def parameters(self) -> ModalParameters:
        """The estimate as :class:`ModalParameters`."""
        return ModalParameters(self.structure, tuple(float(v) for v in self.values), self.dt,
                               self.discretization)

    def normal(self, confidence: float) -> ModalNormal:
        """The normal over the parameters, kept in its ``confidence`` ellipsoid (a profile's
        ``model.parameters``).
        """
        cov = tuple(tuple(float(v) for v in row) for row in self.covariance)
        return ModalNormal(self.parameters(), cov, float(confidence))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the parameters with their std, the covariance, the method's numbers,
        the intervals of every quantity and of the fit.
        """
        return {
            "confidence": float(self.confidence),
            "method": "output-error sandwich H^-1 S H^-1, Newey-West (Bartlett) S; delta method",
            "structure": list(self.structure),
            "parameters": {n: {"value": float(v), "std": float(s)}
                           for n, v, s in zip(self.names, self.values, self.std)},
            "covariance": [[float(v) for v in row] for row in self.covariance],
            "sandwich_over_naive_std": {n: finite_or_none(r)
                                        for n, r in zip(self.names, self.naive_std_ratio)},
            "newey_west_lag": int(self.lag),
            "white_lag": int(self.white_lag),
            "residual_autocorrelation_lag1": dict(self.autocorrelation_lag1),
            "quantities": {k: v.to_dict() for k, v in self.quantities.items()},
            "fit_free_run_pct": {k: v.to_dict() for k, v in self.fit_free_run_pct.items()},
        }


def build_uncertainty(
    structure: tuple[str, ...], values: FloatArray, covariance: FloatArray, naive: FloatArray,
    lag: int, white_lag: int, rho1: tuple[float, ...], dt: float, discretization: str,
    confidence: float, fit: dict[str, Interval], free_run_std: FloatArray,
) -> ModelUncertainty:
    """Assemble a :class:`ModelUncertainty`: every quantity's interval by the delta method."""
    z = z_value(confidence)
    f = model_quantities(structure, dt, discretization, values)
    centre, std = delta_std(f, values, covariance)
    units = {**UNITS}
    quantities = {k: Interval.normal(centre[k], std[k], z, units.get(k, _unit_of(k)))
                  for k in centre}
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.sqrt(np.clip(np.diag(covariance), 0, None)) / np.sqrt(
            np.clip(np.diag(naive), 0, None))
    return ModelUncertainty(
        confidence=float(confidence), structure=tuple(structure),
        names=tuple(parameter_names(structure)), values=values, covariance=covariance,
        naive_std_ratio=ratio, lag=lag, white_lag=white_lag,
        autocorrelation_lag1=dict(zip(OUTPUT_NAMES, rho1)), dt=dt,
        discretization=discretization, quantities=quantities, fit_free_run_pct=fit,
        free_run_std=free_run_std,
    )


def _unit_of(name: str) -> str:
    return "-" if name.startswith("zeta") else "rad/s"
