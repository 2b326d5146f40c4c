"""The robustness tables: a summary per controller and sweep, then one table per sweep."""

from __future__ import annotations

from typing import Any

from rfl_msgs_tools.analysis.robustness import RobustnessResult
from rfl_msgs_tools.present.tables import Table, acceptance_text, format_number

__all__ = ["robustness_tables", "summary_table", "sweep_table"]


def summary_table(result: RobustnessResult) -> Table:
    """Per controller and sweep: runs meeting the criteria, stable runs, the largest rho."""
    names = [s["name"] for s in result.sweeps]
    rows = []
    for c in result.controllers:
        row = [c]
        for name in names:
            pts = result.select(c, name)
            met = sum(bool(p["metrics"] and p["metrics"]["meets_criteria"]["all"]) for p in pts)
            stab = sum(bool(p["stable"]) for p in pts)
            rhos = [p.get("linear", {}).get("spectral_radius") for p in pts]
            rhos = [r for r in rhos if r is not None]
            rho = f", ρ ≤ {max(rhos):.4f}" if rhos else ""
            row.append(f"{met}/{len(pts)} met, {stab}/{len(pts)} stable{rho}")
        rows.append(tuple(row))
    return Table(
        "Robustness summary: acceptance criteria met / stable runs per sweep",
        ("controller", *(result.sweep(n)["title"] for n in names)),
        tuple(rows),
        f"criteria (15)-(17): {acceptance_text()}; stable: the simulated response is bounded "
        "and comes to rest; ρ: largest spectral radius of the linearised perturbed loop over "
        "the sweep.",
    )


def sweep_table(result: RobustnessResult, name: str) -> Table:
    """Every point of the sweep ``name``: metrics, criteria, stability and the linear loop."""
    sweep = result.sweep(name)
    rows = []
    for c in result.controllers:
        for p in result.select(c, name):
            m: dict[str, Any] = p["metrics"] or {}
            lin: dict[str, Any] = p.get("linear") or {}
            crit = m.get("meets_criteria", {}).get("all")
            rows.append((
                c, f"{p['value']:g}", format_number(m.get("settling_time_s"), 2),
                format_number(m.get("overshoot_pct"), 1), format_number(m.get("ess_deg"), 3),
                format_number(m.get("alpha_peak_deg"), 2), format_number(m.get("iae"), 2),
                "met" if crit else "not met", "yes" if p["stable"] else "NO",
                format_number(lin.get("spectral_radius"), 5),
                format_number(lin.get("phase_margin_deg"), 1)))
    return Table(
        f"{sweep['title']} ({sweep['unit']}), scenario {result.scenario}",
        ("controller", sweep["unit"], "t_s ±2 % [s]", "overshoot [%]", "e_ss [°]",
         "α peak [°]", "IAE", "criteria", "stable", "ρ (linear)", "PM [°]"),
        tuple(rows),
        result.definitions.get(name, ""),
    )


def robustness_tables(result: RobustnessResult) -> list[Table]:
    """:func:`summary_table`, then :func:`sweep_table` of every sweep in the result's order."""
    return [summary_table(result), *(sweep_table(result, s["name"]) for s in result.sweeps)]
