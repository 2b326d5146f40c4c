"""``make demo``: every chosen controller on every scenario through the lock-step graph.

Writes, under the output folder, one bag and one PNG per run (``<controller>/<scenario>/``),
``metrics.json`` and ``metrics.md``, and prints the metrics table.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rfl_msgs_tools.bag_io import read_run
from rfl_msgs_tools.hil import run_hil
from rfl_msgs_tools.metrics import compute_metrics
from rfl_msgs_tools.plots import plot_run
from rfl_reference.scenarios import load_scenarios

__all__ = ["format_table", "run_demo"]

DEFAULT_SCENARIOS = ("step", "variable_periodic_step", "constant_periodic_step")
DT_S = 0.002


def _fmt(value: float | None, digits: int) -> str:
    return "never" if value is None else f"{value:.{digits}f}"


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """Markdown table of RMSE, IAE, ITAE, overshoot, settling time and α range per run."""
    head = (
        "| controller | scenario | RMSE [deg] | IAE | ITAE | overshoot [%] | t_s (2 %) [s] "
        "| e_ss [deg] | α range [deg] | criteria |\n"
        "|---|---|---:|---:|---:|---:|---:|---:|---|---|\n"
    )
    lines = []
    for r in rows:
        m = r["metrics"]
        lines.append(
            f"| {r['controller']} | {r['scenario']} | {m['rmse_deg']:.3f} | {m['iae']:.2f} | "
            f"{m['itae']:.1f} | {m['overshoot_pct']:.2f} | {_fmt(m['settling_time_s'], 3)} | "
            f"{m['ess_deg']:.4f} | [{m['alpha_min_deg']:.2f}, {m['alpha_max_deg']:.2f}] | "
            f"{'met' if m['meets_criteria']['all'] else 'not met'} |"
        )
    return head + "\n".join(lines) + "\n"


def run_demo(
    out: Path,
    controllers: Sequence[str] = ("lqr",),
    scenarios: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """Run the demo campaign into ``out`` (replacing earlier demo runs there)."""
    scenarios = list(scenarios or DEFAULT_SCENARIOS)
    known = load_scenarios()
    rows = []
    for controller in controllers:
        for scenario in scenarios:
            run_dir = out / controller / scenario
            if run_dir.exists():
                shutil.rmtree(run_dir)
            run_dir.mkdir(parents=True)
            bag = run_dir / "bag"
            summary = run_hil(controller, scenario, "lockstep", bag)
            print(summary.line(), flush=True)
            record = read_run(bag, require_reference=True)
            metrics = compute_metrics(
                record.t_s, record.theta_deg, record.alpha_deg, record.ref_deg, DT_S
            )
            png = plot_run(
                record,
                run_dir / f"{controller}_{scenario}.png",
                title=f"{controller} — {known[scenario].description}",
            )
            rows.append(
                {
                    "controller": controller,
                    "scenario": scenario,
                    "bag": str(bag),
                    "plot": str(png),
                    "summary": summary.to_dict(),
                    "metrics": metrics.to_dict(),
                }
            )
    table = format_table(rows)
    (out / "metrics.md").write_text(table)
    (out / "metrics.json").write_text(json.dumps(rows, indent=2, allow_nan=False) + "\n")
    print()
    print(table)
    print(f"bags, plots and tables under {out}/")
    return rows
