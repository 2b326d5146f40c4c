"""Linear state-space plant model and its YAML model file.

The model is continuous time, ``dx/dt = A x + B u``, ``y = C x + D u``, with the voltage
``u`` in V and the outputs ``y = [theta, alpha]`` in degrees (docs/conventions.md, Units). The
model file also records the sample period and how the model is discretised (``euler`` or
``zoh``), so a model identified from a bag of the simulated plant has the plant's own poles.

Model file (YAML)::

    name: paper_rfl
    A: [[...], ...]          # n x n, 1/s
    B: [[...], ...]          # n x 1 (a flat list of n numbers is accepted)
    C: [[...], ...]          # 2 x n, deg per state unit
    D: [[0.0], [0.0]]        # 2 x 1 (optional, zeros)
    dt: 0.002                # sample period, s
    discretization: euler    # euler | zoh
    units: {input: V, outputs: [deg, deg]}
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from rfl_plant_sim.common.bounds import MAX_MODEL_ORDER, check_dt_s
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.files import package_data_dir, read_yaml_mapping, write_atomic
from rfl_plant_sim.plant.limits import NOMINAL_DT_S

__all__ = [
    "DISCRETIZATIONS",
    "ModelFileError",
    "PlantModel",
    "discretize",
    "load_model_file",
    "paper_model_path",
    "save_model_file",
]

DISCRETIZATIONS = ("euler", "zoh")
OUTPUT_NAMES = ("theta", "alpha")

FloatArray = NDArray[np.float64]


class ModelFileError(RflError):
    """A model file is missing, malformed, or holds an invalid model."""


@dataclass(frozen=True)
class PlantModel:
    """A continuous-time state-space model with its sampling information.

    Attributes
    ----------
    A, B, C, D
        State-space matrices: ``A`` (n, n) in 1/s, ``B`` (n, 1), ``C`` (2, n) and ``D`` (2, 1).
        Outputs are theta and alpha in degrees, the input is the motor voltage in V.
    dt
        Sample period in s.
    discretization
        ``"euler"`` (forward Euler, the paper's integrator) or ``"zoh"`` (exact zero-order hold).
    name
        A short label.
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    D: FloatArray
    dt: float = NOMINAL_DT_S
    discretization: str = "euler"
    name: str = "model"
    units: dict[str, Any] = field(
        default_factory=lambda: {"input": "V", "outputs": ["deg", "deg"]}
    )

    def __post_init__(self) -> None:
        mats = {}
        for key in ("A", "B", "C", "D"):
            value = np.array(getattr(self, key), dtype=np.float64)
            if key == "B" and value.ndim == 1:
                value = value.reshape(-1, 1)
            if value.ndim != 2:
                raise ModelFileError(f"{key} must be a matrix, got shape {value.shape}")
            if not np.all(np.isfinite(value)):
                raise ModelFileError(f"{key} holds non-finite values")
            value.setflags(write=False)
            mats[key] = value
        n = mats["A"].shape[0]
        if not 1 <= n <= MAX_MODEL_ORDER:
            raise ModelFileError(
                f"A is {n} x {n}: the model order must be in [1, {MAX_MODEL_ORDER}] "
                "(docs/conventions.md, Limits)"
            )
        expected = {"A": (n, n), "B": (n, 1), "C": (2, n), "D": (2, 1)}
        for key, shape in expected.items():
            if mats[key].shape != shape:
                raise ModelFileError(
                    f"{key} has shape {mats[key].shape}, expected {shape} for order n={n}"
                )
        check_dt_s("dt", self.dt, ModelFileError)
        if not isinstance(self.units, dict):
            raise ModelFileError(
                f"units must be a mapping like {{input: V, outputs: [deg, deg]}}, "
                f"got {self.units!r}"
            )
        if self.discretization not in DISCRETIZATIONS:
            raise ModelFileError(
                f"discretization must be one of {DISCRETIZATIONS}, got {self.discretization!r}"
            )
        for key, value in mats.items():
            object.__setattr__(self, key, value)
        object.__setattr__(self, "dt", float(self.dt))

    @property
    def order(self) -> int:
        """The state dimension n."""
        return int(self.A.shape[0])

    def discrete(self, method: str | None = None) -> tuple[FloatArray, FloatArray]:
        """Return ``(Ad, Bd)`` for this model's sample period and integrator (or ``method``)."""
        return discretize(self.A, self.B, self.dt, method or self.discretization)

    def poles(self) -> NDArray[np.complex128]:
        """Continuous-time poles (eigenvalues of A), rad/s."""
        return np.linalg.eigvals(self.A)

    def dc_gain(self) -> FloatArray:
        """Steady-state output per volt, ``-C A^-1 B + D``, shape (2,), deg/V."""
        return (-self.C @ np.linalg.solve(self.A, self.B) + self.D).ravel()

    def with_input_gain(self, factor: float) -> PlantModel:
        """The model with the input gain scaled, ``B -> factor B`` (motor/amplifier gain).

        Parameters
        ----------
        factor
            Dimensionless scale of ``B``; 1 returns this model itself.

        Returns
        -------
        PlantModel
            The scaled model, named ``NAME*gainFACTOR``; the rest is unchanged.
        """
        if factor == 1.0:
            return self
        return PlantModel(
            A=self.A, B=self.B * factor, C=self.C, D=self.D, dt=self.dt,
            discretization=self.discretization, name=f"{self.name}*gain{factor:g}",
            units=dict(self.units),
        )

    def to_dict(self) -> dict[str, Any]:
        """The model file content as plain Python types."""
        return {
            "name": self.name,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "dt": self.dt,
            "discretization": self.discretization,
            "units": dict(self.units),
        }


def discretize(
    A: FloatArray, B: FloatArray, dt: float, method: str = "euler"
) -> tuple[FloatArray, FloatArray]:
    """Discretise ``(A, B)`` with sample period ``dt`` (s).

    ``euler``: ``Ad = I + dt A``, ``Bd = dt B`` (forward Euler, paper §2.4).
    ``zoh``: exact zero-order hold via the matrix exponential of ``[[A, B], [0, 0]] dt``.
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64).reshape(A.shape[0], -1)
    n, m = B.shape
    if method == "euler":
        return np.eye(n) + dt * A, dt * B
    if method == "zoh":
        block = np.zeros((n + m, n + m))
        block[:n, :n] = A
        block[:n, n:] = B
        from scipy.linalg import expm  # here: scipy.linalg costs every plant process 0.3 s

        phi = expm(block * dt)
        return phi[:n, :n], phi[:n, n:]
    raise ModelFileError(f"unknown discretization {method!r}; use one of {DISCRETIZATIONS}")


def _require(data: dict[str, Any], key: str, path: Path) -> Any:
    if key not in data:
        raise ModelFileError(f"{path}: missing field '{key}'")
    return data[key]


def _units(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """The file's ``units`` mapping (the default when absent), refused when not a mapping."""
    units = data.get("units")
    if units is None:
        return {"input": "V", "outputs": ["deg", "deg"]}
    if not isinstance(units, dict):
        raise ModelFileError(
            f"{path}: field 'units' must be a mapping like {{input: V, outputs: [deg, deg]}}, "
            f"got {units!r}"
        )
    return dict(units)


def load_model_file(path: str | Path) -> PlantModel:
    """Read and validate a YAML model file.

    Raises
    ------
    ModelFileError
        The file is missing, is not YAML, lacks a field, holds matrices of the wrong shape
        or with non-finite entries, a model order or a ``dt`` beyond the bounds of
        :mod:`rfl_plant_sim.common.bounds`, or ``units`` that are not a mapping. The message
        names the file and the field.
    """
    path = Path(path)
    data = read_yaml_mapping(path, "model file", ModelFileError)
    fields: dict[str, Any] = {}
    for key in ("A", "B", "C"):
        value = _require(data, key, path)
        try:
            fields[key] = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ModelFileError(f"{path}: field '{key}' is not a numeric matrix") from exc
    n_out = fields["C"].shape[0] if fields["C"].ndim == 2 else 2
    try:
        fields["D"] = np.array(data.get("D", np.zeros((n_out, 1))), dtype=np.float64).reshape(
            n_out, -1
        )
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"{path}: field 'D' is not a numeric matrix") from exc
    dt = _require(data, "dt", path)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)):
        raise ModelFileError(f"{path}: field 'dt' must be a number of seconds, got {dt!r}")
    units = _units(data, path)
    try:
        return PlantModel(
            A=fields["A"],
            B=fields["B"],
            C=fields["C"],
            D=fields["D"],
            dt=float(dt),
            discretization=str(data.get("discretization", "euler")),
            name=str(data.get("name", path.stem)),
            units=units,
        )
    except ModelFileError as exc:
        raise ModelFileError(f"{path}: {exc}") from exc


def save_model_file(model: PlantModel, path: str | Path, comment: str | None = None) -> Path:
    """Write ``model`` as a YAML model file that :func:`load_model_file` reads back exactly."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(model.to_dict(), sort_keys=False, default_flow_style=None, width=100)
    if comment:
        text = "".join(f"# {line}\n" for line in comment.splitlines()) + text
    write_atomic(path, text)
    return path


def paper_model_path() -> Path:
    """Path of the shipped paper model file (paper eq. 6-9)."""
    return package_data_dir("rfl_plant_sim", "config") / "paper_model.yaml"
