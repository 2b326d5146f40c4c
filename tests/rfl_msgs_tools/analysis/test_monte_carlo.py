"""The batched Monte-Carlo gives every sampled plant the metrics of its serial run."""

from __future__ import annotations

import math

import pytest

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import load_policy
from rfl_msgs_tools.analysis.robustness.distribution import summarise, worst_of
from rfl_msgs_tools.analysis.robustness.errors import RobustnessError
from rfl_msgs_tools.analysis.robustness.monte_carlo import (
    even_chunk,
    run_monte_carlo,
    sample_plants,
)
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.profile import load_profile
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import PAPER_SCENARIOS, load_scenario
from rfl_reference.tracking.metrics import compute_metrics

METRICS = ("rmse_deg", "iae", "overshoot_pct", "ess_deg", "alpha_peak_deg")
MODEL = load_model_file(paper_model_path())
UNCERTAIN = load_profile("uncertain")


def test_samples_are_reproducible_inside_the_profile_and_replayable() -> None:
    first = sample_plants(UNCERTAIN, 200, seed=3)
    again = sample_plants(UNCERTAIN, 200, seed=3)
    assert [p.to_dict() for p in first.profiles] == [p.to_dict() for p in again.profiles]
    assert first.profiles[0].to_dict() != sample_plants(UNCERTAIN, 1, seed=4).profiles[0].to_dict()
    assert len(first) == 200 + 16 and first.sampled == 200
    assert first.is_corner(200) and not first.is_corner(199)
    delays = set()
    for p in first.profiles:
        assert 0.85 <= p.model.flex_frequency_scale <= 1.15
        assert 0.8 <= p.model.flex_damping_scale <= 1.2
        assert 0.8 <= p.model.input_gain_scale <= 1.2
        delays.add(p.actuator.input_delay_samples)
    assert delays == {0, 1, 2}
    # plant i is the plant `--profile uncertain --profile-seed 3+i` realises
    for i in (0, 7):
        concrete, spec = UNCERTAIN.realise(MODEL, 3 + i)
        assert concrete.to_dict() == first.profiles[i].to_dict()
        assert spec.noise_seed == first.noise_seeds[i]


def test_batched_metrics_equal_the_serial_runs() -> None:
    plants = sample_plants(UNCERTAIN, 4, seed=1)
    result = run_monte_carlo("P50", plants, ["step"], MODEL, chunk=12, workers=1)  # 12 + 8
    policy = load_policy("P50")
    scenario = load_scenario("step")
    assert len(result.metrics["step"]) == len(plants)
    for i in (0, 1, 2, 3, 4, len(plants) - 1):
        p, seed = plants.profiles[i], plants.noise_seeds[i]
        run = simulate_closed_loop(PlantSimulator.from_spec(p.plant_spec(MODEL, noise_seed=seed)),
                                   policy, policy.sidecar.regressor, scenario)
        serial = compute_metrics(run.t_s, run.theta_deg, run.alpha_deg, run.ref_deg,
                                 MODEL.dt).to_dict()
        batched = result.metrics["step"][i]
        for key in METRICS:
            assert batched[key] == pytest.approx(serial[key], abs=1e-9), key
        assert batched["settling_time_s"] == pytest.approx(serial["settling_time_s"], abs=1e-9)
        assert batched["meets_criteria"] == serial["meets_criteria"]
    assert 0.0 <= result.pass_rate("step") <= 1.0


def test_summary_counts_what_the_runs_say() -> None:
    plants = sample_plants(UNCERTAIN, 3, seed=0, corners=False)
    result = run_monte_carlo("lqr", plants, ["step"], MODEL, workers=1)
    summary = summarise(result)
    rows = summary["scenarios"]["step"]["per_plant"]
    runs = result.metrics["step"]
    assert rows["iae"] == [m["iae"] for m in runs]
    assert summary["scenarios"]["step"]["criteria_pass_rate"] == result.pass_rate("step")
    slowest = [max(s["settling_time_s"] for s in m["steps"]) for m in runs]
    assert summary["worst_plant"]["slowest_plateau_s"] == max(slowest)
    assert summary["worst_plant"]["replay"] == \
        f"--profile uncertain --profile-seed {slowest.index(max(slowest))}"


def test_worst_of_treats_an_unsettled_value_as_the_worst() -> None:
    d = worst_of([1.0, 2.0, 3.0, math.inf])
    assert d["median"] == 2.5 and d["worst"] is None
    assert worst_of([1.0, 2.0, 3.0])["worst"] == 3.0


def test_bad_counts_are_refused() -> None:
    with pytest.raises(RobustnessError, match="sampled plants must be >= 1"):
        sample_plants(UNCERTAIN, 0, seed=0)
    with pytest.raises(RobustnessError, match="chunk must be >= 1"):
        run_monte_carlo("lqr", sample_plants(UNCERTAIN, 1, seed=0), ["step"], MODEL, chunk=0)


def test_chunks_on_a_local_cluster_equal_the_run_here() -> None:
    """Two chunks on two worker processes of a local cluster, as the default places them
    (test_the_local_default_is_one_worker_per_core), give the numbers of one process.
    """
    plants = sample_plants(UNCERTAIN, 4, seed=2, corners=False)
    here = run_monte_carlo("lqr", plants, ["step"], MODEL, chunk=2, workers=1)
    cluster = run_monte_carlo("lqr", plants, ["step"], MODEL, chunk=2, workers=2)
    assert cluster.metrics == here.metrics


def test_chunks_are_as_equal_as_can_be() -> None:
    assert even_chunk(1016, 1024) == 1016
    assert even_chunk(1100, 1024) == 550
    assert even_chunk(20, 3) == 3 and even_chunk(7, 1) == 1 and even_chunk(5, 2) == 2


def test_results_keep_the_plant_order_whatever_the_chunks() -> None:
    """Tasks run longest first; the metrics still come back per scenario in plant order."""
    plants = sample_plants(UNCERTAIN, 3, seed=4, corners=False)
    scenarios = ["step", "variable_periodic_step"]
    whole = run_monte_carlo("lqr", plants, scenarios, MODEL, chunk=3, workers=1)
    split = run_monte_carlo("lqr", plants, scenarios, MODEL, chunk=2, workers=1)
    for name in scenarios:
        assert [m["iae"] for m in split.metrics[name]] == \
            pytest.approx([m["iae"] for m in whole.metrics[name]], abs=1e-9)
    assert len({m["iae"] for m in whole.metrics["step"]}) == 3  # three different plants


def test_a_few_plants_run_every_scenario_in_one_batch(monkeypatch) -> None:
    """Three plants on two scenarios: one packed task, the numbers of one task per scenario."""
    import rfl_msgs_tools.analysis.robustness.monte_carlo as mc

    plants = sample_plants(UNCERTAIN, 3, seed=4, corners=False)
    scenarios = ["variable_periodic_step", "step"]
    names: list[str] = []
    real = mc.run_tasks

    def recorded(tasks, fn, **kwargs):
        names.extend(t.name for t in tasks)
        return real(tasks, fn, **kwargs)

    monkeypatch.setattr(mc, "run_tasks", recorded)
    packed = run_monte_carlo("lqr", plants, scenarios, MODEL, workers=1)
    apart = run_monte_carlo("lqr", plants, scenarios, MODEL, chunk=3, workers=1)
    assert names == ["variable_periodic_step, step plants 0-2",
                     "variable_periodic_step plants 0-2", "step plants 0-2"]
    assert list(packed.metrics) == list(apart.metrics) == scenarios
    for name in scenarios:  # to round-off: the policy's products round by the number of rows
        assert [m["iae"] for m in packed.metrics[name]] == \
            pytest.approx([m["iae"] for m in apart.metrics[name]], abs=1e-9)
        assert [m["meets_criteria"] for m in packed.metrics[name]] == \
            [m["meets_criteria"] for m in apart.metrics[name]]


def test_the_local_default_is_one_worker_per_core(monkeypatch) -> None:
    """Without ``workers`` the chunks go to one worker process per core (at most one per
    task); ``workers=1`` runs them here, without a cluster.
    """
    import rfl_msgs_tools.analysis.robustness.monte_carlo as mc

    placed = []

    def fake_run_tasks(tasks, fn, workers=None, scheduler=None, **_):
        placed.append(workers)
        return [{name: [{"task": t.name}] * len(t.profiles) for name in t.scenarios}
                for t in tasks]

    monkeypatch.setattr(mc, "run_tasks", fake_run_tasks)
    monkeypatch.setattr(mc.os, "sched_getaffinity", lambda pid: {0, 1, 2})
    plants = sample_plants(UNCERTAIN, 8, seed=0, corners=False)
    run_monte_carlo("lqr", plants, ["step", "variable_periodic_step"], MODEL, chunk=2)
    run_monte_carlo("lqr", plants, ["step"], MODEL, chunk=8)  # one task
    run_monte_carlo("lqr", plants, ["step"], MODEL, chunk=2, workers=1)
    run_monte_carlo("lqr", plants, ["step"], MODEL, chunk=2, workers=2)
    assert placed == [3, None, None, 2]
    assert mc.local_workers(5) == 3 and mc.local_workers(2) == 2 and mc.local_workers(1) is None
    with pytest.raises(RobustnessError, match="workers must be a whole number"):
        run_monte_carlo("lqr", plants, ["step"], MODEL, workers=0)


def test_the_local_workers_get_even_shares() -> None:
    """One scenario of 1000 plants is cut in two for two workers, its plants in order; the
    three paper scenarios (already balanced: the longest against the two others), ten chunks
    per scenario, one worker, or too few plants to cut stay as they are.
    """
    import rfl_msgs_tools.analysis.robustness.monte_carlo as mc

    samples = {name: load_scenario(name).sample_count(MODEL.dt) for name in PAPER_SCENARIOS}

    def chunks(count: int, per_task: int, names=PAPER_SCENARIOS) -> list[mc.MonteCarloChunk]:
        return [mc.MonteCarloChunk("lqr", (name,), MODEL, tuple(range(start, start + per_task)),
                                   tuple(range(start, start + per_task)), start)
                for name in names for start in range(0, count, per_task)]

    one = chunks(1000, 1000, ("step",))
    halves = mc.balanced_tasks(one, samples, 2)
    assert [(t.first_index, len(t.profiles)) for t in halves] == [(0, 500), (500, 500)]
    assert halves[1].profiles == halves[1].noise_seeds == tuple(range(500, 1000))
    costs = [mc._cost(t, samples) for t in halves]
    assert mc._makespan(costs, 2) < mc._makespan([mc._cost(t, samples) for t in one], 2)
    for unchanged, workers in ((chunks(1000, 1000), 2), (chunks(10_000, 1000), 2), (one, 1),
                               (chunks(400, 400, ("step",)), 2)):
        assert mc.balanced_tasks(unchanged, samples, workers) == unchanged
