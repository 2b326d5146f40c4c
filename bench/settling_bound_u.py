#!/usr/bin/env python3
"""The fastest any controller can settle the hardest plateaus on the weakest plants of U.

The robust goal asks every plateau to settle within 2.5 s on 99 % of U's plants. The slowest
plateaus are the 30° steps of ``variable_periodic_step`` (−10° → 20° and 15° → −15°), and the
slowest plants those with the least input gain (×0.8, where ±10 V moves the base 20 % less).
This script computes the LP lower bound of the settling time
(``rfl_inverse_controller.training.settling_bound.minimum_settling_time``: no controller with
|u| ≤ 10 V and that much preview settles faster) of those two steps on the nominal plant, on
the nominal plant with its input gain ×0.8 and ×0.9, and on U's four corners with gain ×0.8
(flexible-mode frequency and damping at their ends), for 0.4 s of preview (S200's) and 24 ms
(P50's). The input delay of U (0–2 samples) only removes preview, and the sensors do not enter
the bound.

Writes ``bench/results/settling_bound_u.json``. ``python bench/settling_bound_u.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Previews, samples: S200's 0.4 s and P50's 24 ms.
PREVIEWS = (200, 12)
#: The steps bounded: the plateaus of this size in the scenario.
STEP_DEG = 30.0
SCENARIO = "variable_periodic_step"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "bench" / "results" /
                                              "settling_bound_u.json"))
    args = parser.parse_args(argv)
    from tqdm import tqdm

    from rfl_inverse_controller.training.settling_bound import _step_levels, step_bound
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path
    from rfl_plant_sim.plant.profile import load_profile

    model = load_model_file(paper_model_path())
    levels = _step_levels(SCENARIO, model.dt)
    steps = [i for i in range(len(levels) - 1) if abs(levels[i + 1] - levels[i]) >= STEP_DEG]
    plants = {f"input gain ×{g:g}": dataclasses.replace(model, B=model.B * g)
              for g in (1.0, 0.9, 0.8)}
    for corner in load_profile("uncertain").corners():
        d = corner.to_dict()
        if d["model"]["input_gain_scale"] == 0.8 and d["actuator"]["input_delay_samples"] == 0:
            m = d["model"]
            plants[f"corner: frequency ×{m['flex_frequency_scale']:g}, damping "
                   f"×{m['flex_damping_scale']:g}, input gain ×0.8"] = corner.perturb(model)
    started = time.perf_counter()
    rows = []
    for name, plant in tqdm(list(plants.items()), desc="plants"):
        for preview in PREVIEWS:
            bounds = []
            for i in steps:
                bounds.append(step_bound(plant, levels, i, preview))
            rows.append({"plant": name, "preview_samples": preview,
                         "preview_s": preview * model.dt,
                         "steps": [[levels[i], levels[i + 1]] for i in steps],
                         "lower_bound_s": bounds, "slowest_s": max(bounds)})
    result = {"benchmark": "settling_bound_u", "scenario": SCENARIO,
              "wall_s": round(time.perf_counter() - started, 1), "rows": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    for r in rows:
        print(f"{r['plant']:<60} preview {r['preview_s']:.3f} s: "
              f"{', '.join(f'{b:.3f}' for b in r['lower_bound_s'])} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
