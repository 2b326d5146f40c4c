"""Monte-Carlo throughput: the batched closed loop against the serial one, in one run.

Usage::

    .venv/bin/python bench/monte_carlo.py [--plants 1000] [--large 10000] [--controller S200] \
        [--serial 12] [--workers N]

1. The Monte-Carlo: ``--plants`` plants drawn from the ``uncertain`` plant profile (seed 0,
   no corners), the three paper scenarios, one controller, batched (``run_monte_carlo`` with
   its local default, one worker per core, unless ``--workers``), metrics included.
   Wall time and peak resident memory; with ``--large``, the same for that many plants.
2. The serial simulator (``simulate_closed_loop``) on the first ``--serial`` of the same
   plants and scenarios, in the same run; its time per plant is scaled to ``--plants``.
3. Throughput (plant-steps per second) of the Monte-Carlo's batched run against the batch
   size, on the step scenario.
4. The batched loop beside its floor, a plain batched loop of the same plants and controller
   (``plain_loop_us``), alternating round by round at a batch of 1024.

Writes ``bench/results/monte_carlo.json`` and ``docs/benchmarks_monte_carlo.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from rfl_inverse_controller.loop.batched import _run, scenario_metrics
from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.batch import BatchPolicy
from rfl_inverse_controller.policy.exported import load_policy
from rfl_inverse_controller.policy.regressor import BatchRegressorWindow
from rfl_msgs_tools.analysis.robustness.monte_carlo import (
    DEFAULT_CHUNK,
    even_chunk,
    local_workers,
    run_monte_carlo,
    sample_plants,
)
from rfl_msgs_tools.bench.machine import matmul_gflops
from rfl_plant_sim.common.markdown import markdown_grid
from rfl_plant_sim.plant.batch import BatchPlant
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.profile import load_profile
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import PAPER_SCENARIOS, load_scenario
from rfl_reference.tracking.metrics import compute_metrics

RESULTS = Path(__file__).resolve().parent / "results" / "monte_carlo.json"
DOC = Path(__file__).resolve().parents[1] / "docs" / "benchmarks_monte_carlo.md"
BATCH_SIZES = (1, 4, 16, 64, 256, 1024, 4096)
#: Goals: the whole Monte-Carlo within this many seconds (``--plants 1000`` on 2 cores; ten times
#: that for ``--large 10000``), this much faster than serial, within this much memory per process,
#: and at most this many ns of one core per plant-step (half of the 1018 ns of 2026-12-22: 28.5 s
#: for the 56 M plant-steps on two workers).
GOAL_WALL_S = 15.0
GOAL_LARGE_WALL_S = 150.0
GOAL_RATIO = 25.0
GOAL_MEMORY_MB = 2048.0
GOAL_CORE_NS_PER_STEP = 509.0


def _monte_carlo(controller: str, count: int, model, chunk: int,
                 workers: int | None) -> tuple[object, dict[str, float]]:
    """One Monte-Carlo of ``count`` plants: its result and its wall time, worker processes and
    one core's ns per plant-step (wall x workers / plant-steps).
    """
    plants = sample_plants(load_profile("uncertain"), count, seed=0, corners=False)
    tasks = len(PAPER_SCENARIOS) * -(-count // even_chunk(count, chunk))
    used = local_workers(tasks, workers) or 1
    start = time.perf_counter()
    result = run_monte_carlo(controller, plants, PAPER_SCENARIOS, model, chunk=chunk,
                             workers=workers, progress=True)
    wall = time.perf_counter() - start
    steps = count * sum(load_scenario(s).sample_count(model.dt) for s in PAPER_SCENARIOS)
    return result, {"plants": count, "wall_s": wall, "workers": used,
                    "core_ns_per_step": wall * used / steps * 1e9,
                    "plant_steps_per_s": steps / wall}


def _peak_rss_mb() -> float:
    """The larger peak resident memory of this process and of its largest child (a worker)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, child) / 1024.0


def serial_seconds(controller: str, plants, count: int, model) -> float:
    """Wall time of the serial simulator (with metrics) over the first ``count`` plants."""
    policy = load_policy(controller)
    spec = policy.sidecar.regressor
    start = time.perf_counter()
    for name in PAPER_SCENARIOS:
        scenario = load_scenario(name)
        for p, seed in list(zip(plants.profiles, plants.noise_seeds))[:count]:
            plant = PlantSimulator.from_spec(p.plant_spec(model, noise_seed=seed))
            run = simulate_closed_loop(plant, policy, spec, scenario)
            compute_metrics(run.t_s, run.theta_deg, run.alpha_deg, run.ref_deg, model.dt)
    return time.perf_counter() - start


def throughput_curve(controller: str, plants, model) -> list[dict[str, float]]:
    """Plant-steps per second of the Monte-Carlo's own batched run (``scenario_metrics``, the
    step scenario, metrics included) for each batch size, on the first plants of ``plants``.
    """
    policy = load_policy(controller)
    spec = policy.sidecar.regressor
    evaluate = BatchPolicy(policy.onnx_path)
    samples = load_scenario(PAPER_SCENARIOS[0]).sample_count(model.dt)
    specs = [p.plant_spec(model, noise_seed=seed)
             for p, seed in zip(plants.profiles, plants.noise_seeds)]
    rows = []
    for size in tqdm(BATCH_SIZES, desc="batch sizes", unit="size"):
        start = time.perf_counter()
        scenario_metrics(evaluate, spec, specs[:size], PAPER_SCENARIOS[0], model.dt)
        wall = time.perf_counter() - start
        rows.append({"batch": size, "plant_steps_per_s": size * samples / wall,
                     "us_per_step": wall / samples * 1e6})
    return rows


def plain_loop_us(policy: BatchPolicy, spec, specs, ref, samples: int) -> float:
    """µs per sample of a plain batched loop over ``specs``: the floor numpy and torch set.

    The Monte-Carlo's work written as directly as numpy allows and free of the rule's
    obligations: each product one ``einsum`` over the (P, r, n) matrices (numpy's order of
    summation, not the rule's), every plant's noise drawn up front in one block from one
    generator, quantisation, the same regressor window and the same policy evaluator, the clip;
    no input delay, no checks for non-finite values, no counts, theta and alpha recorded.
    """
    discrete = [s.model.discrete(s.integrator or s.model.discretization) for s in specs]
    Ad = np.stack([ad for ad, _ in discrete])
    bd = np.stack([b[:, 0] for _, b in discrete])
    C = np.stack([s.model.C for s in specs])
    A = np.stack([s.model.A for s in specs])
    b = np.stack([s.model.B[:, 0] for s in specs])
    size = len(specs)
    std = np.array([[s.theta_noise_std_deg, s.alpha_noise_std_deg] for s in specs])
    q = np.array([[s.theta_quantization_deg, s.alpha_quantization_deg] for s in specs])
    q_safe = np.where(q > 0, q, 1.0)
    limit = np.array([s.saturation_v for s in specs])
    noise = np.random.default_rng(0).standard_normal((samples, size, 2)) * std
    window = BatchRegressorWindow(spec, specs[0].model.dt, size)
    x = np.zeros((size, A.shape[1]))
    u = np.zeros(size)
    theta, alpha = np.empty((samples, size)), np.empty((samples, size))
    lead = spec.max_lead
    start = time.perf_counter()
    for k in range(samples):
        y = np.einsum("pij,pj->pi", C, x)
        ydot = np.einsum("pij,pj->pi", C, np.einsum("pij,pj->pi", A, x) + b * u[:, None])
        y = np.where(q > 0, np.round((y + noise[k]) / q_safe) * q_safe, y + noise[k])
        theta[k], alpha[k] = y[:, 0], y[:, 1]
        window.push(y, ydot, u, ref[:, k : k + lead + 1])
        u = np.clip(policy(window.vectors()), -limit, limit)
        x = np.einsum("pij,pj->pi", Ad, x) + bd * u[:, None]
    return (time.perf_counter() - start) / samples * 1e6


def loop_beside_floor(controller: str, plants, model, size: int = 1024, samples: int = 2000,
                      rounds: int = 3) -> dict[str, float]:
    """The batched loop (``_run``: plants, windows, policy, records of theta and alpha) and the
    plain loop (:func:`plain_loop_us`) on the same ``size`` plants and step reference,
    alternating for ``rounds`` rounds: the medians, µs per sample of the whole batch.
    """
    policy = load_policy(controller)
    spec = policy.sidecar.regressor
    evaluate = BatchPolicy(policy.onnx_path)
    specs = [p.plant_spec(model, noise_seed=seed)
             for p, seed in list(zip(plants.profiles, plants.noise_seeds))[:size]]
    ref = np.broadcast_to(load_scenario(PAPER_SCENARIOS[0]).sample(samples, model.dt,
                                                                   spec.max_lead),
                          (size, samples + spec.max_lead))
    ours, plain = [], []
    for _ in tqdm(range(rounds), desc="loop beside its floor", unit="round"):
        start = time.perf_counter()
        _run(BatchPlant(specs), evaluate, spec, ref, samples, 0, None, ("theta", "alpha"))
        ours.append((time.perf_counter() - start) / samples * 1e6)
        plain.append(plain_loop_us(evaluate, spec, specs, ref, samples))
    return {"batch": size, "samples": samples, "rounds": rounds,
            "loop_us_per_step": float(np.median(ours)),
            "plain_us_per_step": float(np.median(plain))}


def policy_share(controller: str, size: int, calls: int = 200) -> float:
    """Median µs of one BatchPolicy call on a (size, L) block of regressors."""
    policy = load_policy(controller)
    evaluate = BatchPolicy(policy.onnx_path)
    phi = np.random.default_rng(0).normal(0.0, 10.0, size=(size, len(policy.sidecar.regressor)))
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        evaluate(phi)
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6)


def main() -> None:
    """Run the benchmark and write its results file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", type=int, default=1000)
    parser.add_argument("--controller", default="S200")
    parser.add_argument("--serial", type=int, default=12, help="plants run serially")
    parser.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, help="plants per task")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: the Monte-Carlo's, one per core)")
    parser.add_argument("--large", type=int, default=None,
                        help="also a Monte-Carlo of this many plants (wall time, memory)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--doc", type=Path, default=DOC)
    args = parser.parse_args()

    load_start = os.getloadavg()
    gflops = matmul_gflops()
    model = load_model_file(paper_model_path())
    plants = sample_plants(load_profile("uncertain"), args.plants, seed=0, corners=False)
    result, run = _monte_carlo(args.controller, args.plants, model, args.chunk, args.workers)
    batched_s = run["wall_s"]
    memory_mb = _peak_rss_mb()
    large = None
    if args.large:
        large = _monte_carlo(args.controller, args.large, model, args.chunk, args.workers)[1]
        large["peak_memory_mb"] = _peak_rss_mb()
    serial_s = serial_seconds(args.controller, plants, args.serial, model)
    serial_full_s = serial_s * args.plants / args.serial
    samples = sum(
        load_scenario(s).sample_count(model.dt) for s in PAPER_SCENARIOS
    )
    curve_plants = sample_plants(load_profile("uncertain"), max(BATCH_SIZES), seed=0,
                                 corners=False)
    curve = throughput_curve(args.controller, curve_plants, model)
    profile_batch = 1024
    policy_us = policy_share(args.controller, profile_batch)
    floor = loop_beside_floor(args.controller, curve_plants, model, profile_batch)
    out = {
        "machine": {"python": platform.python_version(), "processor": platform.processor(),
                    "cores": len(os.sched_getaffinity(0)), "matmul_gflops": gflops},
        "load_average": list(load_start),
        "controller": args.controller,
        "plants": args.plants,
        "workers": run["workers"],
        "chunk": args.chunk,
        "scenarios": list(PAPER_SCENARIOS),
        "samples_per_plant": samples,
        "monte_carlo_s": batched_s,
        "plant_steps_per_s": args.plants * samples / batched_s,
        "core_ns_per_step": run["core_ns_per_step"],
        "peak_memory_mb": memory_mb,
        "large": large,
        "load_average_end": list(os.getloadavg()),
        "serial_plants": args.serial,
        "serial_s": serial_s,
        "serial_scaled_s": serial_full_s,
        "ratio": serial_full_s / batched_s,
        "pass_rate": {s: result.pass_rate(s) for s in PAPER_SCENARIOS},
        "throughput_curve": curve,
        "floor": floor,
        "profile": {"batch": profile_batch, "policy_us_per_step": policy_us,
                    "total_us_per_step": next(r["us_per_step"] for r in curve
                                              if r["batch"] == profile_batch)},
        "goals": {"monte_carlo_s": GOAL_WALL_S, "large_s": GOAL_LARGE_WALL_S,
                  "ratio": GOAL_RATIO, "peak_memory_mb": GOAL_MEMORY_MB,
                  "core_ns_per_step": GOAL_CORE_NS_PER_STEP},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    args.doc.write_text(render_markdown(out))
    print(render_markdown(out))
    print(f"wrote {args.out} and {args.doc}")


def _verdict(ok: bool) -> str:
    return "met" if ok else "missed"


def render_markdown(r: dict) -> str:
    """The results as the Markdown page docs/benchmarks_monte_carlo.md."""
    goals = r["goals"]
    lines = [
        "# Monte-Carlo benchmark (`bench/monte_carlo.py`)",
        "",
        f"Generated by `bench/monte_carlo.py --plants {r['plants']}"
        + (f" --large {r['large']['plants']}" if r.get("large") else "")
        + f" --controller {r['controller']} --serial {r['serial_plants']} --chunk "
        f"{r['chunk']}` (the Monte-Carlo's local default: {r['workers']} worker processes, one "
        "per core); raw data in "
        "`bench/results/monte_carlo.json`. Both simulators run in the same run, one after "
        f"the other, on {r['machine']['cores']} cores (load average "
        f"{r['load_average'][0]:.2f} at start and "
        f"{r.get('load_average_end', r['load_average'])[0]:.2f} at the end; a float64 2000² "
        f"matmul at {r['machine']['matmul_gflops']:g} GFLOP/s, `bench.machine.matmul_gflops`)."
        + (" The machine was shared with other engineers' jobs: a load above the "
           f"{r['machine']['cores']} cores means this run had less than the whole machine."
           if max(r["load_average"][0], r.get("load_average_end", [0.0])[0])
           > 0.5 * r["machine"]["cores"] else ""),
        "",
        f"{r['plants']} plants drawn from the `uncertain` plant profile (flexible-mode "
        "frequency ×[0.85, 1.15] and damping ×[0.8, 1.2], input gain ×[0.8, 1.2], 0–2 samples "
        "of input delay, the realistic sensors; seed 0), the three paper scenarios "
        f"({r['samples_per_plant']} samples per plant), "
        f"controller {r['controller']}, tracking metrics of every run included.",
        "",
    ]
    measures = [
        (f"Monte-Carlo, batched (`run_monte_carlo`, {r['workers']} process(es))",
         f"{r['monte_carlo_s']:.1f} s", f"≤ {goals['monte_carlo_s']:g} s",
         _verdict(r['monte_carlo_s'] <= goals['monte_carlo_s'])),
        (f"serial simulator on the first {r['serial_plants']} plants, scaled",
         f"{r['serial_scaled_s']:.0f} s", "", ""),
        ("ratio serial / batched", f"{r['ratio']:.1f}×", f"≥ {goals['ratio']:g}×",
         _verdict(r['ratio'] >= goals['ratio'])),
        ("peak resident memory, largest process", f"{r['peak_memory_mb']:.0f} MB",
         f"≤ {goals['peak_memory_mb']:g} MB",
         _verdict(r['peak_memory_mb'] <= goals['peak_memory_mb'])),
        ("batched throughput", f"{r['plant_steps_per_s'] / 1e6:.2f} M plant-steps/s", "", ""),
        ("one core's time per plant-step (wall × workers / plant-steps)",
         f"{r['core_ns_per_step']:.0f} ns", f"≤ {goals['core_ns_per_step']:g} ns",
         _verdict(r['core_ns_per_step'] <= goals['core_ns_per_step'])),
    ]
    big = r.get("large")
    if big:
        measures += [
            (f"Monte-Carlo of {big['plants']} plants ({big['workers']} process(es))",
             f"{big['wall_s']:.1f} s", f"≤ {goals['large_s']:g} s",
             _verdict(big['wall_s'] <= goals['large_s'])),
            ("its one core's time per plant-step", f"{big['core_ns_per_step']:.0f} ns", "", ""),
            ("peak resident memory, largest process, both runs",
             f"{big['peak_memory_mb']:.0f} MB", f"≤ {goals['peak_memory_mb']:g} MB",
             _verdict(big['peak_memory_mb'] <= goals['peak_memory_mb'])),
        ]
    lines += markdown_grid(("measure", "value", "goal", ""), measures)
    lines += [
        "",
        "Pass rate of the acceptance criteria over the sampled plants: "
        + ", ".join(f"{k} {v:.1%}" for k, v in r["pass_rate"].items()) + ".",
        "",
        "## Throughput against batch size",
        "",
        "The Monte-Carlo's own batched run (`scenario_metrics`: the loop, then the metrics) "
        "on the first plants of the same draw, step scenario (10000 samples).",
        "",
        *markdown_grid(("batch", "plant-steps/s", "µs per step of the whole batch"),
                       [(str(row["batch"]), f"{row['plant_steps_per_s']:,.0f}",
                         f"{row['us_per_step']:.0f}") for row in r["throughput_curve"]], "rrr"),
    ]
    prof = r["profile"]
    steps = r["plants"] * r["samples_per_plant"]
    core_s = steps * prof["total_us_per_step"] / prof["batch"] / 1e6
    cores = r["machine"]["cores"]
    lines += [
        "",
        "## Where the time goes",
        "",
        f"At a batch of {prof['batch']}, one step of the whole batch takes "
        f"{prof['total_us_per_step']:.0f} µs, of which the controller's evaluation "
        f"(`BatchPolicy`, the {r['controller']} network on a ({prof['batch']}, L) block) takes "
        f"{prof['policy_us_per_step']:.0f} µs "
        f"({prof['policy_us_per_step'] / prof['total_us_per_step']:.0%}); the plants, the "
        "windows and the bookkeeping take the rest. That is "
        f"{prof['total_us_per_step'] / prof['batch'] * 1e3:.0f} ns per plant-step on one core, "
        f"so the {r['plants']} × {r['samples_per_plant']} plant-steps of the Monte-Carlo take "
        f"{core_s:.0f} s of one core's time: under {goals['monte_carlo_s']:g} s needs both "
        f"cores at full use and a per-step cost below "
        f"{goals['monte_carlo_s'] * cores / steps * 1e9:.0f} ns. The measured run used "
        f"{r['workers']} worker process(es) at "
        f"{core_s / (r['monte_carlo_s'] * r['workers']):.0%} of that single-core rate each "
        "(the rest: the cluster's start, the tasks' imports and the scenario lengths' "
        "imbalance).",
        "",
    ]
    floor = r.get("floor")
    if floor:
        lines += [
            f"Beside its floor, in the same run ({floor['rounds']} alternating rounds of "
            f"{floor['samples']} samples at a batch of {floor['batch']}, medians): the batched "
            f"loop of the Monte-Carlo takes {floor['loop_us_per_step']:.0f} µs per sample "
            f"({floor['loop_us_per_step'] / floor['batch'] * 1e3:.0f} ns per plant-step), a "
            "plain batched loop of the same plants and controller "
            f"{floor['plain_us_per_step']:.0f} µs "
            f"({floor['plain_us_per_step'] / floor['batch'] * 1e3:.0f} ns; `plain_loop_us`: "
            "each product one einsum, the noise drawn up front, the same window and policy, no "
            "delay line, checks or counts): "
            f"{floor['loop_us_per_step'] / floor['plain_us_per_step']:.2f}× the floor. The "
            "two alternate, so their ratio holds; against the sections above, measured minutes "
            "earlier, the absolute times carry the shared host's drift.",
            "",
        ]
    lines += [
        "What the batched loop does per sample, for the batch as a whole "
        "(`rfl_inverse_controller.loop.batched`): the controller's layers run in torch on one "
        "thread into buffers kept for the batch (numpy's products went to OpenBLAS, whose "
        "threads spin against the other processes of a shared machine: in one process the "
        "whole loop ran 3-4x slower with them), feature-major: each layer is W h + b on an "
        "(H, P) block, the loops along its contiguous rows; the regressor windows are rings "
        "in the same loop-last layout, so a sample writes one slot per signal and phi(k) of "
        "every loop is one gather of L rows, which enters the first layer without a copy; the "
        "plants' products run in a plant-last "
        "layout, each term over rows of P contiguous values and summed in the order of the "
        "rule's own products, so every plant stays equal to the rule bit for bit "
        "(`tests/rfl_plant_sim/plant/test_batch.py`); each plant's noise is drawn into its own "
        "rows 512 samples at a time and transposed once into sample-major order. The "
        "controller's two 32-wide sigmoid layers remain the largest single share; float64 "
        "throughout, as the rule requires. The local workers run without Dask's statistical "
        "profiler, and a task is cut in two where that evens out the workers' shares "
        "(`balanced_tasks`).",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    np.seterr(over="ignore")
    main()
