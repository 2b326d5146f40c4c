"""The campaign's tables: the analogues of the paper's Tables 3-8, its BIBO result and the
local stability certificates, ours beside the paper's values.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rfl_msgs_tools.present.tables import MISSING, Table, acceptance_text, format_number

__all__ = ["SCENARIO_TITLES", "campaign_tables"]

#: The paper's name of each scenario, for table and figure titles.
SCENARIO_TITLES = {
    "step": "single step",
    "variable_periodic_step": "variable-amplitude periodic step",
    "constant_periodic_step": "constant periodic step",
}
#: The numbers of the paper's dynamic-parameter and error-metric tables of each scenario.
TABLE_NUMBERS = {"step": (3, 4), "variable_periodic_step": (5, 6),
                 "constant_periodic_step": (7, 8)}


def _range(lo: float, hi: float) -> str:
    """``[lo, hi]`` with one decimal."""
    return f"[{lo:.1f}, {hi:.1f}]"


def _paper(paper: dict[str, Any], scenario: str, controller: str) -> dict[str, Any]:
    """The paper's values of one controller on one scenario (empty if it has none)."""
    return dict(paper.get(scenario, {}).get(controller, {}))


def campaign_tables(runs: Sequence[dict[str, Any]], paper: dict[str, Any]) -> list[Table]:
    """The paper-style tables of a campaign, ours beside the paper's ("paper" columns)."""
    tables = []
    by = {(r["controller"], r["scenario"]): r for r in runs}
    controllers = list(dict.fromkeys(r["controller"] for r in runs))
    for scenario, (t_dyn, t_err) in TABLE_NUMBERS.items():
        present = [c for c in controllers if (c, scenario) in by]
        if not present:
            continue
        title = SCENARIO_TITLES[scenario]
        rows = []
        for c in present:
            m, p = by[(c, scenario)]["metrics"], _paper(paper, scenario, c)
            row = [c]
            if scenario == "step":
                row += [format_number(m["overshoot_pct"], 1),
                        format_number(p.get("overshoot_pct"), 1),
                        format_number(m["settling_time_s"], 2),
                        format_number(p.get("settling_time_s"), 2)]
            row += [_range(m["alpha_min_deg"], m["alpha_max_deg"]),
                    _range(*p["alpha_range_deg"]) if "alpha_range_deg" in p else MISSING]
            rows.append(tuple(row))
        header = ["controller"]
        if scenario == "step":
            header += ["overshoot [%]", "paper", "t_s ±2 % [s]", "paper"]
        header += ["α range [°]", "paper"]
        tables.append(Table(f"Table {t_dyn} analogue: dynamic parameters, {title}",
                            tuple(header), tuple(rows)))
        rows = []
        for c in present:
            m, p = by[(c, scenario)]["metrics"], _paper(paper, scenario, c)
            rows.append((c, format_number(m["rmse_deg"], 4), format_number(p.get("rmse_deg"), 4),
                         format_number(m["iae"], 2), format_number(p.get("iae"), 2),
                         format_number(m["itae"], 1), format_number(p.get("itae"), 1),
                         format_number(m["ess_deg"], 3),
                         "met" if m["meets_criteria"]["all"] else "not met"))
        tables.append(Table(
            f"Table {t_err} analogue: error metrics, {title}",
            ("controller", "RMSE [°]", "paper", "IAE", "paper", "ITAE", "paper",
             "e_ss [°]", "criteria (15)-(17)"),
            tuple(rows),
            note="IAE = Σ|e|·Ts (deg·s), ITAE = Σ t|e|·Ts (deg·s²), e_ss the worst plateau's "
                 f"mean error over its last second; criteria: {acceptance_text()}.",
        ))
    rows = []
    for c in controllers:
        run = by.get((c, "step"))
        if run is None or run.get("bibo") is None:
            continue
        b, p = run["bibo"], paper.get("bibo", {}).get(c, {})
        poles = ", ".join(f"{re:.4f}{im:+.4f}i" for re, im in b["poles"])
        rows.append((c, f"{b['b1']:.4g}", f"{b['a1']:.4f}", f"{b['a2']:.4f}", poles,
                     ", ".join(f"{m:.4f}" for m in b["pole_magnitudes"]),
                     f"{b['fit_pct']:.2f}", "stable" if b["bibo_stable"] else "NOT stable",
                     f"|p| = {p['pole_magnitude']}" if p else MISSING))
    if rows:
        tables.append(Table(
            "BIBO analogue (paper §3.8): G(z) = b1 z⁻¹ / (1 + a1 z⁻¹ + a2 z⁻²), θ_ref → θ, step",
            ("controller", "b1", "a1", "a2", "poles", "pole magnitudes", "fit [%]", "verdict",
             "paper"),
            tuple(rows),
        ))
    certificates = _certificate_table(runs)
    if certificates is not None:
        tables.append(certificates)
    return tables


def _gain_margin_cell(m: dict[str, Any]) -> str:
    """The gain margin, dB (the lower one if only that exists; inf without a crossover)."""
    if m.get("valid") is False:  # unstable at the operating point: no gain margin
        return MISSING
    if m.get("gain_margin_db") is not None:
        return f"{m['gain_margin_db']:.2f}"
    if m.get("lower_gain_margin_db") is not None:
        return f"{m['lower_gain_margin_db']:.2f} (lower)"
    return "∞"


def _certificate_table(runs: Sequence[dict[str, Any]]) -> Table | None:
    """Spectral radius and margins of the linearised loop beside the BIBO pole magnitudes."""
    rows = []
    for run in runs:
        cert = run.get("certificate")
        if run["scenario"] != "step" or not cert:
            continue
        m, origin, bibo = cert["margins"], cert.get("origin") or {}, run.get("bibo") or {}
        rows.append((
            run["controller"], f"{cert['operating_point']['theta_ref_deg']:g}",
            f"{cert['spectral_radius']:.6f}", "stable" if cert["stable"] else "NOT stable",
            _gain_margin_cell(m),
            format_number(m.get("phase_margin_deg"), 1),
            format_number(m.get("delay_margin_samples") if m.get("valid", True) else None, 1),
            format_number(m.get("stability_margin"), 3),
            format_number(origin.get("spectral_radius"), 6),
            ", ".join(f"{x:.4f}" for x in bibo.get("pole_magnitudes", [])) or MISSING,
            cert["jacobian"]["method"]))
    if not rows:
        return None
    return Table(
        "Local stability certificate (linearised closed loop) beside the BIBO fit, step",
        ("controller", "θ_ref [°]", "ρ", "verdict", "GM [dB]", "PM [°]",
         "delay margin [samples]", "modulus margin", "ρ at origin", "BIBO pole magnitudes",
         "∂u/∂φ"),
        tuple(rows),
        note="ρ: spectral radius of the closed loop linearised at the equilibrium for the "
             "step's final reference (plant state, the regressor's delayed signals); margins "
             "of the loop broken at the plant input over the Nyquist range "
             "(rfl_msgs_tools.analysis.certificate); PM the smallest over the gain crossovers; "
             "modulus margin = min over frequency of the distance of L to -1; GM — for a loop "
             "unstable at the operating point.",
    )
