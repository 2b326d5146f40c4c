"""``make demo``: the campaign over the shipped default controllers with their evaluation over
uncertain plants, the robustness sweeps of the same controllers, and the HTML report of all.

The defaults are ``lqr``, the paper's ``C5`` and the working neural controllers shipped;
names that are not shipped are skipped with a note.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from rfl_inverse_controller.policy.exported import models_dir
from rfl_msgs_tools.analysis.robustness import run_robustness
from rfl_msgs_tools.analysis.robustness.monte_carlo import local_workers
from rfl_msgs_tools.campaign.campaign import run_campaign
from rfl_msgs_tools.present.report import render_report
from rfl_msgs_tools.present.robustness_report import write_robustness
from rfl_reference.scenarios import PAPER_SCENARIOS

__all__ = ["DEFAULT_CONTROLLERS", "run_demo"]

#: What `make demo` runs: the baseline, the paper's selected model, the working neural ones
#: (the fastest nominally, S200, and the robust one, R200).
DEFAULT_CONTROLLERS = ("lqr", "C5", "P50", "S200", "R200")


def run_demo(
    out: Path,
    controllers: Sequence[str] | None = None,
    scenarios: Sequence[str] | None = None,
    monte_carlo: int | None = None,
    profile: str = "uncertain",
    seed: int = 0,
    workers: int | None = None,
) -> Path:
    """Run the campaign (with the robust evaluation over ``monte_carlo`` plants of
    ``profile``) and the report into ``out``; returns the report path.

    The campaign's graph runs and Monte-Carlo go on a local cluster of ``workers`` processes
    (None: one per core this process may run on, or none, the runs one after the other here,
    on one core). Lock-step runs give the same numbers either way.
    """
    wanted = list(controllers or DEFAULT_CONTROLLERS)
    shipped = {p.stem for p in models_dir().glob("*.json")}
    chosen = [c for c in wanted if c in shipped or Path(c).suffix == ".json"]
    for missing in sorted(set(wanted) - set(chosen)):
        print(f"demo: controller {missing} is not shipped; skipped")
    scenarios = list(scenarios or PAPER_SCENARIOS)
    run_campaign(out, chosen, scenarios, monte_carlo=monte_carlo, profile=profile, seed=seed,
                 workers=workers or local_workers(len(chosen) * len(scenarios)))
    print()
    print((out / "tables.md").read_text())
    print("robustness sweeps of the same controllers on the step (offline, same code):")
    write_robustness(run_robustness(chosen), out / "robustness")
    report = render_report(out)
    print(f"bags, figures and tables under {out}/; report: {report}")
    return report
