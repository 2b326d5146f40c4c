#!/usr/bin/env python3
"""A commissioned controller judged on the true rig that made its bags, through the graph.

For each controller and each of the paper's three scenarios: ``rfl hil --mode lockstep
--profile TRUE_RIG --profile-seed S`` records a bag, ``rfl metrics`` scores it; then, per
controller, the criteria on every scenario, every plateau against 2.5 s and 5 % overshoot, the
slowest plateau against the true rig's LP bound (the 30 deg plateaus of
variable_periodic_step on the true rig's model, the slowest to bound of the three scenarios as
bench/settling_bound_u.py has it, 200 samples of preview; kept from an earlier ``--out`` of
the same rig, whose controllers are kept too) and, with ``--commission DIR``, against the 1-99 %
range that DIR's Monte-Carlo predicted. Writes ``--out`` (JSON).
``python bench/true_rig_runs.py bags/rig_b/true_rig.yaml --controllers R200
bags/rig_b/commissioned/K200.json --commission bags/rig_b/commissioned
--out bags/rig_b/commissioned/true_rig_runs.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

SCENARIOS = ("step", "variable_periodic_step", "constant_periodic_step")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("profile", help="the true rig's plant profile")
    parser.add_argument("--controllers", nargs="+", required=True)
    parser.add_argument("--commission", default=None, help="the commission DIR")
    parser.add_argument("--seed", type=int, default=1, help="--profile-seed of the runs")
    parser.add_argument("--preview", type=int, default=200)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)

    from rfl_inverse_controller.training.settling_bound import plateau_bounds
    from rfl_plant_sim.plant.profile import load_profile
    from rfl_reference.tracking.criteria import ROBUST_GOAL

    rfl = str(Path(sys.executable).with_name("rfl"))
    true = load_profile(args.profile)
    model = true.plant_spec(true.load_model()).model
    previous = json.loads(Path(args.out).read_text()) if Path(args.out).is_file() else {}
    if previous.get("profile") == str(args.profile) and \
            previous.get("preview_samples") == args.preview:
        bounds = previous["lp_bound"]  # the same rig: its bounds and runs so far are kept
    else:
        previous = {}
        bounds = {s: [b for b in plateau_bounds(model, s, args.preview, min_step_deg=30.0)]
                  for s in ("variable_periodic_step",)}
    lp = max(b["lower_bound_s"] for rows in bounds.values() for b in rows)
    print(f"true rig LP bound (slowest plateau): {lp:.3f} s", flush=True)
    predicted = None
    if args.commission:
        data = json.loads((Path(args.commission) / "commission.json").read_text())
        predicted = data["verdict"]["predicted_slowest_plateau_s"]
    out = {"profile": str(args.profile), "profile_seed": args.seed,
           "preview_samples": args.preview, "lp_bound": bounds,
           "lp_bound_slowest_s": lp, "predicted_slowest_plateau_s": predicted,
           "controllers": dict(previous.get("controllers", {}))}
    with tempfile.TemporaryDirectory(prefix="rfl_true_rig_") as scratch:
        for c in args.controllers:
            runs = {}
            for s in SCENARIOS:
                bag = Path(scratch) / f"{Path(c).stem}_{s}"
                subprocess.run([rfl, "hil", "--controller", c, "--scenario", s, "--mode",
                                "lockstep", "--profile", str(args.profile), "--profile-seed",
                                str(args.seed), "--out", str(bag)], check=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                metrics = Path(scratch) / f"{bag.name}.json"
                subprocess.run([rfl, "metrics", str(bag), "--json", str(metrics)], check=True,
                               stdout=subprocess.DEVNULL)
                runs[s] = json.loads(metrics.read_text())
                print(f"{c} {s}: settling {runs[s]['settling_time_s']} s", flush=True)
            steps = [st for m in runs.values() for st in m["steps"]]
            times = [st["settling_time_s"] for st in steps]
            slowest = None if any(t is None for t in times) else max(times)
            entry = {
                "criteria": {s: bool(m["meets_criteria"]["all"]) for s, m in runs.items()},
                "plateaus_in_goal": all(
                    st["settling_time_s"] is not None
                    and st["settling_time_s"] <= ROBUST_GOAL["settling_time_s"]
                    and st["overshoot_pct"] <= ROBUST_GOAL["overshoot_pct"] for st in steps),
                "slowest_plateau_s": slowest,
                "largest_overshoot_pct": max(st["overshoot_pct"] for st in steps),
                "within_lp_margin": slowest is not None and slowest <= 1.1 * lp,
                "slowest_over_lp": None if slowest is None else slowest / lp,
                "per_scenario": {s: {"settling_time_s": m["settling_time_s"],
                                     "step_settling_s": [st["settling_time_s"]
                                                         for st in m["steps"]],
                                     "overshoot_pct": m["overshoot_pct"], "iae": m["iae"]}
                                 for s, m in runs.items()},
            }
            if predicted is not None and slowest is not None and predicted["p1"] is not None \
                    and predicted["p99"] is not None:
                entry["inside_predicted_1_99"] = predicted["p1"] <= slowest <= predicted["p99"]
            out["controllers"][c] = entry
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({c: {k: v for k, v in e.items() if k != "per_scenario"}
                      for c, e in out["controllers"].items()}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
