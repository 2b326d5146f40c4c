"""Measurements without the graph: the platform's own timing, controller inference, and the
offline closed-loop simulation.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Any

from rfl_msgs_tools.bench.medians import median
from rfl_plant_sim.common.realtime import DEFAULT_BUSY_WAIT_S
from rfl_reference.scenarios import PAPER_SCENARIOS

__all__ = ["bench_inference", "bench_offline", "bench_platform", "paper_period_s", "timeit"]

#: Fall this many periods behind and the platform loop re-anchors its deadlines.
REANCHOR_PERIODS = 50
#: A period longer than nominal by more than this is counted as late, s.
LATE_PERIOD_S = 1e-3
#: Random regressor vectors on which onnxruntime and numpy are compared.
INFERENCE_VECTORS = 256
#: Standard deviation of those vectors' entries (deg, deg/s and V alike).
INFERENCE_SPREAD = 5.0
#: Seed of those vectors.
INFERENCE_SEED = 0
#: Microseconds per second.
US_PER_S = 1e6


def paper_period_s() -> float:
    """The paper model's sample period, s (the period of every benchmarked loop)."""
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    return load_model_file(paper_model_path()).dt


def timeit(fn: Callable[[], Any], n: int) -> float:
    """Seconds per call of ``fn`` over ``n`` calls."""
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n


def bench_platform(
    seconds: float, period_s: float | None = None, busy_wait_s: float = DEFAULT_BUSY_WAIT_S
) -> dict[str, Any]:
    """A bare Python deadline loop, no ROS: what the machine itself allows (period deviation).

    Same absolute-deadline scheme as the plant (sleep until ``busy_wait_s`` s before, then busy
    wait). Stalls here bound every real-time number of the graph.

    Parameters
    ----------
    seconds
        Length of the loop, s.
    period_s
        Its period, s (default: the paper model's sample period).
    busy_wait_s
        Busy wait before each deadline, s.
    """
    from rfl_plant_sim.common.loop_stats import summarize

    period_s = paper_period_s() if period_s is None else period_s
    clock = time.perf_counter
    stamps = []
    deadline = clock()
    end = deadline + seconds
    while deadline < end:
        deadline += period_s
        remaining = deadline - clock() - busy_wait_s
        if remaining > 0:
            time.sleep(remaining)
        while clock() < deadline:
            pass
        stamps.append(clock())
        if stamps[-1] - deadline > REANCHOR_PERIODS * period_s:  # re-anchor like the plant
            deadline = stamps[-1]
    periods = [b - a for a, b in zip(stamps, stamps[1:])]
    return {
        "seconds": seconds,
        "period_dev_ms": summarize(abs(p - period_s) for p in periods),
        "periods_over_1ms_late": sum(1 for p in periods if p - period_s > LATE_PERIOD_S),
        "periods": len(periods),
    }


def bench_inference(controllers: list[str], calls: int, rounds: int) -> list[dict[str, Any]]:
    """Onnxruntime vs numpy per single-vector call, interleaved, per controller."""
    import numpy as np

    from rfl_inverse_controller.policy.exported import load_policy
    from rfl_inverse_controller.policy.numpy_eval import numpy_policy

    out = []
    for name in controllers:
        policy = load_policy(name)
        fast = numpy_policy(policy)
        rng = np.random.default_rng(INFERENCE_SEED)
        X = rng.normal(0.0, INFERENCE_SPREAD, size=(INFERENCE_VECTORS, len(policy.regressor)))
        diff = float(np.max(np.abs(np.array([policy(x) for x in X])
                                   - np.array([fast(x) for x in X]))))
        ort, npy = [], []
        for _ in range(rounds):
            ort.append(timeit(functools.partial(policy, X[0]), calls))
            npy.append(timeit(functools.partial(fast, X[0]), calls))
        o, f = median(ort) * US_PER_S, median(npy) * US_PER_S
        out.append({
            "controller": name, "kind": policy.sidecar.kind, "inputs": len(policy.regressor),
            "onnxruntime_us": round(o, 3), "numpy_us": round(f, 3),
            "speedup": round(o / f, 2) if f > 0 else None, "max_abs_diff_v": diff,
            "rounds": rounds, "calls_per_round": calls,
        })
    return out


def bench_offline(
    controllers: list[str], rounds: int, scenario: str = PAPER_SCENARIOS[0]
) -> list[dict[str, Any]]:
    """simulate_closed_loop speed (x real time), numpy evaluator vs onnxruntime, interleaved."""
    import numpy as np

    from rfl_inverse_controller.loop.simulate import simulate_closed_loop
    from rfl_inverse_controller.policy.exported import load_policy
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path
    from rfl_plant_sim.plant.simulator import PlantSimulator
    from rfl_reference.scenarios import load_scenario

    model = load_model_file(paper_model_path())
    scen = load_scenario(scenario)
    out = []
    for name in controllers:
        policy = load_policy(name)
        speeds: dict[bool, list[float]] = {True: [], False: []}
        records = {}
        for _ in range(rounds):
            for fast in (True, False):
                start = time.perf_counter()
                rec = simulate_closed_loop(PlantSimulator(model), policy, policy.regressor, scen,
                                           fast=fast)
                speeds[fast].append(rec.n_samples * model.dt / (time.perf_counter() - start))
                records[fast] = rec
        diff = float(np.max(np.abs(records[True].theta_deg - records[False].theta_deg)))
        out.append({
            "controller": name, "scenario": scen.name, "samples": records[True].n_samples,
            "x_real_time_numpy": round(median(speeds[True]), 1),
            "x_real_time_onnxruntime": round(median(speeds[False]), 1),
            "max_abs_theta_diff_deg": diff, "rounds": rounds,
        })
    return out
