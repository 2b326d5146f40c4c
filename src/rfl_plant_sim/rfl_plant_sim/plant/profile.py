"""Plant profiles: the plant's realism and model uncertainty, layered on the model file.

A profile (docs/profiles.md) is a YAML file with three sections: ``model`` (factors on the
model the plant is given, or another model file), ``actuator`` and ``sensors`` (the effects of
:class:`~rfl_plant_sim.plant.batch.BatchPlant`'s stepping rule). It is named by a shipped name
(``config/profiles/NAME.yaml``: ``nominal``, ``realistic``, ``uncertain``) or a path::

    profile = load_profile("uncertain")
    plant = profile.sample(np.random.default_rng(0))     # one concrete plant
    spec = plant.plant_spec(model, noise_seed=7)          # its PlantSpec (model perturbed)
    corner_specs = [c.plant_spec(model) for c in profile.corners()]

A field left out takes the nominal value, so ``nominal`` is today's plant exactly. Every
numeric field may be ``{uniform: [low, high]}``; a profile with one is *random*.
:meth:`PlantProfile.sample` draws every random field once, in :data:`FIELD_ORDER`. The model
may also be given by its modal parameters, ``model.parameters``
(:mod:`rfl_plant_sim.plant.parametric`), or by a multivariate normal over them, drawn after
the numeric fields (a profile written by ``rfl identify --profile-out``).
"""

from __future__ import annotations

import itertools
import secrets
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from rfl_plant_sim.common.bounds import MAX_SEED
from rfl_plant_sim.common.files import package_data_dir, read_yaml_mapping, write_atomic
from rfl_plant_sim.plant.batch import PlantSpec
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.modal import perturb_flexible_mode
from rfl_plant_sim.plant.model import PlantModel, load_model_file, paper_model_path
from rfl_plant_sim.plant.parametric import ModalNormal, ModalParameters, read_parameters
from rfl_plant_sim.plant.profile_fields import (
    NON_NEGATIVE,
    POSITIVE,
    SAMPLES,
    ProfileError,
    Uniform,
    Value,
    check_value,
    read_value,
)

__all__ = [
    "FIELD_ORDER",
    "PROFILE_DRAW_STREAM",
    "SEED_LIMIT",
    "SHIPPED_PROFILES",
    "ActuatorSection",
    "ModelSection",
    "PlantProfile",
    "ProfileError",
    "SensorSection",
    "Uniform",
    "load_profile",
    "profile_path",
    "profile_rng",
    "profiles_dir",
    "run_seed",
    "save_profile",
]

FloatArray = NDArray[np.float64]

#: The profiles shipped in ``config/profiles/``.
SHIPPED_PROFILES = ("nominal", "realistic", "uncertain")
#: Fresh seeds of :func:`run_seed` lie in ``[0, SEED_LIMIT)`` (a ROS integer parameter holds them).
SEED_LIMIT = MAX_SEED + 1
#: The child of ``SeedSequence(seed)`` a plant is drawn with (:func:`profile_rng`); the noise
#: generator takes ``seed`` itself, so the draw and the noise are independent streams.
PROFILE_DRAW_STREAM = 0

#: Each field's rule (:mod:`rfl_plant_sim.plant.profile_fields`).
_RULES = {
    "flex_frequency_scale": POSITIVE, "flex_damping_scale": POSITIVE,
    "input_gain_scale": POSITIVE,
    "saturation_v": POSITIVE, "deadzone_v": NON_NEGATIVE, "coulomb_friction_v": NON_NEGATIVE,
    "viscous_friction_v_per_deg_s": NON_NEGATIVE, "input_delay_samples": SAMPLES,
    "theta_quantization_deg": NON_NEGATIVE, "alpha_quantization_deg": NON_NEGATIVE,
    "theta_noise_std_deg": NON_NEGATIVE, "alpha_noise_std_deg": NON_NEGATIVE,
    "measurement_delay_samples": SAMPLES,
}


class _Section:
    """The checks and iteration every section shares (its numeric fields, in order)."""

    section = ""

    def __post_init__(self) -> None:
        for name, value in self.items():
            object.__setattr__(self, name, check_value(f"{self.section}.{name}", value,
                                                       _RULES[name]))

    def items(self) -> Iterator[tuple[str, Value]]:
        """``(field, value)`` of the numeric fields, in the file's order."""
        for f in fields(self):  # type: ignore[arg-type]
            if f.name in _RULES:
                yield f.name, getattr(self, f.name)


@dataclass(frozen=True)
class ModelSection(_Section):
    """``model``: uncertainty as factors of the model the plant is given.

    Attributes
    ----------
    file
        Another model file to start from (absolute), or None: the plant's own model.
    flex_frequency_scale, flex_damping_scale
        Factors on the flexible mode's natural frequency and damping ratio (modal move,
        :func:`~rfl_plant_sim.plant.modal.perturb_flexible_mode`, ``natural`` convention).
    input_gain_scale
        Factor on ``B``.
    parameters
        The model itself as modal parameters (:mod:`rfl_plant_sim.plant.parametric`), or a
        multivariate normal over them (random), or None. It replaces the model the plant is
        given; the factors above then act on it.
    """

    section = "model"
    file: Path | None = None
    parameters: ModalParameters | ModalNormal | None = None
    flex_frequency_scale: Value = 1.0
    flex_damping_scale: Value = 1.0
    input_gain_scale: Value = 1.0


@dataclass(frozen=True)
class ActuatorSection(_Section):
    """``actuator``: amplifier and base (steps 2-5 of the stepping rule).

    Attributes
    ----------
    saturation_v
        Amplifier limit, V.
    deadzone_v
        Deadzone of the amplifier voltage, V.
    coulomb_friction_v
        Base Coulomb friction as an equivalent input voltage, V.
    viscous_friction_v_per_deg_s
        Base viscous friction, equivalent V per deg/s of theta rate.
    input_delay_samples
        Samples between the amplifier voltage and the motor.
    """

    section = "actuator"
    saturation_v: Value = SATURATION_V
    deadzone_v: Value = 0.0
    coulomb_friction_v: Value = 0.0
    viscous_friction_v_per_deg_s: Value = 0.0
    input_delay_samples: Value = 0


@dataclass(frozen=True)
class SensorSection(_Section):
    """``sensors``: the published measurement (step 1 of the stepping rule).

    Attributes
    ----------
    theta_quantization_deg, alpha_quantization_deg
        Resolution per channel, deg (0: none).
    theta_noise_std_deg, alpha_noise_std_deg
        White-noise standard deviation per channel, deg.
    measurement_delay_samples
        Samples between a state and its published measurement.
    """

    section = "sensors"
    theta_quantization_deg: Value = 0.0
    alpha_quantization_deg: Value = 0.0
    theta_noise_std_deg: Value = 0.0
    alpha_noise_std_deg: Value = 0.0
    measurement_delay_samples: Value = 0


_SECTIONS: tuple[tuple[str, type[_Section]], ...] = (
    ("model", ModelSection), ("actuator", ActuatorSection), ("sensors", SensorSection),
)
#: Every numeric field as ``section.field``, in the order a random profile draws them.
FIELD_ORDER = tuple(f"{s}.{f.name}" for s, cls in _SECTIONS for f in fields(cls)  # type: ignore[arg-type]
                    if f.name in _RULES)


@dataclass(frozen=True)
class PlantProfile:
    """One plant profile (module docstring; docs/profiles.md).

    Attributes
    ----------
    name, description
        Its label and what it is for.
    model, actuator, sensors
        The three sections.
    source
        The file it was read from, or None.
    """

    name: str
    description: str = ""
    model: ModelSection = field(default_factory=ModelSection)
    actuator: ActuatorSection = field(default_factory=ActuatorSection)
    sensors: SensorSection = field(default_factory=SensorSection)
    source: Path | None = None

    # -- values --------------------------------------------------------------------------
    def values(self) -> dict[str, Value]:
        """``{section.field: value}`` of every numeric field, in :data:`FIELD_ORDER`."""
        return {f"{s.section}.{name}": value for s in self._sections() for name, value in s.items()}

    def _sections(self) -> tuple[_Section, ...]:
        return (self.model, self.actuator, self.sensors)

    @property
    def random_fields(self) -> tuple[str, ...]:
        """The fields that are distributions, in :data:`FIELD_ORDER`, then
        ``model.parameters`` when it is a normal.
        """
        numeric = tuple(k for k, v in self.values().items() if isinstance(v, Uniform))
        return numeric + (("model.parameters",) if self._normal is not None else ())

    @property
    def _normal(self) -> ModalNormal | None:
        p = self.model.parameters
        return p if isinstance(p, ModalNormal) else None

    @property
    def is_random(self) -> bool:
        """Whether any field is a distribution."""
        return bool(self.random_fields)

    def _with(self, chosen: Mapping[str, float | int]) -> PlantProfile:
        """A copy with the fields of ``chosen`` (``section.field``) set."""
        sections = {}
        for s in self._sections():
            mine = {k.split(".", 1)[1]: v for k, v in chosen.items()
                    if k.startswith(f"{s.section}.")}
            sections[s.section] = replace(s, **mine) if mine else s
        return replace(self, **sections)

    # -- drawing -------------------------------------------------------------------------
    def sample(self, rng: np.random.Generator) -> PlantProfile:
        """A concrete profile: every random field drawn once, in :data:`FIELD_ORDER`.

        A number ``{uniform: [low, high]}`` draws ``rng.uniform(low, high)``, a whole number
        of samples ``rng.integers(low, high + 1)``; concrete fields draw nothing. The same
        generator state gives the same plant.

        Parameters
        ----------
        rng
            The generator to draw from (advanced by one draw per random field).

        Returns
        -------
        PlantProfile
            This profile itself when it is concrete.
        """
        if not self.is_random:
            return self
        values = self.values()
        chosen: dict[str, Any] = {k: values[k].draw(rng)  # type: ignore[union-attr]
                                  for k in self.random_fields if k in values}
        if self._normal is not None:
            chosen["model.parameters"] = self._normal.draw(rng)
        return self._with(chosen)

    def corners(self) -> list[PlantProfile]:
        """Every combination of the ends of the random fields, as concrete profiles.

        The first random field (in :data:`FIELD_ORDER`) varies slowest; a field whose ends
        are equal has one. A normal ``model.parameters`` contributes the ends of its
        ellipsoid's principal axes (:meth:`ModalNormal.corners`) and varies fastest. A concrete
        profile is its own one corner.
        """
        values = self.values()
        names = self.random_fields
        ends: list[Any] = [values[k].ends if k in values else self._normal.corners()  # type: ignore[union-attr]
                           for k in names]
        return [self._with(dict(zip(names, combo))) for combo in itertools.product(*ends)]

    def draw(self, seed: int | None) -> PlantProfile:
        """:meth:`sample` with :func:`profile_rng` of ``seed`` (a fresh one when None); a
        concrete profile is returned as it is.
        """
        return self.sample(profile_rng(seed)) if self.is_random else self

    # -- the plant -----------------------------------------------------------------------
    def _concrete(self, what: str) -> None:
        if self.is_random:
            raise ProfileError(
                f"profile '{self.name}' is random ({', '.join(self.random_fields)}): draw a "
                f"plant with sample() or draw() before {what}"
            )

    def load_model(self, model_file: str | Path | None = None) -> PlantModel:
        """The model this profile starts from, unperturbed.

        The model of ``model.parameters`` (its mean when it is a normal) when the profile has
        them, else ``model_file`` when given, else the profile's ``model.file``, else the
        shipped paper model.

        Raises
        ------
        ProfileError
            Both ``model_file`` and the profile's ``model.file`` or ``model.parameters`` name a
            model.
        ModelFileError
            The model file is bad.
        """
        params = self.model.parameters
        own = self.model.file if params is None else "model.parameters"
        if model_file and own is not None:
            raise ProfileError(
                f"profile '{self.name}' names its model ({own}) and a model file "
                f"{model_file} was given too; give one"
            )
        if params is not None:
            mean = params.mean if isinstance(params, ModalNormal) else params
            return mean.model(name=self.name)
        return load_model_file(model_file or self.model.file or paper_model_path())

    def perturb(self, model: PlantModel) -> PlantModel:
        """``model`` with the flexible mode moved and ``B`` scaled; ``model`` itself when every
        factor is 1. With concrete ``model.parameters`` their model replaces ``model`` (which
        then only has to be of the same order, e.g. :meth:`load_model`'s).

        Raises
        ------
        ProfileError
            The profile is random.
        ModalError
            The model has no flexible mode, or the damping factor takes its ratio to 1.
        """
        self._concrete("perturbing a model")
        m = self.model
        if isinstance(m.parameters, ModalParameters):
            drawn = m.parameters.model(name=self.name)
            if drawn.order != model.order:
                raise ProfileError(
                    f"profile '{self.name}': model.parameters have order {drawn.order}, the "
                    f"model given has order {model.order}"
                )
            model = drawn
        moved = perturb_flexible_mode(model, float(m.flex_frequency_scale),  # type: ignore[arg-type]
                                      float(m.flex_damping_scale))  # type: ignore[arg-type]
        return moved.with_input_gain(float(m.input_gain_scale))  # type: ignore[arg-type]

    def plant_spec(
        self,
        model: PlantModel,
        *,
        noise_seed: int | None = None,
        initial_state: FloatArray | None = None,
        integrator: str | None = None,
    ) -> PlantSpec:
        """The :class:`PlantSpec` of this concrete profile on ``model`` (perturbed here).

        Parameters
        ----------
        model
            The unperturbed model (e.g. :meth:`load_model`).
        noise_seed
            Seed of the plant's noise generator; None draws a fresh one.
        initial_state
            ``x(0)`` in the perturbed model's basis (the same basis); zeros when None.
        integrator
            ``"euler"`` or ``"zoh"``; None takes the model file's discretization.

        Raises
        ------
        ProfileError
            The profile is random.
        """
        self._concrete("building a plant")
        effects = {**dict(self.actuator.items()), **dict(self.sensors.items())}
        return PlantSpec(self.perturb(model), initial_state=initial_state,
                         noise_seed=noise_seed, integrator=integrator, **effects)

    def realise(
        self,
        model: PlantModel,
        seed: int | None,
        *,
        initial_state: FloatArray | None = None,
        integrator: str | None = None,
    ) -> tuple[PlantProfile, PlantSpec]:
        """The plant of one run from ``seed``, as the plant node and ``rfl sim`` build it.

        A random profile is drawn with :func:`profile_rng` of ``seed``; the plant's noise is
        seeded with ``seed`` itself (None: fresh for both).

        Returns
        -------
        concrete, spec
            The concrete profile (this one when it is concrete) and its :class:`PlantSpec`.
        """
        concrete = self.draw(seed)
        return concrete, concrete.plant_spec(model, noise_seed=seed,
                                             initial_state=initial_state, integrator=integrator)

    # -- presentation --------------------------------------------------------------------
    def describe(self) -> str:
        """One line: the name, the model file if any, and every field's value."""
        parts = [f"{k}={v.to_yaml()['uniform'] if isinstance(v, Uniform) else v!r}"
                 for k, v in self.values().items()]
        params = self.model.parameters
        if isinstance(params, ModalNormal):
            parts.append(f"model.parameters=normal over {len(params.mean.values)} modal "
                         f"parameters within its {params.confidence:g} ellipsoid")
        elif params is not None:
            parts.append("model.parameters=[" + ", ".join(f"{v:.6g}" for v in params.values)
                         + "]")
        model = f" on {self.model.file}" if self.model.file is not None else ""
        return f"profile '{self.name}'{model}: {', '.join(parts)}"

    def to_dict(self) -> dict[str, Any]:
        """The profile as YAML-ready data that :func:`load_profile` reads back."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for s in self._sections():
            section: dict[str, Any] = {}
            if isinstance(s, ModelSection):
                section["file"] = None if s.file is None else str(s.file)
                if s.parameters is not None:
                    section["parameters"] = s.parameters.to_yaml()
            for name, value in s.items():
                section[name] = value.to_yaml() if isinstance(value, Uniform) else value
            out[s.section] = section
        return out


def profile_rng(seed: int | None) -> np.random.Generator:
    """The generator a plant is drawn with from ``seed``: the first child
    (:data:`PROFILE_DRAW_STREAM`) of ``numpy.random.SeedSequence(seed)``; fresh when None.
    """
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(np.random.SeedSequence(int(seed),
                                                        spawn_key=(PROFILE_DRAW_STREAM,)))


def run_seed(seed: int | None) -> int:
    """The seed of one run: ``seed`` when it is >= 0, else a fresh one in ``[0, SEED_LIMIT)``
    (to be logged, so the run can be repeated).
    """
    if seed is not None and seed >= 0:
        return int(seed)
    return secrets.randbelow(SEED_LIMIT)


def profiles_dir() -> Path:
    """The folder of the shipped profiles (``config/profiles`` of rfl_plant_sim)."""
    return package_data_dir("rfl_plant_sim", "config") / "profiles"


def profile_path(name_or_path: str | Path) -> Path:
    """The file of a profile named by a shipped name (``realistic``) or a path.

    Raises
    ------
    ProfileError
        Neither a shipped profile nor an existing file.
    """
    text = str(name_or_path)
    if text in SHIPPED_PROFILES:
        return profiles_dir() / f"{text}.yaml"
    path = Path(text)
    if not path.is_file():
        raise ProfileError(
            f"{text}: not a shipped profile ({', '.join(SHIPPED_PROFILES)}) nor a profile file"
        )
    return path


def _read_section(path: Path, name: str, data: Any, cls: type[_Section]) -> _Section:
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: section '{name}' must be a mapping, got {data!r}")
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(map(str, set(data) - known))
    if unknown:
        raise ProfileError(f"{path}: unknown field '{name}.{unknown[0]}' (known: "
                           f"{', '.join(sorted(known))})")
    values: dict[str, Any] = {}
    for key, value in data.items():
        if key == "file":
            values["file"] = _model_file(path, value)
        elif key == "parameters":
            values["parameters"] = None if value is None else read_parameters(
                f"{name}.parameters", value)
        else:
            values[key] = read_value(f"{name}.{key}", value, _RULES[key])
    if values.get("file") is not None and values.get("parameters") is not None:
        raise ProfileError(f"{path}: fields 'model.file' and 'model.parameters' both name a "
                           "model; give one")
    return cls(**values)


def _model_file(path: Path, value: Any) -> Path | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise ProfileError(f"{path}: field 'model.file' must be a path or null, got {value!r}")
    file = Path(value) if Path(value).is_absolute() else path.parent / value
    if not file.is_file():
        raise ProfileError(f"{path}: field 'model.file': {file} not found")
    return file.resolve()


def load_profile(name_or_path: str | Path) -> PlantProfile:
    """Read and check a plant profile, named by a shipped name or a path.

    Raises
    ------
    ProfileError
        The file is missing or not YAML, has an unknown key, a value of the wrong type, a
        negative or non-finite value, a distribution with ``low > high``, or a ``model.file``
        that does not exist; the message names the file and the field.
    """
    path = profile_path(name_or_path)
    data = read_yaml_mapping(path, "plant profile", ProfileError)
    known = {"name", "description", *(s for s, _ in _SECTIONS)}
    unknown = sorted(map(str, set(data) - known))
    if unknown:
        raise ProfileError(f"{path}: unknown key '{unknown[0]}' (known: "
                           f"{', '.join(sorted(known))})")
    name = data.get("name", path.stem)
    description = data.get("description") or ""
    if not isinstance(name, str) or not name:
        raise ProfileError(f"{path}: field 'name' must be a non-empty string, got {name!r}")
    if not isinstance(description, str):
        raise ProfileError(f"{path}: field 'description' must be a string, got {description!r}")
    try:
        sections = {s: _read_section(path, s, data.get(s), cls) for s, cls in _SECTIONS}
    except ProfileError as exc:
        text = str(exc)
        raise ProfileError(text if text.startswith(f"{path}:") else f"{path}: {text}") from None
    return PlantProfile(name=name, description=description.strip(), source=path.resolve(),
                        **sections)  # type: ignore[arg-type]


def save_profile(profile: PlantProfile, path: str | Path, comment: str | None = None) -> Path:
    """Write ``profile`` as a YAML profile file that :func:`load_profile` reads back.

    Parameters
    ----------
    profile
        The profile (:meth:`PlantProfile.to_dict` is written).
    path
        The file; its folder is created.
    comment
        Lines written as ``#`` comments at the top.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(profile.to_dict(), sort_keys=False, default_flow_style=None,
                          width=100)
    if comment:
        text = "".join(f"# {line}\n" for line in comment.splitlines()) + text
    write_atomic(path, text)
    return path
