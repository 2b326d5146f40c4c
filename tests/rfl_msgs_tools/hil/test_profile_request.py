"""A plant profile through `rfl hil`'s request and `rfl sim`: checked before any node starts,
handed to the plant node, and built offline as the node builds it.
"""

from __future__ import annotations

import numpy as np
import pytest

from rfl_msgs_tools.cli import main as cli
from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.request import HilRequest
from rfl_msgs_tools.hil.settings import plant_settings
from rfl_plant_sim.plant.profile import ProfileError, load_profile, profiles_dir


def test_the_plant_gets_the_profile_and_its_seed(tmp_path) -> None:
    plan = HilRequest("lqr", "step", "lockstep", tmp_path / "bag", duration_s=0.1,
                      profile="uncertain", profile_seed=3).resolve()
    settings = plant_settings(plan)
    assert settings["profile"] == str(profiles_dir() / "uncertain.yaml")
    assert settings["profile_seed"] == 3 and settings["model_file"] == ""
    assert plan.profile == load_profile("uncertain")


def test_without_flags_the_plant_keeps_its_parameters(tmp_path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("rfl_plant:\n  ros__parameters:\n    profile: realistic\n"
                      "    profile_seed: 5\n")
    plan = HilRequest("lqr", "step", "lockstep", tmp_path / "bag", duration_s=0.1,
                      params_file=params).resolve()
    assert plan.profile.name == "realistic"  # what the plant node will load
    settings = plant_settings(plan)
    assert "profile" not in settings and "profile_seed" not in settings
    plain = HilRequest("lqr", "step", "lockstep", tmp_path / "b2", duration_s=0.1).resolve()
    assert plain.profile.name == "nominal"


def test_bad_profiles_are_refused_before_the_run(tmp_path) -> None:
    with pytest.raises(ProfileError, match="realistc: not a shipped profile"):
        HilRequest("lqr", "step", "lockstep", tmp_path / "x", profile="realistc").resolve()
    with pytest.raises(HilError, match=r"profile seed must be in \[0, 9223372036854775807\]"):
        HilRequest("lqr", "step", "lockstep", tmp_path / "x", profile_seed=-2).resolve()
    with pytest.raises(HilError, match="got 1180591620717411303424"):  # 2**70: refused here,
        HilRequest("lqr", "step", "lockstep", tmp_path / "x",  # not inside rclpy
                   profile_seed=2**70).resolve()


def test_rfl_sim_builds_the_plant_of_the_profile_and_seed(tmp_path, capsys) -> None:
    from rfl_inverse_controller.loop.simulate import simulate_closed_loop
    from rfl_inverse_controller.policy.exported import load_policy
    from rfl_plant_sim.plant.simulator import PlantSimulator
    from rfl_reference.scenarios import load_scenario

    out = tmp_path / "run.npz"
    code = cli.main(["sim", "--controller", "lqr", "--scenario", "step", "--duration", "0.5",
                     "--profile", "uncertain", "--profile-seed", "3", "--out", str(out)])
    assert code == 0
    assert "profile 'uncertain'" in capsys.readouterr().err
    u = load_profile("uncertain")
    _, spec = u.realise(u.load_model(), 3)
    policy = load_policy("lqr")
    expected = simulate_closed_loop(PlantSimulator.from_spec(spec), policy, policy.regressor,
                                    load_scenario("step"), 0.5)
    np.testing.assert_array_equal(np.load(out)["theta_deg"], expected.theta_deg)


def test_rfl_sim_bad_profile_is_one_line(tmp_path, capsys) -> None:
    code = cli.main(["sim", "--controller", "lqr", "--scenario", "step", "--profile",
                     str(tmp_path / "none.yaml"), "--out", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[-1].startswith("rfl: error: ") and "none.yaml" in err[-1]
