"""The stages of ``rfl commission``, in order, each announced on the progress callback.

1. read and check the bags (:mod:`.bags`);
2. identify the excitation bag with order selection and the covariance of the selected order
   (:func:`~rfl_msgs_tools.analysis.identification.identify`); the other open-loop bags
   validate it;
3. the plant profile of the identification (:func:`identified_profile`), ``DIR/profile.yaml``;
4. robust training over that profile from the recipe's warm start, on the profile's mean
   model (:func:`train_specialized`), the rounds set by the budget (:func:`planned_rounds`);
5. the Monte-Carlo over the profile's plants and corners (:func:`evaluate_robustness`),
   ``DIR/monte_carlo/``;
6. the local certificate on the identified plant (:func:`certificate_record`);
7. the LP settling bound of every plateau of the recipe's scenarios on the identified plant
   (:func:`plateau_bounds`) beside the controller's settling times there;
8. the verdict (:mod:`.verdict`), ``DIR/commission.json`` and the report page.

The budget (minutes) is split as measured: what identification took is spent, the training gets
``training_share`` of the rest, and the Monte-Carlo, certificate and LP bound what is left.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rfl_msgs_tools.commission import DEFAULT_BUDGET_MIN
from rfl_msgs_tools.commission.bags import check_excitation, free_run_fit, io_arrays, read_bags
from rfl_msgs_tools.commission.errors import CommissionError
from rfl_msgs_tools.commission.recipe import (
    CommissionRecipe,
    planned_rounds,
    training_recipe,
)
from rfl_msgs_tools.commission.verdict import nominal_verdict, verdict
from rfl_plant_sim.common.files import write_atomic

__all__ = ["DEFAULT_BUDGET_MIN", "PROFILE_FILE", "RESULT_FILE", "commission", "rejudge"]

#: The files of DIR.
PROFILE_FILE = "profile.yaml"
RESULT_FILE = "commission.json"


def _nominal_runs(controller: Path, model: Any) -> dict[str, Any]:
    """:meth:`RunMetrics.to_dict` of the controller on ``model`` (noise-free), per scenario."""
    from rfl_inverse_controller.loop.offline_metrics import closed_loop_runs
    from rfl_inverse_controller.policy.exported import load_policy

    policy = load_policy(str(controller))
    return {name: metrics.to_dict() for name, (_rec, metrics)
            in closed_loop_runs(policy, policy.sidecar.regressor, model).items()}


def _write_result(out: Path, data: dict[str, Any]) -> None:
    """``DIR/commission.json`` (strict JSON: no NaN)."""
    write_atomic(out / RESULT_FILE, json.dumps(data, indent=1, allow_nan=False) + "\n")


def commission(
    bags: Sequence[str | Path],
    out_dir: str | Path,
    recipe: CommissionRecipe,
    budget_min: float = DEFAULT_BUDGET_MIN,
    progress: Callable[[str], None] | None = None,
    plots: bool = True,
) -> dict[str, Any]:
    """Run every stage (module docstring) and return the record of ``DIR/commission.json``.

    Raises
    ------
    CommissionError
        The bags cannot support commissioning (too short, open loop missing, saturated, no
        excitation of the flexible mode), or the recipe is bad.
    """
    from rfl_inverse_controller.training.settling_bound import plateau_bounds
    from rfl_inverse_controller.training.specialized import train_specialized
    from rfl_msgs_tools.analysis.certificate import certificate_record
    from rfl_msgs_tools.analysis.identification import identify
    from rfl_msgs_tools.analysis.identification.errors import IdentificationError
    from rfl_msgs_tools.analysis.identification.profile import identified_profile
    from rfl_msgs_tools.analysis.robustness.evaluation import evaluate_robustness
    from rfl_msgs_tools.present.commission_report import write_report
    from rfl_msgs_tools.present.monte_carlo_report import write_monte_carlo
    from rfl_plant_sim.plant.profile import save_profile

    start = time.perf_counter()
    report_line = progress or (lambda _line: None)

    def say(line: str) -> None:
        """Stage lines carry the time since the start."""
        report_line(f"{line} ({time.perf_counter() - start:.0f} s)" if line.startswith("[")
                    else line)

    budget_s = 60.0 * float(budget_min)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ident = recipe.identification

    say("[1/8] bags")
    bags_read = read_bags(bags)
    checks = check_excitation(bags_read.excitation_path, bags_read.excitation, ident)
    say(f"  excitation {checks['bag']}: {checks['seconds']:.1f} s, alpha "
        f"{checks['alpha_to_noise']:.3g} x its noise floor, "
        f"{100 * checks['saturated_fraction']:.2f} % saturated; "
        f"{len(bags_read.validation)} more open-loop bag(s) validate, "
        f"{len(bags_read.closed_loop)} closed-loop bag(s) not used")

    say("[2/8] identification")
    u, y, dt = io_arrays(bags_read.excitation)
    try:
        result = identify(u, y, dt, orders=ident["orders"], split=ident["split"],
                          confidence=ident["confidence"], progress=lambda line: say("  " + line))
    except IdentificationError as exc:
        raise CommissionError(f"{bags_read.excitation_path}: {exc}") from None
    unc = result.selected.uncertainty
    if unc is None or "flex_natural_frequency_hz" not in unc.quantities:
        raise CommissionError(
            f"{bags_read.excitation_path}: no excitation of the flexible mode: the selected "
            f"order {result.selected_order} has no flexible mode")
    validation = [{"bag": str(p), "fit_free_run_pct": free_run_fit(result.selected.model, r)}
                  for p, r in bags_read.validation]
    for v in validation:
        say(f"  validation {v['bag']}: free-run fit theta {v['fit_free_run_pct']['theta']:.2f} %"
            f", alpha {v['fit_free_run_pct']['alpha']:.2f} %")
    say(f"  selected order {result.selected_order}: {result.selection_reason}")

    say("[3/8] plant profile")
    profile_path = out / PROFILE_FILE
    profile = identified_profile(result, ident["profile_confidence"], name="identified",
                                 source=str(bags_read.excitation_path))
    save_profile(profile, profile_path,
                 comment=f"plant profile identified from {bags_read.excitation_path} by "
                         "rfl commission; docs/profiles.md, Model parameters")
    model = profile.load_model()
    say(f"  {profile_path}: {len(profile.corners())} corners")

    left = budget_s - (time.perf_counter() - start)
    train_s = max(0.0, float(recipe.training["training_share"]) * left)
    rounds = planned_rounds(recipe, train_s)
    say(f"[4/8] robust training: {rounds} round(s) in {train_s:.0f} s of the budget")
    train = training_recipe(recipe, profile_path, rounds)
    sidecar = train_specialized(model, out, train, progress=lambda line: say("  " + line),
                                stop_after_s=train_s,
                                evaluate=bool(recipe.training["evaluate_rounds"]))
    controller = out / f"{train.name}.json"

    mc = recipe.monte_carlo
    say(f"[5/8] Monte-Carlo: {mc['plants']} plants of the profile and its corners")
    record = evaluate_robustness([str(sidecar)], str(profile_path), int(mc["plants"]),
                                 int(mc["seed"]), model, workers=mc["workers"],
                                 progress=lambda line: say("  " + line))
    mc_paths = write_monte_carlo(record, out / "monte_carlo", plots=plots)
    summary = record["controllers"][train.name]

    say("[6/8] certificate on the identified plant")
    cert = certificate_record(str(controller), model=model)
    say("  " + cert["summary"])

    preview = int(recipe.lp_bound["preview_samples"])
    say(f"[7/8] LP settling bound of every plateau ({preview} samples of preview)")
    bounds = {}
    for name in recipe.lp_bound["scenarios"]:
        bounds[name] = plateau_bounds(model, name, preview)
        say(f"  {name}: slowest {max(b['lower_bound_s'] for b in bounds[name]):.3f} s")
    if not bounds:
        say("  no scenario to bound (lp_bound.scenarios is empty): not compared")
    runs = _nominal_runs(controller, model)

    say("[8/8] verdict and report")
    nominal = nominal_verdict(runs, bounds)
    judged = verdict(nominal, summary, cert)
    data = {
        "bags": {"excitation": checks, "validation": validation,
                 "closed_loop_not_used": [str(p) for p in bags_read.closed_loop]},
        "identification": {**result.to_dict(), "bag": str(bags_read.excitation_path)},
        "profile": str(profile_path.name),
        "controller": {"name": train.name, "sidecar": controller.name,
                       "onnx": f"{train.name}.onnx", "rounds_planned": rounds,
                       "warm_start_from": recipe.training["warm_start_from"]},
        "nominal_runs": runs,
        "lp_bound": {"preview_samples": preview, "plateaus": bounds},
        "monte_carlo": {"file": str(mc_paths["json"].relative_to(out)),
                        "plants": summary["plants"], "corners": summary["corners"],
                        "robust_goal": summary["robust_goal"]},
        "certificate": cert,
        "verdict": judged,
        "recipe": str(recipe.source),
        "budget_min": float(budget_min),
        "wall_s": round(time.perf_counter() - start, 1),
    }
    from rfl_plant_sim.common.numeric import json_ready

    data = json_ready(data)
    _write_result(out, data)
    report = write_report(data, out, plots=plots)
    say(f"  verdict: {'met' if judged['met'] else 'not met'}; {out / RESULT_FILE}, {report}")
    return data


def rejudge(out_dir: str | Path, plots: bool = True) -> dict[str, Any]:
    """Judge a commission DIR again from what it holds, and rewrite its JSON and report.

    The verdict is recomputed (:mod:`.verdict`) from ``commission.json``'s runs on the
    identified plant, LP bounds and certificate and the Monte-Carlo's ``monte_carlo.json``;
    nothing is simulated again. For a DIR written before the verdict's rules changed.
    """
    from rfl_msgs_tools.present.commission_report import write_report
    from rfl_plant_sim.common.numeric import json_ready

    out = Path(out_dir)
    data = json.loads((out / RESULT_FILE).read_text())
    mc = json.loads((out / data["monte_carlo"]["file"]).read_text())
    summary = mc["controllers"][data["controller"]["name"]]
    nominal = nominal_verdict(data["nominal_runs"], data["lp_bound"]["plateaus"])
    data["verdict"] = json_ready(verdict(nominal, summary, data["certificate"]))
    _write_result(out, data)
    write_report(data, out, plots=plots)
    return data
