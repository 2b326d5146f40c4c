"""Every numeric option of every ``rfl`` command has a stated limit, checked before any work:
one ``rfl: error:`` line naming the option, the limit and the value, exit 2
(:mod:`rfl_msgs_tools.cli.limits`, docs/conventions.md, Limits).

The commands run in-process (:func:`rfl_msgs_tools.cli.main.main`); a refused option never
reaches its command, so nothing here starts a graph, a cluster or a simulation.
"""

from __future__ import annotations

import argparse

import pytest

from rfl_msgs_tools.cli import main as cli
from rfl_msgs_tools.cli.limits import LIMITS_KEY, Limit, check_limits
from rfl_plant_sim.common.bounds import MAX_SEED, LimitError, check_seed
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT

#: The numeric options checked by the bounds of their own module instead (the durations:
#: ``bounds.check_duration_s`` and ``bounds.sample_count``, tests/test_fault_cases.py).
CHECKED_ELSEWHERE = {("hil", "duration"), ("sim", "duration"), ("excite", "seconds"),
                     ("robustness", "duration")}


def _commands(parser: argparse.ArgumentParser,
              prefix: str = "") -> dict[str, argparse.ArgumentParser]:
    """``{"hil": parser, "bag play": parser, ...}``: every leaf command of ``parser``."""
    found: dict[str, argparse.ArgumentParser] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found.update(_commands(sub, f"{prefix}{name} "))
    return found or {prefix.strip(): parser}


def test_every_numeric_option_has_a_stated_limit() -> None:
    """Int and float options of every command: a recorded limit, stated in the help."""
    missing = []
    for command, parser in _commands(cli.build_parser()).items():
        limits = parser.get_default(LIMITS_KEY) or {}
        for action in parser._actions:
            if action.type not in (int, float) or (command, action.dest) in CHECKED_ELSEWHERE:
                continue
            if action.dest not in limits:
                missing.append(f"{command} {action.option_strings}")
            else:
                assert f"(limit {limits[action.dest].text()})" in (action.help or ""), action
    assert not missing, missing


@pytest.mark.parametrize(("argv", "fragment"), [
    ("robustness --controllers lqr --monte-carlo 1000000000 --out {tmp}/r",
     "--monte-carlo must be at most 100000"),
    ("campaign --out {tmp}/c --controllers lqr --workers 1000", "--workers must be at most 64"),
    ("robustness --controllers lqr --monte-carlo 10 --workers 65 --out {tmp}/r",
     "--workers must be at most 64"),
    ("hil --external x --external-wait 1e300 --scenario step --out {tmp}/h",
     "--external-wait must be at most 3600 s"),
    ("hil --external x --external-wait nan --scenario step --out {tmp}/h",
     "--external-wait must be a finite number, got nan"),
    ("robustness --controllers lqr --monte-carlo 10 --chunk 0 --out {tmp}/r",
     "--chunk must be at least 1"),
    ("robustness --controllers lqr --monte-carlo 10 --chunk -1 --out {tmp}/r",
     "--chunk must be at least 1"),
    ("hil --controller lqr --scenario step --preview inf --out {tmp}/h",
     "--preview must be a finite number"),
    ("bag play {tmp}/nobag --rate 0", "--rate must be above 0"),
    ("bag play {tmp}/nobag --clock 1e9", "--clock must be at most 1000 Hz"),
    ("train-preview --horizon 10 --data-seconds 1e12", "--data-seconds must be at most 4000 s"),
    ("identify {tmp}/nobag --split 1", "--split must be below 1"),
    ("certificate --controller lqr --saturation 0", "--saturation must be above 0 V"),
    ("train-preview --horizon 10 --hidden 1000000000", "a layer has 1 to 64 units"),
    ("train-preview --horizon 10 --hidden 4,4,4,4,4", "give 1 to 4 layers"),
])
def test_unbounded_inputs_are_refused_before_any_work(argv: str, fragment: str, tmp_path,
                                                       capsys) -> None:
    code = cli.main(argv.replace("{tmp}", str(tmp_path)).split())
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == EXIT_BAD_INPUT, err
    assert len(lines) == 1 and lines[0].startswith("rfl: error: "), err
    assert fragment in lines[0], lines[0]
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("command", ["hil --controller lqr", "sim --controller lqr"])
@pytest.mark.parametrize("seed", [str(2**70), "-1"])
def test_hil_and_sim_agree_on_the_profile_seed(command: str, seed: str, tmp_path,
                                               capsys) -> None:
    """The same range for both commands, from the same bound: a seed out of it is one line."""
    argv = f"{command} --scenario step --profile-seed {seed} --out {tmp_path}/o".split()
    assert cli.main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert err.startswith("rfl: error: --profile-seed must be") , err


def test_the_largest_seed_is_accepted_by_both() -> None:
    assert check_seed("seed", MAX_SEED) == MAX_SEED
    with pytest.raises(LimitError, match="must be in"):
        check_seed("seed", MAX_SEED + 1)


def test_a_namespace_ros_refuses_is_one_line(tmp_path, capsys) -> None:
    """300 characters: ROS's own namespace rules, checked before any node starts."""
    argv = ["hil", "--controller", "lqr", "--scenario", "step", "--namespace",
            "/" + "a" * 300, "--out", str(tmp_path / "h")]
    assert cli.main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("rfl: error: namespace '/aaa") and "refused by ROS" in err[-1], err


def test_a_namespace_whose_service_names_are_too_long_is_refused() -> None:
    """A namespace ROS takes, but under which the live view's services exceed ROS's names."""
    from rfl_msgs_tools.hil.errors import HilError
    from rfl_msgs_tools.hil.namespace import check_namespace

    longest = "/" + "a" * 206  # 207 characters: 247 with /rfl_live_view/get_available_...
    assert check_namespace(longest) == longest
    with pytest.raises(HilError, match=r"\(208 characters\) is refused by ROS: Invalid service"):
        check_namespace(longest + "a")


def test_limit_checks_and_states_its_range() -> None:
    limit = Limit("--x", 0.0, 10.0, "s", low_open=True)
    assert limit.text() == "> 0 to 10 s"
    limit.check(None)
    limit.check(10.0)
    for bad, message in ((0.0, "must be above 0 s"), (10.5, "must be at most 10 s"),
                         (float("inf"), "finite")):
        with pytest.raises(LimitError, match=message):
            limit.check(bad)
    args = argparse.Namespace(x=11.0, **{LIMITS_KEY: {"x": limit}})
    with pytest.raises(LimitError, match="--x must be at most 10 s"):
        check_limits(args)
