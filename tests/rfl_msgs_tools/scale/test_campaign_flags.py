"""``rfl campaign --workers N | --scheduler ADDRESS``: parsed, exclusive, checked before any run."""

from __future__ import annotations

from pathlib import Path

import pytest

from rfl_msgs_tools.cli.main import build_parser, main
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT


def test_the_flags_parse_and_default_to_the_serial_campaign() -> None:
    parser = build_parser()
    base = ["campaign", "--controllers", "lqr", "--out", "x"]
    args = parser.parse_args(base)
    assert args.workers is None and args.scheduler is None
    assert parser.parse_args([*base, "--workers", "2"]).workers == 2
    assert parser.parse_args([*base, "--scheduler", "tcp://h:8786"]).scheduler == "tcp://h:8786"
    with pytest.raises(SystemExit):
        parser.parse_args([*base, "--workers", "2", "--scheduler", "tcp://h:8786"])


def test_zero_workers_is_one_line_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "campaign"
    code = main(["campaign", "--controllers", "lqr", "--scenarios", "step", "--out", str(out),
                 "--workers", "0"])
    assert code == EXIT_BAD_INPUT and not out.exists()
    err = capsys.readouterr().err
    assert err == "rfl: error: --workers must be at least 1 (docs/conventions.md, Limits), got 0\n"


def test_an_unknown_scenario_fails_before_any_task_starts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["campaign", "--controllers", "lqr", "--scenarios", "no_such_scenario",
                 "--out", str(tmp_path / "c"), "--workers", "2"])
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("rfl: error: ") and "no_such_scenario" in err and "task" not in err
