"""A model given by its modal parameters, and a multivariate normal over them.

This is the parameterisation ``rfl identify`` estimates (docs/identification.md): the model is in
real modal form, one 1x1 block ``[s]`` per real pole and one 2x2 block
``[[sigma, omega], [-omega, sigma]]`` per complex pair (poles ``sigma +- j omega``), and the
discrete input matrix is normalised to ``dt`` on the first state of each block. The free
parameters, in this order, are

- per block, in the order of ``structure``: ``s`` (a real pole), or ``sigma, omega`` (a pair),
  all in rad/s;
- ``C`` row by row: the n entries of the theta row, then the n entries of the alpha row, in deg
  per unit state.

``d = 3 n`` numbers in all. :class:`ModalParameters` is one such model, :class:`ModalNormal`
a normal distribution over them, kept inside its confidence ellipsoid (docs/profiles.md,
Model parameters): the plant profile's ``model.parameters``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rfl_plant_sim.plant.model import DISCRETIZATIONS, PlantModel
from rfl_plant_sim.plant.profile_fields import ProfileError

__all__ = [
    "BLOCK_KINDS",
    "ModalNormal",
    "ModalParameters",
    "modal_model",
    "parameter_names",
    "read_parameters",
    "state_count",
]

FloatArray = NDArray[np.float64]

#: The kinds of block of ``structure``: a real pole, or a complex pair.
BLOCK_KINDS = ("real", "pair")

_MAX_REJECTIONS = 1000  # draws tried per accepted one before the ellipsoid is declared empty
_SYMMETRY_TOL = 1e-9  # |S - S^T| allowed, relative to the largest |S|
_PSD_TOL = 1e-9  # most negative eigenvalue allowed, relative to the largest


def state_count(structure: Sequence[str]) -> int:
    """The model order n of a block structure (1 state per real pole, 2 per pair)."""
    return sum(1 if kind == "real" else 2 for kind in structure)


def parameter_names(structure: Sequence[str]) -> list[str]:
    """The names of the ``3 n`` parameters, in order (``pole0``, ``sigma1``, ``omega1``, ...,
    ``C_theta_0`` ..., ``C_alpha_0`` ...); the index is the block's first state.
    """
    names: list[str] = []
    i = 0
    for kind in structure:
        if kind == "real":
            names.append(f"pole{i}")
            i += 1
        else:
            names += [f"sigma{i}", f"omega{i}"]
            i += 2
    return names + [f"C_{out}_{j}" for out in ("theta", "alpha") for j in range(i)]


def modal_model(
    structure: Sequence[str], values: FloatArray, dt: float, discretization: str,
    name: str = "modal",
) -> PlantModel:
    """The continuous-time :class:`PlantModel` of the modal parameters ``values``.

    Parameters
    ----------
    structure
        ``"real"`` or ``"pair"`` per block.
    values
        The ``3 n`` parameters (module docstring), rad/s and deg.
    dt
        Sample period, s.
    discretization
        ``"euler"`` or ``"zoh"``: the continuous ``B`` is the one whose discrete input matrix
        under this integrator is ``dt`` on the first state of each block (Euler: 1 there).

    Returns
    -------
    PlantModel
        ``A`` block diagonal (1/s), ``B`` (per V), ``C`` (deg), ``D = 0``.
    """
    n = state_count(structure)
    values = np.asarray(values, dtype=np.float64)
    A = np.zeros((n, n))
    bd = np.zeros(n)
    i = 0
    for j, kind in enumerate(structure):
        k = _block_offset(structure, j)
        if kind == "real":
            A[k, k] = values[i]
            i += 1
        else:
            sigma, omega = values[i], values[i + 1]
            A[k : k + 2, k : k + 2] = [[sigma, omega], [-omega, sigma]]
            i += 2
        bd[k] = dt
    if discretization == "zoh":
        block = np.zeros((2 * n, 2 * n))
        block[:n, :n] = A
        block[:n, n:] = np.eye(n)
        from scipy.linalg import expm  # here: scipy.linalg costs every plant process 0.3 s

        psi = expm(block * dt)[:n, n:]  # int_0^dt expm(A t) dt
        B = np.linalg.solve(psi, bd)
    else:
        B = bd / dt
    C = values[n : 3 * n].reshape(2, n)
    return PlantModel(A=A, B=B.reshape(n, 1), C=C, D=np.zeros((2, 1)), dt=dt,
                      discretization=discretization, name=name)


def _block_offset(structure: Sequence[str], j: int) -> int:
    return state_count(structure[:j])


@dataclass(frozen=True)
class ModalParameters:
    """One model given by its modal parameters (module docstring).

    Attributes
    ----------
    structure
        ``"real"`` or ``"pair"`` per block.
    values
        The ``3 n`` parameters, rad/s and deg.
    dt
        Sample period, s.
    discretization
        ``"euler"`` or ``"zoh"``.
    """

    structure: tuple[str, ...]
    values: tuple[float, ...]
    dt: float
    discretization: str

    def model(self, name: str = "modal") -> PlantModel:
        """Its :class:`PlantModel` (:func:`modal_model`)."""
        return modal_model(self.structure, np.array(self.values), self.dt,
                           self.discretization, name=name)

    def to_yaml(self) -> dict[str, object]:
        """The YAML form of ``model.parameters`` (no covariance: a concrete model)."""
        return {"structure": list(self.structure), "dt": self.dt,
                "discretization": self.discretization,
                "names": parameter_names(self.structure), "mean": list(self.values)}


@dataclass(frozen=True)
class ModalNormal:
    """A multivariate normal over the modal parameters, kept inside its confidence ellipsoid.

    A draw is ``mean + L z`` (``L L^T = covariance``, ``z`` standard normal), redrawn until
    ``z^T z <= chi2_d(confidence)``: the plants lie in the ``confidence`` region of the
    parameters. The corners are the ``2 d`` ends of the ellipsoid's principal axes,
    ``mean +- sqrt(chi2_d(confidence) lambda_i) v_i``.

    Attributes
    ----------
    mean
        The centre, a :class:`ModalParameters` (the identified model).
    covariance
        (d, d) symmetric positive semi-definite, in the parameters' units squared, as rows
        (:attr:`matrix` is the array).
    confidence
        In (0, 1): the probability of the ellipsoid the draws are kept in.
    """

    mean: ModalParameters
    covariance: tuple[tuple[float, ...], ...]
    confidence: float

    @property
    def matrix(self) -> FloatArray:
        """The covariance as a (d, d) array."""
        return np.array(self.covariance, dtype=np.float64)

    @property
    def radius(self) -> float:
        """``sqrt(chi2_d(confidence))``: the ellipsoid's radius in standard deviations."""
        from scipy.stats import chi2  # here: scipy.stats costs every plant process a second

        return math.sqrt(float(chi2.ppf(self.confidence, len(self.mean.values))))

    def _factor(self) -> tuple[FloatArray, FloatArray]:
        lam, V = np.linalg.eigh(self.matrix)
        return np.clip(lam, 0.0, None), V

    def draw(self, rng: np.random.Generator) -> ModalParameters:
        """One draw inside the ellipsoid (``d`` standard normals per try).

        Raises
        ------
        ProfileError
            No draw fell inside the ellipsoid in 1000 tries (a confidence near 0).
        """
        lam, V = self._factor()
        r2 = self.radius**2
        d = lam.size
        for _ in range(_MAX_REJECTIONS):
            z = rng.standard_normal(d)
            if float(z @ z) <= r2:
                x = np.array(self.mean.values) + V @ (np.sqrt(lam) * z)
                return ModalParameters(self.mean.structure, tuple(float(v) for v in x),
                                       self.mean.dt, self.mean.discretization)
        raise ProfileError(f"model.parameters: no draw fell inside the {self.confidence} "
                           f"ellipsoid in {_MAX_REJECTIONS} tries")

    def corners(self) -> list[ModalParameters]:
        """The ``2 d`` ends of the ellipsoid's principal axes (largest variance first, the
        ``+`` end before the ``-`` end); an axis of zero variance gives one point.
        """
        lam, V = self._factor()
        centre = np.array(self.mean.values)
        out: list[ModalParameters] = []
        seen: set[bytes] = set()
        for i in np.argsort(-lam, kind="stable"):
            for sign in (1.0, -1.0):
                x = centre + sign * self.radius * math.sqrt(lam[i]) * V[:, i]
                key = x.tobytes()
                if key in seen:
                    continue
                seen.add(key)
                out.append(ModalParameters(self.mean.structure, tuple(float(v) for v in x),
                                           self.mean.dt, self.mean.discretization))
        return out

    def to_yaml(self) -> dict[str, object]:
        """The YAML form of ``model.parameters``."""
        data = self.mean.to_yaml()
        data["covariance"] = [[float(v) for v in row] for row in self.covariance]
        data["confidence"] = float(self.confidence)
        return data


def read_parameters(field: str, data: object) -> ModalParameters | ModalNormal:
    """``model.parameters`` as read from YAML (docs/profiles.md, Model parameters).

    Raises
    ------
    ProfileError
        A missing or unknown key, a structure other than ``real``/``pair`` entries, a ``dt``
        that is not positive, an unknown discretization, ``names`` or ``mean`` of the wrong
        length, a pair with ``omega <= 0``, a covariance that is not d x d, finite, symmetric
        and positive semi-definite, or a confidence outside (0, 1); the message names the field.
    """
    if not isinstance(data, dict):
        raise ProfileError(f"field '{field}' must be a mapping, got {data!r}")
    known = {"structure", "dt", "discretization", "names", "mean", "covariance", "confidence"}
    unknown = sorted(map(str, set(data) - known))
    if unknown:
        raise ProfileError(f"unknown field '{field}.{unknown[0]}' (known: "
                           f"{', '.join(sorted(known))})")
    for key in ("structure", "dt", "discretization", "mean"):
        if key not in data:
            raise ProfileError(f"field '{field}.{key}' is missing")
    structure = data["structure"]
    if (not isinstance(structure, list) or not structure
            or any(k not in BLOCK_KINDS for k in structure)):
        raise ProfileError(f"field '{field}.structure' must be a non-empty list of "
                           f"{' / '.join(BLOCK_KINDS)}, got {structure!r}")
    dt = data["dt"]
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (math.isfinite(dt)
                                                                      and dt > 0):
        raise ProfileError(f"field '{field}.dt' must be a positive number of seconds, "
                           f"got {dt!r}")
    disc = data["discretization"]
    if disc not in DISCRETIZATIONS:
        raise ProfileError(f"field '{field}.discretization' must be one of {DISCRETIZATIONS}, "
                           f"got {disc!r}")
    names = parameter_names(structure)
    d = len(names)
    if "names" in data and data["names"] != names:
        raise ProfileError(f"field '{field}.names' must be {names} for structure "
                           f"{structure}, got {data['names']!r}")
    mean = _finite_vector(f"{field}.mean", data["mean"], d)
    for name, value in zip(names, mean):
        if name.startswith("omega") and not value > 0:
            raise ProfileError(f"field '{field}.mean': {name} must be > 0, got {value!r}")
    params = ModalParameters(tuple(structure), tuple(mean), float(dt), str(disc))
    if "covariance" not in data:
        if "confidence" in data:
            raise ProfileError(f"field '{field}.confidence' needs '{field}.covariance'")
        return params
    cov = _covariance(f"{field}.covariance", data["covariance"], d)
    conf = data.get("confidence", 0.99)
    if isinstance(conf, bool) or not isinstance(conf, (int, float)) or not 0.0 < conf < 1.0:
        raise ProfileError(f"field '{field}.confidence' must be in (0, 1), got {conf!r}")
    return ModalNormal(params, tuple(tuple(float(v) for v in row) for row in cov), float(conf))


def _finite_vector(field: str, value: object, d: int) -> list[float]:
    if (not isinstance(value, list) or len(value) != d
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
        raise ProfileError(f"field '{field}' must be a list of {d} numbers, got {value!r}")
    out = [float(v) for v in value]
    if not all(math.isfinite(v) for v in out):
        raise ProfileError(f"field '{field}' must be finite, got {value!r}")
    return out


def _covariance(field: str, value: object, d: int) -> FloatArray:
    if not isinstance(value, list) or len(value) != d:
        raise ProfileError(f"field '{field}' must be a {d} x {d} matrix (list of {d} rows)")
    rows = [_finite_vector(f"{field}[{i}]", row, d) for i, row in enumerate(value)]
    S = np.array(rows)
    scale = max(float(np.max(np.abs(S))), np.finfo(float).tiny)
    if np.max(np.abs(S - S.T)) > _SYMMETRY_TOL * scale:
        raise ProfileError(f"field '{field}' must be symmetric")
    S = 0.5 * (S + S.T)
    lam = np.linalg.eigvalsh(S)
    if lam[0] < -_PSD_TOL * max(float(lam[-1]), 0.0) or lam[-1] < 0:
        raise ProfileError(f"field '{field}' must be positive semi-definite (smallest "
                           f"eigenvalue {lam[0]:.3g})")
    return S
