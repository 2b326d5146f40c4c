"""Excitation signals and open-loop data sets, made with the plant's own stepping code.

- :func:`random_step_voltage`: the paper's training input (§2.4): a new level uniform in
  [-1.5, 1.5] V every 2 s.
- :func:`pseudo_random_square_voltage`: the identification excitation (§2.3): a square wave
  whose amplitude and half-period vary at random within safe limits.
- :func:`open_loop_record`: drive the plant (same :class:`PlantSimulator` as the plant node)
  and return a :class:`RunRecord`.
- :func:`inverse_training_set`: regressors and targets for an inverse model, where the desired
  output theta_ref is the plant's own theta (its future values for preview terms).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.regressor import RegressorSpec, build_regressor_matrix
from rfl_plant_sim.common.bounds import sample_count
from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.plant.batch import PlantSpec
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel
from rfl_plant_sim.plant.simulator import PlantSimulator

__all__ = [
    "DataRecipe",
    "inverse_training_set",
    "open_loop_record",
    "pseudo_random_square_voltage",
    "random_step_voltage",
    "spec_open_loop_record",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DataRecipe:
    """How a training set was made (recorded in the sidecar)."""

    kind: str = "random_step"
    duration_s: float = 1000.0
    hold_s: float = 2.0
    low_v: float = -1.5
    high_v: float = 1.5
    seed: int = 0
    integrator: str = "euler"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dict(self.__dict__)


def random_step_voltage(
    duration_s: float, dt_s: float, hold_s: float = 2.0, low_v: float = -1.5,
    high_v: float = 1.5, seed: int = 0,
) -> FloatArray:
    """Piecewise-constant voltage, a new level uniform in [low_v, high_v] every ``hold_s``.

    Raises
    ------
    LimitError
        ``duration_s`` is not positive or holds more than
        :data:`~rfl_plant_sim.common.bounds.MAX_SAMPLES` samples of ``dt_s``.
    """
    n = sample_count("the excitation length", duration_s, dt_s)
    per = max(int(round(hold_s / dt_s)), 1)
    levels = np.random.default_rng(seed).uniform(low_v, high_v, size=-(-n // per))
    return np.repeat(levels, per)[:n]


def pseudo_random_square_voltage(
    duration_s: float, dt_s: float, amplitude_v: tuple[float, float] = (1.0, 3.0),
    half_period_s: tuple[float, float] = (0.05, 0.5), seed: int = 0,
) -> FloatArray:
    """Square wave of random amplitude (V) and random half-periods (s), alternating sign.

    The defaults excite the 3.6 Hz flexible mode enough that alpha stands well above 0.01 deg
    of measurement noise (std ~0.16 deg, a free-run fit ceiling of ~94 %) while |alpha| stays
    within the paper's quasi-linear +-5 deg.

    Raises
    ------
    LimitError
        As :func:`random_step_voltage`.
    """
    rng = np.random.default_rng(seed)
    n = sample_count("the excitation length", duration_s, dt_s)
    out = np.empty(n)
    k, sign = 0, 1.0
    while k < n:
        length = max(int(round(rng.uniform(*half_period_s) / dt_s)), 1)
        out[k : k + length] = sign * rng.uniform(*amplitude_v)
        k += length
        sign = -sign
    return out


def open_loop_record(
    model: PlantModel, voltage_v: FloatArray, noise_std_deg: float = 0.0,
    noise_seed: int | None = None, integrator: str | None = None,
) -> RunRecord:
    """Drive the plant with ``voltage_v`` (V per sample); record what the plant node publishes."""
    return spec_open_loop_record(PlantSpec(
        model, noise_seed=noise_seed, integrator=integrator,
        theta_noise_std_deg=noise_std_deg, alpha_noise_std_deg=noise_std_deg), voltage_v)


def spec_open_loop_record(spec: PlantSpec, voltage_v: FloatArray) -> RunRecord:
    """:func:`open_loop_record` of any plant, e.g. a profile's (``profile.plant_spec(model)``),
    with its sensors and actuator.
    """
    model = spec.model
    plant = PlantSimulator.from_spec(spec)
    u = np.asarray(voltage_v, dtype=np.float64)
    n = u.size
    cols = np.empty((5, n))
    for k in range(n):
        s = plant.measure()
        cols[:, k] = (s.theta_deg, s.alpha_deg, s.theta_rate_deg_s, s.alpha_rate_deg_s,
                      s.u_prev_v)
        plant.step(u[k])
    return RunRecord(
        t_s=np.arange(n) * model.dt,
        theta_deg=cols[0], alpha_deg=cols[1], theta_rate_deg_s=cols[2],
        alpha_rate_deg_s=cols[3], u_prev_v=cols[4], command_v=u.copy(),
        ref_deg=np.full(n, np.nan), meta={"source": "open_loop"},
    )


def inverse_training_set(
    record: RunRecord, spec: RegressorSpec, dt_s: float
) -> tuple[FloatArray, FloatArray]:
    """``(X, u)`` for an inverse model: theta_ref is replaced by the plant's own theta."""
    applied = np.clip(record.command_v, -SATURATION_V, SATURATION_V)
    X, target, _ = build_regressor_matrix(
        spec,
        {
            "theta": record.theta_deg, "alpha": record.alpha_deg,
            "theta_dot": record.theta_rate_deg_s, "alpha_dot": record.alpha_rate_deg_s,
            "u": applied, "theta_ref": record.theta_deg,
        },
        dt_s,
    )
    return X, target


def array_hash(*arrays: FloatArray) -> str:
    """Short SHA-256 of the arrays' bytes, to identify a data set in a sidecar."""
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]
