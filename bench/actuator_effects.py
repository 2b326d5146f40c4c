#!/usr/bin/env python3
"""The actuator and sensor estimates of ``rfl identify`` on records of known plants.

Each case is an open-loop record of the paper plant with known effects (a plant profile's
actuator and sensors), written to a bag and read back as ``rfl identify`` reads it, then
identified at order 4 and its effects estimated (:func:`record_effects`). The table of
docs/identification.md ("Measured beyond the tests") comes from here:
``python bench/actuator_effects.py --seconds 20 --out bench/results/actuator_effects.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: name: (description, excitation, effects: profile fields)
CASES = {
    "both_prbs": ("deadzone 0.1 V and Coulomb 0.1 V, PRBS", "prbs",
                  {"deadzone_v": 0.1, "coulomb_friction_v": 0.1,
                   "theta_noise_std_deg": 0.01, "alpha_noise_std_deg": 0.01}),
    "realistic_prbs": ("`realistic` sensors and actuator, PRBS", "prbs", "realistic"),
    "both_steps": ("deadzone 0.1 V and Coulomb 0.1 V, random steps (0.5 s holds, ±1.5 V)",
                   "steps", {"deadzone_v": 0.1, "coulomb_friction_v": 0.1,
                             "theta_noise_std_deg": 0.01, "alpha_noise_std_deg": 0.01}),
    "deadzone_encoder": ("deadzone 0.15 V, no friction, 2048-count encoder, 0.03° on α, PRBS",
                         "prbs", {"deadzone_v": 0.15, "theta_quantization_deg": 360 / 2048,
                                  "alpha_noise_std_deg": 0.03}),
}


def _profile(effects):
    from rfl_plant_sim.plant.profile import (
        ActuatorSection,
        PlantProfile,
        SensorSection,
        load_profile,
    )

    if isinstance(effects, str):
        return load_profile(effects)
    sensors = {k: v for k, v in effects.items() if k in SensorSection.__dataclass_fields__}
    actuator = {k: v for k, v in effects.items() if k in ActuatorSection.__dataclass_fields__}
    return PlantProfile(name="known", description="bench", sensors=SensorSection(**sensors),
                        actuator=ActuatorSection(**actuator))


def _excitation(kind: str, seconds: float, dt: float, seed: int) -> np.ndarray:
    from rfl_inverse_controller.training.data import pseudo_random_square_voltage

    if kind == "prbs":
        return pseudo_random_square_voltage(seconds, dt, seed=seed)
    hold = int(round(0.5 / dt))
    levels = np.random.default_rng(seed).uniform(-1.5, 1.5, size=int(np.ceil(seconds / 0.5)))
    return np.repeat(levels, hold)[: int(round(seconds / dt))]


def run_case(name: str, seconds: float, seed: int) -> dict:
    """One case: the truth beside what the record says, and the time it took."""
    from rfl_inverse_controller.training.data import spec_open_loop_record
    from rfl_msgs_tools.analysis.identification import identify
    from rfl_msgs_tools.analysis.identification.effects import record_effects
    from rfl_msgs_tools.bag import read_run, record_to_bag
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    description, kind, effects = CASES[name]
    model = load_model_file(paper_model_path())
    profile = _profile(effects)
    _, spec = profile.realise(model, seed)
    u = _excitation(kind, seconds, model.dt, seed)
    with tempfile.TemporaryDirectory() as tmp:
        bag = record_to_bag(spec_open_loop_record(spec, u), Path(tmp) / "bag",
                            compression="none")
        record = read_run(bag)
    start = time.perf_counter()
    y = np.column_stack([record.theta_deg, record.alpha_deg])[:-1]
    result = identify(record.applied_v[:-1], y, model.dt, orders=[4], horizon=20)
    fx = record_effects(result, record)
    return {"case": name, "description": description, "seconds_of_record": seconds,
            "seed": seed, "true": {"deadzone_v": spec.deadzone_v,
                                   "coulomb_friction_v": spec.coulomb_friction_v},
            "effects": fx.to_dict(), "lines": fx.lines(),
            "wall_s": round(time.perf_counter() - start, 1)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    from tqdm import tqdm

    rows = [run_case(name, args.seconds, args.seed) for name in tqdm(args.cases, desc="cases")]
    Path(args.out).write_text(json.dumps({"cases": rows}, indent=1) + "\n")
    print("| plant, excitation | deadzone (true) | Coulomb (true) | passes | wall |")
    print("| --- | --- | --- | --- | --- |")
    for r in rows:
        a, t = r["effects"]["actuator"], r["true"]
        dz, fc = a["deadzone"], a["coulomb_friction"]
        z = 1.959964
        dz_s = (f"{dz['value_v']:.3g} V [{dz['low_v']:.3g}, {dz['high_v']:.3g}]"
                if dz["identifiable"] else dz["reason"])
        fc_s = (f"{fc['value_v']:.3g} ± {z * fc['std_v']:.2g} V" if fc["identifiable"]
                else fc["reason"])
        p = r["effects"]["passes"]
        print(f"| {r['description']} | {dz_s} ({t['deadzone_v']:g}) | {fc_s} "
              f"({t['coulomb_friction_v']:g}) | {p['count']}"
              f"{'' if p['converged'] else ', not settled'} | {r['wall_s']} s |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
