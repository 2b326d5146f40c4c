"""Robustness sweeps (the paper's future work, §3.13): fixed controllers, perturbed plants.

``rfl robustness --controllers lqr C5 ... --out DIR`` runs every controller, unchanged (as
designed or trained on the nominal model), against perturbed plants on one scenario (``step``
by default) with the offline closed-loop simulator
(:func:`rfl_inverse_controller.loop.simulate.simulate_closed_loop`, the code the lock-step graph
runs; no ROS), and writes ``DIR/robustness.json``, ``DIR/robustness.md`` and one PNG per sweep,
``DIR/robustness_<sweep>.png`` (metric against perturbation, one line per controller).

Perturbations (one at a time, everything else nominal)
------------------------------------------------------
``flex_frequency`` and ``flex_damping``
    Basis-free, through the modal decomposition ``A = V diag(lambda) V^-1``. The flexible
    mode is the complex pair ``lambda = -zeta w_n +- j w_n sqrt(1 - zeta^2)`` (the one with the
    smallest damping ratio if there are several; the paper model has one, -7.86 +- 22.5j:
    ``w_n`` = 23.8 rad/s, ``zeta`` = 0.33). ``flex_frequency = s`` scales the natural frequency,
    ``w_n -> s w_n``, at constant ``zeta`` (so the damped frequency and the real part scale by
    ``s`` as well: ``lambda -> s lambda``); ``flex_damping = s`` scales the damping ratio,
    ``zeta -> s zeta``, at constant ``w_n``. The other eigenvalues and the eigenvectors ``V``
    are kept and ``B``, ``C`` are unchanged, so every mode keeps its residue
    ``(C v_i)(w_i^T B)``; the new ``A = Re(V diag(lambda') V^-1)`` is real because the pair
    stays conjugate. (``convention="parts"`` in :func:`perturb_flexible_mode` instead scales
    the imaginary part for frequency and the real part for damping.) The flexible mode's
    share of the DC gain changes as ``1/lambda``; each point records the perturbed ``w_n``,
    ``zeta`` and DC gain.
``input_gain``
    ``B -> g B`` (motor/amplifier gain).
``noise``
    White Gaussian measurement noise of standard deviation ``sigma`` deg on the published
    theta and alpha (the plant's ``noise_std_deg``, seed ``noise_seed``); rates stay clean.
``delay``
    Computation delay: the command computed at sample k is applied over sample
    ``k + delay`` (``simulate_closed_loop(..., delay_samples=delay)``).
``saturation``
    Amplifier limit ``+-V`` lower than the nominal 10 V.

Per point: the SPEC §6 metrics (settling time ±2 %, overshoot, e_ss, |alpha| peak, IAE, RMSE,
acceptance criteria) and response flags. Because the plant is open-loop stable and its input
is saturated, every response is bounded in the strict BIBO sense; the flag therefore asks for
more: ``bounded`` (finite, ``max |theta| <= 5 max |theta_ref|`` and ``max |alpha| <= 45 deg``)
and ``settled`` (over the last 2 s, or the last quarter of a shorter final plateau, the
0.1 s block means of theta vary by at most
``0.02 |last step| + 4 sigma/sqrt(50)`` and those of alpha by at most
``0.01 |last step| + 0.1 deg + 4 sigma/sqrt(50)``: no limit cycle and no drift, and the
applied voltage is at the limit in less than half of those samples); ``stable`` is both.
Beside the simulation each point carries the local certificate of the perturbed loop
(:func:`rfl_msgs_tools.analysis.certificate.certify`, same delay and saturation, at the scenario's
final reference): spectral radius and margins.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.plant.model import PlantModel

__all__ = [
    "DEFAULT_SWEEPS",
    "SWEEPS",
    "Perturbation",
    "RobustnessError",
    "RobustnessResult",
    "SweepDef",
    "evaluate_point",
    "find_robustness_json",
    "flexible_mode",
    "perturb_flexible_mode",
    "response_flags",
    "robustness_html",
    "run_robustness",
    "scale_input_gain",
]

FloatArray = NDArray[np.float64]

NOMINAL_SATURATION_V = 10.0
TAIL_S = 2.0
BLOCK_S = 0.1
THETA_BOUND_FACTOR = 5.0
ALPHA_BOUND_DEG = 45.0


class RobustnessError(ValueError):
    """Bad sweep definition or a model without a flexible mode."""


# --------------------------------------------------------------------------- perturbations


def flexible_mode(A: FloatArray) -> tuple[complex, float, float]:
    """``(lambda, w_n, zeta)`` of the least damped complex eigenvalue of ``A`` (Im > 0)."""
    eig = np.linalg.eigvals(np.asarray(A, dtype=np.float64))
    pairs = [lam for lam in eig if lam.imag > 1e-9 * max(1.0, abs(lam))]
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
    """The model with its flexible mode moved (module docstring); other modes unchanged.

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
    if np.max(np.abs(A_new.imag)) > 1e-8 * max(1.0, np.max(np.abs(A_new.real))):
        raise RobustnessError("the perturbed A is not real (eigenvector pairing failed)")
    label = f"{model.name}*mode(f{freq_scale:g},d{damping_scale:g})"
    return replace(model, A=A_new.real, name=label)


def scale_input_gain(model: PlantModel, gain: float) -> PlantModel:
    """The model with ``B -> gain B``."""
    if not (math.isfinite(gain) and gain > 0):
        raise RobustnessError(f"input gain must be positive, got {gain!r}")
    if gain == 1.0:
        return model
    return replace(model, B=model.B * gain, name=f"{model.name}*gain{gain:g}")


@dataclass(frozen=True)
class Perturbation:
    """One plant condition; the default is the nominal bench."""

    freq_scale: float = 1.0
    damping_scale: float = 1.0
    input_gain: float = 1.0
    noise_std_deg: float = 0.0
    delay_samples: int = 0
    saturation_v: float = NOMINAL_SATURATION_V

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
        SweepDef("saturation", "saturation_v", (10.0, 7.5, 5.0),
                 "saturation limit", "±V", NOMINAL_SATURATION_V),
    )
}
DEFAULT_SWEEPS = tuple(SWEEPS)


# --------------------------------------------------------------------------- one point


def response_flags(
    record: RunRecord, saturation_v: float, noise_std_deg: float = 0.0, tail_s: float = TAIL_S
) -> dict[str, Any]:
    """``bounded``, ``settled`` and ``stable`` of one run (module docstring) with their inputs."""
    theta, alpha = record.theta_deg, record.alpha_deg
    ref = record.ref_deg[np.isfinite(record.ref_deg)]
    finite = bool(np.all(np.isfinite(theta)) and np.all(np.isfinite(alpha)))
    r_max = float(np.max(np.abs(ref))) if ref.size else 0.0
    dref = np.abs(np.diff(ref)) if ref.size > 1 else np.zeros(1)
    steps = dref[dref > 1e-9]
    last_step = float(steps[-1]) if steps.size else 1.0
    theta_bound = max(THETA_BOUND_FACTOR * r_max, 10.0)
    theta_peak = float(np.max(np.abs(theta))) if finite else math.inf
    alpha_peak = float(np.max(np.abs(alpha))) if finite else math.inf
    bounded = finite and theta_peak <= theta_bound and alpha_peak <= ALPHA_BOUND_DEG
    dt = float(np.median(np.diff(record.t_s)))
    block = max(1, int(round(BLOCK_S / dt)))
    jumps = np.flatnonzero(np.abs(np.diff(np.nan_to_num(record.ref_deg))) > 1e-9)
    plateau_s = (theta.size - (jumps[-1] + 1 if jumps.size else 0)) * dt
    tail_s = max(min(tail_s, 0.25 * plateau_s), 2 * BLOCK_S)  # short runs: last quarter
    n_tail = min(theta.size, int(round(tail_s / dt)) // block * block)
    if finite and n_tail >= block:
        th_b = theta[-n_tail:].reshape(-1, block).mean(axis=1)
        al_b = alpha[-n_tail:].reshape(-1, block).mean(axis=1)
        theta_ptp, alpha_ptp = float(np.ptp(th_b)), float(np.ptp(al_b))
        applied = record.applied_v[-n_tail:-1]
        sat_frac = float(np.mean(np.abs(applied) >= saturation_v * (1 - 1e-9)))
    else:
        theta_ptp = alpha_ptp = math.inf
        sat_frac = 1.0
    noise_tol = 4.0 * noise_std_deg / math.sqrt(block)
    theta_tol = 0.02 * last_step + noise_tol
    alpha_tol = 0.01 * last_step + 0.1 + noise_tol
    settled = bool(theta_ptp <= theta_tol and alpha_ptp <= alpha_tol and sat_frac < 0.5)
    cmd = record.command_v[np.isfinite(record.command_v)]
    return {
        "bounded": bool(bounded),
        "settled": settled,
        "stable": bool(bounded and settled),
        "theta_peak_deg": theta_peak if math.isfinite(theta_peak) else None,
        "theta_bound_deg": theta_bound,
        "tail_theta_ptp_deg": theta_ptp if math.isfinite(theta_ptp) else None,
        "tail_theta_tol_deg": theta_tol,
        "tail_alpha_ptp_deg": alpha_ptp if math.isfinite(alpha_ptp) else None,
        "tail_alpha_tol_deg": alpha_tol,
        "tail_s": n_tail * dt,
        "tail_saturated_fraction": sat_frac,
        "command_peak_v": float(np.max(np.abs(cmd))) if cmd.size else None,
    }


_METRIC_KEYS = ("settling_time_s", "overshoot_pct", "ess_deg", "alpha_peak_deg", "iae",
                "rmse_deg", "itae", "alpha_min_deg", "alpha_max_deg")


def _plant_info(model: PlantModel) -> dict[str, Any]:
    info: dict[str, Any] = {"name": model.name,
                            "dc_gain_theta_deg_per_v": float(model.dc_gain()[0])}
    try:
        lam, wn, zeta = flexible_mode(model.A)
        info.update(flex_pole=[lam.real, lam.imag], flex_wn_rad_s=wn,
                    flex_hz=wn / (2 * math.pi), flex_zeta=zeta)
    except RobustnessError:
        pass
    return info


def evaluate_point(
    policy: Callable[[FloatArray], float],
    spec: Any,
    model: PlantModel,
    scenario: Any,
    perturbation: Perturbation,
    duration_s: float | None = None,
    noise_seed: int = 0,
    linear: bool = True,
) -> dict[str, Any]:
    """Simulate one (controller, perturbed plant) pair; metrics, flags and the certificate."""
    from rfl_inverse_controller.loop.simulate import simulate_closed_loop
    from rfl_plant_sim.plant.simulator import PlantSimulator
    from rfl_reference.tracking.metrics import MetricsError, compute_metrics

    plant_model = perturbation.apply(model)
    plant = PlantSimulator(plant_model, saturation_v=perturbation.saturation_v,
                           noise_std_deg=perturbation.noise_std_deg, noise_seed=noise_seed)
    record = simulate_closed_loop(plant, policy, spec, scenario, duration_s,
                                  delay_samples=perturbation.delay_samples)
    flags = response_flags(record, perturbation.saturation_v, perturbation.noise_std_deg)
    point: dict[str, Any] = {"perturbation": asdict(perturbation),
                             "plant": _plant_info(plant_model), "response": flags,
                             "stable": flags["stable"], "metrics": None}
    try:
        m = compute_metrics(record.t_s, record.theta_deg, record.alpha_deg, record.ref_deg,
                            plant.dt).to_dict()
        point["metrics"] = {k: m[k] for k in _METRIC_KEYS} | {
            "meets_criteria": m["meets_criteria"]}
    except MetricsError as exc:
        point["metrics_error"] = str(exc)
    if linear:
        from rfl_msgs_tools.analysis.certificate import CertificateError, certify

        finals = record.ref_deg[np.isfinite(record.ref_deg)]
        try:
            cert = certify(policy, model=plant_model, theta_ref_deg=float(finals[-1]),
                           delay_samples=perturbation.delay_samples,
                           saturation_v=perturbation.saturation_v, spec=spec)
            mg = cert.margins
            point["linear"] = {
                "spectral_radius": cert.spectral_radius, "stable": cert.stable,
                "gain_margin_db": mg["gain_margin_db"],
                "phase_margin_deg": mg["phase_margin_deg"],
                "delay_margin_samples": mg["delay_margin_samples"],
                "stability_margin": mg["stability_margin"],
                "equilibrium_theta_deg": cert.operating_point.theta_deg,
            }
        except (CertificateError, np.linalg.LinAlgError) as exc:
            point["linear"] = {"error": str(exc)}
    return point


# --------------------------------------------------------------------------- the sweep


def _definitions() -> dict[str, str]:
    return {
        "flex_frequency": "modal: w_n -> s w_n at constant zeta (lambda -> s lambda); other "
                          "eigenvalues, eigenvectors, B and C unchanged",
        "flex_damping": "modal: zeta -> s zeta at constant w_n; other eigenvalues, "
                        "eigenvectors, B and C unchanged",
        "input_gain": "B -> g B",
        "noise": "white Gaussian noise, sigma deg, on published theta and alpha (seeded)",
        "delay": "command computed at k applied over k + d",
        "saturation": "amplifier limit +-V",
        "metrics": "SPEC §6 metrics of the published (noisy) theta and alpha, as a bag of "
                   "the run would give them; with noise the ±2 % band (0.4 deg for 20 deg) "
                   "can be left by noise alone",
        "stable": f"bounded (max|theta| <= {THETA_BOUND_FACTOR:g} max|theta_ref|, "
                  f"max|alpha| <= {ALPHA_BOUND_DEG:g} deg) and settled (last {TAIL_S:g} s "
                  "or last quarter "
                  "of a shorter final plateau: "
                  f"{BLOCK_S:g} s block means of theta within 0.02|step| + 4 sigma/sqrt(n), "
                  "alpha within 0.01|step| + 0.1 deg + 4 sigma/sqrt(n), voltage at the limit "
                  "< 50 % of the time)",
        "linear": "local certificate of the perturbed loop at the scenario's final reference "
                  "(spectral radius < 1: locally stable)",
    }


def _resolve_sweeps(
    sweeps: Sequence[str] | None, values: Mapping[str, Sequence[float]] | None
) -> list[SweepDef]:
    names = list(sweeps or DEFAULT_SWEEPS)
    unknown = [s for s in names + list(values or {}) if s not in SWEEPS]
    if unknown:
        raise RobustnessError(f"unknown sweep {unknown[0]!r}; known: {', '.join(SWEEPS)}")
    out = []
    for name in names:
        sweep = SWEEPS[name]
        if values and name in values:
            vals = tuple(float(v) for v in values[name])
            if not vals:
                raise RobustnessError(f"sweep {name} needs at least one value")
            if name == "delay" and any(v != int(v) or v < 0 for v in vals):
                raise RobustnessError(f"delay values must be non-negative integers, got {vals}")
            if name != "delay" and any(not math.isfinite(v) or v < 0 for v in vals):
                raise RobustnessError(f"{name} values must be finite and >= 0, got {vals}")
            sweep = replace(sweep, values=vals)
        out.append(sweep)
    return out


def run_robustness(
    controllers: Sequence[str | tuple[str, Callable[[FloatArray], float], Any]],
    scenario: str = "step",
    sweeps: Sequence[str] | None = None,
    values: Mapping[str, Sequence[float]] | None = None,
    model: PlantModel | None = None,
    duration_s: float | None = None,
    noise_seed: int = 0,
    linear: bool = True,
    scenarios_file: str | Path | None = None,
    progress: bool = True,
) -> RobustnessResult:
    """Every controller × every sweep point; returns a :class:`RobustnessResult`.

    ``controllers`` holds shipped names / sidecar paths, or ``(name, policy, spec)`` triples
    for policies that are not exported. ``values`` overrides a sweep's values.
    """
    from rfl_inverse_controller.policy.exported import load_policy
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path
    from rfl_reference.scenarios import load_scenario

    chosen = _resolve_sweeps(sweeps, values)
    model = model or load_model_file(paper_model_path())
    scen = load_scenario(scenario, scenarios_file)
    loaded: list[tuple[str, str, Any, Any]] = []
    for c in controllers:
        if isinstance(c, tuple):
            name, policy, spec = c
            loaded.append((name, "callable", policy, spec))
        else:
            pol = load_policy(c)
            loaded.append((pol.name, pol.sidecar.kind, pol, pol.regressor))
    total = len(loaded) * sum(len(s.values) for s in chosen)
    bar = _progress(total, progress)
    points: list[dict[str, Any]] = []
    try:
        for name, _kind, policy, spec in loaded:
            cache: dict[tuple[float, ...], dict[str, Any]] = {}
            for sweep in chosen:
                for value in sweep.values:
                    pert = sweep.perturbation(value)
                    if pert.key() not in cache:
                        cache[pert.key()] = evaluate_point(policy, spec, model, scen, pert,
                                                           duration_s, noise_seed, linear)
                    points.append({"controller": name, "sweep": sweep.name,
                                   "value": float(value), **cache[pert.key()]})
                    bar.set_postfix_str(f"{name} {sweep.name}={value:g}", refresh=False)
                    bar.update(1)
    finally:
        bar.close()
    return RobustnessResult(
        controllers={name: kind for name, kind, _, _ in loaded},
        scenario=scen.name,
        duration_s=float(scen.duration_s if duration_s is None else duration_s),
        model=model.name,
        noise_seed=int(noise_seed),
        sweeps=[{"name": s.name, "field": s.field, "values": list(s.values), "title": s.title,
                 "unit": s.unit, "nominal": s.nominal} for s in chosen],
        points=points,
        definitions=_definitions(),
        nominal_model=_plant_info(model),
    )


class _NoBar:
    def set_postfix_str(self, *_: Any, **__: Any) -> None:
        pass

    def update(self, *_: Any) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, enabled: bool) -> Any:
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is pinned in requirements.txt
        return _NoBar()
    return tqdm(total=total, desc="robustness", unit="run", file=sys.stderr)


# --------------------------------------------------------------------------- results


def _fmt(v: float | None, digits: int) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


@dataclass
class RobustnessResult:
    """All points of a robustness campaign; :meth:`to_dict` is the ``robustness.json``."""

    controllers: dict[str, str]
    scenario: str
    duration_s: float
    model: str
    noise_seed: int
    sweeps: list[dict[str, Any]]
    points: list[dict[str, Any]]
    definitions: dict[str, str]
    nominal_model: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (``json.dumps(..., allow_nan=False)`` works)."""
        return _clean({
            "format": "rfl-hil-robustness", "version": 1,
            "controllers": self.controllers, "scenario": self.scenario,
            "duration_s": self.duration_s, "model": self.model,
            "nominal_model": self.nominal_model, "noise_seed": self.noise_seed,
            "sweeps": self.sweeps, "definitions": self.definitions, "points": self.points,
        })

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobustnessResult:
        """Inverse of :meth:`to_dict`."""
        if data.get("format") != "rfl-hil-robustness":
            raise RobustnessError("not a robustness.json (field 'format')")
        return cls(dict(data["controllers"]), str(data["scenario"]), float(data["duration_s"]),
                   str(data["model"]), int(data.get("noise_seed", 0)), list(data["sweeps"]),
                   list(data["points"]), dict(data.get("definitions", {})),
                   dict(data.get("nominal_model", {})))

    @classmethod
    def load(cls, path: str | Path) -> RobustnessResult:
        """Read ``robustness.json`` (a file or the folder holding it)."""
        path = Path(path)
        if path.is_dir():
            path = path / "robustness.json"
        if not path.is_file():
            raise RobustnessError(f"{path}: not found")
        return cls.from_dict(json.loads(path.read_text()))

    def select(self, controller: str, sweep: str) -> list[dict[str, Any]]:
        """The points of one controller in one sweep, in sweep order."""
        return [p for p in self.points if p["controller"] == controller and p["sweep"] == sweep]

    # ---------------------------------------------------------------- tables
    def tables(self) -> list[tuple[str, tuple[str, ...], list[tuple[str, ...]], str]]:
        """``(title, header, rows, note)``: a summary, then one table per sweep."""
        out = []
        names = [s["name"] for s in self.sweeps]
        rows = []
        for c in self.controllers:
            row = [c]
            for name in names:
                pts = self.select(c, name)
                met = sum(bool(p["metrics"] and p["metrics"]["meets_criteria"]["all"])
                          for p in pts)
                stab = sum(bool(p["stable"]) for p in pts)
                rhos = [p.get("linear", {}).get("spectral_radius") for p in pts]
                rhos = [r for r in rhos if r is not None]
                rho = f", ρ ≤ {max(rhos):.4f}" if rhos else ""
                row.append(f"{met}/{len(pts)} met, {stab}/{len(pts)} stable{rho}")
            rows.append(tuple(row))
        out.append((
            "Robustness summary: acceptance criteria met / stable runs per sweep",
            ("controller", *(self._sweep(n)["title"] for n in names)), rows,
            "criteria (15)-(17): |e_ss| < 2°, t_s < 6 s, |α|peak < 8.6°; stable: the "
            "simulated response is bounded and comes to rest; ρ: largest spectral radius of "
            "the linearised perturbed loop over the sweep.",
        ))
        for name in names:
            sweep = self._sweep(name)
            rows = []
            for c in self.controllers:
                for p in self.select(c, name):
                    m = p["metrics"] or {}
                    lin = p.get("linear") or {}
                    crit = m.get("meets_criteria", {}).get("all")
                    rows.append((
                        c, f"{p['value']:g}", _fmt(m.get("settling_time_s"), 2),
                        _fmt(m.get("overshoot_pct"), 1), _fmt(m.get("ess_deg"), 3),
                        _fmt(m.get("alpha_peak_deg"), 2), _fmt(m.get("iae"), 2),
                        "met" if crit else "not met", "yes" if p["stable"] else "NO",
                        _fmt(lin.get("spectral_radius"), 5),
                        _fmt(lin.get("phase_margin_deg"), 1)))
            out.append((
                f"{sweep['title']} ({sweep['unit']}), scenario {self.scenario}",
                ("controller", sweep["unit"], "t_s ±2 % [s]", "overshoot [%]", "e_ss [°]",
                 "α peak [°]", "IAE", "criteria", "stable", "ρ (linear)", "PM [°]"),
                rows, self.definitions.get(name, "")))
        return out

    def _sweep(self, name: str) -> dict[str, Any]:
        return next(s for s in self.sweeps if s["name"] == name)

    def markdown(self) -> str:
        """``robustness.md``: the definitions and every table."""
        lines = [f"# Robustness sweeps ({self.scenario}, {self.duration_s:g} s, "
                 f"model {self.model})", "",
                 "Controllers are fixed (designed or trained on the nominal model); only the "
                 "plant changes, one parameter at a time.", ""]
        for title, header, rows, note in self.tables():
            lines += [f"## {title}", "", "| " + " | ".join(header) + " |",
                      "|" + "---|" * len(header)]
            lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |"
                      for r in rows]
            lines += ["", note, ""] if note else [""]
        lines += ["## Definitions", ""]
        lines += [f"- **{k}**: {v}" for k, v in self.definitions.items()]
        return "\n".join(lines) + "\n"

    # ---------------------------------------------------------------- plots
    def plot(self, out_dir: str | Path) -> list[Path]:
        """One PNG per sweep: six metrics against the perturbation, a line per controller."""
        from rfl_msgs_tools.present.plots import FIGURE_DPI, _pyplot

        plt = _pyplot()
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        panels = (("settling_time_s", "t_s ±2 % [s]"), ("overshoot_pct", "overshoot [%]"),
                  ("ess_deg", "|e_ss| [°]"), ("alpha_peak_deg", "|α| peak [°]"),
                  ("iae", "IAE [°·s]"), ("spectral_radius", "ρ linearised loop"))
        paths = []
        for sweep in self.sweeps:
            fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
            for c in self.controllers:
                pts = self.select(c, sweep["name"])
                x = np.array([p["value"] for p in pts])
                stable = np.array([bool(p["stable"]) for p in pts])
                for ax, (key, label) in zip(axes.ravel(), panels):
                    if key == "spectral_radius":
                        y = [(p.get("linear") or {}).get(key) for p in pts]
                    else:
                        y = [(p["metrics"] or {}).get(key) for p in pts]
                    y = np.array([np.nan if v is None else abs(v) if key == "ess_deg" else v
                                  for v in y], dtype=float)
                    line, = ax.plot(x, y, "o-", ms=4, lw=1.2, label=c)
                    bad = ~stable & np.isfinite(y)
                    if bad.any():
                        ax.plot(x[bad], y[bad], "x", color="red", ms=9, mew=2)
                    ax.set_ylabel(label)
            for ax, (key, _) in zip(axes.ravel(), panels):
                ax.grid(True, alpha=0.3)
                ax.set_xlabel(sweep["unit"])
                if key == "spectral_radius":
                    ax.axhline(1.0, color="k", lw=0.8, ls="--")
                elif key == "settling_time_s":
                    ax.axhline(6.0, color="k", lw=0.8, ls="--")
                elif key == "alpha_peak_deg":
                    ax.axhline(8.6, color="k", lw=0.8, ls="--")
            axes[0, 0].legend(loc="best", fontsize=8)
            fig.suptitle(f"Robustness: {sweep['title']} ({self.scenario}); red x: not stable, "
                         "gaps: not settled; dashed: limits")
            fig.tight_layout()
            path = out_dir / f"robustness_{sweep['name']}.png"
            fig.savefig(path, dpi=FIGURE_DPI)
            plt.close(fig)
            paths.append(path)
        return paths

    def write(self, out_dir: str | Path, plots: bool = True) -> dict[str, Any]:
        """Write ``robustness.json``, ``robustness.md`` and the PNGs; returns their paths."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        data = self.to_dict()
        if plots:
            data["figures"] = {p.stem.removeprefix("robustness_"): p.name
                               for p in self.plot(out_dir)}
        (out_dir / "robustness.json").write_text(json.dumps(data, indent=2, allow_nan=False)
                                                 + "\n")
        (out_dir / "robustness.md").write_text(self.markdown())
        return {"json": out_dir / "robustness.json", "markdown": out_dir / "robustness.md",
                "figures": [out_dir / f for f in data.get("figures", {}).values()]}


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def find_robustness_json(folder: str | Path) -> Path | None:
    """``folder/robustness.json`` or ``folder/robustness/robustness.json``, if present."""
    folder = Path(folder)
    for cand in (folder / "robustness.json", folder / "robustness" / "robustness.json"):
        if cand.is_file():
            return cand
    return None


def robustness_html(path: str | Path) -> str:
    """HTML body of the report's robustness section (tables and inline PNGs)."""
    import base64
    import html

    path = Path(path)
    data = json.loads(path.read_text())
    result = RobustnessResult.from_dict(data)
    parts = [f"<p>Scenario <b>{html.escape(result.scenario)}</b>, "
             f"{result.duration_s:g} s, offline simulator (the lock-step graph's code). "
             "Controllers fixed, one plant parameter perturbed at a time.</p>"]
    for title, header, rows, note in result.tables():
        head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                       for r in rows)
        parts.append(f"<h3>{html.escape(title)}</h3><table><tr>{head}</tr>{body}</table>")
        if note:
            parts.append(f'<p class="note">{html.escape(note)}</p>')
        name = next((s["name"] for s in result.sweeps if title.startswith(s["title"])), None)
        fig = data.get("figures", {}).get(name) if name else None
        if fig and (path.parent / fig).is_file():
            b64 = base64.b64encode((path.parent / fig).read_bytes()).decode("ascii")
            parts.append(f'<img alt="{html.escape(name or "")}" '
                         f'src="data:image/png;base64,{b64}">')
    return "\n".join(parts)
