"""Monte-Carlo over a plant profile: one controller, many sampled plants, all in batches.

The plants are drawn from a random plant profile (docs/profiles.md; ``uncertain`` is the
uncertainty set U): plant ``i`` of a Monte-Carlo with seed ``S`` is the plant that
``rfl hil --profile P --profile-seed S+i`` builds (:meth:`PlantProfile.realise`: the same draw
and the same noise seed), so any plant of it, the worst one say, replays through the graph.
The corners of the profile (every combination of the ends of its ranges) follow as plants
``N .. N+C-1`` with noise seeds ``S+N ..``. :func:`run_monte_carlo` runs the controller against
every plant on every scenario with the batched closed loop
(:func:`rfl_inverse_controller.loop.batched.scenarios_metrics`), a chunk of plants at a time
(a few plants: on all the scenarios in one batch), and scores each run with the tracking
metrics (docs/metrics.md). The chunks are independent tasks:
by default they run on a local Dask cluster of one worker per core of this machine
(:func:`local_workers`; a task cut in two where that evens out the workers' shares,
:func:`balanced_tasks`), with ``workers=1`` here one after the other, or on a running Dask
cluster (``scheduler``); the results are the same (:func:`rfl_msgs_tools.scale.run_tasks`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from rfl_inverse_controller.loop.batched import scenarios_metrics
from rfl_inverse_controller.policy.batch import BatchPolicy
from rfl_inverse_controller.policy.exported import load_policy
from rfl_msgs_tools.analysis.robustness.errors import RobustnessError
from rfl_msgs_tools.scale import run_tasks
from rfl_plant_sim.plant.model import PlantModel
from rfl_plant_sim.plant.profile import PlantProfile
from rfl_reference.scenarios import load_scenario

__all__ = [
    "BATCH_OVERHEAD_LOOPS",
    "DEFAULT_CHUNK",
    "MIN_SPLIT_PLANTS",
    "MonteCarloChunk",
    "MonteCarloPlants",
    "MonteCarloResult",
    "PACKED_LOOPS",
    "balanced_tasks",
    "even_chunk",
    "local_workers",
    "run_chunk",
    "run_monte_carlo",
    "sample_plants",
]

#: Plants simulated together at most, by default. Each sample costs numpy and torch about the
#: same number of calls whatever the batch, so wide batches pay: S200 over uncertain plants
#: took 1409 ns per plant-step in batches of 256 and 836 ns in batches of 1024 (measured
#: side by side). A 61 s scenario's two recorded signals then take 500 MB.
DEFAULT_CHUNK = 1024
#: A chunk of at most this many loops runs every scenario in one batch: the per-sample cost of
#: a narrow batch is then paid for the longest scenario only. Wider ones run a scenario each
#: (their reference is then one row broadcast, not one per loop).
PACKED_LOOPS = 256
#: What one sample of a batch costs beyond its loops, in loops: a batch of P loops costs about
#: ``P + 512`` loops' worth per sample (S200 at 512, 1024 and 2048 loops: 462, 752 and 1187 µs
#: per sample, measured one after the other). The balance of the local workers uses it.
BATCH_OVERHEAD_LOOPS = 512
#: A task is cut in two for balance only where both halves keep at least this many plants.
MIN_SPLIT_PLANTS = 256


@dataclass(frozen=True)
class MonteCarloPlants:
    """The plants of one Monte-Carlo: concrete profiles and their noise seeds, in order.

    Attributes
    ----------
    profile
        The name of the profile they come from.
    seed
        The Monte-Carlo's seed ``S``.
    profiles
        The sampled plants first, then the corners.
    noise_seeds
        ``S + i`` for plant ``i``.
    sampled
        How many of ``profiles`` are sampled (the rest are corners).
    """

    profile: str
    seed: int
    profiles: tuple[PlantProfile, ...]
    noise_seeds: tuple[int, ...]
    sampled: int

    def __len__(self) -> int:
        return len(self.profiles)

    def is_corner(self, i: int) -> bool:
        """Whether plant ``i`` is a corner of the profile."""
        return i >= self.sampled


def sample_plants(profile: PlantProfile, count: int, seed: int,
                  corners: bool = True) -> MonteCarloPlants:
    """``count`` plants of ``profile`` (plant i as ``--profile-seed seed+i`` draws it), then its
    corners when ``corners`` (a concrete profile has none: then ``count`` copies of it).
    """
    if count < 1:
        raise RobustnessError(f"the number of sampled plants must be >= 1, got {count}")
    if seed < 0:
        raise RobustnessError(f"the Monte-Carlo seed must be >= 0, got {seed}")
    drawn = [profile.draw(seed + i) for i in range(count)]
    extra = profile.corners() if corners and profile.is_random else []
    plants = tuple(drawn + extra)
    return MonteCarloPlants(profile.name, int(seed), plants,
                            tuple(seed + i for i in range(len(plants))), count)


@dataclass(frozen=True)
class MonteCarloResult:
    """Per scenario, the metrics of every plant, in the order of ``plants``.

    ``metrics[scenario][i]`` is :meth:`RunMetrics.to_dict` of plant i on that scenario.
    """

    controller: str
    plants: MonteCarloPlants
    metrics: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def pass_rate(self, scenario: str) -> float:
        """The fraction of plants that meet the acceptance criteria on ``scenario``."""
        runs = self.metrics[scenario]
        return sum(bool(m["meets_criteria"]["all"]) for m in runs) / len(runs)


@dataclass(frozen=True)
class MonteCarloChunk:
    """One task: a controller against a run of consecutive plants on one or more scenarios."""

    controller: str
    scenarios: tuple[str, ...]
    model: PlantModel
    profiles: tuple[PlantProfile, ...]
    noise_seeds: tuple[int, ...]
    first_index: int

    @property
    def name(self) -> str:
        """``scenario[, scenario ...] plants a-b`` (for progress and errors)."""
        last = self.first_index + len(self.profiles) - 1
        return f"{', '.join(self.scenarios)} plants {self.first_index}-{last}"


def run_chunk(chunk: MonteCarloChunk) -> dict[str, list[dict[str, Any]]]:
    """Per scenario, the metrics of every plant of ``chunk`` (:meth:`RunMetrics.to_dict`), in
    order.
    """
    policy = load_policy(chunk.controller)
    spec = policy.sidecar.regressor
    model = chunk.model
    specs = [p.plant_spec(model, noise_seed=seed)
             for p, seed in zip(chunk.profiles, chunk.noise_seeds)]
    metrics = scenarios_metrics(BatchPolicy(policy.onnx_path), spec, specs, chunk.scenarios,
                                model.dt)
    return {name: [m.to_dict() for m in runs] for name, runs in metrics.items()}


def run_monte_carlo(
    controller: str,
    plants: MonteCarloPlants,
    scenarios: Sequence[str],
    model: PlantModel,
    chunk: int = DEFAULT_CHUNK,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = False,
) -> MonteCarloResult:
    """Run ``controller`` against every plant on every scenario.

    Parameters
    ----------
    controller
        A shipped controller name or a sidecar path.
    plants
        The plants, from :func:`sample_plants`.
    scenarios
        Scenario names of the shipped scenario file.
    model
        The model the profiles perturb.
    chunk
        How many plants one batch (one task) holds.
    workers, scheduler
        Run the chunks on a local Dask cluster of this many workers (None: one per core,
        :func:`local_workers`; 1: here, in this process), or on the cluster at this address
        (:func:`rfl_msgs_tools.scale.run_tasks`).
    progress
        Show a progress bar over the chunks.
    """
    if chunk < 1:
        raise RobustnessError(f"chunk must be >= 1, got {chunk}")
    sidecar = load_policy(controller).sidecar  # a bad controller fails before any task
    # every scenario loads (a bad name fails here, before any task), and its length orders them
    samples = {name: load_scenario(name).sample_count(model.dt) for name in scenarios}
    size = even_chunk(len(plants), chunk)
    together = size * len(scenarios) <= min(chunk, PACKED_LOOPS)
    groups = [tuple(scenarios)] if together else [(name,) for name in scenarios]
    tasks = [
        MonteCarloChunk(controller, group, model, plants.profiles[start : start + size],
                        plants.noise_seeds[start : start + size], start)
        for group in groups
        for start in range(0, len(plants), size)
    ]
    if scheduler is None:
        tasks = balanced_tasks(tasks, samples, _cores(workers))
        workers = local_workers(len(tasks), workers)
    # the longest first: the workers then finish together (longest-processing-time order)
    order = sorted(range(len(tasks)), key=lambda i: -_cost(tasks[i], samples))
    results = run_tasks([tasks[i] for i in order], run_chunk, workers=workers,
                        scheduler=scheduler, progress=progress,
                        names=[tasks[i].name for i in order], desc=f"monte-carlo {sidecar.name}")
    by_task = dict(zip(order, results))
    result = MonteCarloResult(sidecar.name, plants)
    for name in scenarios:  # per scenario in the order asked, plants in order
        for i, task in enumerate(tasks):
            if name in task.scenarios:
                result.metrics.setdefault(name, []).extend(by_task[i][name])
    return result


def _cost(task: MonteCarloChunk, samples: dict[str, int]) -> int:
    """A task's cost in loop-samples: its longest scenario's samples x (its loops + the batch's
    overhead, :data:`BATCH_OVERHEAD_LOOPS`).
    """
    loops = len(task.profiles) * len(task.scenarios)
    return max(samples[s] for s in task.scenarios) * (loops + BATCH_OVERHEAD_LOOPS)


def _makespan(costs: Sequence[int], workers: int) -> int:
    """The busiest worker's cost when ``costs`` go longest first to the least loaded worker."""
    loads = [0] * workers
    for cost in sorted(costs, reverse=True):
        loads[loads.index(min(loads))] += cost
    return max(loads)


def balanced_tasks(tasks: Sequence[MonteCarloChunk], samples: dict[str, int],
                   workers: int) -> list[MonteCarloChunk]:
    """``tasks`` with some cut in two halves of consecutive plants, where that shortens the
    busiest of ``workers`` workers' share (costs by :func:`_cost`, shares longest first).

    1000 plants on one scenario are one task, which leaves a second worker idle: cut in two,
    each worker runs a batch of 500 (by the model 0.67 of the cost of the batch of 1000; S200
    measured 462 against 752 µs per sample). On the three paper scenarios the same plants
    stay three tasks: the longest scenario on one worker and the two others on the second
    (30 500 against 25 500 samples) is already the best the model finds. A cut keeps
    :data:`MIN_SPLIT_PLANTS` plants in each half and happens only where the model says it
    pays, so small runs and runs of many chunks stay as they are. The plants stay in order: a
    half takes its task's place.
    """
    tasks = list(tasks)
    best = _makespan([_cost(t, samples) for t in tasks], workers)
    while True:
        trials = []
        for i, task in enumerate(tasks):
            if len(task.profiles) < 2 * MIN_SPLIT_PLANTS:
                continue
            trial = [*tasks[:i], *_halves(task), *tasks[i + 1:]]
            trials.append((_makespan([_cost(t, samples) for t in trial], workers), trial))
        if not trials:
            return tasks
        span, trial = min(trials, key=lambda found: found[0])
        if span >= best:
            return tasks
        best, tasks = span, trial


def _halves(task: MonteCarloChunk) -> tuple[MonteCarloChunk, MonteCarloChunk]:
    """``task`` as two tasks of its first and second half of plants."""
    def part(a: int, b: int) -> MonteCarloChunk:
        return MonteCarloChunk(task.controller, task.scenarios, task.model, task.profiles[a:b],
                               task.noise_seeds[a:b], task.first_index + a)

    half = len(task.profiles) // 2
    return part(0, half), part(half, len(task.profiles))


def _cores(workers: int | None) -> int:
    """The workers a local run may use: ``workers``, or the cores this process may run on."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise RobustnessError(f"workers must be a whole number of 1 or more, got {workers!r}")
    return len(os.sched_getaffinity(0)) if workers is None else workers


def local_workers(tasks: int, workers: int | None = None) -> int | None:
    """The worker processes of a local run of ``tasks`` tasks, as :func:`run_tasks` takes them:
    ``workers`` (None: the cores this process may run on), at most one per task; None where
    that is one, which runs the tasks here without a cluster.

    Raises
    ------
    RobustnessError
        ``workers`` not a whole number of 1 or more.
    """
    count = min(_cores(workers), tasks)
    return count if count > 1 else None


def even_chunk(count: int, chunk: int) -> int:
    """The size of ``ceil(count / chunk)`` chunks as equal as can be: 1016 plants in chunks
    of at most 1024 are one chunk, 1100 are two of 550 (not 1024 and 76, whose batch would
    pay the per-sample cost of a large one).
    """
    pieces = -(-count // chunk)
    return -(-count // pieces)
