"""A plant profile from an identification: the identified model and its uncertainty.

The profile's ``model.parameters`` is the multivariate normal over the selected model's modal
parameters (its estimate and covariance, :mod:`.uncertainty`), whose plants are kept inside its
``confidence`` ellipsoid (docs/profiles.md, Model parameters). The sensors and the actuator are
given by the caller; left out, each channel's noise is the RMS of the validation free-run
residual (the white noise that explains what the model does not), everything else nominal.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rfl_msgs_tools.analysis.identification.errors import IdentificationError
from rfl_msgs_tools.analysis.identification.result import IdentificationResult
from rfl_msgs_tools.analysis.identification.uncertainty import z_value
from rfl_plant_sim.plant.profile import (
    ActuatorSection,
    ModelSection,
    PlantProfile,
    SensorSection,
)

__all__ = ["DEFAULT_PROFILE_CONFIDENCE", "identified_profile", "residual_noise_std"]

#: Confidence of the region a profile written from data keeps its plants in.
DEFAULT_PROFILE_CONFIDENCE = 0.99

_DESCRIBED = (
    ("flex_natural_frequency_hz", "flexible mode f_n", "Hz", 5),
    ("flex_damping_ratio", "damping ratio", "", 4),
    ("motor_pole_rad_s", "motor pole", "rad/s", 5),
    ("motor_velocity_gain_deg_s_per_v", "motor velocity gain", "deg/s/V", 5),
    ("dc_gain_theta_deg_per_v", "theta DC gain", "deg/V", 5),
)


def residual_noise_std(result: IdentificationResult) -> dict[str, float]:
    """RMS of the selected order's validation free-run residual per output, deg."""
    sel = result.selected
    rms = np.sqrt(np.mean((sel.y_val - sel.y_val_free_run) ** 2, axis=0))
    return {"theta": float(rms[0]), "alpha": float(rms[1])}


def identified_profile(
    result: IdentificationResult,
    confidence: float = DEFAULT_PROFILE_CONFIDENCE,
    name: str = "identified",
    source: str = "",
    sensors: Mapping[str, Any] | None = None,
    actuator: Mapping[str, Any] | None = None,
) -> PlantProfile:
    """The plant profile of an identification (module docstring).

    Parameters
    ----------
    result
        An identification whose selected order has its uncertainty.
    confidence
        In (0, 1): the plants lie in this confidence region of the parameters.
    name
        The profile's name.
    source
        What was identified (e.g. the bag), for the description.
    sensors, actuator
        Fields of the ``sensors`` and ``actuator`` sections (the profile's own names and
        units); None takes the residual noise (sensors) and the nominal actuator.

    Raises
    ------
    IdentificationError
        The selected order has no uncertainty, or ``confidence`` is not in (0, 1).
    ProfileError
        A sensor or actuator field is out of its rule.
    """
    unc = result.selected.uncertainty
    if unc is None:
        raise IdentificationError("the selected order has no covariance (identify with a "
                                  "confidence) to write a profile from")
    if isinstance(confidence, bool) or not 0.0 < float(confidence) < 1.0:
        raise IdentificationError(f"profile confidence must be in (0, 1), got {confidence!r}")
    from_residual = sensors is None
    if sensors is None:
        noise = residual_noise_std(result)
        sensors = {"theta_noise_std_deg": noise["theta"], "alpha_noise_std_deg": noise["alpha"]}
    z = z_value(confidence)
    parts = []
    for key, label, unit, digits in _DESCRIBED:
        q = unc.quantities.get(key)
        if q is not None:
            half = z * q.std
            parts.append(f"{label} {q.value:.{digits}g} +- {half:.2g} {unit}".rstrip())
    where = f" from {source}" if source else ""
    description = (
        f"identified{where} by rfl identify (order {result.selected_order}, "
        f"{result.discretization}, dt {result.dt:g} s): model.parameters is the output-error "
        f"estimate and its covariance, plants kept in its {confidence:g} ellipsoid. "
        f"Marginal {confidence:g} intervals: " + "; ".join(parts) + ". Sensor noise: "
        + ("RMS of the validation free-run residual" if from_residual else "as given") + "."
    )
    return PlantProfile(
        name=name,
        description=description,
        model=ModelSection(parameters=unc.normal(float(confidence))),
        actuator=ActuatorSection(**dict(actuator or {})),
        sensors=SensorSection(**dict(sensors)),
    )
