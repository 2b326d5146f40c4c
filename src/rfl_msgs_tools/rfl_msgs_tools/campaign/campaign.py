"""``rfl campaign``: every controller × every scenario through the lock-step graph.

Writes ``DIR/<controller>/<scenario>/bag`` per run, ``DIR/campaign.json`` (``runs``,
``best_neural``), ``DIR/tables.md`` (the analogues of the paper's Tables 3–8 and its BIBO
result, with the paper's values beside ours) and ``DIR/figures/<scenario>.png`` (θ and α of
every controller, the analogues of Figures 5–10). Every number is recomputed from the bags.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rfl_inverse_controller.policy.exported import Sidecar, resolve_controller
from rfl_msgs_tools.analysis.bibo import BiboError, fit_bibo
from rfl_msgs_tools.bag.io import read_run
from rfl_msgs_tools.hil.inprocess import run_hil
from rfl_msgs_tools.present.plots import plot_poles, plot_runs
from rfl_plant_sim.common.paths import package_data_dir
from rfl_reference.scenarios import PAPER_SCENARIOS
from rfl_reference.tracking.metrics import compute_metrics

__all__ = [
    "NEURAL_KINDS",
    "Table",
    "campaign_tables",
    "load_paper_results",
    "run_campaign",
]

#: Sidecar kinds that count as neural controllers when choosing ``best_neural``.
NEURAL_KINDS = ("mlp_inverse", "mlp_preview", "mlp_specialized")
DT_S = 0.002
SCENARIO_TITLES = {
    "step": "single step",
    "variable_periodic_step": "variable-amplitude periodic step",
    "constant_periodic_step": "constant periodic step",
}


@dataclass(frozen=True)
class Table:
    """A titled table: a header row and rows of already formatted cells."""

    title: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""

    def markdown(self) -> str:
        """GitHub-flavoured Markdown."""
        lines = [f"### {self.title}", "", "| " + " | ".join(self.header) + " |",
                 "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        if self.note:
            lines += ["", self.note]
        return "\n".join(lines) + "\n"


def load_paper_results() -> dict[str, Any]:
    """The paper's Tables 3–8 and BIBO result (``config/paper_results.yaml``)."""
    path = package_data_dir("rfl_msgs_tools", "config") / "paper_results.yaml"
    return dict(yaml.safe_load(path.read_text()))


def _num(value: float | None, digits: int) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _range(lo: float, hi: float) -> str:
    return f"[{lo:.1f}, {hi:.1f}]"


def _paper(paper: dict[str, Any], scenario: str, controller: str) -> dict[str, Any]:
    return dict(paper.get(scenario, {}).get(controller, {}))


def campaign_tables(runs: Sequence[dict[str, Any]], paper: dict[str, Any]) -> list[Table]:
    """The paper-style tables of a campaign, ours beside the paper's ("paper" columns)."""
    tables = []
    by = {(r["controller"], r["scenario"]): r for r in runs}
    controllers = list(dict.fromkeys(r["controller"] for r in runs))
    number = {"step": (3, 4), "variable_periodic_step": (5, 6),
              "constant_periodic_step": (7, 8)}
    for scenario, (t_dyn, t_err) in number.items():
        present = [c for c in controllers if (c, scenario) in by]
        if not present:
            continue
        title = SCENARIO_TITLES[scenario]
        rows = []
        for c in present:
            m, p = by[(c, scenario)]["metrics"], _paper(paper, scenario, c)
            row = [c]
            if scenario == "step":
                row += [_num(m["overshoot_pct"], 1), _num(p.get("overshoot_pct"), 1),
                        _num(m["settling_time_s"], 2), _num(p.get("settling_time_s"), 2)]
            row += [_range(m["alpha_min_deg"], m["alpha_max_deg"]),
                    _range(*p["alpha_range_deg"]) if "alpha_range_deg" in p else "—"]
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
            rows.append((c, _num(m["rmse_deg"], 4), _num(p.get("rmse_deg"), 4),
                         _num(m["iae"], 2), _num(p.get("iae"), 2),
                         _num(m["itae"], 1), _num(p.get("itae"), 1),
                         _num(m["ess_deg"], 3),
                         "met" if m["meets_criteria"]["all"] else "not met"))
        tables.append(Table(
            f"Table {t_err} analogue: error metrics, {title}",
            ("controller", "RMSE [°]", "paper", "IAE", "paper", "ITAE", "paper",
             "e_ss [°]", "criteria (15)-(17)"),
            tuple(rows),
            note="IAE = Σ|e|·Ts (deg·s), ITAE = Σ t|e|·Ts (deg·s²), e_ss the worst plateau's "
                 "mean error over its last second; criteria: |e_ss| < 2°, t_s < 6 s, "
                 "|α|peak < 8.6°.",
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
                     f"|p| = {p['pole_magnitude']}" if p else "—"))
    if rows:
        tables.append(Table(
            "BIBO analogue (paper §3.8): G(z) = b1 z⁻¹ / (1 + a1 z⁻¹ + a2 z⁻²), θ_ref → θ, step",
            ("controller", "b1", "a1", "a2", "poles", "pole magnitudes", "fit [%]", "verdict", "paper"),
            tuple(rows),
        ))
    certificates = _certificate_table(runs)
    if certificates is not None:
        tables.append(certificates)
    return tables


def _add_certificate(entry: dict[str, Any], controller: str, ref_deg: Any) -> None:
    """Put the local stability certificate beside the BIBO fit (issue 7, point 5)."""
    from rfl_msgs_tools.analysis.certificate import CertificateError, certificate_record

    finals = np.asarray(ref_deg)[np.isfinite(ref_deg)]
    try:
        entry["certificate"] = certificate_record(controller, theta_ref_deg=float(finals[-1]))
    except (CertificateError, ValueError, IndexError, np.linalg.LinAlgError) as exc:
        entry["certificate"] = None
        entry["certificate_error"] = str(exc)


def _gain_margin_cell(m: dict[str, Any]) -> str:
    if m.get("valid") is False:  # unstable at the operating point: no gain margin
        return "—"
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
            _num(m.get("phase_margin_deg"), 1), _num(m.get("delay_margin_samples") if m.get("valid", True) else None, 1),
            _num(m.get("stability_margin"), 3),
            _num(origin.get("spectral_radius"), 6),
            ", ".join(f"{x:.4f}" for x in bibo.get("pole_magnitudes", [])) or "—",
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
             "(rfl_msgs_tools.analysis.certificate); PM the smallest over the gain crossovers; modulus "
             "margin = min over frequency of the distance of L to -1; GM — for a loop "
             "unstable at the operating point.",
    )


def _is_neural(kind: str) -> bool:
    return kind in NEURAL_KINDS


def _step_rank(metrics: dict[str, Any]) -> tuple[int, float]:
    """Sort key of a step run: meeting all criteria first, then the lower IAE."""
    return (0 if metrics["meets_criteria"]["all"] else 1, float(metrics["iae"]))


def _goal_checks(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Issue 7 point 3 for every neural controller, from its runs' bag metrics.

    The IAE limit is 1.3x the IAE of this campaign's ``lqr`` run on the same scenario when
    there is one, else the shipped LQR's offline IAE.
    """
    from rfl_inverse_controller.training.preview import LQR_IAE_REFERENCE, goal_check
    from rfl_reference.tracking.criteria import GOAL

    lqr_iae = dict(LQR_IAE_REFERENCE)
    lqr_iae.update({r["scenario"]: float(r["metrics"]["iae"]) for r in runs
                    if r["controller"] == "lqr"})
    by_controller: dict[str, dict[str, Any]] = {}
    for r in runs:
        if _is_neural(r["kind"]):
            by_controller.setdefault(r["controller"], {})[r["scenario"]] = r["metrics"]
    checks = {c: goal_check(m, lqr_iae) for c, m in by_controller.items()}
    return {"goal": dict(GOAL), "lqr_iae": lqr_iae, "checks": checks,
            "met": sorted(c for c, v in checks.items() if all(x["all"] for x in v.values()))}


def _best_neural(runs: Sequence[dict[str, Any]], goal: dict[str, Any]) -> tuple[str | None, str]:
    """``best_neural`` and the rule that chose it (see :func:`run_campaign`)."""
    if goal["met"]:
        ratio = {c: np.mean([r["metrics"]["iae"] / goal["lqr_iae"][r["scenario"]]
                             for r in runs if r["controller"] == c]) for c in goal["met"]}
        return min(goal["met"], key=lambda c: ratio[c]), (
            "among neural controllers meeting the issue-7 goal on every scenario (from their "
            "bags), the lowest mean IAE relative to the LQR")
    neural_steps = [r for r in runs if r["scenario"] == "step" and _is_neural(r["kind"])]
    best = min(neural_steps, key=lambda r: _step_rank(r["metrics"]))["controller"] \
        if neural_steps else None
    return best, ("no neural controller meets the issue-7 goal on every scenario: among neural "
                  "controllers, the step run meeting criteria (15)-(17) with the lowest IAE")


def run_campaign(
    out: str | Path,
    controllers: Sequence[str],
    scenarios: Sequence[str] = PAPER_SCENARIOS,
    progress: Callable[[str], None] | None = print,
) -> dict[str, Any]:
    """Run the campaign into ``out`` and write its JSON, tables and figures."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kinds = {c: Sidecar.read(resolve_controller(c)).kind for c in controllers}
    runs: list[dict[str, Any]] = []
    records: dict[str, list[tuple[str, Any]]] = {s: [] for s in scenarios}
    start = time.perf_counter()
    total, done = len(controllers) * len(scenarios), 0
    for controller in controllers:
        for scenario in scenarios:
            run_dir = out / controller / scenario
            if run_dir.exists():
                shutil.rmtree(run_dir)
            run_dir.mkdir(parents=True)
            bag = run_dir / "bag"
            # The paper's controllers exceed eq. 17 (C6: alpha down to -20.5 deg), and the tables
            # compare whole runs: the plant's alpha safety stop is off here; the metrics report
            # the eq. 17 criterion instead (issue 6).
            summary = run_hil(controller, scenario, "lockstep", bag, alpha_limit_rad=0.0)
            record = read_run(bag, require_reference=True)
            metrics = compute_metrics(record.t_s, record.theta_deg, record.alpha_deg,
                                      record.ref_deg, DT_S).to_dict()
            entry: dict[str, Any] = {
                "controller": controller, "kind": kinds[controller], "scenario": scenario,
                "bag": str(bag.relative_to(out)), "samples": summary.samples,
                "wall_s": round(summary.wall_s, 2), "metrics": metrics, "bibo": None,
            }
            if scenario == "step":
                try:
                    ok = np.isfinite(record.ref_deg)
                    bibo = fit_bibo(record.ref_deg[ok], record.theta_deg[ok], DT_S)
                    entry["bibo"] = bibo.to_dict()
                    plot_poles(bibo.poles, run_dir / "poles.png",
                               title=f"{controller}: closed-loop G(z) poles")
                except BiboError as exc:
                    entry["bibo_error"] = str(exc)
                _add_certificate(entry, controller, record.ref_deg)
            runs.append(entry)
            records[scenario].append((controller, record))
            done += 1
            if progress:
                progress(f"[{done}/{total}] {summary.line()}  "
                         f"({time.perf_counter() - start:.0f} s elapsed)")
    figures = {}
    for scenario, recs in records.items():
        if recs:
            path = plot_runs(recs, out / "figures" / f"{scenario}.png",
                             title=f"θ and α, {SCENARIO_TITLES.get(scenario, scenario)}")
            figures[scenario] = str(path.relative_to(out))
    goal = _goal_checks(runs)
    best, rule = _best_neural(runs, goal)
    paper = load_paper_results()
    tables = campaign_tables(runs, paper)
    (out / "tables.md").write_text("\n".join(t.markdown() for t in tables))
    result = {
        "controllers": kinds,
        "scenarios": list(scenarios),
        "runs": runs,
        "best_neural": best,
        "best_neural_rule": rule,
        "goal": goal,
        "figures": figures,
        "paper": paper,
    }
    (out / "campaign.json").write_text(json.dumps(result, indent=2, allow_nan=False) + "\n")
    if progress:
        progress(f"campaign: {len(runs)} runs in {time.perf_counter() - start:.0f} s -> "
                 f"{out / 'campaign.json'}")
    return result
