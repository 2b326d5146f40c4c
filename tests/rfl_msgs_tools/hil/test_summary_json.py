"""A run's summary and statistics JSON hold NaN and inf as ``null``: standard JSON, whatever
the run did (a run interrupted before its first sample has no theta RMSE and no wall time).
"""

from __future__ import annotations

import json
import math

from rfl_msgs_tools.cli.output import write_json
from rfl_msgs_tools.hil.summary import HilSummary, write_stats_json


def _interrupted_at_start() -> HilSummary:
    return HilSummary(bag="b", controller="lqr", scenario="step", mode="lockstep", samples=0,
                      wall_s=0.0, sim_s=0.0, theta_rmse_deg=math.nan, late_commands=0,
                      interrupted=True, stats={"plant": {"period_jitter_s": math.inf}})


def _strict(path) -> dict:
    def refuse(token: str) -> None:
        raise AssertionError(f"non-standard JSON number {token}")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_the_summary_of_a_run_interrupted_at_start_is_written(tmp_path) -> None:
    path = tmp_path / "summary.json"
    write_json(str(path), _interrupted_at_start().to_dict())
    data = _strict(path)
    assert data["theta_rmse_deg"] is None and data["real_time_factor"] is None
    assert data["interrupted"] is True and data["samples"] == 0


def test_the_statistics_json_holds_no_nan(tmp_path) -> None:
    path = tmp_path / "stats.json"
    write_stats_json(path, _interrupted_at_start())
    data = _strict(path)
    assert data["real_time_factor"] is None and data["plant"]["period_jitter_s"] is None
