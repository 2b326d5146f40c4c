"""Local stability certificate of a controller in closed loop with the plant model.

``rfl certificate --controller NAME`` linearises the closed loop at an operating point and
reports the spectral radius of the linearised closed-loop matrix and the loop margins. Pure
numpy/scipy (onnx only to read an MLP's weights); no ROS.

The pieces live below this verdict: the loop and its exact state-space realisation in
:mod:`rfl_inverse_controller.loop.linearise`, the margins of the loop broken at the plant input
in :mod:`rfl_inverse_controller.loop.margins`, and the controller's gain ``J = du/dphi`` in
:mod:`rfl_inverse_controller.policy.jacobian` (analytic from the ONNX graph of every exported
controller, else central finite differences; when both are possible both are computed and
their largest difference is reported as ``jacobian.analytic_vs_fd_max_abs``). Around an
equilibrium ``phi*`` the controller is replaced by ``c = c* + J (phi - phi*)``.

Operating point
---------------
The equilibrium for a constant reference ``theta_ref = r`` (default: the scenario's final
value, 20 deg for ``step``): every signal constant, rates 0, ``x* = (I - Ad)^-1 Bd a*``. For a
controller without ``e_int`` the applied voltage ``a*`` solves ``sat(f(phi(a*))) = a*`` on
``[-sat, sat]`` (a root always exists; all roots on an 801-point grid are refined with
``brentq`` and the one whose ``theta*`` is closest to ``r`` is taken). With ``e_int``,
equilibrium forces ``theta* = r``, so ``a* = r / (dtheta/du)_DC`` and ``e_int*`` solves
``f(phi(a*, e_int*)) = a*``. At a saturated equilibrium the loop gain is 0 (``sat'`` = 0);
this is flagged. ``theta_ref = 0`` gives the certificate at the origin.

Verdict
-------
The closed-loop matrix is ``A_ol + B_ol C_ol``; the verdict ``stable`` is its spectral radius
below 1 (margins are reported beside it, never instead of it). For a loop that is unstable at
the operating point the margins are crossing distances, not margins: the certificate then sets
``margins.valid = false`` and says so.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.loop.linearise import (
    LinearisationError,
    LinearLoop,
    build_linear_loop,
)
from rfl_inverse_controller.loop.margins import loop_margins, python_control_margins, refine_root
from rfl_inverse_controller.policy.batch import as_batch
from rfl_inverse_controller.policy.exported import PolicyError
from rfl_inverse_controller.policy.jacobian import controller_jacobian
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.numeric import json_ready
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel

__all__ = [
    "Certificate",
    "CertificateError",
    "OperatingPoint",
    "certificate_record",
    "certify",
    "certify_points",
    "find_operating_point",
]

FloatArray = NDArray[np.float64]

#: Spectral radius below which the linearised loop is called stable.
STABILITY_LIMIT = 1.0
#: Default reference of the certificate, deg (the final value of the ``step`` scenario).
DEFAULT_THETA_REF_DEG = 20.0
#: Points of the voltage grid searched for equilibria (over [-sat, sat]).
EQUILIBRIUM_GRID_POINTS = 801
#: |e_int| range searched for the equilibrium of a controller with integral action, deg*s,
#: and the points per sign of its log-spaced grid.
E_INT_SEARCH_MIN = 1e-3
E_INT_SEARCH_MAX = 1e6
E_INT_SEARCH_POINTS = 200
#: A DC gain to theta below this (deg/V) leaves no equilibrium with integral action.
DC_GAIN_FLOOR_DEG_PER_V = 1e-12
#: Relative tolerance of "at the voltage limit" for an equilibrium.
SATURATION_RTOL = 1e-12
#: The equilibrium's theta is "not at the reference" beyond this fraction of max(|r|, 1 deg).
REFERENCE_MISS_FRACTION = 0.02
#: A pole of magnitude above 1 + this counts as unstable.
UNSTABLE_POLE_TOL = 1e-12
#: Dominant closed-loop poles listed in the JSON form.
LISTED_POLES = 6


class CertificateError(RflError):
    """The closed loop cannot be linearised (bad spec, no equilibrium, unusable policy)."""


# --------------------------------------------------------------------------- operating point


@dataclass(frozen=True)
class OperatingPoint:
    """A closed-loop equilibrium for a constant reference.

    Angles in deg, voltages in V: the reference, the applied voltage ``u_v`` and the command
    ``command_v``, theta and alpha at rest, ``e_int`` (deg*s, None without integral action),
    whether the command saturates, ``|applied - u_v|`` and the regressor ``phi`` (labels in
    ``labels``). ``equilibria`` lists every equilibrium found, ``equilibrium_phis`` their
    regressors.
    """

    theta_ref_deg: float
    u_v: float
    command_v: float
    theta_deg: float
    alpha_deg: float
    e_int: float | None
    saturated: bool
    residual_v: float
    phi: FloatArray
    labels: tuple[str, ...]
    equilibria: tuple[dict[str, Any], ...] = ()
    equilibrium_phis: tuple[FloatArray, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "theta_ref_deg": self.theta_ref_deg,
            "u_v": self.u_v,
            "command_v": self.command_v,
            "theta_deg": self.theta_deg,
            "alpha_deg": self.alpha_deg,
            "e_int": self.e_int,
            "saturated": self.saturated,
            "residual_v": self.residual_v,
            "phi": {lab: float(v) for lab, v in zip(self.labels, self.phi)},
            "equilibria": list(self.equilibria),
        }


def _phi_at(spec: RegressorSpec, values: dict[str, FloatArray]) -> FloatArray:
    cols = [np.broadcast_to(values[t.signal], values["u"].shape) for t in spec.terms]
    return np.column_stack(cols)


def find_operating_point(
    policy: Callable[[FloatArray], float],
    spec: RegressorSpec,
    model: PlantModel,
    theta_ref_deg: float,
    saturation_v: float = SATURATION_V,
    integrator: str | None = None,
    grid: int = EQUILIBRIUM_GRID_POINTS,
) -> OperatingPoint:
    """The equilibrium of the closed loop at constant ``theta_ref_deg`` (see module notes).

    Kept as one function: one algorithm, the plant's equilibrium per volt and the root of the
    controller's map at it, in its two forms (with an integrator state: the integrator's value at
    the voltage that holds the reference; without: the voltage itself, saturation included); both
    share the equilibrium and the regressor's values.

    Parameters
    ----------
    policy
        Maps one regressor vector to a voltage, V.
    spec
        The policy's regressor.
    model
        The plant.
    theta_ref_deg
        The constant reference, deg.
    saturation_v
        Amplifier limit, V.
    integrator
        ``"euler"`` or ``"zoh"`` instead of the model's own discretisation.
    grid
        Points of the voltage grid searched for equilibria.

    Returns
    -------
    OperatingPoint
        The equilibrium whose theta is closest to the reference, with all equilibria found.

    Raises
    ------
    CertificateError
        If the plant has a pole at z = 1, or (with integral action) holding the reference
        needs more than the limit or no ``e_int`` holds it.
    """
    Ad, Bd = model.discrete(integrator)
    n = model.order
    try:
        x_per_v = np.linalg.solve(np.eye(n) - Ad, Bd[:, 0])
    except np.linalg.LinAlgError as exc:
        raise CertificateError("the plant has a pole at z = 1: no unique equilibrium") from exc
    y_per_v = model.C @ x_per_v
    ydot_per_v = model.C @ (model.A @ x_per_v + model.B[:, 0])
    batch = as_batch(policy)
    r = float(theta_ref_deg)
    sat = float(saturation_v)
    uses_e = any(t.signal == "e_int" for t in spec.terms)

    def values(u: FloatArray, e: FloatArray | float = 0.0) -> dict[str, FloatArray]:
        u = np.atleast_1d(np.asarray(u, dtype=np.float64))
        return {"theta": u * y_per_v[0], "alpha": u * y_per_v[1],
                "theta_dot": u * ydot_per_v[0], "alpha_dot": u * ydot_per_v[1], "u": u,
                "theta_ref": np.full(u.shape, r), "e_int": np.broadcast_to(e, u.shape)}

    if uses_e:
        if abs(y_per_v[0]) < DC_GAIN_FLOOR_DEG_PER_V:
            raise CertificateError("the plant has no DC gain to theta: no equilibrium")
        u_star = r / y_per_v[0]
        if abs(u_star) >= sat:
            raise CertificateError(f"holding theta = {r} deg needs {u_star:.3f} V, beyond the "
                                   f"{sat} V limit")

        def h_e(e: FloatArray) -> FloatArray:
            e = np.atleast_1d(np.asarray(e, dtype=np.float64))
            phi = _phi_at(spec, values(np.full(e.shape, u_star), e))
            return batch(phi) - u_star

        positive = np.geomspace(E_INT_SEARCH_MIN, E_INT_SEARCH_MAX, E_INT_SEARCH_POINTS)
        negative = -np.geomspace(E_INT_SEARCH_MAX, E_INT_SEARCH_MIN, E_INT_SEARCH_POINTS)
        e_grid = np.concatenate([negative, [0.0], positive])
        hv = h_e(e_grid)
        idx = np.flatnonzero(np.sign(hv[:-1]) * np.sign(hv[1:]) <= 0)
        if idx.size == 0:
            raise CertificateError(f"no e_int in [-{E_INT_SEARCH_MAX:g}, {E_INT_SEARCH_MAX:g}] "
                                   "deg*s makes the controller hold "
                                   f"{u_star:.4f} V at theta = {r} deg")
        roots = [refine_root(lambda e: float(h_e(e)[0]), e_grid[i], e_grid[i + 1]) for i in idx]
        e_star = min(roots, key=abs)
        phi = _phi_at(spec, values(np.array([u_star]), e_star))[0]
        command = float(policy(phi))
        return OperatingPoint(r, float(u_star), command, float(u_star * y_per_v[0]),
                              float(u_star * y_per_v[1]), float(e_star), False,
                              abs(command - u_star), phi, tuple(spec.labels),
                              tuple({"u_v": float(u_star), "theta_deg": float(r),
                                     "e_int": float(e), "saturated": False} for e in roots),
                              tuple(_phi_at(spec, values(np.array([u_star]), e))[0]
                                    for e in roots))

    def h(u: FloatArray) -> FloatArray:
        return np.clip(batch(_phi_at(spec, values(u))), -sat, sat) - np.atleast_1d(u)

    u_grid = np.linspace(-sat, sat, grid)
    hv = h(u_grid)
    cands: list[float] = []
    for i in np.flatnonzero(hv == 0.0):
        cands.append(float(u_grid[i]))
    for i in np.flatnonzero(np.sign(hv[:-1]) * np.sign(hv[1:]) < 0):
        cands.append(refine_root(lambda u: float(h(np.array([u]))[0]), u_grid[i], u_grid[i + 1]))
    if not cands:  # cannot happen for a continuous policy (h(-sat) >= 0 >= h(sat))
        raise CertificateError("no closed-loop equilibrium found")
    cands = sorted(set(cands))
    eq = tuple({"u_v": u, "theta_deg": float(u * y_per_v[0]),
                "saturated": bool(abs(u) >= sat * (1 - SATURATION_RTOL))} for u in cands)
    u_star = min(cands, key=lambda u: abs(u * y_per_v[0] - r))
    phi = _phi_at(spec, values(np.array([u_star])))[0]
    command = float(policy(phi))
    applied = min(max(command, -sat), sat)
    return OperatingPoint(r, float(u_star), command, float(u_star * y_per_v[0]),
                          float(u_star * y_per_v[1]), None, bool(abs(command) >= sat),
                          abs(applied - u_star), phi, tuple(spec.labels), eq,
                          tuple(_phi_at(spec, values(np.array([u])))[0] for u in cands))


# --------------------------------------------------------------------------- certificate


@dataclass(frozen=True)
class Certificate:
    """The local stability certificate of one controller at one operating point."""

    controller: str
    kind: str
    model: str
    discretization: str
    dt: float
    delay_samples: int
    operating_point: OperatingPoint
    jacobian: FloatArray
    jacobian_method: str
    jacobian_check: float | None
    loop: LinearLoop
    spectral_radius: float
    poles: NDArray[np.complex128]
    margins: dict[str, Any]
    dc_gain: float | None
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def stable(self) -> bool:
        """Spectral radius of the linearised closed loop below 1."""
        return bool(self.spectral_radius < STABILITY_LIMIT)

    def summary(self) -> str:
        """One line for the console."""
        m = self.margins

        def f(x: float | None, fmt: str, none: str = "n/a") -> str:
            return none if x is None else format(x, fmt)

        head = (f"{self.controller}: theta_ref {self.operating_point.theta_ref_deg:g} deg, "
                f"rho = {self.spectral_radius:.6f} -> ")
        if not self.stable:
            return (head + f"NOT locally stable; worst PM {f(m['phase_margin_deg'], '.1f')} "
                    f"deg, min|1+L| {m['stability_margin']:.3f} (J: {self.jacobian_method})")
        return (head + "locally stable; GM "
                f"{f(m['gain_margin_db'], '.2f', 'inf')} dB, "
                f"PM {f(m['phase_margin_deg'], '.1f')} deg, "
                f"delay margin {f(m['delay_margin_samples'], '.2f')} samples, "
                f"min|1+L| {m['stability_margin']:.3f} (J: {self.jacobian_method})")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (finite numbers or None only)."""
        ol_poles = np.linalg.eigvals(self.loop.A_ol)
        return json_ready({
            "controller": self.controller,
            "kind": self.kind,
            "model": self.model,
            "discretization": self.discretization,
            "dt": self.dt,
            "delay_samples": self.delay_samples,
            "operating_point": self.operating_point.to_dict(),
            "jacobian": {
                "method": self.jacobian_method,
                "analytic_vs_fd_max_abs": self.jacobian_check,
                "du_dphi": {lab: float(v) for lab, v in
                            zip(self.operating_point.labels, self.jacobian)},
            },
            "state_dimension": len(self.loop.state_labels),
            "state_labels": list(self.loop.state_labels),
            "spectral_radius": self.spectral_radius,
            "stable": self.stable,
            "dominant_poles_z": [[float(p.real), float(p.imag)] for p in self.poles[:LISTED_POLES]],
            "open_loop_unstable_poles": int(np.sum(np.abs(ol_poles) > 1.0 + UNSTABLE_POLE_TOL)),
            "closed_loop_dc_gain_ref_to_theta": self.dc_gain,
            "margins": self.margins,
            "notes": list(self.notes),
        })


def _gain(
    policy: Callable[[FloatArray], float], phi: FloatArray, method: str
) -> tuple[FloatArray, str, float | None]:
    """:func:`controller_jacobian`, its errors reported as :class:`CertificateError`."""
    try:
        return controller_jacobian(policy, phi, method)
    except PolicyError as exc:
        raise CertificateError(str(exc)) from exc


def _loop(model: PlantModel, spec: RegressorSpec, J: FloatArray, delay_samples: int) -> LinearLoop:
    """:func:`build_linear_loop`, its errors reported as :class:`CertificateError`."""
    try:
        return build_linear_loop(model, spec, J, delay_samples)
    except LinearisationError as exc:
        raise CertificateError(str(exc)) from exc


def certify(
    controller: str | Path | Any,
    model: PlantModel | None = None,
    theta_ref_deg: float = DEFAULT_THETA_REF_DEG,
    delay_samples: int = 0,
    jacobian: str = "auto",
    saturation_v: float = SATURATION_V,
    spec: RegressorSpec | None = None,
    name: str | None = None,
) -> Certificate:
    """Linearise ``controller`` (name, path, or a policy object) in closed loop and certify it.

    ``controller`` may be a shipped name (``lqr``, ``C5``), a sidecar path, an
    :class:`OnnxPolicy`, or any callable ``phi -> u`` together with ``spec``.
    """
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    if isinstance(controller, (str, Path)):
        from rfl_inverse_controller.policy.exported import load_policy

        policy: Any = load_policy(controller)
    else:
        policy = controller
    spec = spec or getattr(policy, "regressor", None)
    if spec is None:
        raise CertificateError("a callable controller needs its RegressorSpec (spec=...)")
    sidecar = getattr(policy, "sidecar", None)
    label = name or (sidecar.name if sidecar is not None else str(controller))
    kind = sidecar.kind if sidecar is not None else "callable"
    model = model or load_model_file(paper_model_path())
    op = find_operating_point(policy, spec, model, theta_ref_deg, saturation_v)
    J, method, check = _gain(policy, op.phi, jacobian)
    notes: list[str] = []
    if op.saturated:
        notes.append("the equilibrium command is saturated: sat' = 0, the loop is open there")
        J = np.zeros_like(J)
    miss = abs(op.theta_deg - op.theta_ref_deg)
    if miss > REFERENCE_MISS_FRACTION * max(abs(op.theta_ref_deg), 1.0):
        notes.append(f"the equilibrium theta* = {op.theta_deg:.4g} deg is not at the reference "
                     f"{op.theta_ref_deg:g} deg")
    if len(op.equilibria) > 1:
        notes.append(f"{len(op.equilibria)} equilibria; certified the one closest to the "
                     "reference")
    loop = _loop(model, spec, J, delay_samples)
    if len(op.equilibria) > 1:  # the local verdict of every equilibrium, for context
        rated = []
        for eq, phi in zip(op.equilibria, op.equilibrium_phis):
            J_eq = np.zeros_like(J) if eq.get("saturated") else _gain(policy, phi, jacobian)[0]
            rho_eq = _loop(model, spec, J_eq, delay_samples).spectral_radius()
            rated.append({**eq, "spectral_radius": rho_eq})
        op = replace(op, equilibria=tuple(rated))
    poles = loop.closed_loop_poles()
    rho = float(np.max(np.abs(poles)))
    margins = loop_margins(loop)
    margins["valid"] = rho < STABILITY_LIMIT
    if not margins["valid"]:
        notes.append("the linearised loop is unstable here: the listed gain/phase crossings "
                     "are distances to crossings, not stability margins")
    return Certificate(
        controller=label, kind=kind, model=model.name, discretization=model.discretization,
        dt=model.dt, delay_samples=int(delay_samples), operating_point=op, jacobian=J,
        jacobian_method=method, jacobian_check=check, loop=loop, spectral_radius=rho,
        poles=poles, margins=margins, dc_gain=loop.dc_gain_ref_to_theta(), notes=tuple(notes))


def certify_points(
    controller: str | Path | Any,
    theta_refs: Sequence[float] = (DEFAULT_THETA_REF_DEG, 0.0),
    **kwargs: Any,
) -> list[Certificate]:
    """:func:`certify` at several operating points (default: the step's final value, origin)."""
    from rfl_inverse_controller.policy.exported import load_policy

    policy = load_policy(controller) if isinstance(controller, (str, Path)) else controller
    return [certify(policy, theta_ref_deg=r, **kwargs) for r in theta_refs]


def certificate_record(
    controller: str | Path | Any,
    theta_ref_deg: float = DEFAULT_THETA_REF_DEG,
    include_origin: bool = True,
    **kwargs: Any,
) -> dict[str, Any]:
    """JSON form of the certificate at ``theta_ref_deg``, with ``"origin"`` (theta_ref = 0)
    nested when ``include_origin`` (the form ``campaign.json`` stores beside the BIBO fit).
    """
    from rfl_inverse_controller.policy.exported import load_policy

    policy = load_policy(controller) if isinstance(controller, (str, Path)) else controller
    main = certify(policy, theta_ref_deg=theta_ref_deg, **kwargs)
    data = main.to_dict()
    data["summary"] = main.summary()
    data["margins"]["python_control"] = json_ready(python_control_margins(main.loop))
    if include_origin and theta_ref_deg != 0.0:
        origin = certify(policy, theta_ref_deg=0.0, **kwargs)
        data["origin"] = origin.to_dict() | {"summary": origin.summary()}
    return data
