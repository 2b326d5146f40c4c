"""Training data of the preview inverse model: the h-step inverse learned from plant data.

The paper's one-step inverse (eq. 13) cannot work on this plant: the θ channel is
non-minimum-phase (C·B < 0, right-half-plane zeros), so the exact one-step inverse is unstable.
The *h-step* inverse is well behaved. If the voltage is constant over ``[k, k+h)``,

    θ(k+h) = C₀ Ad^h x(k) + g_h u(k),        g_h = C₀ Σ_{j<h} Ad^j Bd,

and the state is a linear function of the published window, ``x(k) = M⁻¹ [y(k); ẏ(k) − C B
u(k−1)]`` with ``M = [C; C A]`` of full rank (docs/conventions.md, Sample timing: the rates are
from the left). So

    u(k) = (θ(k+h) − C₀ Ad^h x(k)) / g_h = F(θ(k+h), θ(k), α(k), θ̇(k), α̇(k), u(k−1))

is an exact, *linear* map from "the θ I want h samples from now" and the measured window to the
voltage (:func:`predictive_inverse_weights`). An MLP learns F **from plant data**. With
|u| ≤ 10 V the map that the saturated plant inverts is ``sat(F)``: a desired θ beyond what
10 V reaches in h samples maps to the limit.

Training data (:class:`PreviewRecipe`, :func:`preview_voltage`, :func:`preview_dataset`)
---------------------------------------------------------------------------------------
* Open-loop simulation of the plant with the plant's own stepping code
  (:func:`~rfl_inverse_controller.training.data.open_loop_record`, Euler by default).
* Excitation on the preview's time scale: a random step voltage made of *long* holds of
  ``h .. long_hold_max·h`` samples and, with probability ``short_prob``, *short* holds of
  ``1 .. h−1`` samples between them (they excite the flexible mode and make u(k−1) differ from
  u(k) at the start of the next long hold). A level is ±10 V (the saturation, probability
  ``sat_prob``), uniform in ±``small_v`` (slow motion near rest, probability ``small_prob``) or
  uniform in ±``amplitude_v``.
* Samples: only the k at which the applied voltage stays constant over ``[k, k+h)``, so that
  θ(k+h) is exactly determined by the window and u(k) (the relation above holds to round-off;
  :func:`predictive_inverse_weights` checks it). The regressor's desired-θ entry is the
  plant's own θ(k+h); the target is the applied u(k).
* Saturation samples: every kept sample with |u(k)| = 10 V is copied ``sat_copies`` times with
  the desired θ pushed beyond θ(k+h) by δ ~ U(0, ``sat_extra_deg``) in the direction of u, with
  the same target ±10 V: what the saturated plant does for a target it cannot reach in h
  samples. These are the only samples whose desired θ is not one the plant reached.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.regressor import (
    CURRENT_STATE_TERMS,
    RegressorSpec,
    build_regressor_matrix,
)
from rfl_inverse_controller.training.data import array_hash, open_loop_record
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel

__all__ = [
    "PreviewData",
    "PreviewError",
    "PreviewRecipe",
    "constant_ahead",
    "predictive_inverse_weights",
    "preview_dataset",
    "preview_spec",
    "preview_voltage",
]

FloatArray = NDArray[np.float64]


class PreviewError(RflError):
    """A preview recipe, horizon or preview length is invalid."""


def preview_spec(preview: int) -> RegressorSpec:
    """``[theta_ref(k+p), theta(k), alpha(k), theta_dot(k), alpha_dot(k), u(k-1)]``."""
    if isinstance(preview, bool) or not isinstance(preview, int) or preview < 0:
        raise PreviewError(f"preview must be a whole number of samples >= 0, got {preview!r}")
    return RegressorSpec.parse([f"theta_ref@{-preview}", *CURRENT_STATE_TERMS])


def predictive_inverse_weights(model: PlantModel, horizon: int) -> tuple[FloatArray, float]:
    """Weights ``w`` (6,) with ``u(k) = w · phi(k)`` for the regressor of :func:`preview_spec`.

    ``phi = [θ_des(k+h), θ(k), α(k), θ̇(k), α̇(k), u(k−1)]``; returns ``(w, g_h)``. This is the
    exact h-step inverse of the model when u is constant over ``[k, k+h)``.
    """
    if horizon < 1:
        raise PreviewError(f"horizon must be >= 1 sample, got {horizon}")
    A, B, C = model.A, model.B, model.C
    Ad, Bd = model.discrete()
    M = np.vstack([C, C @ A])
    Minv = np.linalg.inv(M)
    acc = np.zeros_like(Bd)
    power = np.eye(model.order)
    for _ in range(horizon):
        acc += power @ Bd
        power = Ad @ power
    g = float((C[0] @ acc)[0])
    state = -(C[0] @ power @ Minv) / g  # acts on [θ, α, θ̇ − CB₀u, α̇ − CB₁u]
    cb = (C @ B).ravel()
    u_prev = -float(state[2] * cb[0] + state[3] * cb[1])
    return np.concatenate([[1.0 / g], state, [u_prev]]), g


@dataclass(frozen=True)
class PreviewRecipe:
    """How the preview training set is made (recorded in the sidecar; see module docstring).

    Hold lengths are in multiples of the horizon h; voltages in V; angles in deg.
    """

    horizon: int = 50
    duration_s: float = 400.0
    long_hold_max: float = 2.0
    short_prob: float = 0.5
    sat_prob: float = 0.2
    small_prob: float = 0.3
    small_v: float = 2.0
    amplitude_v: float = SATURATION_V
    sat_copies: int = 1
    sat_extra_deg: float = 45.0
    seed: int = 0
    integrator: str = "euler"

    def __post_init__(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise PreviewError(
                f"horizon must be a positive number of samples, got {self.horizon!r}")
        if not self.duration_s > 0:
            raise PreviewError(f"duration_s must be positive, got {self.duration_s}")
        if not self.long_hold_max >= 1.0:
            raise PreviewError(f"long_hold_max must be >= 1 (holds >= h), got {self.long_hold_max}")
        for name in ("short_prob", "sat_prob", "small_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise PreviewError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.sat_prob + self.small_prob > 1.0:
            raise PreviewError("sat_prob + small_prob must not exceed 1")
        if not 0 < self.amplitude_v <= SATURATION_V or not 0 < self.small_v <= SATURATION_V:
            raise PreviewError(f"voltages must be in (0, {SATURATION_V}] V")
        if self.sat_copies < 0 or self.sat_extra_deg < 0:
            raise PreviewError("sat_copies and sat_extra_deg must be >= 0")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


def preview_voltage(recipe: PreviewRecipe, dt_s: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """The excitation ``u(0..N-1)`` (V) and a mask of the samples that start a long hold.

    Long holds last ``h .. long_hold_max h`` samples; each is preceded, with probability
    ``short_prob``, by a short hold of ``1 .. h-1`` samples. Levels: ±10 V with probability
    ``sat_prob``, uniform in ±small_v with ``small_prob``, else uniform in ±amplitude_v.
    """
    rng = np.random.default_rng(recipe.seed)
    h = recipe.horizon
    n = int(round(recipe.duration_s / dt_s))
    u = np.empty(n)
    long_start = np.zeros(n, dtype=bool)
    long_max = max(int(math.floor(recipe.long_hold_max * h)), h)

    def level() -> float:
        r = rng.uniform()
        if r < recipe.sat_prob:
            return float(rng.choice([-SATURATION_V, SATURATION_V]))
        if r < recipe.sat_prob + recipe.small_prob:
            return float(rng.uniform(-recipe.small_v, recipe.small_v))
        return float(rng.uniform(-recipe.amplitude_v, recipe.amplitude_v))

    k = 0
    while k < n:
        if h > 1 and rng.uniform() < recipe.short_prob:
            length = int(rng.integers(1, h))
            u[k : k + length] = level()
            k += length
            if k >= n:
                break
        length = int(rng.integers(h, long_max + 1))
        u[k : k + length] = level()
        long_start[k] = True
        k += length
    return u, long_start


@dataclass(frozen=True)
class PreviewData:
    """A preview training set: regressors ``X`` (M, 6) in :func:`preview_spec` order, targets."""

    X: FloatArray
    y: FloatArray
    k: NDArray[np.int64]
    n_exact: int
    n_switch: int
    n_saturation: int
    hash: str
    excitation_hash: str

    def summary(self) -> dict[str, Any]:
        """Counts and hash, for the sidecar."""
        return {
            "samples": int(self.X.shape[0]),
            "exact_samples": self.n_exact,
            "switch_samples": self.n_switch,
            "saturation_samples": self.n_saturation,
            "hash": self.hash,
            "excitation_hash": self.excitation_hash,
        }


def constant_ahead(u: FloatArray, horizon: int) -> NDArray[np.bool_]:
    """``mask[k]``: ``u`` is constant over ``[k, k + horizon)`` (and k + horizon < N)."""
    n = u.size
    # remaining[k] = number of samples from k to the end of k's constant run
    remaining = np.empty(n, dtype=np.int64)
    remaining[-1] = 1
    for i in range(n - 2, -1, -1):
        remaining[i] = remaining[i + 1] + 1 if u[i] == u[i + 1] else 1
    mask = remaining >= horizon
    mask[max(n - horizon, 0) :] = False
    return mask


def preview_dataset(model: PlantModel, recipe: PreviewRecipe) -> PreviewData:
    """Simulate the excitation open loop and build ``(X, y)`` (see the module docstring)."""
    h = recipe.horizon
    u_cmd, _ = preview_voltage(recipe, model.dt)
    record = open_loop_record(model, u_cmd, integrator=recipe.integrator)
    applied = np.clip(u_cmd, -SATURATION_V, SATURATION_V)
    X, target, ks = build_regressor_matrix(
        preview_spec(h),
        {
            "theta": record.theta_deg,
            "alpha": record.alpha_deg,
            "theta_dot": record.theta_rate_deg_s,
            "alpha_dot": record.alpha_rate_deg_s,
            "u": applied,
            "theta_ref": record.theta_deg,  # the desired θ(k+h) is the plant's own θ(k+h)
        },
        model.dt,
    )
    keep = constant_ahead(applied, h)[ks] & (ks >= 1)
    X, target, ks = X[keep], target[keep], ks[keep]
    n_switch = int(np.count_nonzero(X[:, 5] != target))
    rng = np.random.default_rng(recipe.seed + 1)
    sat = np.flatnonzero(np.abs(target) >= SATURATION_V)
    parts_x, parts_y, parts_k = [X], [target], [ks]
    for _ in range(recipe.sat_copies):
        Xs = X[sat].copy()
        Xs[:, 0] += np.sign(target[sat]) * rng.uniform(0.0, recipe.sat_extra_deg, sat.size)
        parts_x.append(Xs)
        parts_y.append(target[sat].copy())
        parts_k.append(ks[sat].copy())
    Xa = np.concatenate(parts_x)
    ya = np.concatenate(parts_y)
    return PreviewData(
        X=Xa,
        y=ya,
        k=np.concatenate(parts_k),
        n_exact=int(X.shape[0]),
        n_switch=n_switch,
        n_saturation=int(Xa.shape[0] - X.shape[0]),
        hash=array_hash(Xa, ya),
        excitation_hash=array_hash(u_cmd),
    )
