"""The perturbed plants: the flexible mode moved, the input gain scaled, and the sweep table.

Every sweep changes one :class:`Perturbation` field, everything else nominal; the package
docstring defines each perturbation.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np
from numpy.typing import NDArray

from rfl_msgs_tools.analysis.robustness.errors import RobustnessError
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel

__all__ = [
    "DEFAULT_SWEEPS",
    "SWEEPS",
    "Perturbation",
    "SweepDef",
    "flexible_mode",
    "perturb_flexible_mode",
    "scale_input_gain",
]

FloatArray = NDArray[np.float64]

# an eigenvalue with Im above this fraction of its magnitude is one of a complex pair
_COMPLEX_TOL = 1e-9
# the perturbed A counts as real when its imaginary part is below this fraction
_REAL_TOL = 1e-8


def flexible_mode(A: FloatArray) -> tuple[complex, float, float]:
    """``(lambda, w_n, zeta)`` of the least damped complex eigenvalue of ``A`` (Im > 0)."""
    eig = np.linalg.eigvals(np.asarray(A, dtype=np.float64))
    pairs = [lam for lam in eig if lam.imag > _COMPLEX_TOL * max(1.0, abs(lam))]
    if not pairs:
        raise RobustnessError("the model has no complex pole pair (no flexible mode)")
    lam = min(pairs, key=lambda p: -p.real / abs(p))
    wn = abs(lam)
    return complex(lam), float(wn), float(-lam.real / wn)


def perturb_flexible_mode(
    model: PlantModel,
    freq_scale: float = 1.0,
    damping_scale: float = 1.0,
    convention: str = "natural",
) -> PlantModel:
    """The model with its flexible mode moved (package docstring); other modes unchanged.

    ``convention="natural"``: ``w_n -> freq_scale w_n`` and ``zeta -> damping_scale zeta``.
    ``convention="parts"``: ``Im lambda -> freq_scale Im lambda``,
    ``Re lambda -> damping_scale Re lambda``.
    """
    if not (freq_scale > 0 and damping_scale > 0):
        raise RobustnessError(f"scales must be positive, got {freq_scale}, {damping_scale}")
    if freq_scale == 1.0 and damping_scale == 1.0:
        return model
    lam, wn, zeta = flexible_mode(model.A)
    if convention == "natural":
        z2 = zeta * damping_scale
        if z2 >= 1.0:
            raise RobustnessError(f"damping ratio {z2:.3f} >= 1: the mode is no longer a pair")
        w2 = wn * freq_scale
        new = complex(-z2 * w2, w2 * math.sqrt(1.0 - z2 * z2))
    elif convention == "parts":
        new = complex(lam.real * damping_scale, lam.imag * freq_scale)
    else:
        raise RobustnessError(f"convention must be 'natural' or 'parts', got {convention!r}")
    eig, V = np.linalg.eig(model.A)
    i_pos = int(np.argmin(np.abs(eig - lam)))
    i_neg = int(np.argmin(np.abs(eig - np.conj(lam))))
    eig = eig.astype(complex).copy()
    eig[i_pos], eig[i_neg] = new, np.conj(new)
    A_new = V @ np.diag(eig) @ np.linalg.inv(V)
    if np.max(np.abs(A_new.imag)) > _REAL_TOL * max(1.0, np.max(np.abs(A_new.real))):
        raise RobustnessError("the perturbed A is not real (eigenvector pairing failed)")
    label = f"{model.name}*mode(f{freq_scale:g},d{damping_scale:g})"
    return replace(model, A=A_new.real, name=label)


def scale_input_gain(model: PlantModel, gain: float) -> PlantModel:
    """The model with ``B -> gain B``."""
    if not (math.isfinite(gain) and gain > 0):
        raise RobustnessError(f"input gain must be positive, got {gain!r}")
    return model.with_input_gain(gain)


@dataclass(frozen=True)
class Perturbation:
    """One plant condition; the default is the nominal bench."""

    freq_scale: float = 1.0
    damping_scale: float = 1.0
    input_gain: float = 1.0
    noise_std_deg: float = 0.0
    delay_samples: int = 0
    saturation_v: float = SATURATION_V

    def apply(self, model: PlantModel) -> PlantModel:
        """The perturbed continuous-time model (mode and input gain; the rest is not a model)."""
        out = perturb_flexible_mode(model, self.freq_scale, self.damping_scale)
        return scale_input_gain(out, self.input_gain)

    def key(self) -> tuple[float, ...]:
        """Hashable identity (for caching identical points across sweeps)."""
        return tuple(float(v) for v in asdict(self).values())


@dataclass(frozen=True)
class SweepDef:
    """A one-parameter sweep: which :class:`Perturbation` field takes which values."""

    name: str
    field: str
    values: tuple[float, ...]
    title: str
    unit: str
    nominal: float

    def perturbation(self, value: float) -> Perturbation:
        """The perturbation of one point."""
        v: float | int = int(value) if self.field == "delay_samples" else float(value)
        return replace(Perturbation(), **{self.field: v})


SWEEPS: dict[str, SweepDef] = {
    s.name: s
    for s in (
        SweepDef("flex_frequency", "freq_scale", (0.8, 0.9, 1.0, 1.1, 1.2),
                 "flexible-mode natural frequency", "× nominal ω_n", 1.0),
        SweepDef("flex_damping", "damping_scale", (0.8, 0.9, 1.0, 1.1, 1.2),
                 "flexible-mode damping ratio", "× nominal ζ", 1.0),
        SweepDef("input_gain", "input_gain", (0.8, 0.9, 1.0, 1.1, 1.2),
                 "input gain (B scaled)", "× nominal B", 1.0),
        SweepDef("noise", "noise_std_deg", (0.0, 0.01, 0.05, 0.1),
                 "measurement noise on θ and α", "σ [deg]", 0.0),
        SweepDef("delay", "delay_samples", (0, 1, 2, 3),
                 "computation delay", "samples (2 ms)", 0),
        SweepDef("saturation", "saturation_v", (SATURATION_V, 7.5, 5.0),
                 "saturation limit", "±V", SATURATION_V),
    )
}
DEFAULT_SWEEPS = tuple(SWEEPS)
