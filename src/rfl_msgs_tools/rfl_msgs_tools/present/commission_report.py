"""The report page of ``rfl commission``: ``DIR/report.html`` with its PNG figures.

What was identified (the selected order's intervals), the controller's distributions over the
identified profile (the Monte-Carlo's tables and box plots, :func:`monte_carlo_html`), the
verdict against the paper's criteria (15)-(17) and the goals, and the LP settling bound of the
identified plant beside the controller's settling times (``DIR/settling_vs_bound.png``).
"""

from __future__ import annotations

import html
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rfl_msgs_tools.present.html import image_html, table_html
from rfl_msgs_tools.present.monte_carlo_report import monte_carlo_html
from rfl_msgs_tools.present.report import STYLE
from rfl_msgs_tools.present.tables import Table
from rfl_plant_sim.common.files import write_atomic

__all__ = ["REPORT_FILE", "plot_settling_vs_bound", "write_report"]

REPORT_FILE = "report.html"
FIGURE_FILE = "settling_vs_bound.png"


def _num(x: Any, digits: int = 3) -> str:
    return "n/a" if x is None else f"{float(x):.{digits}f}"


def _yes(b: Any) -> str:
    return "yes" if b else "NO"


def identification_table(data: Mapping[str, Any]) -> Table:
    """The selected order's quantities: value, std, interval."""
    ident = data["identification"]
    sel = next(o for o in ident["orders"] if o["n"] == ident["selected_order"])
    unc = sel["uncertainty"]
    rows = tuple((k, _num(q["value"], 5), _num(q["std"], 5), _num(q["low"], 5),
                  _num(q["high"], 5), q["unit"]) for k, q in unc["quantities"].items())
    rows += tuple((f"free-run fit {k}", _num(q["value"], 2), _num(q["std"], 2), _num(q["low"], 2),
                   _num(q["high"], 2), "%") for k, q in unc["fit_free_run_pct"].items())
    pct = f"{100 * unc['confidence']:g} %"
    return Table(f"Identified model, order {ident['selected_order']} ({pct} intervals)",
                 ("quantity", "value", "std", f"{pct} low", f"{pct} high", "unit"), rows,
                 note=str(ident.get("selection_reason", "")))


def verdict_table(data: Mapping[str, Any]) -> Table:
    """The verdict's lines: what is judged, on which plant, the value, met or not."""
    v = data["verdict"]
    nom = v["identified_plant"]
    prof = v["profile"]
    pred = v["predicted_slowest_plateau_s"]
    rows = [(f"criteria (15)-(17) on {s}", "identified plant", "", _yes(ok))
            for s, ok in nom["criteria"].items()]
    rows += [
        ("every plateau within 2.5 s and 5 % overshoot", "identified plant",
         f"slowest {_num(nom['slowest_plateau_s'])} s", _yes(nom["plateaus_in_goal"])),
        ("slowest plateau within 10 % of the LP bound", "identified plant",
         f"{_num(nom['slowest_bounded_plateau_s'])} s vs {_num(nom['lp_bound_slowest_s'])} s "
          f"({', '.join(nom['lp_scenarios']) or 'no scenario bounded'})",
         "not compared" if nom["within_lp_margin"] is None else _yes(nom["within_lp_margin"])),
        ("criteria on every plant", "profile (Monte-Carlo)",
         ", ".join(f"{s} {100 * r:.1f} %" for s, r in prof["pass_rate"].items()),
         _yes(prof["criteria_on_every_plant"])),
        ("robust goal on 99 % of plants", "profile (Monte-Carlo)",
         f"worst scenario {100 * prof['worst_scenario_goal_fraction']:.1f} %",
         _yes(prof["robust_goal_met"])),
        ("locally stable (certificate)", "identified plant", "", _yes(v["certificate_stable"])),
        ("predicted slowest plateau 1 / 50 / 99 %", "profile (Monte-Carlo)",
         f"{_num(pred['p1'])} / {_num(pred['p50'])} / {_num(pred['p99'])} s", ""),
    ]
    return Table(f"Verdict: {'met' if v['met'] else 'not met'}",
                 ("what", "on", "value", "met"), tuple(rows))


def bound_table(data: Mapping[str, Any]) -> Table:
    """Per plateau: the step, the controller's settling time, the LP bound."""
    rows = []
    for name, bounds in data["lp_bound"]["plateaus"].items():
        steps = data["nominal_runs"][name]["steps"]
        for i, (b, s) in enumerate(zip(bounds, steps)):
            rows.append((name, str(i + 1), f"{b['step'][0]:g} -> {b['step'][1]:g}",
                         _num(s["settling_time_s"]), _num(b["lower_bound_s"]),
                         _num(s["overshoot_pct"], 2)))
    return Table("Settling time on the identified plant beside the LP bound "
                 f"({data['lp_bound']['preview_samples']} samples of preview)",
                 ("scenario", "plateau", "step (deg)", "settling (s)", "LP bound (s)",
                  "overshoot (%)"), tuple(rows),
                 note="The LP bound: no controller with |u| <= 10 V and this preview settles "
                      "the plateau faster on the identified plant.")


def plot_settling_vs_bound(data: Mapping[str, Any], path: Path) -> Path:
    """Bar pairs per plateau: the controller's settling time and the LP bound, s."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels, achieved, bound = [], [], []
    for name, bounds in data["lp_bound"]["plateaus"].items():
        for i, (b, s) in enumerate(zip(bounds, data["nominal_runs"][name]["steps"])):
            labels.append(f"{name[:8]} {i + 1}")
            achieved.append(float("nan") if s["settling_time_s"] is None
                            else s["settling_time_s"])
            bound.append(float("nan") if b["lower_bound_s"] is None else b["lower_bound_s"])
    fig, ax = plt.subplots(figsize=(max(6.0, 0.35 * len(labels)), 3.5))
    x = range(len(labels))
    ax.bar([i - 0.2 for i in x], achieved, 0.4, label="controller")
    ax.bar([i + 0.2 for i in x], bound, 0.4, label="LP bound")
    ax.axhline(2.5, color="k", lw=0.8, ls="--", label="2.5 s")
    ax.set_xticks(list(x), labels, rotation=70, fontsize=7)
    ax.set_ylabel("settling time (s)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_report(data: Mapping[str, Any], out_dir: str | Path, plots: bool = True) -> Path:
    """Write ``DIR/report.html`` (and its figure) from the commission record ``data``."""
    out = Path(out_dir)
    c = data["controller"]
    ex = data["bags"]["excitation"]
    log = out / f"{c['name']}.log.jsonl"
    ran = f", {len(log.read_text().splitlines())} run" if log.is_file() else ""
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>RFL-HIL commissioning"
        f"</title><style>{STYLE}</style></head><body>",
        f"<h1>Commissioning: {html.escape(c['name'])}</h1>",
        f"<p>Identified from <code>{html.escape(ex['bag'])}</code> ({ex['seconds']:.1f} s of "
        f"open loop); trained over the identified profile <code>{html.escape(data['profile'])}"
        f"</code> from the weights of {html.escape(c['warm_start_from'])} "
        f"({c['rounds_planned']} round(s) planned{ran} in a budget of {data['budget_min']:g} min, "
        f"{data['wall_s']:.0f} s in all). Run it with <code>rfl hil --controller "
        f"DIR/{html.escape(c['sidecar'])}</code>.</p>",
        "<h2>Verdict</h2>", table_html(verdict_table(data)),
        "<h2>What was identified</h2>", table_html(identification_table(data)),
    ]
    effects = data["identification"].get("effects")
    if effects:  # the sensors and the actuator, from the same bag
        parts.append("<p>Sensors and actuator, from the same bag:</p><ul>"
                     + "".join(f"<li>{html.escape(line)}</li>" for line in effects["lines"])
                     + "</ul>")
    for v in data["bags"]["validation"]:
        parts.append(f"<p>Validation on <code>{html.escape(v['bag'])}</code>: free-run fit "
                     f"theta {v['fit_free_run_pct']['theta']:.2f} %, alpha "
                     f"{v['fit_free_run_pct']['alpha']:.2f} %.</p>")
    parts += ["<h2>LP settling bound beside the controller</h2>",
              table_html(bound_table(data))]
    if plots:
        png = plot_settling_vs_bound(data, out / FIGURE_FILE)
        parts.append(image_html(png.read_bytes(), "settling time vs LP bound"))
    parts += ["<h2>The controller over the identified profile</h2>",
              monte_carlo_html(out / data["monte_carlo"]["file"], out),
              f"<h2>Certificate</h2><p>{html.escape(data['certificate']['summary'])}</p>",
              "</body></html>"]
    path = out / REPORT_FILE
    write_atomic(path, "\n".join(parts) + "\n")
    return path
