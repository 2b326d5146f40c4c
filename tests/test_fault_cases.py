"""The fault campaign's cases, one row each: an input through the ``rfl`` command, the exit code
it must give and a fragment of its one-line message (docs/conventions.md, Exit codes and errors
and Limits).

Every case runs ``.venv/bin/rfl`` (the installed entry point) in a process of its own and
checks that no traceback reaches stderr. A bad input (exit 2) ends with one ``rfl: error: ...``
line naming the value; ``rfl hil`` may log its nodes' start-up lines before it. The inputs are
built once per module in a temporary folder (:func:`fx`).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from rfl_inverse_controller.policy.exported import models_dir
from rfl_plant_sim.common.bounds import MAX_JSON_BYTES, MAX_ONNX_BYTES, MAX_YAML_BYTES
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_OK
from rfl_plant_sim.plant.model import paper_model_path

RFL = Path(sys.executable).parent / "rfl"
#: Wall-clock bound of one case, s: every refusal comes before any work.
CASE_TIMEOUT_S = 120.0


@dataclass(frozen=True)
class Case:
    """One row: ``rfl ARGS`` (``{fx}`` is the inputs' folder) gives ``code`` and ``fragment``."""

    name: str
    args: str
    code: int
    fragment: str


CASES = [
    # -- durations and sample counts -----------------------------------------------------
    Case("sim-duration-inf", "sim --controller lqr --scenario step --duration inf --out {fx}/o",
         EXIT_BAD_INPUT, "duration must be a finite number of seconds, got inf"),
    Case("sim-duration-zero", "sim --controller lqr --scenario step --duration 0 --out {fx}/o",
         EXIT_BAD_INPUT, "duration must be positive"),
    Case("sim-duration-negative",
         "sim --controller lqr --scenario step --duration -1 --out {fx}/o",
         EXIT_BAD_INPUT, "duration must be positive"),
    Case("sim-duration-1e9", "sim --controller lqr --scenario step --duration 1e9 --out {fx}/o",
         EXIT_BAD_INPUT, "duration 1e+09 s is longer than the limit of 1e+06 s"),
    Case("sim-duration-samples",
         "sim --controller lqr --scenario step --duration 1e5 --out {fx}/o",
         EXIT_BAD_INPUT, "a run held in memory has at most 2000000"),
    Case("sim-scenario-1e9", "sim --controller lqr --scenario huge --scenarios-file "
         "{fx}/huge_scenario.yaml --out {fx}/o",
         EXIT_BAD_INPUT, "duration_s 1e+09 s is longer than the limit"),
    Case("sim-scenario-1e300", "sim --controller lqr --scenario overflow --scenarios-file "
         "{fx}/overflow_scenario.yaml --out {fx}/o",
         EXIT_BAD_INPUT, "duration_s 1e+300 s is longer than the limit"),
    Case("excite-seconds-zero", "excite --seconds 0 --out {fx}/excite0",
         EXIT_BAD_INPUT, "the excitation length must be positive"),
    Case("excite-seconds-1e12", "excite --seconds 1e12 --out {fx}/excite1",
         EXIT_BAD_INPUT, "the excitation length 1e+12 s is longer than the limit"),
    Case("hil-duration-inf", "hil --controller lqr --scenario step --duration inf "
         "--out {fx}/hil_inf", EXIT_BAD_INPUT, "duration must be a finite number"),
    # -- sample periods, rates, parameters -------------------------------------------------
    Case("model-dt-1e-9", "sim --controller lqr --scenario step --model {fx}/dt_1e-9.yaml "
         "--out {fx}/o", EXIT_BAD_INPUT, "dt must be a sample period in [1e-06, 1] s"),
    Case("model-dt-1e-10", "sim --controller lqr --scenario step --model {fx}/dt_1e-10.yaml "
         "--out {fx}/o", EXIT_BAD_INPUT, "dt must be a sample period in [1e-06, 1] s"),
    Case("hil-rate-1e12", "hil --controller lqr --scenario step --duration 0.1 --params "
         "{fx}/rate_1e12.yaml --out {fx}/hil_rate",
         EXIT_BAD_INPUT, "parameter rate_hz must be within +-1e+06 Hz"),
    Case("hil-watchdog-nan", "hil --controller lqr --scenario step --duration 0.1 --params "
         "{fx}/watchdog_nan.yaml --out {fx}/hil_watchdog",
         EXIT_BAD_INPUT, "parameter watchdog_s must be finite, got nan"),
    # -- model files -----------------------------------------------------------------------
    Case("model-units-5", "sim --controller lqr --scenario step --model {fx}/units_5.yaml "
         "--out {fx}/o", EXIT_BAD_INPUT, "field 'units' must be a mapping"),
    Case("hil-model-units-5", "hil --controller lqr --scenario step --model {fx}/units_5.yaml "
         "--out {fx}/hil_units", EXIT_BAD_INPUT, "field 'units' must be a mapping"),
    Case("model-order-100", "sim --controller lqr --scenario step --model {fx}/order_100.yaml "
         "--out {fx}/o", EXIT_BAD_INPUT, "the model order must be in [1, 64]"),
    Case("identify-orders-1e9", "identify {fx}/good_bag --orders 2-1000000000",
         EXIT_BAD_INPUT, "an order above the limit of 64"),
    # -- YAML and file sizes ---------------------------------------------------------------
    Case("yaml-billion-laughs", "sim --controller lqr --scenario step --model "
         "{fx}/laughs.yaml --out {fx}/o", EXIT_BAD_INPUT, "model file refused: expands to more"),
    Case("yaml-deep", "sim --controller lqr --scenario step --scenarios-file {fx}/deep.yaml "
         "--out {fx}/o", EXIT_BAD_INPUT, "scenario file refused: nested deeper than 64"),
    Case("yaml-size", "sim --controller lqr --scenario step --model {fx}/big.yaml --out {fx}/o",
         EXIT_BAD_INPUT, f"is larger than the limit of {MAX_YAML_BYTES} bytes"),
    Case("json-size", "sim --controller {fx}/big_sidecar/lqr.json --scenario step "
         "--out {fx}/o", EXIT_BAD_INPUT, f"is larger than the limit of {MAX_JSON_BYTES} bytes"),
    Case("onnx-size", "sim --controller {fx}/big_onnx/lqr.json --scenario step --out {fx}/o",
         EXIT_BAD_INPUT, f"is larger than the limit of {MAX_ONNX_BYTES} bytes"),
    # -- sidecars: delays and previews -----------------------------------------------------
    Case("sidecar-delay-1e9", "sim --controller {fx}/delay_1e9/lqr.json --scenario step "
         "--out {fx}/o", EXIT_BAD_INPUT, "a delay of 1000000000 samples is beyond the limit"),
    Case("sidecar-delay-1e6", "sim --controller {fx}/delay_1e6/lqr.json --scenario step "
         "--out {fx}/o", EXIT_BAD_INPUT, "a delay of 1000000 samples is beyond the limit"),
    Case("sidecar-preview-1200", "sim --controller {fx}/preview_1200/S200.json --scenario step "
         "--out {fx}/o", EXIT_BAD_INPUT, "samples is beyond the limit of 500, half the reference"),
    Case("hil-sidecar-preview-1200", "hil --controller {fx}/preview_1200/S200.json --scenario "
         "step --out {fx}/hil_preview", EXIT_BAD_INPUT, "samples is beyond the limit of 500"),
    Case("hil-preview-short", "hil --controller S200 --scenario step --preview 0.1 "
         "--out {fx}/hil_short", EXIT_BAD_INPUT,
         "the reference node's preview of 50 samples (0.1 s) is shorter than the 200 samples"),
    Case("certificate-delay-1e6", "certificate --controller lqr --delay 1000000",
         EXIT_BAD_INPUT, "--delay must be at most 1000 (docs/conventions.md, Limits)"),
    Case("robustness-delay-1e9", "robustness --controllers lqr --sweeps delay --values "
         "delay=1e9 --out {fx}/robustness --quiet --no-plots --no-linear",
         EXIT_BAD_INPUT, "delay_samples must be in [0, 1000] samples"),
    # -- counts, seeds and names of the command line (every other option: cli/test_cli_limits)
    Case("hil-profile-seed-2**70", "hil --controller lqr --scenario step --profile-seed "
         "1180591620717411303424 --out {fx}/hil_seed", EXIT_BAD_INPUT,
         "--profile-seed must be at most 9223372036854775807"),
    Case("hil-namespace-300", "hil --controller lqr --scenario step --namespace /" + "n" * 300
         + " --out {fx}/hil_ns", EXIT_BAD_INPUT, "characters) is refused by ROS"),
    # -- outputs ---------------------------------------------------------------------------
    Case("sim-out-dangling", "sim --controller lqr --scenario step --out {fx}/dangling.npz",
         EXIT_BAD_INPUT, "dangling.npz: --out is a dangling symlink"),
    Case("excite-out-dangling", "excite --seconds 1 --out {fx}/dangling",
         EXIT_BAD_INPUT, "dangling: --out is a dangling symlink"),
    Case("hil-out-dangling", "hil --controller lqr --scenario step --out {fx}/dangling",
         EXIT_BAD_INPUT, "dangling: bag directory is a dangling symlink"),
    # -- silent wrong results --------------------------------------------------------------
    Case("sim-diverges", "sim --controller lqr --scenario step --model {fx}/divergent.yaml "
         "--out {fx}/diverged", EXIT_DIVERGED, "the closed loop diverged at t = "),
]

#: The analyses on a bag holding one /rfl/reference message without a position: they skip and
#: count it. Needs the bag reader change described in the fault-campaign notes (bag/reader.py).
SKIPPED_REFERENCE_CASES = [
    Case(f"{command.split()[0]}-reference-without-position", f"{command} {{fx}}/{bag}",
         EXIT_OK, "skipped 1 /rfl/reference message without a position")
    for command, bag in (("metrics", "no_position_bag"), ("bibo", "no_position_bag"),
                         ("identify --orders 2-4", "no_position_excitation"))
]


def _model_text(**changes: str) -> str:
    lines = paper_model_path().read_text().splitlines()
    for key, value in changes.items():
        lines = [f"{key}: {value}" if line.startswith(f"{key}:") else line for line in lines]
    return "\n".join(lines) + "\n"


def _sidecar_copy(folder: Path, name: str, edit) -> None:
    folder.mkdir()
    side = json.loads((models_dir() / f"{name}.json").read_text())
    edit(side)
    (folder / f"{name}.json").write_text(json.dumps(side))
    shutil.copy(models_dir() / f"{name}.onnx", folder / f"{name}.onnx")


def _set_delay(side: dict, signal: str, delay: int) -> None:
    for term in side["regressor"]["terms"]:
        if term["signal"] == signal:
            term["delay"] = delay


def _sparse(path: Path, size: int) -> None:
    with path.open("wb") as fh:
        fh.truncate(size)


def _record(kind: str):
    """A closed-loop run (lqr on the step, 10 s) or an open-loop excitation (20 s)."""
    from rfl_inverse_controller.loop.simulate import simulate_closed_loop
    from rfl_inverse_controller.policy.exported import load_policy
    from rfl_inverse_controller.training.data import open_loop_record, pseudo_random_square_voltage
    from rfl_plant_sim.plant.model import load_model_file
    from rfl_plant_sim.plant.simulator import PlantSimulator
    from rfl_reference.scenarios import load_scenario

    model = load_model_file(paper_model_path())
    if kind == "closed":
        policy = load_policy("lqr")
        return simulate_closed_loop(PlantSimulator(model), policy, policy.regressor,
                                    load_scenario("step"), 10.0)
    record = open_loop_record(model, pseudo_random_square_voltage(20.0, model.dt, seed=3),
                              noise_std_deg=0.01, noise_seed=3)
    return record


def _bag_from_record(record, path: Path, no_position_at: int | None) -> None:
    """``record`` as the graph records it, the reference of sample ``no_position_at`` (if any)
    without a position.
    """
    from rfl_msgs_tools.bag import typestore, write_messages

    types = typestore().types
    JointState, Float64 = types["sensor_msgs/msg/JointState"], types["std_msgs/msg/Float64"]
    Header, Time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    ref = np.where(np.isfinite(record.ref_deg), record.ref_deg, 0.0)
    empty = np.array([], dtype=np.float64)
    messages = []
    for k in range(record.n_samples):
        t_ns = k * 2_000_000
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        header = Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id="")
        messages.append(("/rfl/joint_states", t_ns, JointState(
            header=header, name=["base", "tip"],
            position=np.radians([record.theta_deg[k], record.alpha_deg[k]]),
            velocity=np.radians([record.theta_rate_deg_s[k], record.alpha_rate_deg_s[k]]),
            effort=np.array([record.u_prev_v[k], 0.0]))))
        position = empty if k == no_position_at else np.radians([ref[k]])
        messages.append(("/rfl/reference", t_ns, JointState(
            header=header, name=["base"], position=position, velocity=empty, effort=empty)))
        messages.append(("/rfl/voltage", t_ns + 1, Float64(data=float(record.command_v[k]))))
    write_messages(path, messages)


@pytest.fixture(scope="module")
def fx(tmp_path_factory) -> Path:
    """Every bad input of the table, in one folder."""
    root = tmp_path_factory.mktemp("fault_cases")
    (root / "huge_scenario.yaml").write_text(
        "scenarios:\n  huge: {segments: [{hold: 1.0, duration_s: 1.0e+9}]}\n")
    (root / "overflow_scenario.yaml").write_text(
        "scenarios:\n  overflow: {segments: [{hold: 1.0, duration_s: 1.0e+300}]}\n")
    (root / "dt_1e-9.yaml").write_text(_model_text(dt="1.0e-9"))
    (root / "dt_1e-10.yaml").write_text(_model_text(dt="1.0e-10"))
    (root / "units_5.yaml").write_text(_model_text(units="5"))
    (root / "divergent.yaml").write_text(
        _model_text().replace("-10.1900]", "+50.0]"))  # an unstable flexible mode
    order = 100
    (root / "order_100.yaml").write_text(
        f"A: {np.eye(order).tolist()}\nB: {np.ones(order).tolist()}\n"
        f"C: {np.ones((2, order)).tolist()}\ndt: 0.002\n")
    (root / "rate_1e12.yaml").write_text("rfl_plant:\n  ros__parameters:\n    rate_hz: 1.0e+12\n")
    (root / "watchdog_nan.yaml").write_text(
        "rfl_plant:\n  ros__parameters:\n    watchdog_s: .nan\n")
    laughs = ["lol0: &a0 [" + ", ".join(["lol"] * 10) + "]"]
    laughs += [f"lol{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 10)]
    (root / "laughs.yaml").write_text("\n".join(laughs) + "\n")
    (root / "deep.yaml").write_text("scenarios: " + "[" * 100 + "]" * 100 + "\n")
    (root / "big.yaml").write_text("name: big\n" + "# padding\n" * (MAX_YAML_BYTES // 10 + 1))
    _sidecar_copy(root / "big_sidecar", "lqr", lambda side: None)
    _sparse(root / "big_sidecar" / "lqr.json", MAX_JSON_BYTES + 1)
    _sidecar_copy(root / "big_onnx", "lqr", lambda side: None)
    _sparse(root / "big_onnx" / "lqr.onnx", MAX_ONNX_BYTES + 1)
    _sidecar_copy(root / "delay_1e9", "lqr", lambda side: _set_delay(side, "u", 10**9))
    _sidecar_copy(root / "delay_1e6", "lqr", lambda side: _set_delay(side, "u", 10**6))

    def preview_1200(side: dict) -> None:
        for term in side["regressor"]["terms"]:
            if term["delay"] < 0:
                term["delay"] *= 6  # S200's 200-sample preview -> 1200

    _sidecar_copy(root / "preview_1200", "S200", preview_1200)
    (root / "dangling").symlink_to(root / "no_such_folder" / "bag")
    (root / "dangling.npz").symlink_to(root / "no_such_folder" / "o.npz")
    good = subprocess.run([str(RFL), "excite", "--seconds", "4", "--out", str(root / "good_bag")],
                          capture_output=True, text=True, timeout=CASE_TIMEOUT_S)
    assert good.returncode == EXIT_OK, good.stderr
    closed, excitation = _record("closed"), _record("open")
    _bag_from_record(closed, root / "no_position_bag", no_position_at=1000)
    _bag_from_record(excitation, root / "no_position_excitation", no_position_at=1000)
    _bag_from_record(closed, root / "good_closed_bag", no_position_at=None)
    _bag_from_record(excitation, root / "good_excitation", no_position_at=None)
    return root


def _run(case: Case, fx: Path) -> None:
    if not RFL.exists():
        pytest.skip(f"rfl is not installed in {RFL.parent}")
    args = [a.replace("{fx}", str(fx)) for a in case.args.split()]
    start = time.monotonic()
    r = subprocess.run([str(RFL), *args], capture_output=True, text=True,
                       timeout=CASE_TIMEOUT_S)
    elapsed = time.monotonic() - start
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == case.code, (r.returncode, r.stdout, r.stderr)
    if case.code == EXIT_BAD_INPUT:
        lines = [line for line in r.stderr.splitlines() if line.strip()]
        assert lines and lines[-1].startswith("rfl: error: "), r.stderr
        assert case.fragment in lines[-1], lines[-1]
        if not case.args.startswith("hil"):  # hil: its nodes may log their start first
            assert len(lines) == 1, r.stderr
    else:
        assert case.fragment in r.stdout, (r.stdout, r.stderr)
        assert "RuntimeWarning" not in r.stderr, r.stderr
    print(f"{case.name}: exit {r.returncode} in {elapsed:.1f} s")


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fault_case(case: Case, fx: Path) -> None:
    _run(case, fx)


@pytest.mark.parametrize("case", SKIPPED_REFERENCE_CASES,
                         ids=[c.name for c in SKIPPED_REFERENCE_CASES])
def test_analysis_skips_a_reference_without_position(case: Case, fx: Path) -> None:
    _run(case, fx)


@pytest.mark.parametrize("command", ["metrics {fx}/good_closed_bag", "bibo {fx}/good_closed_bag",
                                     "identify --orders 2-4 {fx}/good_excitation"])
def test_the_same_bags_without_the_bad_message_analyse(command: str, fx: Path) -> None:
    """The bags of the cases above, every reference whole: each analysis runs (exit 0)."""
    _run(Case(command, command, EXIT_OK, ""), fx)


def test_the_diverged_record_is_written(fx: Path) -> None:
    """The record of a diverged run is kept (its last samples show the divergence)."""
    path = fx / "diverged.npz"
    if not path.exists():
        _run(next(c for c in CASES if c.name == "sim-diverges"), fx)
    with np.load(path) as data:
        assert data["theta_deg"].size == 10_000
