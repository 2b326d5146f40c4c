"""Monte-Carlo over sampled plants: one controller, many perturbed plants, all in batches.

:func:`sample_perturbations` draws plants from uniform ranges of the flexible mode's natural
frequency and damping ratio (moved modally, :func:`perturb_flexible_mode`), the input gain and
the computation delay. :func:`run_monte_carlo` runs the controller against every plant on
every scenario with the batched closed loop
(:func:`rfl_inverse_controller.loop.batched.simulate_batch`), a chunk of plants at a time, and
scores each run with the tracking metrics (docs/metrics.md). The chunks are independent tasks:
they run here one after the other, or on a Dask cluster (:func:`rfl_msgs_tools.scale.run_tasks`,
``workers`` or ``scheduler``) with the same results.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rfl_inverse_controller.loop.batched import simulate_batch
from rfl_inverse_controller.policy.batch import BatchPolicy
from rfl_inverse_controller.policy.exported import load_policy
from rfl_msgs_tools.analysis.robustness.errors import RobustnessError
from rfl_msgs_tools.analysis.robustness.perturbations import Perturbation
from rfl_msgs_tools.scale import run_tasks
from rfl_plant_sim.plant.batch import BatchPlant, PlantSpec
from rfl_plant_sim.plant.model import PlantModel
from rfl_reference.scenarios import load_scenario
from rfl_reference.tracking.metrics import compute_metrics

__all__ = [
    "DEFAULT_CHUNK",
    "MonteCarloChunk",
    "MonteCarloResult",
    "UncertaintyRanges",
    "run_chunk",
    "run_monte_carlo",
    "sample_perturbations",
]

#: Plants simulated together by default: wide enough for numpy and torch to pay off, small
#: enough that a 61 s scenario's traces stay near 400 MB.
DEFAULT_CHUNK = 256


@dataclass(frozen=True)
class UncertaintyRanges:
    """Uniform ranges of the sampled plant parameters (factors of the nominal model).

    Attributes
    ----------
    freq_scale, damping_scale
        Flexible-mode natural frequency and damping ratio factors, sampled jointly.
    input_gain
        Factor on B.
    delay_samples
        Inclusive range of the extra computation delay, samples.
    """

    freq_scale: tuple[float, float] = (0.85, 1.15)
    damping_scale: tuple[float, float] = (0.8, 1.2)
    input_gain: tuple[float, float] = (0.8, 1.2)
    delay_samples: tuple[int, int] = (0, 2)


def sample_perturbations(
    count: int, seed: int, ranges: UncertaintyRanges | None = None
) -> list[Perturbation]:
    """``count`` plants drawn from ``ranges`` with numpy's PCG64 seeded by ``seed``."""
    if count < 1:
        raise RobustnessError(f"the number of sampled plants must be >= 1, got {count}")
    ranges = ranges or UncertaintyRanges()
    rng = np.random.default_rng(seed)
    freq = rng.uniform(*ranges.freq_scale, size=count)
    damping = rng.uniform(*ranges.damping_scale, size=count)
    gain = rng.uniform(*ranges.input_gain, size=count)
    low, high = ranges.delay_samples
    delay = rng.integers(low, high + 1, size=count)
    return [
        Perturbation(freq_scale=float(f), damping_scale=float(d), input_gain=float(g),
                     delay_samples=int(k))
        for f, d, g, k in zip(freq, damping, gain, delay)
    ]


@dataclass(frozen=True)
class MonteCarloResult:
    """Per scenario, the metrics of every sampled plant, in the order of ``perturbations``.

    ``metrics[scenario][i]`` is :meth:`RunMetrics.to_dict` of plant i on that scenario.
    """

    controller: str
    perturbations: tuple[Perturbation, ...]
    metrics: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def pass_rate(self, scenario: str) -> float:
        """The fraction of plants that meet the acceptance criteria on ``scenario``."""
        runs = self.metrics[scenario]
        return sum(bool(m["meets_criteria"]["all"]) for m in runs) / len(runs)


@dataclass(frozen=True)
class MonteCarloChunk:
    """One task: a controller against a run of consecutive plants on one scenario.

    ``first_index`` is the index of the chunk's first plant among all the sampled plants; a
    noisy plant's noise seed is its index, so a chunk gives the same runs wherever it runs.
    """

    controller: str
    scenario: str
    model: PlantModel
    perturbations: tuple[Perturbation, ...]
    first_index: int

    @property
    def name(self) -> str:
        """``scenario plants a-b`` (for progress and errors)."""
        last = self.first_index + len(self.perturbations) - 1
        return f"{self.scenario} plants {self.first_index}-{last}"


def run_chunk(chunk: MonteCarloChunk) -> list[dict[str, Any]]:
    """The metrics of every plant of ``chunk`` (:meth:`RunMetrics.to_dict`), in order."""
    policy = load_policy(chunk.controller)
    spec = policy.sidecar.regressor
    model = chunk.model
    specs = [
        PlantSpec(p.apply(model), saturation_v=p.saturation_v, noise_std_deg=p.noise_std_deg,
                  noise_seed=chunk.first_index + i if p.noise_std_deg > 0 else None)
        for i, p in enumerate(chunk.perturbations)
    ]
    delays = np.array([p.delay_samples for p in chunk.perturbations], dtype=np.int64)
    scenario = load_scenario(chunk.scenario)
    samples = scenario.sample_count(model.dt)
    ref = scenario.sample(samples, model.dt, spec.max_lead)
    record = simulate_batch(BatchPlant(specs), BatchPolicy(policy.onnx_path), spec, ref,
                            samples, delays)
    return [
        compute_metrics(record.t_s, record.theta_deg[i], record.alpha_deg[i], record.ref_deg[i],
                        model.dt).to_dict()
        for i in range(len(specs))
    ]


def run_monte_carlo(
    controller: str,
    perturbations: Sequence[Perturbation],
    scenarios: Sequence[str],
    model: PlantModel,
    chunk: int = DEFAULT_CHUNK,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = False,
) -> MonteCarloResult:
    """Run ``controller`` against every perturbed plant on every scenario.

    Parameters
    ----------
    controller
        A shipped controller name or a sidecar path.
    perturbations
        The plants, e.g. from :func:`sample_perturbations`.
    scenarios
        Scenario names of the shipped scenario file.
    model
        The nominal model the perturbations apply to.
    chunk
        How many plants one batch (one task) holds.
    workers, scheduler
        Run the chunks on a local Dask cluster of this many workers, or on the cluster at
        this address (:func:`rfl_msgs_tools.scale.run_tasks`); neither: here.
    progress
        Show a progress bar over the chunks.
    """
    if chunk < 1:
        raise RobustnessError(f"chunk must be >= 1, got {chunk}")
    sidecar = load_policy(controller).sidecar  # a bad controller fails before any task
    tasks = [
        MonteCarloChunk(controller, name, model, tuple(perturbations[start : start + chunk]),
                        start)
        for name in scenarios
        for start in range(0, len(perturbations), chunk)
    ]
    for name in scenarios:
        load_scenario(name)
    results = run_tasks(tasks, run_chunk, workers=workers, scheduler=scheduler,
                        progress=progress, names=[t.name for t in tasks],
                        desc="monte-carlo chunks")
    result = MonteCarloResult(sidecar.name, tuple(perturbations))
    for task, runs in zip(tasks, results):
        result.metrics.setdefault(task.scenario, []).extend(runs)
    return result
