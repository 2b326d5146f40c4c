"""An outside controller closes the loop: docs/examples/lqr_controller.py, a plain rclpy node
with rclpy's default QoS, drives the lock-step plant, and through ``rfl campaign`` gives the same
numbers and trajectories as the shipped LQR run as ONNX by the controller node.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from node_processes import Proc, node, run_rfl
from numpy.testing import assert_allclose

from rfl_inverse_controller.policy.exported import load_policy
from rfl_inverse_controller.policy.onnx_graph import read_layered_graph
from rfl_msgs_tools.bag import bag_info, read_run
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT, EXIT_FAULT
from rfl_plant_sim.common.records import SIGNAL_FIELDS

pytestmark = pytest.mark.graph

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "lqr_controller.py"
#: The example as a command line, as a user gives it to ``--external NAME=CMD``.
EXAMPLE_CMD = f"{sys.executable} {EXAMPLE}"
#: Upper bound for a campaign of two 20 s lock-step runs on a loaded 2-core machine, s.
CAMPAIGN_TIMEOUT_S = 300.0
#: Upper bound for a short ``rfl hil`` that is expected to fail, s.
HIL_TIMEOUT_S = 120.0
#: The same law in two implementations: float64 sums in another order.
SAME_LAW_ATOL = 1e-9
#: What the BIBO analysis identifies from the two runs' bags: a least-squares fit over lags of
#: 500 Hz signals (columns nearly collinear) amplifies the laws' 1e-16 differences by its
#: condition number; 1.7e-9 relative was seen on this host's BLAS.
IDENTIFIED_RTOL = 1e-6
#: A broken pipe the QoS fix removes: what rclpy logs on a mismatch.
INCOMPATIBLE = "incompatible QoS"


def _example_weights() -> tuple[float, ...]:
    spec = importlib.util.spec_from_file_location("lqr_controller", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return tuple(module.LQR_WEIGHTS)


def test_the_example_implements_the_shipped_lqr_onnx() -> None:
    """Its weights are the ONNX graph's, on the same regressor, and give the same voltages."""
    policy = load_policy("lqr")
    (layer,) = read_layered_graph(policy.onnx_path).layers
    weights = _example_weights()
    assert weights == tuple(np.asarray(layer.weight).ravel())
    assert [(t.signal, t.delay) for t in policy.regressor.terms] == [
        ("theta", 0), ("alpha", 0), ("theta_dot", 0), ("alpha_dot", 0), ("u", 1),
        ("theta_ref", 0)]
    phis = np.random.default_rng(0).uniform(-50.0, 50.0, size=(100, len(weights)))
    for phi in phis:
        assert math.isclose(policy(phi), sum(w * x for w, x in zip(weights, phi)),
                            rel_tol=0, abs_tol=1e-12)


#: A plain rclpy node with rclpy's default QoS (depth 10): u(k) = -GAIN_V_PER_RAD theta(k). It
#: takes samples once its commands have a subscriber (docs/external_controller.md, QoS).
DEFAULT_QOS_NODE = """
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

rclpy.init()
node = rclpy.create_node("default_qos_controller")
pub = node.create_publisher(Float64, "rfl/voltage", 10)


def answer(msg):
    pub.publish(Float64(data=-2.0 * msg.position[0]))


def take_samples():
    if pub.get_subscription_count() >= 1:
        timer.cancel()
        node.create_subscription(JointState, "rfl/joint_states", answer, 10)


timer = node.create_timer(0.01, take_samples)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


def test_a_default_qos_node_drives_the_lockstep_plant(tmp_path) -> None:
    """Node by node, no ``rfl hil``: the lock-step plant and a default-QoS controller."""
    script = tmp_path / "controller.py"
    script.write_text(DEFAULT_QOS_NODE)
    params = tmp_path / "plant.yaml"
    params.write_text("rfl_plant:\n  ros__parameters:\n    mode: lockstep\n    duration_s: 0.2\n"
                      "    min_subscribers: 1\n    initial_state: [1.0, 0.0, 0.0, 0.0]\n")
    controller = Proc([sys.executable, str(script)])
    plant = Proc([*node("plant_node"), "--params-file", str(params)])
    try:
        line = plant.wait_for("finished after")
    finally:
        plant.stop()
        controller.stop()
    assert "finished after 100 samples" in line
    assert "watchdog trips 0" in line and "non-finite commands 0" in line
    for proc in (plant, controller):
        assert not proc.grep(INCOMPATIBLE), proc.log


def _same(a: Any, b: Any, path: str = "", tol: float = SAME_LAW_ATOL) -> None:
    """``a`` equals ``b``: numbers to ``tol`` (relative for large ones)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for key in a:
            _same(a[key], b[key], f"{path}.{key}", tol)
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{i}]", tol)
    elif isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=tol, abs_tol=tol), (path, a, b)
    else:
        assert a == b, (path, a, b)


def test_campaign_runs_the_example_as_the_onnx_lqr(tmp_path) -> None:
    out = tmp_path / "campaign"
    done = run_rfl(["campaign", "--controllers", "lqr", "--external", f"py_lqr={EXAMPLE_CMD}",
                    "--scenarios", "step", "--out", out], CAMPAIGN_TIMEOUT_S)
    assert done.returncode == 0, done.stderr[-3000:]
    assert INCOMPATIBLE not in done.stderr
    result = json.loads((out / "campaign.json").read_text())
    assert result["controllers"] == {"lqr": "lqr", "py_lqr": "external"}
    runs = {r["controller"]: r for r in result["runs"]}
    onnx, example = runs["lqr"], runs["py_lqr"]
    assert onnx["samples"] == example["samples"] == 10_000
    _same(onnx["metrics"], example["metrics"])
    _same(onnx["bibo"], example["bibo"], tol=IDENTIFIED_RTOL)
    assert onnx["metrics"]["meets_criteria"]["all"]
    assert example["certificate"] is None and "no exported model" in example["certificate_error"]
    bags = {name: out / name / "step" / "bag" for name in runs}
    counts = bag_info(bags["py_lqr"]).topics
    assert counts["/rfl/voltage"]["count"] == counts["/rfl/joint_states"]["count"] == 10_000
    a, b = read_run(bags["lqr"]), read_run(bags["py_lqr"])
    for field in SIGNAL_FIELDS:
        assert_allclose(getattr(b, field), getattr(a, field), rtol=0, atol=SAME_LAW_ATOL,
                        err_msg=field)
    assert "py_lqr" in (out / "tables.md").read_text()


def _hil_error(bag: Path, external: str, *extra: str, code: int = EXIT_BAD_INPUT) -> str:
    done = run_rfl(["hil", "--external", external, "--scenario", "step", "--duration", "0.1",
                    "--out", bag, *extra], HIL_TIMEOUT_S)
    assert done.returncode == code, done.stderr[-3000:]
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("rfl: error: ") and "Traceback" not in done.stderr
    return last


def test_hil_waits_for_the_outside_controller_with_a_timeout(tmp_path) -> None:
    line = _hil_error(tmp_path / "nobody", "nobody", "--external-wait", "3")
    # The recorder takes the samples only once the commands have a publisher: 0 of 2.
    assert ("no outside controller connected within 3 s (subscribers of /rfl/joint_states "
            "0 of 2; subscribers of /rfl/reference 1 of 2; publishers of /rfl/voltage 0 of 1)"
            ) in line
    line = _hil_error(tmp_path / "quits", f"quits={sys.executable} -c 'raise SystemExit(4)'")
    assert "the outside controller's command exited with code 4 before it connected" in line


MUTE = """
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

rclpy.init()
node = rclpy.create_node("mute")
node.create_publisher(Float64, "rfl/voltage", 10)
node.create_subscription(JointState, "rfl/joint_states", lambda _m: None, 10)
node.create_subscription(JointState, "rfl/reference", lambda _m: None, 10)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


def test_a_connected_controller_that_never_answers_ends_the_run(tmp_path) -> None:
    script = tmp_path / "mute.py"
    script.write_text(MUTE)
    line = _hil_error(tmp_path / "bag", f"mute={sys.executable} {script}", code=EXIT_FAULT)
    assert "lock-step stalled at sample 0: the outside controller sent no command within 10 s" \
        in line
    assert bag_info(tmp_path / "bag").topics["/rfl/joint_states"]["count"] == 1


#: The example controller, each command sent three times.
REPEATER = """
import importlib.util
import sys

spec = importlib.util.spec_from_file_location("lqr_example", {example!r})
example = importlib.util.module_from_spec(spec)
spec.loader.exec_module(example)


class Repeater(example.LqrController):
    def __init__(self):
        super().__init__()
        self.real_pub, self.pub = self.pub, self

    def publish(self, msg):
        for _ in range({times}):
            self.real_pub.publish(msg)

    def get_subscription_count(self):
        return self.real_pub.get_subscription_count()


example.LqrController = Repeater
example.main()
"""


def test_lockstep_refuses_and_counts_commands_beyond_one_per_sample(tmp_path) -> None:
    """Three commands per sample: the first answers it, the two others (sent before the next
    sample existed) are refused and counted. The run is the law's, every sample in the bag.
    Before, they stepped the plant: exit 0, ``excess_commands: 0``, a re-timed run and a bag
    short of the plant's samples.
    """
    from rfl_inverse_controller.loop.simulate import simulate_closed_loop
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path
    from rfl_plant_sim.plant.simulator import PlantSimulator
    from rfl_reference.scenarios import load_scenario

    script = tmp_path / "repeater.py"
    script.write_text(REPEATER.format(example=str(EXAMPLE), times=3))
    bag, summary_json = tmp_path / "bag", tmp_path / "summary.json"
    done = run_rfl(["hil", "--external", f"repeater={sys.executable} {script}", "--scenario",
                    "step", "--duration", "1", "--out", bag, "--summary-json", summary_json],
                   HIL_TIMEOUT_S)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads(summary_json.read_text())
    counts = {topic: value["count"] for topic, value in bag_info(bag).topics.items()}
    assert summary["samples"] == counts["/rfl/joint_states"] == 500
    # the reference node runs one sample ahead of the plant's clock (preview 0 + 1)
    assert counts["/rfl/reference"] in (500, 501)
    assert summary["excess_commands"] > 0
    # the wire, all of it: what the plant took and refused, and perhaps the last sample's two
    # extra commands, which come after the run's end
    assert 0 <= counts["/rfl/voltage"] - (500 + summary["excess_commands"]) <= 2, counts
    assert "commands beyond one per sample" in done.stdout
    run = read_run(bag)
    policy = load_policy("lqr")
    offline = simulate_closed_loop(PlantSimulator(load_model_file(paper_model_path())), policy,
                                   policy.regressor, load_scenario("step"), 1.0)
    for field in ("theta_deg", "alpha_deg", "u_prev_v"):
        assert_allclose(getattr(run, field), getattr(offline, field), rtol=0,
                        atol=SAME_LAW_ATOL, err_msg=field)
