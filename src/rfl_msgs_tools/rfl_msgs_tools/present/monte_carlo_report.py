"""A robust evaluation as files: ``monte_carlo.json``, ``monte_carlo.md`` and box plots.

The record is :func:`rfl_msgs_tools.analysis.robustness.evaluation.evaluate_robustness`'s; the
tables are :class:`~rfl_msgs_tools.present.tables.Table` objects, so the campaign report renders
the same ones in HTML.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from rfl_msgs_tools.present.html import ReportError, image_html, read_figure, table_html
from rfl_msgs_tools.present.markdown import table_markdown
from rfl_msgs_tools.present.plots import pyplot, save_figure
from rfl_msgs_tools.present.tables import MISSING, Table, acceptance_text, format_number
from rfl_plant_sim.common.files import content_of, read_json_file, write_atomic
from rfl_reference.tracking.criteria import ACCEPTANCE, ROBUST_GOAL

__all__ = ["monte_carlo_html", "monte_carlo_markdown", "monte_carlo_tables",
           "plot_monte_carlo", "write_monte_carlo"]

#: Per-plant quantities of the box plots: the key of ``per_plant`` and the axis label.
PANELS = (("settling_time_s", "slowest plateau t_s ±2 % [s]"),
          ("overshoot_pct", "largest overshoot [%]"),
          ("ess_abs_deg", "largest |e_ss| [°]"),
          ("alpha_peak_deg", "|α| peak [°]"))
# dashed limit lines of the panels
_LIMITS = {"settling_time_s": ROBUST_GOAL["settling_time_s"],
           "overshoot_pct": ROBUST_GOAL["overshoot_pct"],
           "ess_abs_deg": ACCEPTANCE["ess_deg"], "alpha_peak_deg": ACCEPTANCE["alpha_peak_deg"]}


def _pct(x: float | None) -> str:
    return MISSING if x is None else f"{100.0 * x:.1f} %"


def _spread(d: dict[str, float | None], digits: int) -> str:
    """``median / p95 / worst``; an unsettled worst reads "never"."""
    def cell(x: float | None) -> str:
        return "never" if x is None and d["median"] is not None else format_number(x, digits)

    return f"{cell(d['median'])} / {cell(d['p95'])} / {cell(d['worst'])}"


def monte_carlo_tables(record: dict[str, Any]) -> list[Table]:
    """The tables of ``monte_carlo.md`` (and of the report's robust section)."""
    name = record["profile"]["name"]
    head = f"{record['plants']} plants of `{name}` + {record['corners']} corners, seed " \
           f"{record['seed']}"
    rows = []
    for c, s in record["controllers"].items():
        for scen, d in s["scenarios"].items():
            p = d["plateaus"]
            rows.append((c, scen, _pct(d["criteria_pass_rate"]), _pct(d["robust_goal_fraction"]),
                         _spread(p["settling_time_s"], 2), _spread(p["overshoot_pct"], 2),
                         format_number(p["ess_abs_deg"]["worst"], 3),
                         format_number(d["alpha_peak_deg"]["worst"], 2),
                         format_number(d["iae"]["median"], 1)))
    dist = Table(
        f"Monte-Carlo: {head}",
        ("controller", "scenario", "criteria met", "in robust goal", "t_s [s] med / p95 / worst",
         "overshoot [%] med / p95 / worst", "|e_ss| worst [°]", "|α| peak worst [°]",
         "IAE median"),
        tuple(rows),
        note=(f"Over every plateau of every plant. Criteria (15)-(17): {acceptance_text()}. "
              f"In robust goal: every plateau of the plant settles (±2 %) within "
              f"{ROBUST_GOAL['settling_time_s']:g} s with overshoot ≤ "
              f"{ROBUST_GOAL['overshoot_pct']:g} %. \"never\": a plateau that does not settle."))
    goal_rows = []
    for c, s in record["controllers"].items():
        g, m = s["robust_goal"], s["nominal_margins"]
        pc = m["python_control"]
        goal_rows.append((
            c, "yes" if g["criteria_on_every_plant"] else "no",
            _pct(g["worst_scenario_fraction"]), "**met**" if g["met"] else "missed",
            f"{format_number(m['gain_margin_db'], 2)} / {format_number(pc['gain_margin_db'], 2)}",
            f"{format_number(m['phase_margin_deg'], 1)} / "
            f"{format_number(pc['phase_margin_deg'], 1)}",
            "met" if m["meets_goal"] else "missed",
            MISSING if s["iae_median_not_above_lqr"] is None
            else ("yes" if s["iae_median_not_above_lqr"] else "no")))
    goal = Table(
        "Robust goal and nominal margins",
        ("controller", "criteria on every plant", "plants in robust goal (worst scenario)",
         f"≥ {100 * ROBUST_GOAL['plant_fraction']:g} %", "GM [dB] ours / python-control",
         "PM [°] ours / python-control", f"GM ≥ {record['margin_goal']['gain_margin_db']:g} dB, "
         f"PM ≥ {record['margin_goal']['phase_margin_deg']:g}°", "median IAE ≤ LQR's"),
        tuple(goal_rows),
        note=("Margins of the loop broken at the plant input, linearised at rest on 20°; "
              "python-control's stability_margins on the same state-space loop, its "
              "unconfirmed crossings left out (docs/robustness.md)."))
    corner_rows = []
    for c, s in record["controllers"].items():
        certs = [r for r in s.get("corner_certificates", []) if "error" not in r]
        if not certs:
            continue
        gms = [r["gain_margin_db"] for r in certs if r["gain_margin_db"] is not None]
        pms = [r["phase_margin_deg"] for r in certs if r["phase_margin_deg"] is not None]
        corner_rows.append((c, f"{sum(r['stable'] for r in certs)}/{len(certs)}",
                            f"{max(r['spectral_radius'] for r in certs):.6f}",
                            format_number(min(gms) if gms else None, 2),
                            format_number(min(pms) if pms else None, 1)))
    tables = [dist, goal]
    if corner_rows:
        tables.append(Table("Local certificate at the corners of the profile",
                            ("controller", "locally stable", "worst ρ", "smallest GM [dB]",
                             "smallest PM [°]"), tuple(corner_rows),
                            note="Each corner's model and input delay, linearised at rest on "
                                 "20°; margins over the stable corners."))
    worst_rows = []
    for c, s in record["controllers"].items():
        w = s["worst_plant"]
        values = ", ".join(f"{k.split('.')[-1]} {v:.4g}" for k, v in _drawn(w["profile"]).items())
        worst_rows.append((c, str(w["index"]) + (" (corner)" if w["corner"] else ""),
                           "never" if w["slowest_plateau_s"] is None
                           else f"{w['slowest_plateau_s']:.3f}", values,
                           f"`{w['replay']}`" if w["replay"] else "its profile in the JSON"))
    tables.append(Table("Worst plant per controller (slowest plateau over the scenarios)",
                        ("controller", "plant", "slowest plateau [s]", "drawn values",
                         "replay with rfl hil / rfl sim"), tuple(worst_rows)))
    return tables


def _drawn(profile: dict[str, Any]) -> dict[str, float]:
    """The fields of a concrete profile that differ from the nominal plant."""
    neutral = {"flex_frequency_scale": 1.0, "flex_damping_scale": 1.0, "input_gain_scale": 1.0,
               "input_delay_samples": 0}
    fields = [*profile.get("model", {}).items(), *profile.get("actuator", {}).items()]
    return {k: float(v) for k, v in fields if k in neutral and v != neutral[k]}


def monte_carlo_markdown(record: dict[str, Any], figures: dict[str, str]) -> str:
    """``monte_carlo.md``: the tables, then the box plots."""
    parts = ["# Robust evaluation over a plant profile", "",
             "Controllers are fixed; the plants are drawn from the profile "
             f"`{record['profile']['name']}` (docs/profiles.md).", ""]
    parts += [table_markdown(t, 2) for t in monte_carlo_tables(record)]
    for scenario, png in figures.items():
        parts += [f"![{scenario}]({png})", ""]
    return "\n".join(parts) + "\n"


def plot_monte_carlo(record: dict[str, Any], out_dir: str | Path) -> dict[str, Path]:
    """One PNG of box plots per scenario (a box per controller in each panel)."""
    plt = pyplot()
    out_dir = Path(out_dir)
    names = list(record["controllers"])
    paths = {}
    for scenario in record["scenarios"]:
        fig, axes = plt.subplots(1, len(PANELS), figsize=(4.0 * len(PANELS), 4.2))
        for ax, (key, label) in zip(axes, PANELS):
            data, never = [], []
            for c in names:
                raw = record["controllers"][c]["scenarios"][scenario]["per_plant"][key]
                v = np.array([np.nan if x is None else x for x in raw], dtype=np.float64)
                never.append(int(np.sum(~np.isfinite(v))))
                data.append(v[np.isfinite(v)])
            ax.boxplot(data, whis=(0, 99), showfliers=True, flierprops={"markersize": 2})
            ax.set_xticks(range(1, len(names) + 1), names, rotation=30)
            ax.set_ylabel(label)
            if key in _LIMITS:
                ax.axhline(_LIMITS[key], color="k", ls="--", lw=0.8)
            for i, n in enumerate(never):
                if n:
                    ax.annotate(f"{n} never", (i + 1, 1.0), xycoords=("data", "axes fraction"),
                                ha="center", va="top", color="red", fontsize=8)
            ax.grid(alpha=0.3)
        fig.suptitle(f"{scenario}: {record['plants']} plants of {record['profile']['name']} "
                     f"+ {record['corners']} corners (whiskers: 0-99 %)")
        paths[scenario] = save_figure(fig, out_dir / f"monte_carlo_{scenario}.png")
    return paths


def write_monte_carlo(record: dict[str, Any], out_dir: str | Path,
                      plots: bool = True) -> dict[str, Path]:
    """Write ``monte_carlo.json``, ``monte_carlo.md`` and (``plots``) the PNGs into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = {s: p.name for s, p in plot_monte_carlo(record, out_dir).items()} if plots else {}
    data = {**record, "figures": figures}
    write_atomic(out_dir / "monte_carlo.json",
                 json.dumps(data, indent=1, allow_nan=False) + "\n")
    write_atomic(out_dir / "monte_carlo.md", monte_carlo_markdown(record, figures))
    return {"json": out_dir / "monte_carlo.json", "markdown": out_dir / "monte_carlo.md",
            **{s: out_dir / f for s, f in figures.items()}}


def monte_carlo_html(path: str | Path, root: str | Path) -> str:
    """HTML body of the report's robust section: the tables and the box plots inline.

    Figures must lie inside ``root`` (the campaign folder), as every report figure.
    """
    path = Path(path)
    record = read_json_file(path, "Monte-Carlo record", ReportError)
    with content_of(path, ReportError):
        return _monte_carlo_body(record, path, root)


def _monte_carlo_body(record: dict[str, Any], path: Path, root: str | Path) -> str:
    """:func:`monte_carlo_html` of the record read from ``path``."""
    parts = [f"<p>{record['plants']} plants drawn from the plant profile "
             f"<b>{html.escape(record['profile']['name'])}</b> (seed {record['seed']}) and its "
             f"{record['corners']} corners; the batched offline loop (the lock-step graph's "
             "rule), every exported controller, all scenarios.</p>"]
    parts += [table_html(t) for t in monte_carlo_tables(record)]
    for scenario, rel in record.get("figures", {}).items():
        png = read_figure(rel, path.parent, Path(root), path)
        if png is not None:
            parts.append(f"<h3>{html.escape(scenario)}</h3>{image_html(png, scenario)}")
    return "\n".join(parts)
