"""The batched Monte-Carlo gives every sampled plant the metrics of its serial run."""

from __future__ import annotations

import pytest

from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.exported import load_policy
from rfl_msgs_tools.analysis.robustness.errors import RobustnessError
from rfl_msgs_tools.analysis.robustness.monte_carlo import (
    UncertaintyRanges,
    run_monte_carlo,
    sample_perturbations,
)
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import load_scenario
from rfl_reference.tracking.metrics import compute_metrics

METRICS = ("rmse_deg", "iae", "overshoot_pct", "ess_deg", "alpha_peak_deg")


def test_samples_are_reproducible_and_inside_the_ranges() -> None:
    ranges = UncertaintyRanges()
    first = sample_perturbations(200, seed=3)
    assert first == sample_perturbations(200, seed=3)
    assert first != sample_perturbations(200, seed=4)
    for p in first:
        assert ranges.freq_scale[0] <= p.freq_scale <= ranges.freq_scale[1]
        assert ranges.damping_scale[0] <= p.damping_scale <= ranges.damping_scale[1]
        assert ranges.input_gain[0] <= p.input_gain <= ranges.input_gain[1]
    assert {p.delay_samples for p in first} == {0, 1, 2}


def test_batched_metrics_equal_the_serial_runs() -> None:
    model = load_model_file(paper_model_path())
    plants = sample_perturbations(5, seed=1)
    result = run_monte_carlo("P50", plants, ["step"], model, chunk=2)
    policy = load_policy("P50")
    scenario = load_scenario("step")
    assert len(result.metrics["step"]) == 5
    for p, batched in zip(plants, result.metrics["step"]):
        run = simulate_closed_loop(PlantSimulator(p.apply(model), p.saturation_v), policy,
                                   policy.sidecar.regressor, scenario,
                                   delay_samples=p.delay_samples)
        serial = compute_metrics(run.t_s, run.theta_deg, run.alpha_deg, run.ref_deg,
                                 model.dt).to_dict()
        for key in METRICS:
            assert batched[key] == pytest.approx(serial[key], abs=1e-9), key
        assert batched["settling_time_s"] == pytest.approx(serial["settling_time_s"], abs=1e-9)
        assert batched["meets_criteria"] == serial["meets_criteria"]
    assert 0.0 <= result.pass_rate("step") <= 1.0


def test_bad_counts_are_refused() -> None:
    with pytest.raises(RobustnessError, match="sampled plants must be >= 1"):
        sample_perturbations(0, seed=0)
    with pytest.raises(RobustnessError, match="chunk must be >= 1"):
        run_monte_carlo("lqr", sample_perturbations(1, seed=0), ["step"],
                        load_model_file(paper_model_path()), chunk=0)


def test_chunks_on_a_local_cluster_equal_the_run_here() -> None:
    model = load_model_file(paper_model_path())
    plants = sample_perturbations(6, seed=2, ranges=UncertaintyRanges())
    here = run_monte_carlo("lqr", plants, ["step"], model, chunk=2)
    cluster = run_monte_carlo("lqr", plants, ["step"], model, chunk=2, workers=2)
    assert cluster.metrics == here.metrics
