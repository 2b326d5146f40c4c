"""simulate_batch gives every loop the trajectory of simulate_closed_loop, to 1e-9."""

from __future__ import annotations

import numpy as np
import pytest

from rfl_inverse_controller.loop.batched import scenario_metrics, scenarios_metrics, simulate_batch
from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.batch import BatchPolicy
from rfl_inverse_controller.policy.exported import load_policy
from rfl_inverse_controller.policy.numpy_eval import numpy_policy
from rfl_plant_sim.plant.batch import BatchPlant, PlantSpec
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import load_scenario
from rfl_reference.tracking.metrics import compute_metrics

FIELDS = ("t_s", "theta_deg", "alpha_deg", "theta_rate_deg_s", "alpha_rate_deg_s", "u_prev_v",
          "command_v", "ref_deg")
TOLERANCE = 1e-9


@pytest.mark.parametrize("controller", ["lqr", "pid", "P50", "S200"])
def test_every_loop_equals_the_serial_closed_loop(controller: str) -> None:
    model = load_model_file(paper_model_path())
    scenario = load_scenario("variable_periodic_step")
    policy = load_policy(controller)
    spec = policy.sidecar.regressor
    specs = [
        PlantSpec(model),
        PlantSpec(model, noise_seed=7, theta_noise_std_deg=0.01, alpha_noise_std_deg=0.01,
                  theta_quantization_deg=360 / 4096, alpha_quantization_deg=360 / 4096),
        PlantSpec(model.__class__(**{**model.__dict__, "B": model.B * 0.8}), saturation_v=6.0),
    ]
    delays = [0, 2, 1]
    samples = 4000
    ref = scenario.sample(samples, model.dt, spec.max_lead)
    batch = simulate_batch(BatchPlant(specs), numpy_policy(policy).batch, spec, ref, samples,
                           delays)
    for i, s in enumerate(specs):
        plant = PlantSimulator.from_spec(s)
        serial = simulate_closed_loop(plant, policy, spec, scenario, samples * model.dt,
                                      delay_samples=delays[i])
        mine = batch.loop(i)
        for field in FIELDS:
            np.testing.assert_allclose(getattr(mine, field), getattr(serial, field), rtol=0,
                                       atol=TOLERANCE, err_msg=f"loop {i}: {field}")


def test_a_non_finite_output_holds_the_last_command() -> None:
    model = load_model_file(paper_model_path())
    spec = load_policy("lqr").sidecar.regressor
    calls = []

    def policy(phi: np.ndarray) -> np.ndarray:
        calls.append(len(calls))
        u = np.full(phi.shape[0], float(len(calls)))
        if len(calls) == 3:
            u[1] = np.nan
        return u

    ref = np.zeros(5 + spec.max_lead)
    rec = simulate_batch(BatchPlant([PlantSpec(model)] * 2), policy, spec, ref, 5)
    np.testing.assert_array_equal(rec.command_v[0], [1, 2, 3, 4, 5])
    np.testing.assert_array_equal(rec.command_v[1], [1, 2, 2, 4, 5])


def test_reference_shape_is_checked() -> None:
    model = load_model_file(paper_model_path())
    spec = load_policy("lqr").sidecar.regressor
    with pytest.raises(ValueError, match="reference_deg must have shape"):
        simulate_batch(BatchPlant([PlantSpec(model)]), lambda x: x[:, 0], spec, np.zeros(3), 5)


def test_scenario_metrics_are_the_metrics_of_the_recorded_loops() -> None:
    """scenario_metrics records only theta and alpha; its metrics are those of the full
    record of simulate_batch, plant by plant.
    """
    model = load_model_file(paper_model_path())
    policy = load_policy("P50")
    spec = policy.sidecar.regressor
    specs = [PlantSpec(model), PlantSpec(model, noise_seed=3, theta_noise_std_deg=0.02,
                                         alpha_noise_std_deg=0.02, input_delay_samples=1)]
    scenario = load_scenario("step")
    samples = scenario.sample_count(model.dt)
    ref = scenario.sample(samples, model.dt, spec.max_lead)
    batch = BatchPolicy(policy.onnx_path)
    record = simulate_batch(BatchPlant(specs), batch, spec, ref, samples)
    got = scenario_metrics(batch, spec, specs, "step", model.dt)
    assert len(got) == 2
    for i, m in enumerate(got):
        want = compute_metrics(record.t_s, record.theta_deg[i], record.alpha_deg[i],
                               record.ref_deg[i], model.dt)
        assert m.to_dict() == want.to_dict(), i  # the same loops, so the same numbers


def test_scenarios_in_one_batch_give_the_numbers_of_one_batch_each() -> None:
    """Two scenarios of different lengths in one batch: each plant's metrics on each are those
    of the batch of that scenario alone (to round-off: the policy's products round differently
    for another number of rows).
    """
    model = load_model_file(paper_model_path())
    policy = load_policy("S200")
    spec = policy.sidecar.regressor
    specs = [PlantSpec(model), PlantSpec(model, noise_seed=3, theta_noise_std_deg=0.02,
                                         alpha_noise_std_deg=0.02, input_delay_samples=1)]
    batch = BatchPolicy(policy.onnx_path)
    names = ("variable_periodic_step", "step")  # 15500 and 10000 samples
    together = scenarios_metrics(batch, spec, specs, names, model.dt)
    assert list(together) == list(names)
    for name in names:
        alone = scenario_metrics(batch, spec, specs, name, model.dt)
        for got, want in zip(together[name], alone, strict=True):
            for key in ("rmse_deg", "iae", "itae", "overshoot_pct", "ess_deg", "alpha_peak_deg",
                        "settling_time_s"):
                assert getattr(got, key) == pytest.approx(getattr(want, key), abs=TOLERANCE)
            assert got.meets_criteria == want.meets_criteria
    with pytest.raises(ValueError, match="scenarios must be distinct"):
        scenarios_metrics(batch, spec, specs, ("step", "step"), model.dt)
