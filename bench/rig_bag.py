#!/usr/bin/env python3
"""An open-loop excitation bag of a plant profile: what ``rfl excite`` records, on any rig.

The voltage is ``rfl excite``'s pseudo-random square signal; the plant is the profile's (its
model, actuator and sensors: :meth:`PlantProfile.realise`, as the plant node builds it), run
sample by sample as the plant node does, and the bag holds what the node would publish.
``python bench/rig_bag.py bags/rig_b/true_rig.yaml --seconds 60 --seed 7 --out bags/rig_b/excite``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("profile", help="plant profile (shipped name or path)")
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)

    from rfl_inverse_controller.training.data import pseudo_random_square_voltage
    from rfl_msgs_tools.bag import record_to_bag
    from rfl_plant_sim.common.records import RunRecord
    from rfl_plant_sim.plant.profile import load_profile
    from rfl_plant_sim.plant.simulator import PlantSimulator

    profile = load_profile(args.profile)
    model = profile.load_model()
    _, spec = profile.realise(model, args.seed)
    plant = PlantSimulator.from_spec(spec)
    u = pseudo_random_square_voltage(args.seconds, model.dt, seed=args.seed)
    cols = np.empty((5, u.size))
    for k in range(u.size):
        s = plant.measure()
        cols[:, k] = (s.theta_deg, s.alpha_deg, s.theta_rate_deg_s, s.alpha_rate_deg_s,
                      s.u_prev_v)
        plant.step(u[k])
    record = RunRecord(t_s=np.arange(u.size) * model.dt, theta_deg=cols[0], alpha_deg=cols[1],
                       theta_rate_deg_s=cols[2], alpha_rate_deg_s=cols[3], u_prev_v=cols[4],
                       command_v=u.copy(), ref_deg=np.full(u.size, np.nan),
                       meta={"source": "open_loop"})
    path = record_to_bag(record, args.out, compression="zstd")
    print(f"{profile.name}: {u.size} samples ({args.seconds:g} s), seed {args.seed} -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
