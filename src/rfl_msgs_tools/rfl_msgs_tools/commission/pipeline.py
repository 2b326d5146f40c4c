"""The stages of ``rfl commission``, in order, each announced on the progress callback.

1. read and check the bags (:mod:`.bags`);
2. identify the excitation bag with order selection and the covariance of the selected order
   (:func:`~rfl_msgs_tools.analysis.identification.identify`), and from the same bag its
   sensors and actuator (noise, quantisation, input delay, deadzone, Coulomb friction:
   :func:`~rfl_msgs_tools.analysis.identification.effects.record_effects`); the other
   open-loop bags validate it;
3. the plant profile of the identification, with those sensors and actuator
   (:func:`identified_profile`), ``DIR/profile.yaml``;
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
from collections.abc import Callable, Mapping, Sequence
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
from rfl_msgs_tools.commission.verdict import VERDICT_GOAL, nominal_verdict, verdict
from rfl_plant_sim.common.files import write_atomic
from rfl_plant_sim.common.numeric import json_ready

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


def _read_and_check(bags: Sequence[str | Path], ident: Mapping[str, Any],
                    say: Callable[[str], None]) -> tuple[Any, dict[str, Any]]:
    """Stage 1: the bags read, and the checks of the excitation bag."""
    bags_read = read_bags(bags)
    checks = check_excitation(bags_read.excitation_path, bags_read.excitation, ident)
    say(f"  excitation {checks['bag']}: {checks['seconds']:.1f} s, alpha "
        f"{checks['alpha_to_noise']:.3g} x its noise floor, "
        f"{100 * checks['saturated_fraction']:.2f} % saturated; "
        f"{len(bags_read.validation)} more open-loop bag(s) validate, "
        f"{len(bags_read.closed_loop)} closed-loop bag(s) not used")
    return bags_read, checks


def _identify(bags_read: Any, ident: Mapping[str, Any],
              say: Callable[[str], None]) -> tuple[Any, Any, list[dict[str, Any]]]:
    """Stage 2: the identification with order selection, the sensors and actuator of the same
    bag, and the free-run fit on every validation bag.

    Raises
    ------
    CommissionError
        The identification failed, or the selected order has no flexible mode.
    """
    from rfl_msgs_tools.analysis.identification import identify
    from rfl_msgs_tools.analysis.identification.effects import record_effects
    from rfl_msgs_tools.analysis.identification.errors import IdentificationError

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
    effects = record_effects(result, bags_read.excitation, confidence=ident["confidence"])
    for line in effects.lines():
        say("  " + line)
    return result, effects, validation


def _write_profile(result: Any, effects: Any, ident: Mapping[str, Any], source: Path,
                   path: Path, say: Callable[[str], None]) -> Any:
    """Stage 3: the plant profile of the identification and of the bag's sensors and actuator,
    written to ``path``; its mean model.
    """
    from rfl_msgs_tools.analysis.identification.profile import identified_profile
    from rfl_plant_sim.plant.profile import save_profile

    sensors, actuator = effects.profile_sections()
    profile = identified_profile(result, ident["profile_confidence"], name="identified",
                                 source=str(source), sensors=sensors, actuator=actuator)
    save_profile(profile, path, comment=f"plant profile identified from {source} by "
                                        "rfl commission; docs/profiles.md, Model parameters")
    say(f"  {path}: {len(profile.corners())} corners")
    return profile.load_model()


def _stage_printer(progress: Callable[[str], None] | None,
                   start: float) -> Callable[[str], None]:
    """``progress``, with the time since ``start`` after each stage line (``[k/8] ...``)."""
    report_line = progress or (lambda _line: None)

    def say(line: str) -> None:
        report_line(f"{line} ({time.perf_counter() - start:.0f} s)" if line.startswith("[")
                    else line)

    return say


def _monte_carlo(sidecar: Path, profile_path: Path, model: Any, mc: Mapping[str, Any],
                 out: Path, plots: bool, say: Callable[[str], None]) -> tuple[dict[str, Any],
                                                                             dict[str, Any]]:
    """Stage 5: the Monte-Carlo over the profile's plants and corners, written under
    ``out/monte_carlo``; its files and the controller's summary.
    """
    from rfl_msgs_tools.analysis.robustness.evaluation import evaluate_robustness
    from rfl_msgs_tools.present.monte_carlo_report import write_monte_carlo

    record = evaluate_robustness([str(sidecar)], str(profile_path), int(mc["plants"]),
                                 int(mc["seed"]), model, workers=mc["workers"],
                                 progress=lambda line: say("  " + line))
    paths = write_monte_carlo(record, out / "monte_carlo", plots=plots)
    return paths, record["controllers"][sidecar.stem]


def _lp_bounds(model: Any, scenarios: Sequence[str], preview: int,
               say: Callable[[str], None]) -> dict[str, Any]:
    """Stage 7: the LP settling bound of every plateau of ``scenarios`` on ``model``."""
    from rfl_inverse_controller.training.settling_bound import plateau_bounds

    bounds = {}
    for name in scenarios:
        bounds[name] = plateau_bounds(model, name, preview)
        say(f"  {name}: slowest {max(b['lower_bound_s'] for b in bounds[name]):.3f} s")
    if not bounds:
        say("  no scenario to bound (lp_bound.scenarios is empty): not compared")
    return bounds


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
    from rfl_inverse_controller.training.specialized import train_specialized
    from rfl_msgs_tools.analysis.certificate import certificate_record
    from rfl_msgs_tools.present.commission_report import write_report

    start = time.perf_counter()
    say, ident = _stage_printer(progress, start), recipe.identification
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say("[1/8] bags")
    bags_read, checks = _read_and_check(bags, ident, say)
    say("[2/8] identification")
    result, effects, validation = _identify(bags_read, ident, say)
    say("[3/8] plant profile")
    profile_path = out / PROFILE_FILE
    model = _write_profile(result, effects, ident, bags_read.excitation_path, profile_path, say)

    train_s = max(0.0, float(recipe.training["training_share"])
                  * (60.0 * float(budget_min) - (time.perf_counter() - start)))
    rounds = planned_rounds(recipe, train_s)
    say(f"[4/8] robust training: {rounds} round(s) in {train_s:.0f} s of the budget")
    train = training_recipe(recipe, profile_path, rounds)
    # its rounds scored against what the verdict judges on this rig, not the paper plant's goal
    controller = train_specialized(model, out, train, progress=lambda line: say("  " + line),
                                   stop_after_s=train_s,
                                   evaluate=bool(recipe.training["evaluate_rounds"]),
                                   goal=VERDICT_GOAL, lqr_iae={},
                                   settle_target_of_start=recipe.training[
                                       "settle_target_of_start"])

    mc = recipe.monte_carlo
    say(f"[5/8] Monte-Carlo: {mc['plants']} plants of the profile and its corners")
    mc_paths, summary = _monte_carlo(controller, profile_path, model, mc, out, plots, say)
    say("[6/8] certificate on the identified plant")
    cert = certificate_record(str(controller), model=model)
    say("  " + cert["summary"])

    preview = int(recipe.lp_bound["preview_samples"])
    say(f"[7/8] LP settling bound of every plateau ({preview} samples of preview)")
    bounds = _lp_bounds(model, recipe.lp_bound["scenarios"], preview, say)
    runs = _nominal_runs(controller, model)
    say("[8/8] verdict and report")
    nominal = nominal_verdict(runs, bounds)
    judged = verdict(nominal, summary, cert)
    data = {
        "bags": {"excitation": checks, "validation": validation,
                 "closed_loop_not_used": [str(p) for p in bags_read.closed_loop]},
        "identification": {**result.to_dict(), "bag": str(bags_read.excitation_path),
                           "effects": {**effects.to_dict(), "lines": effects.lines()}},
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
