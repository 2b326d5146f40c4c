"""Every `rfl` command turns bad input into one line naming the file or field,
exit code 2, no traceback (``--debug`` shows it).

The main cases (``identify``/``bibo`` on a missing path and on a truncated bag, ``hil``
with an unknown scenario or a missing model) run `rfl` as a process; the rest call
:func:`rfl_msgs_tools.cli.main.main` in-process, which is the same code minus the interpreter start.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rfl_inverse_controller.policy.exported import models_dir
from rfl_msgs_tools.bag import record_to_bag, write_messages
from rfl_msgs_tools.cli import bag as cli_bag
from rfl_msgs_tools.cli import main as cli
from rfl_plant_sim.common.errors import RflError, RunFaultError
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT, EXIT_FAULT
from rfl_plant_sim.common.records import RunRecord

RFL = [sys.executable, "-m", "rfl_msgs_tools.cli.main"]


def rfl(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*RFL, *args], capture_output=True, text=True, timeout=180)


def assert_clean_error(result: subprocess.CompletedProcess[str], *needles: str) -> str:
    assert result.returncode == EXIT_BAD_INPUT, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("rfl: error: "), result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def main_error(capsys, *argv: str) -> str:
    """Run cli.main in-process; assert exit 2 with exactly one ``rfl: error:`` line."""
    code = cli.main(list(argv))
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT, err
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert "Traceback" not in err
    assert lines and lines[-1].startswith("rfl: error: "), err
    return lines[-1]


def _closed_loop_record(n: int = 3000) -> RunRecord:
    t = 0.002 * np.arange(n)
    ref = np.where(t >= 1.0, 20.0, 0.0)
    theta = 20.0 * (1 - np.exp(-np.maximum(t - 1.0, 0) / 0.3))
    zeros = np.zeros(n)
    return RunRecord(t, theta, zeros, zeros, zeros, zeros, zeros, ref)


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    good = record_to_bag(_closed_loop_record(10_000), root / "good")  # 3 MiB: 3 chunks
    truncated = root / "truncated"
    shutil.copytree(good, truncated)
    mcap = next(truncated.glob("*.mcap"))
    with mcap.open("r+b") as fh:
        fh.truncate(mcap.stat().st_size // 2)
    killed = root / "killed"  # what a SIGKILL'd writer leaves: no metadata.yaml, no footer
    shutil.copytree(good, killed)
    (killed / "metadata.yaml").unlink()
    mcap = next(killed.glob("*.mcap"))
    with mcap.open("r+b") as fh:
        fh.truncate(int(mcap.stat().st_size * 0.9))
    from rosbags.typesys import Stores, get_typestore

    Float64 = get_typestore(Stores.ROS2_KILTED).types["std_msgs/msg/Float64"]
    volts_only = write_messages(root / "volts_only",
                                [("/rfl/voltage", k * 2_000_000, Float64(data=1.0))
                                 for k in range(10)])
    wrong_type = write_messages(root / "wrong_type",
                                [("/rfl/joint_states", k * 2_000_000, Float64(data=1.0))
                                 for k in range(10)],
                                topics={"/rfl/joint_states": "std_msgs/msg/Float64"})
    return {"good": good, "truncated": truncated, "killed": killed,
            "volts_only": volts_only, "wrong_type": wrong_type}


# -- the main cases, as processes -----------------------------------------------------------
@pytest.mark.parametrize("command", ["identify", "bibo"])
def test_analysis_on_a_missing_path(tmp_path, command: str) -> None:
    missing = tmp_path / "no_such_bag"
    assert_clean_error(rfl(command, str(missing)), str(missing), "bag not found")


@pytest.mark.parametrize("command", ["identify", "bibo"])
def test_analysis_on_a_truncated_bag(bags, command: str) -> None:
    line = assert_clean_error(rfl(command, str(bags["truncated"])), str(bags["truncated"]))
    assert "not a readable rosbag2 bag" in line and "rfl bag repair" in line


def test_hil_with_an_unknown_scenario(tmp_path) -> None:
    r = rfl("hil", "--controller", "lqr", "--scenario", "no_such_scenario",
            "--out", str(tmp_path / "bag"))
    assert_clean_error(r, "unknown scenario 'no_such_scenario'")
    assert not (tmp_path / "bag").exists()


def test_hil_with_a_missing_model_file(tmp_path) -> None:
    model = tmp_path / "missing_model.yaml"
    r = rfl("hil", "--controller", "lqr", "--scenario", "step", "--model", str(model),
            "--out", str(tmp_path / "bag"))
    assert_clean_error(r, str(model), "model file not found")
    assert not (tmp_path / "bag").exists()


def test_debug_shows_the_traceback(bags) -> None:
    r = rfl("--debug", "identify", str(bags["truncated"]))
    assert r.returncode != 0 and "Traceback" in r.stderr and "BagError" in r.stderr


# -- the other bad inputs, in-process -------------------------------------------------------
@pytest.mark.parametrize("command", [["identify"], ["bibo"], ["metrics"], ["bag", "info"]])
def test_killed_bag_points_to_repair(capsys, bags, command: list[str]) -> None:
    line = main_error(capsys, *command, str(bags["killed"]))
    assert str(bags["killed"]) in line and "rfl bag repair" in line


def test_repair_recovers_the_truncated_bag(capsys, bags, tmp_path) -> None:
    out = tmp_path / "repaired"
    assert cli.main(["bag", "repair", str(bags["killed"]), "--out", str(out)]) == 0
    assert "recovered" in capsys.readouterr().out
    from rfl_msgs_tools.bag import bag_info

    count = bag_info(out).topics["/rfl/joint_states"]["count"]
    assert 5_000 <= count < 10_000  # the finished chunks before the cut
    line = main_error(capsys, "bag", "repair", str(tmp_path / "nothing"))
    assert "no MCAP file to repair" in line


@pytest.mark.parametrize(
    ("command", "bag", "needle"),
    [
        (["identify"], "volts_only", "no topic /rfl/joint_states"),
        (["bibo"], "volts_only", "no topic /rfl/joint_states"),
        (["identify"], "wrong_type", "has type std_msgs/msg/Float64, expected"),
        (["metrics"], "wrong_type", "has type std_msgs/msg/Float64, expected"),
    ],
)
def test_foreign_bags_name_the_topic(capsys, bags, command, bag, needle) -> None:
    line = main_error(capsys, *command, str(bags[bag]))
    assert str(bags[bag]) in line and needle in line


def test_bibo_needs_a_reference(capsys, tmp_path) -> None:
    record = _closed_loop_record()
    no_ref = RunRecord(record.t_s, record.theta_deg, *([np.zeros(record.n_samples)] * 5),
                       np.full(record.n_samples, np.nan))
    bag = record_to_bag(no_ref, tmp_path / "open_loop")
    assert "no topic /rfl/reference" in main_error(capsys, "bibo", str(bag))


def test_hil_bad_files(capsys, tmp_path) -> None:
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("a: [unclosed\n")
    out = str(tmp_path / "bag")
    base = ["hil", "--controller", "lqr", "--scenario", "step", "--out", out]
    assert str(bad_yaml) in main_error(capsys, *base, "--params", str(bad_yaml))
    assert str(bad_yaml) in main_error(capsys, *base, "--scenarios-file", str(bad_yaml))
    assert str(bad_yaml) in main_error(capsys, *base, "--model", str(bad_yaml))
    missing = tmp_path / "nothing.yaml"
    assert "parameter file not found" in main_error(capsys, *base, "--params", str(missing))
    bad_json = tmp_path / "ctrl.json"
    bad_json.write_text('{"format": ')
    line = main_error(capsys, "hil", "--controller", str(bad_json), "--scenario", "step",
                      "--out", out)
    assert str(bad_json) in line and "not valid JSON" in line
    side = json.loads((models_dir() / "lqr.json").read_text())
    del side["regressor"]
    (tmp_path / "lqr.json").write_text(json.dumps(side))
    line = main_error(capsys, "sim", "--controller", str(tmp_path / "lqr.json"),
                      "--scenario", "step", "--out", str(tmp_path / "x.npz"))
    assert "missing field 'regressor'" in line


def test_unknown_names(capsys, tmp_path) -> None:
    assert "unknown controller 'C99'" in main_error(
        capsys, "sim", "--controller", "C99", "--scenario", "step", "--out", str(tmp_path / "x"))
    assert "unknown architecture 'C9'" in main_error(
        capsys, "train", "--arch", "C9", "--out", str(tmp_path / "m"))


@pytest.mark.graph
def test_hil_parameter_file_typos_are_named(capfd, tmp_path) -> None:
    capsys = capfd  # rclpy's logging needs real file descriptors
    params = tmp_path / "params.yaml"
    params.write_text("rfl_plant:\n  ros__parameters:\n    watchdog_sec: 0.1\n")
    base = ["hil", "--controller", "lqr", "--scenario", "step", "--duration", "0.1",
            "--params", str(params)]
    line = main_error(capsys, *base, "--out", str(tmp_path / "b1"))
    assert str(params) in line and "node 'rfl_plant' has no parameter 'watchdog_sec'" in line
    params.write_text("rfl_plnt:\n  ros__parameters:\n    watchdog_s: 0.1\n")
    line = main_error(capsys, *base, "--out", str(tmp_path / "b2"))
    assert "unknown node 'rfl_plnt'" in line
    params.write_text("rfl_plant:\n  ros__parameters:\n    safe_voltage_v: fast\n")
    line = main_error(capsys, *base, "--out", str(tmp_path / "b3"))
    assert "safe_voltage_v" in line


@pytest.mark.parametrize("error", [TypeError, ValueError, KeyError, RuntimeError])
def test_a_bug_is_an_internal_error_not_bad_input(capsys, monkeypatch, error) -> None:
    """Only the packages' own errors (and the OS's) are the user's mistake; a ``KeyError`` or a
    ``ValueError`` from inside is a bug and says so (exit 1, one line).
    """
    def boom(_args) -> int:
        raise error("something nobody validated")

    monkeypatch.setattr(cli_bag, "_cmd_info", boom)
    code = cli.main(["bag", "info", "x"])
    err = capsys.readouterr().err
    assert code == EXIT_FAULT and "Traceback" not in err
    text = str(error("something nobody validated"))
    assert err.strip() == (f"rfl: internal error: {error.__name__}: {text} "
                           "(a bug in rfl; rerun with --debug for the traceback)")


@pytest.mark.parametrize("error, code", [(RflError, EXIT_BAD_INPUT),
                                         (FileNotFoundError, EXIT_BAD_INPUT),
                                         (RunFaultError, EXIT_FAULT)])
def test_the_packages_own_errors_and_the_os_are_one_line(capsys, monkeypatch, error,
                                                          code) -> None:
    def boom(_args) -> int:
        raise error("x.yaml: field k is missing")

    monkeypatch.setattr(cli_bag, "_cmd_info", boom)
    assert cli.main(["bag", "info", "x"]) == code
    assert capsys.readouterr().err.strip() == "rfl: error: x.yaml: field k is missing"


@pytest.mark.parametrize("flags, needle", [
    (["--confidence", "1.5"], "--confidence must be below 1 (docs/conventions.md, Limits), "
                              "got 1.5"),
    (["--profile-out", "p.yaml", "--profile-confidence", "0"],
     "--profile-confidence must be above 0 (docs/conventions.md, Limits), got 0"),
])
def test_identify_bad_confidence_is_one_line(bags, capsys, flags, needle) -> None:
    assert needle in main_error(capsys, "identify", str(bags["good"]), *flags)


def test_excite_profile_with_noise_is_one_line(tmp_path, capsys) -> None:
    err = main_error(capsys, "excite", "--profile", "realistic", "--noise-deg", "0.1",
                     "--out", str(tmp_path / "b"))
    assert "--noise-deg: the noise of a --profile plant is its sensors'" in err


@pytest.mark.parametrize("text, needle", [
    ('{"runs": [{"x": 1}], "paper": {}}', "unexpected content (KeyError: 'controller')"),
    ('{"runs": 5, "paper": 1}', "unexpected content (TypeError"),
    ('[1, 2]', "expected a JSON object"),
    ('{"runs": [', "not valid JSON (line 1)"),
])
def test_a_malformed_campaign_json_is_bad_input_naming_the_file(capsys, tmp_path, text,
                                                                 needle) -> None:
    (tmp_path / "campaign.json").write_text(text)
    line = main_error(capsys, "report", str(tmp_path))
    assert line.startswith(f"rfl: error: {tmp_path / 'campaign.json'}: ") and needle in line
