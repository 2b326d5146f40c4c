"""``rfl sim``'s request: every input checked before the loop runs, then the graph's rule."""

from __future__ import annotations

import numpy as np
import pytest

from rfl_inverse_controller.loop.sim_request import SimRequest
from rfl_inverse_controller.loop.simulate import simulate_closed_loop
from rfl_inverse_controller.policy.errors import PolicyError
from rfl_inverse_controller.policy.exported import load_policy
from rfl_plant_sim.common.bounds import LimitError
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_plant_sim.plant.profile import ProfileError
from rfl_plant_sim.plant.simulator import PlantSimulator
from rfl_reference.scenarios import ScenarioError, load_scenario


def test_a_plan_runs_the_offline_loop_of_its_inputs() -> None:
    plan = SimRequest("lqr", "step", duration_s=2.0).resolve()
    assert plan.n_samples == 1000 and plan.dt_s == 0.002 and plan.policy.name == "lqr"
    record = plan.run()
    policy = load_policy("lqr")
    direct = simulate_closed_loop(PlantSimulator(load_model_file(paper_model_path())), policy,
                                  policy.regressor, load_scenario("step"), 2.0)
    np.testing.assert_array_equal(record.theta_deg, direct.theta_deg)
    np.testing.assert_array_equal(record.command_v, direct.command_v)


def test_a_random_profile_is_drawn_from_its_seed() -> None:
    a = SimRequest("lqr", "step", duration_s=0.1, profile="uncertain", profile_seed=7).resolve()
    b = SimRequest("lqr", "step", duration_s=0.1, profile="uncertain", profile_seed=7).resolve()
    assert a.seed == b.seed == 7 and a.profile.describe() == b.profile.describe()


@pytest.mark.parametrize("request_, error, fragment", [
    (SimRequest("no_such_controller", "step"), PolicyError, "no_such_controller"),
    (SimRequest("lqr", "no_such_scenario"), ScenarioError, "no_such_scenario"),
    (SimRequest("lqr", "step", duration_s=1e12), ScenarioError, "duration"),
    (SimRequest("lqr", "step", duration_s=0.0), ScenarioError, "duration"),
    (SimRequest("lqr", "step", profile="no_such_profile"), ProfileError, "no_such_profile"),
    (SimRequest("lqr", "step", profile_seed=2**70), LimitError, "profile seed"),
])
def test_bad_input_is_refused_before_the_loop_runs(request_, error, fragment) -> None:
    with pytest.raises(error, match=fragment):
        request_.resolve()
