"""``rfl design-lqr`` and ``rfl design-pid``: the baselines, exported as ONNX + sidecar."""

from __future__ import annotations

import argparse
import json
from typing import Any

from rfl_plant_sim.common.exit_codes import EXIT_OK

__all__ = ["LQR_CONFIG", "PID_CONFIG", "add_parser"]

#: The shipped design files (``rfl_inverse_controller/config``).
LQR_CONFIG = "lqr.yaml"
PID_CONFIG = "pid.yaml"


def add_parser(sub: Any) -> None:
    """Add ``design-lqr`` and ``design-pid`` to the subcommands ``sub``."""
    p = sub.add_parser("design-lqr", help="design the LQR baseline and export ONNX + sidecar")
    p.add_argument("--config", default=None, help="LQR YAML (default: shipped lqr.yaml)")
    p.add_argument("--out", default=None, help="folder (default: the shipped models folder)")
    p.set_defaults(func=_cmd_lqr)

    p = sub.add_parser("design-pid", help="export the PID baseline (anti-windup) as ONNX + sidecar")
    p.add_argument("--config", default=None, help="PID YAML (default: shipped pid.yaml)")
    p.add_argument("--out", default=None, help="folder (default: the shipped models folder)")
    p.add_argument("--tune", action="store_true",
                   help="re-tune the gains offline (minutes) instead of using the YAML's")
    p.set_defaults(func=_cmd_pid)


def _cmd_lqr(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.design.lqr import export_lqr
    from rfl_inverse_controller.policy.exported import models_dir
    from rfl_plant_sim.common.files import package_data_dir

    config = args.config or package_data_dir("rfl_inverse_controller", "config") / LQR_CONFIG
    path = export_lqr(config, args.out or models_dir())
    print(f"wrote {path} and {path.with_suffix('.onnx')}")
    return EXIT_OK


def _cmd_pid(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.design.pid import export_pid
    from rfl_inverse_controller.policy.exported import models_dir
    from rfl_plant_sim.common.files import package_data_dir

    config = args.config or package_data_dir("rfl_inverse_controller", "config") / PID_CONFIG
    path = export_pid(config, args.out or models_dir(), tune=args.tune)
    side = json.loads(path.read_text())
    step = side["metrics"]["scenarios"]["step"]
    print(f"wrote {path} and {path.with_suffix('.onnx')} (gains {side['training']['gains']}; "
          f"step settling {step['settling_time_s']} s, overshoot {step['overshoot_pct']:.2f} %)")
    return EXIT_OK
