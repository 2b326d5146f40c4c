#!/usr/bin/env python3
"""Are the sensor and actuator intervals of ``rfl identify`` honest? Coverage over noise seeds.

For each rig (a plant profile: its model, actuator and sensors), open-loop bags that differ only
in their seed (the excitation's and the noise's) are written as the recorder writes them, read
back and identified as ``rfl identify --orders 4`` does (:func:`rfl_msgs_tools.api.identify_run`).
Every interval the report gives is checked against the rig's truth: the deadzone's interval,
the Coulomb friction's and each channel's noise ``± z std``, the quantisation step, and the
input delay's confidence set. docs/identification.md ("Calibration of the sensors and the
actuator") comes from
``python bench/effects_calibration.py --seeds 30 --out bench/results/effects_calibration.json``
(``--rigs realistic --update`` runs one rig again and keeps the others' runs).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

#: rig name: (profile, seconds of excitation)
RIGS = {
    "realistic": ("realistic", 20.0),
    "rig_b": ("bags/rig_b/true_rig.yaml", 30.0),
    "rig_c": ("bench/rigs/rig_c_true.yaml", 30.0),
}
#: The quantities checked, in the table's order.
QUANTITIES = ("deadzone", "coulomb_friction", "theta_noise", "alpha_noise",
              "theta_quantisation", "alpha_quantisation", "input_delay")


def _covered(fx: dict, truth: dict, z: float) -> dict[str, bool | None]:
    """Per quantity: whether its interval holds the truth (None: said not identifiable)."""
    out: dict[str, bool | None] = {}
    dz = fx["actuator"]["deadzone"]
    out["deadzone"] = (dz["low_v"] - 1e-12 <= truth["deadzone_v"] <= dz["high_v"] + 1e-12
                       if dz["identifiable"] else None)
    fc = fx["actuator"]["coulomb_friction"]
    out["coulomb_friction"] = (abs(fc["value_v"] - truth["coulomb_friction_v"])
                               <= z * fc["std_v"] if fc["identifiable"] else None)
    for ch in ("theta", "alpha"):
        n = fx["sensors"][ch]["noise"]
        true_std = truth[f"{ch}_noise_std_deg"]
        # an exact-zero noise is held when the interval reaches 0 (σ̂ is clipped at 0)
        out[f"{ch}_noise"] = (abs(n["std_deg"] - true_std) <= z * n["std_std_deg"] + 1e-15
                              if true_std > 0 else n["std_deg"] - z * n["std_std_deg"] <= 1e-15)
        q = fx["sensors"][ch]["quantisation"]
        true_q = truth[f"{ch}_quantization_deg"]
        out[f"{ch}_quantisation"] = (
            q["detected"] and abs(q["step_deg"] - true_q) <= max(z * q["std_deg"], 1e-9 * true_q)
            if true_q > 0 else not q["detected"])
    delay = fx["input_delay"]
    out["input_delay"] = (truth["input_delay_samples"] in delay["confidence_set"]
                          if delay is not None else None)
    return out


def run_one(rig: str, seed: int) -> dict:
    """One bag of ``rig`` from ``seed``: the truth, the estimates and which intervals hold it."""
    from rfl_inverse_controller.training.data import (
        pseudo_random_square_voltage,
        spec_open_loop_record,
    )
    from rfl_msgs_tools.analysis.identification.uncertainty import z_value
    from rfl_msgs_tools.api import identify_run
    from rfl_msgs_tools.bag import record_to_bag
    from rfl_plant_sim.plant.profile import load_profile

    name, seconds = RIGS[rig]
    profile = load_profile(name)
    model = profile.load_model()
    _, spec = profile.realise(model, seed)
    u = pseudo_random_square_voltage(seconds, model.dt, seed=seed)
    truth = {k: getattr(spec, k) for k in (
        "deadzone_v", "coulomb_friction_v", "input_delay_samples", "theta_noise_std_deg",
        "alpha_noise_std_deg", "theta_quantization_deg", "alpha_quantization_deg")}
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        bag = record_to_bag(spec_open_loop_record(spec, u), Path(tmp) / "bag",
                            compression="none")
        found = identify_run(bag, orders=[4])
    fx = found.effects.to_dict()
    return {"rig": rig, "seed": seed, "seconds_of_record": seconds, "truth": truth,
            "covered": _covered(fx, truth, z_value(fx["confidence"])),
            "effects": {"sensors": fx["sensors"], "input_delay": fx["input_delay"],
                        "actuator": fx["actuator"],
                        "refinement": fx["passes"]["refinement"]},
            "wall_s": round(time.perf_counter() - start, 2)}


def _table(runs: list[dict]) -> list[str]:
    """Markdown: per rig and quantity, the share of bags whose interval holds the truth."""
    lines = ["| rig | bags | " + " | ".join(QUANTITIES) + " |",
             "| --- | ---: |" + " ---: |" * len(QUANTITIES)]
    for rig in dict.fromkeys(r["rig"] for r in runs):
        mine = [r for r in runs if r["rig"] == rig]
        cells = []
        for q in QUANTITIES:
            said = [r["covered"][q] for r in mine if r["covered"][q] is not None]
            missing = len(mine) - len(said)
            cell = f"{100 * sum(said) / len(said):.0f} %" if said else "n/i"
            cells.append(cell + (f" ({missing} n/i)" if said and missing else ""))
        lines.append(f"| {rig} | {len(mine)} | " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rigs", nargs="+", default=list(RIGS), choices=list(RIGS))
    parser.add_argument("--seeds", type=int, default=30, help="bags per rig (seeds 0..N-1)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", required=True)
    parser.add_argument("--update", action="store_true",
                        help="replace only these rigs' runs in an existing --out")
    args = parser.parse_args(argv)
    from tqdm import tqdm

    jobs = [(rig, seed) for rig in args.rigs for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        runs = list(tqdm(pool.map(run_one, *zip(*jobs)), total=len(jobs), desc="bags"))
    rigs = {r: RIGS[r] for r in args.rigs}
    if args.update:
        old = json.loads(Path(args.out).read_text())
        runs = [r for r in old["runs"] if r["rig"] not in rigs] + runs
        rigs = {**old["rigs"], **rigs}
    Path(args.out).write_text(json.dumps({"rigs": rigs, "runs": runs}, indent=1) + "\n")
    print("\n".join(_table(runs)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
