"""The plant's stepping rule over a batch of plants at once.

Every plant of the batch has its own model (A, B, C), integrator, initial state, actuator and
sensors (:class:`PlantSpec`). All of them step together, one sample at a time.
:class:`~rfl_plant_sim.plant.simulator.PlantSimulator`, the plant of the node and of the single
closed loop, is this batch with one plant. Per plant, sample k goes in this order
(docs/conventions.md, Sample timing; docs/profiles.md, Stepping order):

1. **Measurement** (:meth:`BatchPlant.measure`). ``y_true(k) = C x(k)`` and the rates from the
   left ``ydot_true(k) = C (A x(k) + B u_eff(k-1))``, with ``u_eff(k-1)`` the voltage that drove
   the state over the previous sample (step 5). With a measurement delay of m samples the
   plant publishes ``y_true`` and ``ydot_true`` of sample ``k - m`` (those of sample 0 while
   ``k < m``). Then white noise per channel (``theta_noise_std_deg``, ``alpha_noise_std_deg``)
   and quantisation per channel, ``round(y / q) q``, on y only: the rates stay noise-free and
   unquantised.
2. **Command** (:meth:`BatchPlant.step`). A non-finite ``u(k)`` applies 0 V (counted), then
   ``u(k)`` is clipped to ``±saturation_v`` (counted): the amplifier voltage ``v(k)``.
3. **Input delay** d: the voltage applied over sample k is ``v(k - d)``, 0 V while ``k < d``.
   ``u_prev_v``, what the plant publishes as ``u(k-1)`` with sample k, is ``v(k-1-d)``.
4. **Deadzone** dz: ``w = 0`` if ``|v| <= dz``, else ``v - dz sign(v)``.
5. **Base friction**, as an equivalent voltage: ``u_eff = w - Fc tanh(r / w_s) - b r``, with
   ``r`` the noise-free, undelayed theta rate of step 1, ``Fc = coulomb_friction_v``,
   ``b = viscous_friction_v_per_deg_s`` and ``w_s`` = :data:`FRICTION_SMOOTHING_DEG_S`.
6. **State**: ``x(k+1) = Ad x(k) + Bd u_eff(k)``.

With every effect off (the nominal plant) steps 3-5 are the identity and the rule is the one
of docs/conventions.md; the fast paths below skip them. The Coulomb law is smooth (tanh)
rather than a sign: the model is linear in a non-physical basis with no stiction state to stick
in, and a sign switching on a rate that crosses zero every sample would chatter; the smooth law
is deterministic and a linear slope ``Fc / w_s`` near rest.

Each plant's noise comes from its own generator (numpy PCG64 seeded with its ``noise_seed``),
drawn in the same order for every batch size: :data:`NOISE_BLOCK` (theta, alpha) pairs at a
time. A plant with the same standard deviation on both channels draws exactly what one
``noise_std_deg`` drew before the channels were split.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import KW_ONLY, dataclass

import numpy as np
from numpy.typing import NDArray

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel

__all__ = [
    "FRICTION_SMOOTHING_DEG_S",
    "MAX_DELAY_SAMPLES",
    "NOISE_BLOCK",
    "BatchPlant",
    "PlantSpec",
    "PlantSpecError",
]

FloatArray = NDArray[np.float64]

#: Noise samples drawn ahead per plant and refill (a block of draws equals that many single
#: draws of the same generator). The sample-major block of a batch holds P x 512 pairs: 8 MB for
#: a Monte-Carlo chunk of 1024 plants (4096 held 64 MB, and the refill's copy strode through it).
NOISE_BLOCK = 512
#: The rate scale ``w_s`` of the smooth Coulomb law ``Fc tanh(rate / w_s)``, deg/s: at 1 deg/s
#: the friction is 76 % of ``Fc``, at 3 deg/s 99.5 %. Its slope at rest, ``Fc / w_s`` V per
#: deg/s, stays far below what destabilises the explicit one-sample law on the paper model
#: (about 4.6 V per deg/s; docs/profiles.md), so it cannot chatter for any realistic ``Fc``.
FRICTION_SMOOTHING_DEG_S = 1.0
#: The longest input or measurement delay a plant takes, samples (20 s at 500 Hz).
MAX_DELAY_SAMPLES = 10_000

_THETA = 0


class PlantSpecError(RflError):
    """A :class:`PlantSpec` with a setting out of range (the message names plant and field)."""


@dataclass(frozen=True)
class PlantSpec:
    """One plant of a batch: its model and the settings of its simulator.

    Only ``model``, ``saturation_v`` and ``initial_state`` may be given by position. The
    actuator and sensor fields carry the names of a plant profile's ``actuator`` and
    ``sensors`` sections (docs/profiles.md); every default is the nominal plant.

    Attributes
    ----------
    model
        The continuous-time model (its order and ``dt`` must equal the batch's).
    saturation_v
        Symmetric amplifier limit, V (> 0).
    initial_state
        ``x(0)`` in the model's basis; zeros when None.
    noise_seed
        Seed of the plant's noise generator; None draws a fresh seed.
    integrator
        ``"euler"`` or ``"zoh"``; None takes the model file's discretization.
    deadzone_v
        Amplifier voltages within ``±deadzone_v`` move nothing; larger ones lose it, V.
    coulomb_friction_v
        Base Coulomb friction as an equivalent input voltage, V (smooth law, module docstring).
    viscous_friction_v_per_deg_s
        Base viscous friction, equivalent V per deg/s of theta rate.
    input_delay_samples
        Whole samples between the amplifier voltage and the motor.
    theta_quantization_deg, alpha_quantization_deg
        Resolution of the published theta and alpha, deg; 0 disables it.
    theta_noise_std_deg, alpha_noise_std_deg
        Standard deviation of the white noise on the published theta and alpha, deg.
    measurement_delay_samples
        Whole samples between a state and its published measurement.
    """

    model: PlantModel
    saturation_v: float = SATURATION_V
    initial_state: FloatArray | None = None
    _: KW_ONLY
    noise_seed: int | None = None
    integrator: str | None = None
    deadzone_v: float = 0.0
    coulomb_friction_v: float = 0.0
    viscous_friction_v_per_deg_s: float = 0.0
    input_delay_samples: int = 0
    theta_quantization_deg: float = 0.0
    alpha_quantization_deg: float = 0.0
    theta_noise_std_deg: float = 0.0
    alpha_noise_std_deg: float = 0.0
    measurement_delay_samples: int = 0

    @property
    def has_effects(self) -> bool:
        """Whether any of steps 3-5 or a measurement delay acts (module docstring)."""
        return bool(self.deadzone_v or self.coulomb_friction_v
                    or self.viscous_friction_v_per_deg_s or self.input_delay_samples
                    or self.measurement_delay_samples)


_NON_NEGATIVE = (
    "deadzone_v", "coulomb_friction_v", "viscous_friction_v_per_deg_s",
    "theta_quantization_deg", "alpha_quantization_deg",
    "theta_noise_std_deg", "alpha_noise_std_deg",
)
_DELAYS = ("input_delay_samples", "measurement_delay_samples")


def _is_real(value: object) -> bool:
    """A finite real number (not a bool)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and \
        math.isfinite(value)


def _check_spec(i: int, spec: PlantSpec, n: int) -> FloatArray:
    """Validate plant ``i`` of a batch of order ``n``; its ``x(0)``."""
    sat = spec.saturation_v
    if not (_is_real(sat) and sat > 0):
        raise PlantSpecError(f"plant {i}: saturation_v must be positive, got {sat!r}")
    for name in _NON_NEGATIVE:
        value = getattr(spec, name)
        if not (_is_real(value) and value >= 0):
            raise PlantSpecError(f"plant {i}: {name} must be >= 0, got {value!r}")
    for name in _DELAYS:
        value = getattr(spec, name)
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or \
                not 0 <= value <= MAX_DELAY_SAMPLES:
            raise PlantSpecError(
                f"plant {i}: {name} must be a whole number of samples in "
                f"[0, {MAX_DELAY_SAMPLES}], got {value!r}"
            )
    if spec.initial_state is None:
        return np.zeros(n)
    x0 = np.asarray(spec.initial_state, dtype=np.float64)
    if x0.shape != (n,) or not np.all(np.isfinite(x0)):
        raise PlantSpecError(
            f"plant {i}: initial_state must hold {n} finite numbers, got {spec.initial_state!r}"
        )
    return x0


class _Products:
    """``M_p @ v_p (+ b_p * u_p)`` for every plant p at once, to the bit of the rule's products.

    Structure of arrays: the (P, r, n) matrices are kept as (n, r, P) and the vectors come as
    (n, P) or, with ``b``, (n + 1, P) with u as the last row, so that every operation runs over
    rows of P contiguous values: one product of all terms, then their sums. The terms add up in
    the order of the per-plant products the batch took before (numpy's einsum on (P, r, n)):
    even terms in order, odd terms in order, then the two; ``b * u`` last, as in
    ``A @ x + b * u``. That order is also ``A @ x`` of one plant for the order-4 models (the
    bit-for-bit test of the rule).

    Parameters
    ----------
    matrices
        (P, r, n) one matrix per plant.
    inputs
        (P, r) the input column per plant, or None.
    """

    def __init__(self, matrices: FloatArray, inputs: FloatArray | None = None) -> None:
        full = matrices if inputs is None else np.concatenate([matrices, inputs[:, :, None]], 2)
        self._m = np.ascontiguousarray(full.transpose(2, 1, 0))
        self._n = matrices.shape[2]
        self._terms = np.empty_like(self._m)
        self._odd = np.empty(self._m.shape[1:])

    def __call__(self, v: FloatArray, out: FloatArray) -> FloatArray:
        """``out`` (r, P) from ``v`` (n, P) or (n + 1, P)."""
        terms, n, odd = self._terms, self._n, self._odd
        np.multiply(self._m, v[:, None, :], out=terms)
        out[...] = terms[0]
        for j in range(2, n, 2):
            out += terms[j]
        if n > 1:
            odd[...] = terms[1]
            for j in range(3, n, 2):
                odd += terms[j]
            out += odd
        if terms.shape[0] > n:
            out += terms[n]
        return out


class BatchPlant:
    """A batch of P plants of one order n, stepped together (module docstring for the rule).

    Parameters
    ----------
    plants
        One :class:`PlantSpec` per plant; all models need the same order and ``dt``.

    Attributes
    ----------
    x
        (P, n) states of the current sample.
    u_prev_v
        (P,) the amplifier voltage each plant applied over the previous sample,
        ``v(k-1-d)``, V.
    k
        The current sample index (common to all plants).
    non_finite_commands, saturated_commands
        (P,) how many commands were not finite (0 V applied) or were clipped.
    saturation_v, deadzone_v, coulomb_friction_v, viscous_friction_v_per_deg_s
        (P,) the actuators, V (V per deg/s).
    input_delay_samples, measurement_delay_samples
        (P,) the delays, samples.
    noise_std_deg, quantization_deg
        (P, 2) the sensors per channel (theta, alpha), deg.

    Raises
    ------
    PlantSpecError
        No plant, plants of different orders or ``dt``, or a setting out of range.
    """

    def __init__(self, plants: Sequence[PlantSpec]) -> None:
        if not plants:
            raise PlantSpecError("a batch needs at least one plant")
        orders = {p.model.order for p in plants}
        dts = {p.model.dt for p in plants}
        if len(orders) != 1 or len(dts) != 1:
            raise PlantSpecError(
                f"the plants of a batch need one order and one dt, got orders {sorted(orders)} "
                f"and dt {sorted(dts)}"
            )
        n = orders.pop()
        self._x0 = np.stack([_check_spec(i, p, n) for i, p in enumerate(plants)])
        self.plants = tuple(plants)
        self.size = len(plants)
        self.dt = dts.pop()
        discrete = [p.model.discrete(p.integrator or p.model.discretization) for p in plants]
        self._Ad = np.stack([ad for ad, _ in discrete])
        self._bd = np.stack([bd[:, 0] for _, bd in discrete])
        self._C = np.stack([p.model.C for p in plants])
        self._A = np.stack([p.model.A for p in plants])
        self._b = np.stack([p.model.B[:, 0] for p in plants])
        # the batch's products, plant index last (_Products)
        self._C_soa = _Products(self._C)
        self._Ab_soa = _Products(self._A, self._b)
        self._Adbd_soa = _Products(self._Ad, self._bd)
        self._rows = np.arange(self.size)

        def column(name: str, dtype: type = np.float64) -> NDArray:
            return np.array([getattr(p, name) for p in plants], dtype=dtype)

        self.saturation_v = column("saturation_v")
        self._limit_one = float(self.saturation_v[0])
        self.deadzone_v = column("deadzone_v")
        self.coulomb_friction_v = column("coulomb_friction_v")
        self.viscous_friction_v_per_deg_s = column("viscous_friction_v_per_deg_s")
        self.input_delay_samples = column("input_delay_samples", np.int64)
        self.measurement_delay_samples = column("measurement_delay_samples", np.int64)
        self.noise_std_deg = np.stack(
            [column("theta_noise_std_deg"), column("alpha_noise_std_deg")], axis=1)
        self.quantization_deg = np.stack(
            [column("theta_quantization_deg"), column("alpha_quantization_deg")], axis=1)
        self._effects = any(p.has_effects for p in plants)
        self._deadzone = bool(np.any(self.deadzone_v > 0))
        self._friction = bool(np.any(self.coulomb_friction_v > 0)
                              or np.any(self.viscous_friction_v_per_deg_s > 0))
        self._depth_in = int(self.input_delay_samples.max()) + 1
        self._depth_meas = int(self.measurement_delay_samples.max()) + 1
        self._noisy = np.flatnonzero(np.any(self.noise_std_deg > 0, axis=1))
        self._all_noisy = self._noisy.size == self.size
        # one scale where both channels have it: exactly the draws of the single-std plant
        self._noise_scale = {
            int(i): (float(s[0]) if s[0] == s[1] else s.copy())
            for i, s in ((i, self.noise_std_deg[i]) for i in self._noisy)
        }
        self._quantized = np.flatnonzero(np.any(self.quantization_deg > 0, axis=1))
        self._all_quantized = self._quantized.size == self.size
        q = self.quantization_deg[self._quantized]
        self._q_on = q > 0
        self._q_safe = np.where(self._q_on, q, 1.0)
        self._q_every_channel = bool(self._q_on.all())
        # the input delay line by sample slot: phase k % depth reads v(k - d) of plant p at
        # flat position ((k - d) % depth) * P + p
        depth = self._depth_in
        self._v_taps = np.array(
            [((r - self.input_delay_samples) % depth) * self.size + self._rows
             for r in range(depth)], dtype=np.intp)
        self.reset()

    # -- state ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Every plant back to ``x(0)``, ``k = 0``, ``u(-1) = 0``; delay lines and noise too."""
        if self.size == 1:
            self.x = self._x0.copy()
        else:  # [x(k); u_eff(k-1)] by rows, and the buffer of the next sample's
            self._z = np.zeros((self._x0.shape[1] + 1, self.size))
            self._z[:-1] = self._x0.T
            self._z_next = np.empty_like(self._z)
            self.x = self._z[:-1].T
        self.u_prev_v = np.zeros(self.size)
        self._u_eff = np.zeros(self.size)
        self.k = 0
        self.non_finite_commands = np.zeros(self.size, dtype=np.int64)
        self.saturated_commands = np.zeros(self.size, dtype=np.int64)
        self._rngs = {int(i): np.random.default_rng(self.plants[i].noise_seed) for i in self._noisy}
        self._noise = np.empty((NOISE_BLOCK, self._noisy.size, 2))  # sample-major
        self._noise_scales = np.array(
            [np.broadcast_to(self._noise_scale[int(i)], (2,)) for i in self._noisy]
        ).reshape(self._noisy.size, 1, 2)
        self._noise_at = NOISE_BLOCK  # drawn at the first measurement
        self._v_line = np.zeros((self._depth_in, self.size))  # slot k % depth holds v(k)
        if self._depth_meas > 1:  # every slot holds sample 0 until overwritten
            y, ydot = self._true_measurement()
            self._y_line = np.repeat(y[:, None, :], self._depth_meas, axis=1)
            self._ydot_line = np.repeat(ydot[:, None, :], self._depth_meas, axis=1)

    def _true_measurement(self) -> tuple[FloatArray, FloatArray]:
        """``y_true(k)`` and ``ydot_true(k)``, each (P, 2): step 1 without delay, noise or
        quantisation.
        """
        if self.size == 1:  # the products of the rule, without the batch's overhead
            x = self.x
            u = self._u_eff if self._effects else self.u_prev_v
            c = self._C[0]
            y = (c @ x[0])[None]
            ydot = (c @ (self._A[0] @ x[0] + self._b[0] * u[0]))[None]
            return y, ydot
        z = self._z  # its last row is u: the batch keeps it there (step)
        y = self._C_soa(z[:-1], np.empty((2, self.size)))
        xdot = self._Ab_soa(z, np.empty((z.shape[0] - 1, self.size)))
        return y.T, self._C_soa(xdot, np.empty((2, self.size))).T

    def _next_noise(self) -> FloatArray:
        if self._noise_at >= NOISE_BLOCK:
            # scale x standard normal is bit for bit what normal(0, scale) draws; each plant
            # draws into its own contiguous rows, then one transposing copy (writing a plant's
            # column of the sample-major block directly strides across all of it)
            drawn = np.empty((self._noisy.size, NOISE_BLOCK, 2))
            for j, i in enumerate(self._noisy):
                self._rngs[int(i)].standard_normal(out=drawn[j])
            drawn *= self._noise_scales
            self._noise[:] = drawn.transpose(1, 0, 2)
            self._noise_at = 0
        draw = self._noise[self._noise_at]
        self._noise_at += 1
        return draw

    # -- the rule ------------------------------------------------------------------------
    def measure(self) -> tuple[FloatArray, FloatArray]:
        """Step 1: the measurement of the current sample of every plant.

        Noise is drawn once per call.

        Returns
        -------
        y_deg
            (P, 2): theta and alpha, deg, delayed, with noise and quantisation.
        ydot_deg_s
            (P, 2): their rates from the left, deg/s, delayed (noise-free, unquantised).
        """
        if self._depth_meas > 1:
            slot = (self.k - self.measurement_delay_samples) % self._depth_meas
            y = self._y_line[self._rows, slot]
            ydot = self._ydot_line[self._rows, slot]
        else:
            y, ydot = self._true_measurement()
        if self._all_noisy:
            y = y + self._next_noise()
        elif self._noisy.size:
            y[self._noisy] += self._next_noise()
        if self._all_quantized:
            q = self._q_safe
            if self._q_every_channel:
                y = np.round(y / q)
                y *= q
            else:
                y = np.where(self._q_on, np.round(y / q) * q, y)
        elif self._quantized.size:
            q, raw = self._q_safe, y[self._quantized]
            y[self._quantized] = np.where(self._q_on, np.round(raw / q) * q, raw)
        return y, ydot

    def saturate(self, command_v: FloatArray) -> FloatArray:
        """Step 2: the amplifier voltages, clipped per plant, 0 V where non-finite."""
        u = np.asarray(command_v, dtype=np.float64)
        finite = np.isfinite(u)
        return np.where(finite, np.clip(np.where(finite, u, 0.0), -self.saturation_v,
                                        self.saturation_v), 0.0)

    def step(self, command_v: FloatArray) -> FloatArray:
        """Steps 2-6: apply one command per plant over one sample and advance to ``k + 1``.

        Returns
        -------
        ndarray
            (P,) the amplifier voltages applied over sample k, ``v(k - d)``, V (the next
            ``u_prev_v``).
        """
        if self.size == 1:  # one plant: the same rule on scalars (the node's per-sample path)
            applied_one = self.step_one(float(np.asarray(command_v).reshape(-1)[0]))
            return np.array([applied_one])
        u = np.asarray(command_v, dtype=np.float64)
        finite = np.isfinite(u)
        if finite.all():  # the common case: clip only
            applied = np.clip(u, -self.saturation_v, self.saturation_v)
            self.saturated_commands += applied != u
        else:
            applied = self.saturate(u)
            self.non_finite_commands += ~finite
            self.saturated_commands += finite & (applied != u)
        if self._effects:
            return self._advance(applied)
        self._next_state(applied)
        self.u_prev_v = applied
        self.k += 1
        return applied

    def _next_state(self, w: FloatArray) -> None:
        """Step 6 of a batch: ``x(k+1) = Ad x(k) + Bd w(k)``; ``w`` stays as the input row."""
        z, z_next = self._z, self._z_next
        z[-1] = w
        self._Adbd_soa(z, z_next[:-1])
        z_next[-1] = w
        self._z, self._z_next = z_next, z
        self.x = z_next[:-1].T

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
        if self._effects:
            return float(self._advance(np.array([applied]))[0])
        self.x = (self._Ad[0] @ self.x[0] + self._bd[0] * applied)[None]
        self.u_prev_v[0] = applied
        self.k += 1
        return applied

    def _advance(self, v: FloatArray) -> FloatArray:
        """Steps 3-6 on the amplifier voltages ``v(k)`` (P,); returns ``v(k - d)``."""
        k = self.k
        if self._depth_in > 1:
            phase = k % self._depth_in
            self._v_line[phase] = v
            v = np.take(self._v_line, self._v_taps[phase])
        w = v
        if self._deadzone:
            dz = self.deadzone_v
            w = np.where(np.abs(v) <= dz, 0.0, v - dz * np.sign(v))
        if self._friction:
            rate = self._true_measurement()[1][:, _THETA]
            w = (w - self.coulomb_friction_v * np.tanh(rate / FRICTION_SMOOTHING_DEG_S)
                 - self.viscous_friction_v_per_deg_s * rate)
        if self.size == 1:
            self.x = (self._Ad[0] @ self.x[0] + self._bd[0] * w[0])[None]
        else:
            self._next_state(w)
        self.u_prev_v = v
        self._u_eff = w
        self.k = k + 1
        if self._depth_meas > 1:
            y, ydot = self._true_measurement()
            slot = self.k % self._depth_meas
            self._y_line[:, slot] = y
            self._ydot_line[:, slot] = ydot
        return v
