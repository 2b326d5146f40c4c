"""`rfl hil --profile` through the real graph equals `rfl sim --profile` offline to 1e-9.

The plant node and ``rfl sim`` build their plant from the same profile and seed
(docs/profiles.md), so a lock-step bag of a realistic plant (quantisation, noise, deadzone,
friction) and of a plant drawn from the uncertain profile (moved mode, scaled gain, input delay)
equal the offline loop; so do a profile file of delays and a profile written from data (a
plant drawn from the normal over an identified model's parameters). Each run is one
``rfl hil`` process on the test's own ROS domain.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rfl_msgs_tools.bag import read_run
from rfl_msgs_tools.cli import main as cli
from rfl_plant_sim.plant.profile import load_profile

pytestmark = pytest.mark.graph
#: Long enough to cross the step at t = 1 s and see the closed loop respond.
DURATION_S = 2.0
#: A lock-step run of 2 s on a loaded 2-core machine, start-up included, s.
RUN_TIMEOUT_S = 120.0
RFL = [sys.executable, "-m", "rfl_msgs_tools.cli.main"]
FIELDS = ("theta_deg", "alpha_deg", "theta_rate_deg_s", "alpha_rate_deg_s", "u_prev_v",
          "command_v", "ref_deg")


#: A profile file of its own: both delays, on top of the realistic sensors.
DELAYS = """name: delays
actuator: {input_delay_samples: 2}
sensors: {measurement_delay_samples: 1, theta_quantization_deg: 0.087890625,
          alpha_noise_std_deg: 0.01}
"""


def identified_profile_file(path) -> str:
    """A profile written from data: an identification of a 20 s open-loop record."""
    from rfl_inverse_controller.training.data import open_loop_record, pseudo_random_square_voltage
    from rfl_msgs_tools.analysis.identification import identify
    from rfl_msgs_tools.analysis.identification.profile import identified_profile
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path
    from rfl_plant_sim.plant.profile import save_profile

    model = load_model_file(paper_model_path())
    u = pseudo_random_square_voltage(20.0, model.dt, seed=11)
    rec = open_loop_record(model, u, noise_std_deg=0.01, noise_seed=12)
    y = np.column_stack([rec.theta_deg, rec.alpha_deg])
    result = identify(u[:-1], y[:-1], model.dt, orders=[4])
    return str(save_profile(identified_profile(result, name="identified"), path))


@pytest.mark.parametrize("profile, seed", [("realistic", 7), ("uncertain", 3), ("delays", 1),
                                           ("identified", 2)])
def test_lockstep_with_a_profile_equals_offline(tmp_path, profile: str, seed: int) -> None:
    if profile == "delays":
        (tmp_path / "delays.yaml").write_text(DELAYS)
        profile = str(tmp_path / "delays.yaml")
    if profile == "identified":
        profile = identified_profile_file(tmp_path / "identified.yaml")
    flags = ["--controller", "lqr", "--scenario", "step", "--duration", str(DURATION_S),
             "--profile", profile, "--profile-seed", str(seed)]
    bag = tmp_path / "bag"
    run = subprocess.run([*RFL, "hil", *flags, "--mode", "lockstep", "--out", str(bag)],
                         capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    assert run.returncode == 0, run.stderr
    name = load_profile(profile).name
    assert f"plant profile '{name}'" in run.stderr and f"profile_seed {seed}" in run.stderr
    assert cli.main(["sim", *flags, "--out", str(tmp_path / "offline.npz")]) == 0
    assert cli.main(["sim", *flags[:6], "--out", str(tmp_path / "nominal.npz")]) == 0
    recorded = read_run(bag)
    offline = np.load(tmp_path / "offline.npz")
    nominal = np.load(tmp_path / "nominal.npz")
    assert recorded.n_samples == offline["theta_deg"].size == int(DURATION_S / 0.002)
    for field in FIELDS:
        assert_allclose(getattr(recorded, field), offline[field], rtol=0, atol=1e-9,
                        err_msg=field)
    assert np.max(np.abs(offline["theta_deg"] - nominal["theta_deg"])) > 1e-3  # it acted
    if profile == "realistic":
        q = load_profile("realistic").sensors.theta_quantization_deg
        steps = recorded.theta_deg / q
        assert_allclose(steps, np.round(steps), atol=1e-6)  # the published theta is quantised
