"""Closed loops of many plants at once, without ROS.

:func:`simulate_batch` steps P closed loops together: a :class:`BatchPlant` (each plant its own
model, saturation, noise seed and quantisation), one policy evaluated on a (P, L) block of
regressors, each loop its own reference and its own computation delay. Per loop it follows the
rule of the single closed loop (:func:`rfl_inverse_controller.loop.simulate.simulate_closed_loop`)
and so of the lock-step graph: measure sample k, compute ``u(k)`` from the window, apply it
(``delay_samples`` later, 0 V before), step.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.batch import BatchPolicy
from rfl_inverse_controller.policy.controller_core import BatchControllerCore
from rfl_inverse_controller.policy.regressor import RegressorSpec
from rfl_plant_sim.common.bounds import check_delay_samples
from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.plant.batch import BatchPlant, PlantSpec
from rfl_reference.scenarios import load_scenario, seconds_to_ns
from rfl_reference.tracking.metrics import RunMetrics, compute_metrics

__all__ = ["scenario_metrics", "scenarios_metrics", "simulate_batch"]

FloatArray = NDArray[np.float64]


#: Loops whose records :func:`scenarios_metrics` turns loop-major at a time (bounds the copy).
METRICS_BLOCK = 64
#: The signals a closed loop records, per sample, in :class:`RunRecord`'s order.
_SIGNALS = ("theta", "alpha", "theta_rate", "alpha_rate", "u_prev", "command")


def simulate_batch(
    plant: BatchPlant,
    policy: Callable[[FloatArray], FloatArray],
    spec: RegressorSpec,
    reference_deg: FloatArray,
    samples: int,
    delay_samples: Sequence[int] | NDArray[np.int64] | int = 0,
    progress: Callable[[int], None] | None = None,
) -> RunRecord:
    """Run P closed loops for ``samples`` samples; a :class:`RunRecord` of (P, N) signals.

    Parameters
    ----------
    plant
        The P plants; reset before the run.
    policy
        Maps a (P, L) block of regressors to (P,) voltages (e.g. ``NumpyOnnxPolicy.batch``).
    spec
        The policy's regressor.
    reference_deg
        (P, samples + spec.max_lead) or (samples + spec.max_lead,) for one reference shared by
        every loop, deg.
    delay_samples
        Computation delay per loop (or one for all): the command computed at sample k is
        applied over sample ``k + delay``, 0 V before.
    progress
        Called with the number of samples done, every few thousand samples.
    """
    ref = _reference(reference_deg, plant.size, samples, spec.max_lead)
    out = _run(plant, policy, spec, ref, samples, delay_samples, progress, _SIGNALS)
    # sample-major while stepping (each sample writes one contiguous row), loop-major here
    rows = {name: np.ascontiguousarray(out[name].T) for name in _SIGNALS}
    return RunRecord(
        t_s=_sample_times(samples, plant.dt),
        theta_deg=rows["theta"],
        alpha_deg=rows["alpha"],
        theta_rate_deg_s=rows["theta_rate"],
        alpha_rate_deg_s=rows["alpha_rate"],
        u_prev_v=rows["u_prev"],
        command_v=rows["command"],
        ref_deg=ref[:, :samples],
        meta={"source": "offline-batch"},
    )


def _sample_times(samples: int, dt_s: float) -> FloatArray:
    """t(k) = k dt of ``samples`` samples, s, from the whole-nanosecond period."""
    return np.arange(samples) * (seconds_to_ns(dt_s) / 1e9)


def _reference(reference_deg: FloatArray, size: int, samples: int, lead: int) -> FloatArray:
    """The (size, samples + lead) reference of every loop (a shared one broadcast)."""
    ref = np.asarray(reference_deg, dtype=np.float64)
    if ref.ndim == 1:
        ref = np.broadcast_to(ref, (size, ref.size))
    if ref.shape != (size, samples + lead):
        raise ValueError(
            f"reference_deg must have shape {(size, samples + lead)}, got {ref.shape}"
        )
    return ref


def _run(
    plant: BatchPlant,
    policy: Callable[[FloatArray], FloatArray],
    spec: RegressorSpec,
    ref: FloatArray,
    samples: int,
    delay_samples: Sequence[int] | NDArray[np.int64] | int,
    progress: Callable[[int], None] | None,
    keep: Sequence[str],
) -> dict[str, FloatArray]:
    """The closed loops of the module docstring; the ``keep`` signals, each (samples, P)."""
    size, lead = plant.size, spec.max_lead
    delays = np.broadcast_to(np.asarray(delay_samples, dtype=np.int64), (size,))
    if np.any(delays < 0):
        raise ValueError(f"delay_samples must be >= 0, got {delays.min()}")
    check_delay_samples("delay_samples", int(delays.max()))
    core = BatchControllerCore(policy, spec, plant.dt, size)
    plant.reset()
    finite_reference = bool(np.isfinite(ref).all())
    out = {name: np.empty((samples, size)) for name in keep}
    theta, alpha = out.get("theta"), out.get("alpha")
    theta_rate, alpha_rate = out.get("theta_rate"), out.get("alpha_rate")
    u_prev, command = out.get("u_prev"), out.get("command")
    rows = np.arange(size)
    depth = int(delays.max()) + 1
    pending = np.zeros((depth, size))  # ring of computed commands; slot k % depth
    for k in range(samples):
        y, ydot = plant.measure()
        if theta is not None:
            theta[k] = y[:, 0]
        if alpha is not None:
            alpha[k] = y[:, 1]
        if theta_rate is not None:
            theta_rate[k] = ydot[:, 0]
        if alpha_rate is not None:
            alpha_rate[k] = ydot[:, 1]
        if u_prev is not None:
            u_prev[k] = plant.u_prev_v
        u = core.step(y, ydot, plant.u_prev_v, ref[:, k : k + lead + 1], finite_reference)
        if command is not None:
            command[k] = u
        if depth > 1:
            pending[k % depth] = u
            late = k - delays
            u = np.where(late >= 0, pending[late % depth, rows], 0.0)
        plant.step(u)
        if progress is not None and (k + 1) % 4096 == 0:
            progress(k + 1)
    return out


def scenario_metrics(policy: BatchPolicy, spec: RegressorSpec, plants: Sequence[PlantSpec],
                     scenario: str, dt_s: float) -> list[RunMetrics]:
    """Every plant of ``plants`` through the shipped ``scenario`` under one exported controller,
    in one batch; the tracking metrics of each run, in order
    (:func:`scenarios_metrics` of one scenario).
    """
    return scenarios_metrics(policy, spec, plants, (scenario,), dt_s)[scenario]


def scenarios_metrics(policy: BatchPolicy, spec: RegressorSpec, plants: Sequence[PlantSpec],
                      scenarios: Sequence[str], dt_s: float) -> dict[str, list[RunMetrics]]:
    """Every plant of ``plants`` through every shipped scenario of ``scenarios`` under one
    exported controller (``policy`` on the regressor ``spec``), all in one batch of
    ``len(plants) x len(scenarios)`` loops; per scenario, the tracking metrics of each plant's
    run, in order. The Monte-Carlo, the robust evaluation and the robust training score
    controllers with it.

    One batch for all the scenarios: each sample costs numpy and torch about the same number of
    calls whatever the batch, so a few plants on three scenarios take the samples of the
    longest scenario instead of the sum of all three. A scenario shorter than the longest keeps
    its last reference value past its end; its metrics read its own samples only, which the
    steps after them cannot change (each loop of the batch is stepped on its own). The numbers
    equal those of a batch per scenario to round-off (about 1e-13: the policy's products round
    by the number of rows, :class:`~rfl_inverse_controller.policy.batch.BatchPolicy`). Several
    scenarios hold one reference row per loop: ``8 (samples + lead)`` bytes each, half what the
    two recorded signals take.

    Parameters
    ----------
    policy
        The controller's batched evaluator.
    spec
        Its regressor.
    plants
        The plants (:meth:`~rfl_plant_sim.plant.profile.PlantProfile.plant_spec`).
    scenarios
        Scenario names of the shipped scenario file, each once.
    dt_s
        The sample period, s.
    """
    if len(set(scenarios)) != len(scenarios):
        raise ValueError(f"scenarios must be distinct, got {list(scenarios)}")
    lead = spec.max_lead
    references = {name: load_scenario(name) for name in scenarios}
    counts = {name: ref.sample_count(dt_s) for name, ref in references.items()}
    longest = max(counts.values())
    sampled = {name: references[name].sample(counts[name], dt_s, lead) for name in scenarios}
    # loop j * P + i: plant i on scenario j; one scenario is one reference broadcast (no copy)
    padded = [np.pad(sampled[name], (0, longest - counts[name]), mode="edge")
              for name in scenarios]
    ref = np.broadcast_to(padded[0], (len(plants), longest + lead)) if len(padded) == 1 else \
        np.repeat(np.stack(padded), len(plants), axis=0)
    plant = BatchPlant([p for _ in scenarios for p in plants])
    # only what the metrics read: a third of simulate_batch's memory
    out = _run(plant, policy, spec, ref, longest, 0, None, ("theta", "alpha"))
    t_s = _sample_times(longest, dt_s)
    metrics: dict[str, list[RunMetrics]] = {}
    for j, name in enumerate(scenarios):
        n, first = counts[name], j * len(plants)
        rows = metrics[name] = []
        for start in range(first, first + len(plants), METRICS_BLOCK):  # a block at a time
            stop = min(start + METRICS_BLOCK, first + len(plants))
            theta = np.ascontiguousarray(out["theta"][:n, start:stop].T)
            alpha = np.ascontiguousarray(out["alpha"][:n, start:stop].T)
            rows.extend(compute_metrics(t_s[:n], th, al, sampled[name][:n], dt_s)
                        for th, al in zip(theta, alpha))
    return metrics
