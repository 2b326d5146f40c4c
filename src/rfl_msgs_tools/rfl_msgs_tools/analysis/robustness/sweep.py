"""The sweep runner: every controller against every point of the chosen sweeps."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_msgs_tools.analysis.robustness.errors import RobustnessError
from rfl_msgs_tools.analysis.robustness.perturbations import DEFAULT_SWEEPS, SWEEPS, SweepDef
from rfl_msgs_tools.analysis.robustness.point import (
    ALPHA_BOUND_DEG,
    ALPHA_REST_DEG,
    ALPHA_REST_FRACTION,
    BLOCK_S,
    MAX_SATURATED_FRACTION,
    NOISE_SIGMAS,
    TAIL_S,
    THETA_BOUND_FACTOR,
    THETA_REST_FRACTION,
    evaluate_point,
    evaluate_points,
    plant_info,
)
from rfl_msgs_tools.analysis.robustness.result import RobustnessResult
from rfl_plant_sim.plant.model import PlantModel

__all__ = ["definitions", "run_robustness"]

FloatArray = NDArray[np.float64]


def definitions() -> dict[str, str]:
    """What each sweep, the metrics and the flags mean: the ``definitions`` of the JSON."""
    return {
        "flex_frequency": "modal: w_n -> s w_n at constant zeta (lambda -> s lambda); other "
                          "eigenvalues, eigenvectors, B and C unchanged",
        "flex_damping": "modal: zeta -> s zeta at constant w_n; other eigenvalues, "
                        "eigenvectors, B and C unchanged",
        "input_gain": "B -> g B",
        "noise": "white Gaussian noise, sigma deg, on published theta and alpha (seeded)",
        "delay": "command computed at k applied over k + d",
        "saturation": "amplifier limit +-V",
        "metrics": "tracking metrics (docs/metrics.md) of the published (noisy) theta and "
                   "alpha, as a bag of "
                   "the run would give them; with noise the ±2 % band (0.4 deg for 20 deg) "
                   "can be left by noise alone",
        "stable": f"bounded (max|theta| <= {THETA_BOUND_FACTOR:g} max|theta_ref|, "
                  f"max|alpha| <= {ALPHA_BOUND_DEG:g} deg) and settled (last {TAIL_S:g} s "
                  "or last quarter "
                  "of a shorter final plateau: "
                  f"{BLOCK_S:g} s block means of theta within {THETA_REST_FRACTION:g}|step| + "
                  f"{NOISE_SIGMAS:g} sigma/sqrt(n), alpha within {ALPHA_REST_FRACTION:g}|step| + "
                  f"{ALPHA_REST_DEG:g} deg + {NOISE_SIGMAS:g} sigma/sqrt(n), voltage at the limit "
                  f"< {100 * MAX_SATURATED_FRACTION:g} % of the time)",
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
        for name, kind, policy, spec in loaded:
            # each distinct plant once (the sweeps share their nominal point)
            wanted = [(sweep, value, sweep.perturbation(value))
                      for sweep in chosen for value in sweep.values]
            distinct = list({pert.key(): pert for _, _, pert in wanted}.values())
            if kind == "callable":  # a policy of one regressor vector: one loop at a time
                results = []
                for pert in distinct:
                    results.append(evaluate_point(policy, spec, model, scen, pert, duration_s,
                                                  noise_seed, linear))
                    bar.update(sum(p.key() == pert.key() for _, _, p in wanted))
            else:  # an exported controller: every plant of its sweeps in one batch
                bar.set_postfix_str(f"{name}: {len(distinct)} plants in one batch")
                results = evaluate_points(policy, spec, model, scen, distinct, duration_s,
                                          noise_seed, linear)
                bar.update(len(wanted))
            by_key = {pert.key(): result for pert, result in zip(distinct, results)}
            points.extend({"controller": name, "sweep": sweep.name, "value": float(value),
                           **by_key[pert.key()]} for sweep, value, pert in wanted)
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
        definitions=definitions(),
        nominal_model=plant_info(model),
    )


class _NoBar:
    """The progress bar of a quiet run."""

    def set_postfix_str(self, *_: Any, **__: Any) -> None:
        pass

    def update(self, *_: Any) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, enabled: bool) -> Any:
    """A tqdm bar on stderr, or one that shows nothing."""
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is pinned in requirements.txt
        return _NoBar()
    return tqdm(total=total, desc="robustness", unit="run", file=sys.stderr)
