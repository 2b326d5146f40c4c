"""The plant's stepping rule over a batch of plants at once.

Every plant of the batch has its own model (A, B, C), integrator, saturation, initial state,
noise and quantisation. All of them step together, one sample at a time. The rule is the one of
:class:`~rfl_plant_sim.plant.simulator.PlantSimulator` (docs/conventions.md, Sample timing):

- the measurement of sample k is ``y(k) = C x(k)``, plus noise, then quantisation;
- the rates from the left are ``ydot(k) = C (A x(k) + B u(k-1))``;
- a command is clipped to ``±saturation_v``; a non-finite command applies 0 V;
- the state advances as ``x(k+1) = Ad x(k) + Bd u(k)``.

Each plant's noise comes from its own generator (numpy PCG64 seeded with its seed), drawn in
the same order for every batch size. :class:`~rfl_plant_sim.plant.simulator.PlantSimulator`,
the plant of the node and of the single closed loop, is this batch with one plant.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel

__all__ = ["BatchPlant", "PlantSpec"]

FloatArray = NDArray[np.float64]

#: Noise samples drawn ahead per plant and refill (a block of draws equals that many single
#: draws of the same generator).
NOISE_BLOCK = 4096


@dataclass(frozen=True)
class PlantSpec:
    """One plant of a batch: its model and the settings of its simulator.

    Attributes
    ----------
    model
        The continuous-time model (its ``dt`` must equal the batch's).
    saturation_v
        Symmetric input limit, V.
    initial_state
        ``x(0)`` in the model's basis; zeros when None.
    noise_std_deg
        Standard deviation of the white noise on the published theta and alpha, deg.
    noise_seed
        Seed of the plant's noise generator; None draws a fresh seed.
    quantization_deg
        Encoder resolution on theta and alpha, deg; 0 disables it.
    integrator
        ``"euler"`` or ``"zoh"``; None takes the model file's discretization.
    """

    model: PlantModel
    saturation_v: float = SATURATION_V
    initial_state: FloatArray | None = None
    noise_std_deg: float = 0.0
    noise_seed: int | None = None
    quantization_deg: float = 0.0
    integrator: str | None = None


class BatchPlant:
    """A batch of P plants of one order n, stepped together.

    Parameters
    ----------
    plants
        One :class:`PlantSpec` per plant; all models need the same order and ``dt``.

    Attributes
    ----------
    x
        (P, n) states of the current sample.
    u_prev_v
        (P,) the voltage each plant applied over the previous sample, V.
    k
        The current sample index (common to all plants).
    non_finite_commands, saturated_commands
        (P,) how many commands were not finite (0 V applied) or were clipped.
    """

    def __init__(self, plants: Sequence[PlantSpec]) -> None:
        if not plants:
            raise ValueError("a batch needs at least one plant")
        orders = {p.model.order for p in plants}
        dts = {p.model.dt for p in plants}
        if len(orders) != 1 or len(dts) != 1:
            raise ValueError(
                f"the plants of a batch need one order and one dt, got orders {sorted(orders)} "
                f"and dt {sorted(dts)}"
            )
        self.plants = tuple(plants)
        self.size = len(plants)
        self.dt = dts.pop()
        discrete = [p.model.discrete(p.integrator or p.model.discretization) for p in plants]
        self._Ad = np.stack([ad for ad, _ in discrete])
        self._bd = np.stack([bd[:, 0] for _, bd in discrete])
        self._C = np.stack([p.model.C for p in plants])
        self._A = np.stack([p.model.A for p in plants])
        self._b = np.stack([p.model.B[:, 0] for p in plants])
        self.saturation_v = np.array([float(p.saturation_v) for p in plants])
        self._limit_one = float(self.saturation_v[0])
        if not (np.all(np.isfinite(self.saturation_v)) and np.all(self.saturation_v > 0)):
            raise ValueError(f"saturation_v must be positive, got {self.saturation_v}")
        n = orders.pop()
        self._x0 = np.zeros((self.size, n))
        for i, p in enumerate(plants):
            if p.initial_state is not None:
                x0 = np.asarray(p.initial_state, dtype=np.float64)
                if x0.shape != (n,) or not np.all(np.isfinite(x0)):
                    raise ValueError(
                        f"plant {i}: initial_state must hold {n} finite numbers, "
                        f"got {p.initial_state!r}"
                    )
                self._x0[i] = x0
        self.noise_std_deg = np.array([float(p.noise_std_deg) for p in plants])
        self.quantization_deg = np.array([float(p.quantization_deg) for p in plants])
        if np.any(~np.isfinite(self.noise_std_deg)) or np.any(self.noise_std_deg < 0):
            raise ValueError(f"noise_std_deg must be >= 0, got {self.noise_std_deg}")
        if np.any(~np.isfinite(self.quantization_deg)) or np.any(self.quantization_deg < 0):
            raise ValueError(f"quantization_deg must be >= 0, got {self.quantization_deg}")
        self._noisy = np.flatnonzero(self.noise_std_deg > 0)
        self._quantized = np.flatnonzero(self.quantization_deg > 0)
        self.reset()

    def reset(self) -> None:
        """Every plant back to ``x(0)``, ``k = 0``, ``u(-1) = 0``; the noise reseeded."""
        self.x = self._x0.copy()
        self.u_prev_v = np.zeros(self.size)
        self.k = 0
        self.non_finite_commands = np.zeros(self.size, dtype=np.int64)
        self.saturated_commands = np.zeros(self.size, dtype=np.int64)
        self._rngs = {int(i): np.random.default_rng(self.plants[i].noise_seed) for i in self._noisy}
        self._noise = np.zeros((self._noisy.size, 0, 2))
        self._noise_at = 0

    def _next_noise(self) -> FloatArray:
        if self._noise_at >= self._noise.shape[1]:
            self._noise = np.stack(
                [
                    self._rngs[int(i)].normal(0.0, self.noise_std_deg[i], size=(NOISE_BLOCK, 2))
                    for i in self._noisy
                ]
            )
            self._noise_at = 0
        draw = self._noise[:, self._noise_at]
        self._noise_at += 1
        return draw

    def measure(self) -> tuple[FloatArray, FloatArray]:
        """The measurement of the current sample of every plant.

        Returns
        -------
        y_deg
            (P, 2): theta and alpha, deg, with noise and quantisation.
        ydot_deg_s
            (P, 2): their rates from the left, deg/s (noise-free).
        """
        x = self.x
        if self.size == 1:  # the same products as the einsums, without their overhead
            c = self._C[0]
            y = (c @ x[0])[None]
            ydot = (c @ (self._A[0] @ x[0] + self._b[0] * self.u_prev_v[0]))[None]
        else:
            y = np.einsum("pij,pj->pi", self._C, x)
            xdot = np.einsum("pij,pj->pi", self._A, x) + self._b * self.u_prev_v[:, None]
            ydot = np.einsum("pij,pj->pi", self._C, xdot)
        if self._noisy.size:
            y[self._noisy] += self._next_noise()
        if self._quantized.size:
            q = self.quantization_deg[self._quantized, None]
            y[self._quantized] = np.round(y[self._quantized] / q) * q
        return y, ydot

    def saturate(self, command_v: FloatArray) -> FloatArray:
        """The voltages the amplifiers apply: clipped per plant, 0 V where non-finite."""
        u = np.asarray(command_v, dtype=np.float64)
        finite = np.isfinite(u)
        return np.where(finite, np.clip(np.where(finite, u, 0.0), -self.saturation_v,
                                        self.saturation_v), 0.0)

    def step(self, command_v: FloatArray) -> FloatArray:
        """Apply one command per plant over one sample and advance to ``k + 1``.

        Returns the applied voltages, (P,), V.
        """
        if self.size == 1:  # one plant: the same rule on scalars (the node's per-sample path)
            applied_one = self.step_one(float(np.asarray(command_v).reshape(-1)[0]))
            return np.array([applied_one])
        u = np.asarray(command_v, dtype=np.float64)
        applied = self.saturate(u)
        finite = np.isfinite(u)
        self.non_finite_commands += ~finite
        self.saturated_commands += finite & (applied != u)
        self.x = np.einsum("pij,pj->pi", self._Ad, self.x) + self._bd * applied[:, None]
        self.u_prev_v = applied
        self.k += 1
        return applied

    def step_one(self, command_v: float) -> float:
        """:meth:`step` of a batch of one plant, on a scalar; returns the applied V."""
        if self.size != 1:
            raise ValueError(f"step_one steps a batch of one plant; this one has {self.size}")
        if math.isfinite(command_v):
            limit = self._limit_one
            applied = min(max(command_v, -limit), limit)
            if applied != command_v:
                self.saturated_commands[0] += 1
        else:
            self.non_finite_commands[0] += 1
            applied = 0.0
        self.x = (self._Ad[0] @ self.x[0] + self._bd[0] * applied)[None]
        self.u_prev_v[0] = applied
        self.k += 1
        return applied
