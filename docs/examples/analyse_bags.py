#!/usr/bin/env python3
"""Analyse recorded runs from a script with ``rfl_msgs_tools.api`` (docs/scripting.md).

A closed-loop bag gives its tracking metrics, the paper's BIBO verdict and a plot; an
open-loop excitation bag gives the identified plant with the 95 % interval of its flexible
mode. By default the bags are the shipped ones (``bags/lqr_step``,
``bags/identification_prbs_120s``); the results go to OUT (``summary.json`` and
``lqr_step.png``)::

    python3 docs/examples/analyse_bags.py OUT [--closed-loop BAG] [--open-loop BAG]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rfl_msgs_tools import api

BAGS = Path(__file__).resolve().parents[2] / "bags"


def analyse(closed_loop: Path, open_loop: Path, out: Path) -> dict[str, Any]:
    """The summary of both bags (also written to ``out/summary.json``)."""
    out.mkdir(parents=True, exist_ok=True)
    run = api.read_run(closed_loop, require_reference=True)
    metrics = api.run_metrics(run)
    verdict = api.bibo(run)
    api.plot_run(run, out / "lqr_step.png", title=closed_loop.name)

    found = api.identify_run(open_loop, orders=[4], effects=False)
    chosen = found.result.selected
    flex = chosen.uncertainty.quantities["flex_natural_frequency_hz"]

    summary = {
        "closed_loop": {
            "bag": str(closed_loop),
            "samples": run.n_samples,
            "settling_time_s": metrics.settling_time_s,
            "overshoot_pct": metrics.overshoot_pct,
            "iae": metrics.iae,
            "criteria_met": metrics.meets_criteria["all"],
            "bibo_stable": verdict.bibo_stable,
            "bibo_fit_pct": verdict.fit_pct,
        },
        "open_loop": {
            "bag": str(open_loop),
            "order": chosen.n,
            "flex_frequency_hz": flex.value,
            "flex_frequency_95_hz": [flex.low, flex.high],
            "fit_theta_pct": chosen.uncertainty.fit_free_run_pct["theta"].value,
        },
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def main() -> None:
    """Analyse the two bags and write their results to OUT (the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--closed-loop", type=Path, default=BAGS / "lqr_step")
    parser.add_argument("--open-loop", type=Path, default=BAGS / "identification_prbs_120s")
    args = parser.parse_args()
    summary = analyse(args.closed_loop, args.open_loop, args.out)
    closed, opened = summary["closed_loop"], summary["open_loop"]
    print(f"{closed['bag']}: settling {closed['settling_time_s']:.3f} s, overshoot "
          f"{closed['overshoot_pct']:.2f} %, criteria "
          f"{'met' if closed['criteria_met'] else 'not met'}, "
          f"{'BIBO stable' if closed['bibo_stable'] else 'not BIBO stable'}")
    low, high = opened["flex_frequency_95_hz"]
    print(f"{opened['bag']}: order {opened['order']}, flexible mode "
          f"{opened['flex_frequency_hz']:.4f} Hz, 95 % [{low:.4f}, {high:.4f}]")


if __name__ == "__main__":
    main()
