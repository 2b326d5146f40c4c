"""The analyses of bags and controllers: ``rfl metrics``, ``bibo``, ``identify``, ``excite``,
``certificate`` and ``robustness``.

The analysis modules load only when their command runs (scipy and onnx take a second to import):
an option left out leaves the analysis' own default in place.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from rfl_msgs_tools.cli.limits import limited
from rfl_msgs_tools.cli.output import npz_path, write_json, write_npz
from rfl_plant_sim.common.bounds import (
    MAX_DELAY_SAMPLES,
    MAX_DT_S,
    MAX_MODEL_ORDER,
    MAX_PLANTS,
    MAX_SEED,
    MAX_WORKERS,
    MIN_DT_S,
)
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.exit_codes import EXIT_OK
from rfl_plant_sim.plant.limits import NOMINAL_DT_S, SATURATION_V

__all__ = ["EXCITE_NOISE_DEG", "EXCITE_SECONDS", "add_parser", "parse_orders",
           "parse_sweep_values"]

#: Default length of an ``rfl excite`` record, s ...
EXCITE_SECONDS = 120.0
#: ... and its measurement noise (standard deviation on theta and alpha), deg.
EXCITE_NOISE_DEG = 0.01
#: The largest measurement noise sigma of ``rfl excite --noise-deg``, deg (a full turn).
MAX_NOISE_DEG = 360.0
#: The largest operating point of ``rfl certificate --theta-ref``, deg (a full turn).
MAX_THETA_REF_DEG = 360.0
#: The largest amplifier limit of ``rfl certificate --saturation``, V (the amplifier's 10 V x 10).
MAX_SATURATION_V = 100.0
#: The limits shared by several options (:func:`~rfl_msgs_tools.cli.limits.limited`).
_DT = {"low": MIN_DT_S, "high": MAX_DT_S, "unit": "s"}
_ORDER = {"low": 1, "high": MAX_MODEL_ORDER}
_DELAY = {"low": 0, "high": MAX_DELAY_SAMPLES}
_SEED = {"low": 0, "high": MAX_SEED}


def add_parser(sub: Any) -> None:
    """Add ``metrics``, ``bibo``, ``identify``, ``excite``, ``robustness`` and ``certificate``."""
    for add in (_add_metrics, _add_bibo, _add_identify, _add_excite, _add_robustness,
                _add_certificate):
        add(sub)


def _add_metrics(sub: Any) -> None:
    """``rfl metrics``."""
    p = sub.add_parser("metrics", help="tracking metrics of a closed-loop bag (docs/metrics.md)")
    p.add_argument("bag")
    p.add_argument("--json", default=None, help="write the metrics JSON here")
    limited(p, "--dt", type=float, default=NOMINAL_DT_S, help="sample period, s", **_DT)
    p.set_defaults(func=_cmd_metrics)


def _add_bibo(sub: Any) -> None:
    """``rfl bibo``."""
    p = sub.add_parser("bibo", help="fit G(z) theta_ref -> theta of a closed-loop bag")
    p.add_argument("bag")
    p.add_argument("--json", default=None)
    p.add_argument("--plot", default=None, help="unit-circle pole plot PNG")
    limited(p, "--na", type=int, default=None, help="denominator order", **_ORDER)
    limited(p, "--nb", type=int, default=None, help="numerator order", **_ORDER)
    limited(p, "--delay", type=int, default=None, help="input delay, samples", **_DELAY)
    limited(p, "--dt", type=float, default=NOMINAL_DT_S, help="sample period, s", **_DT)
    p.set_defaults(func=_cmd_bibo)


def _add_identify(sub: Any) -> None:
    """``rfl identify``."""
    p = sub.add_parser("identify", help="prediction-error identification of orders 2-6 from a bag")
    p.add_argument("bag")
    p.add_argument("--json", default=None)
    p.add_argument("--orders", default=None)
    limited(p, "--split", type=float, default=None, help="identification fraction (time)",
            low=0.0, high=1.0, low_open=True, high_open=True)
    p.add_argument("--discretization", choices=("euler", "zoh"), default="euler")
    p.add_argument("--model-out", default=None, help="write the selected model (plant format)")
    p.add_argument("--plot", default=None, help="validation PNG, measured vs simulated")
    limited(p, "--confidence", type=float, default=None,
            help="confidence of the reported intervals (default 0.95)",
            low=0.0, high=1.0, low_open=True, high_open=True)
    p.add_argument("--profile-out", default=None,
                   help="write a plant profile of the selected model and its uncertainty")
    limited(p, "--profile-confidence", type=float, default=None,
            help="the profile's plants lie in this confidence region (default 0.99)",
            low=0.0, high=1.0, low_open=True, high_open=True)
    p.add_argument("--no-effects", action="store_true",
                   help="skip the sensor and actuator estimates (docs/identification.md)")
    p.set_defaults(func=_cmd_identify)


def _add_excite(sub: Any) -> None:
    """``rfl excite``."""
    p = sub.add_parser("excite", help="open-loop excitation bag of the plant (identification data)")
    p.add_argument("--signal", choices=("prbs", "random_step"), default="prbs",
                   help="pseudo-random square voltage (paper 2.3) or the 2 s random steps (2.4)")
    p.add_argument("--seconds", type=float, default=EXCITE_SECONDS,
                   help="length, s (limit > 0 to 4000 s at 2 ms: 2000000 samples)")
    limited(p, "--noise-deg", type=float, default=None,
            help=f"measurement noise sigma, deg (default {EXCITE_NOISE_DEG:g}; not with "
            "--profile)", low=0.0, high=MAX_NOISE_DEG, unit="deg")
    limited(p, "--seed", type=int, default=0,
            help="seed (of the signal, the noise, and the plant drawn from --profile)", **_SEED)
    p.add_argument("--model", default=None)
    p.add_argument("--profile", default=None, metavar="NAME|PATH",
                   help="plant profile whose sensors and actuator the plant has "
                   "(docs/profiles.md; default: the model with --noise-deg only)")
    p.add_argument("--compression", choices=("none", "zstd"), default="zstd")
    p.add_argument("--arrays", default=None, help="also save the signals and regressor (.npz)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=_cmd_excite)


def _add_robustness(sub: Any) -> None:
    """``rfl robustness``."""
    p = sub.add_parser("robustness", help="sweeps of plant perturbations for fixed controllers")
    p.add_argument("--controllers", nargs="+", required=True, help="shipped names or paths")
    p.add_argument("--out", required=True, help="folder for robustness.json, .md and PNGs")
    p.add_argument("--scenario", default="step")
    p.add_argument("--scenarios-file", default=None)
    p.add_argument("--sweeps", nargs="+", default=None,
                   help="flex_frequency flex_damping input_gain noise delay saturation (all)")
    p.add_argument("--values", action="append", default=None, metavar="SWEEP=V1,V2",
                   help="override a sweep's values, e.g. delay=0,1,2,3,4 (repeatable)")
    p.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    p.add_argument("--model", default=None, help="nominal plant model YAML (default: paper)")
    limited(p, "--noise-seed", type=int, default=0, help="seed of the measurement noise",
            **_SEED)
    p.add_argument("--no-linear", action="store_true", help="skip the per-point certificate")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    limited(p, "--monte-carlo", type=int, default=None, metavar="N", low=1, high=MAX_PLANTS,
            help="instead of the sweeps: N plants drawn from --profile plus its corners, every "
            "controller on all three scenarios (monte_carlo.json, .md, PNGs)")
    p.add_argument("--profile", default="uncertain",
                   help="plant profile of the Monte-Carlo: shipped name or path")
    limited(p, "--seed", type=int, default=0,
            help="Monte-Carlo seed S: plant i is --profile-seed S+i", **_SEED)
    limited(p, "--chunk", type=int, default=None, help="plants per batch (task)", low=1,
            high=MAX_PLANTS)
    limited(p, "--workers", type=int, default=None, metavar="N", low=1, high=MAX_WORKERS,
            help="run the Monte-Carlo's chunks on a local Dask cluster of N processes "
                 "(default: one per core; 1: in this process)")
    p.add_argument("--scheduler", default=None, help="or on the Dask cluster at this address")
    p.set_defaults(func=_cmd_robustness)


def _add_certificate(sub: Any) -> None:
    """``rfl certificate``."""
    p = sub.add_parser("certificate", help="local stability certificate of a controller")
    p.add_argument("--controller", required=True, help="shipped name or path")
    limited(p, "--theta-ref", type=float, default=None, low=-MAX_THETA_REF_DEG,
            high=MAX_THETA_REF_DEG, unit="deg",
            help="operating point: the constant reference, deg (step final value)")
    p.add_argument("--origin", action="store_true", help="also certify at theta_ref = 0")
    limited(p, "--delay", type=int, default=0, help="computation delay, samples", **_DELAY)
    p.add_argument("--jacobian", choices=("auto", "analytic", "fd"), default="auto")
    limited(p, "--saturation", type=float, default=SATURATION_V, help="amplifier limit, V",
            low=0.0, low_open=True, high=MAX_SATURATION_V, unit="V")
    p.add_argument("--model", default=None, help="plant model YAML (default: paper model)")
    p.add_argument("--json", default=None, help="write the certificate JSON here (- = stdout)")
    p.set_defaults(func=_cmd_certificate)


def parse_orders(text: str) -> list[int]:
    """``2-6`` or ``2,4,5`` -> a list of model orders.

    Raises
    ------
    RflError
        Not of either form, or an order below 1 or above
        :data:`~rfl_plant_sim.common.bounds.MAX_MODEL_ORDER` (checked before the list is made).
    """
    try:
        if "-" in text:
            low, high = (int(v) for v in text.split("-", 1))
            bounds = [low, high]
        else:
            bounds = [int(v) for v in text.split(",")]
    except ValueError as exc:
        raise RflError(f"--orders must look like 2-6 or 2,4, got {text!r}") from exc
    if bounds and max(bounds) > MAX_MODEL_ORDER:
        raise RflError(
            f"--orders {text}: an order above the limit of {MAX_MODEL_ORDER} (docs/conventions.md, "
            "Limits)"
        )
    orders = list(range(bounds[0], bounds[1] + 1)) if "-" in text else bounds
    if not orders or min(orders) < 1:
        raise RflError(f"--orders must name positive orders, got {text!r}")
    return orders


def parse_sweep_values(items: Sequence[str] | None) -> dict[str, list[float]]:
    """``["delay=0,1,2", "noise=0,0.2"]`` -> ``{"delay": [0, 1, 2], "noise": [0, 0.2]}``.

    Raises
    ------
    RflError
        An item without ``=`` or with a value that is not a number.
    """
    out: dict[str, list[float]] = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = [float(v) for v in text.split(",") if v.strip()]
        except ValueError as exc:
            raise RflError(f"--values must look like delay=0,1,2, got {item!r}") from exc
    return out


#: The ``RunRecord.meta`` key under which the bag reader counts the ``/rfl/reference`` messages
#: without a position it skipped.
SKIPPED_REFERENCES = "skipped_references"


def _note_skipped(record: Any) -> None:
    """Say how many reference messages without a position the bag reader skipped, if any."""
    skipped = int(record.meta.get(SKIPPED_REFERENCES, 0) or 0)
    if skipped:
        print(f"note: skipped {skipped} /rfl/reference message{'s' if skipped != 1 else ''} "
              "without a position (the reference before each holds over it)")


def _given(**options: Any) -> dict[str, Any]:
    """The options given on the command line (the others keep the analysis' defaults)."""
    return {name: value for name, value in options.items() if value is not None}


def _cmd_metrics(args: argparse.Namespace) -> int:
    from rfl_msgs_tools import api

    record = api.read_run(args.bag, require_reference=True)
    _note_skipped(record)
    m = api.run_metrics(record, args.dt)
    if args.json:
        write_json(args.json, m.to_dict())
    print(
        f"{args.bag}: RMSE {m.rmse_deg:.3f} deg, IAE {m.iae:.3f}, ITAE {m.itae:.3f}, "
        f"overshoot {m.overshoot_pct:.2f} %, settling "
        + (f"{m.settling_time_s:.3f} s" if m.settling_time_s is not None else "never")
        + f", e_ss {m.ess_deg:.4f} deg, alpha [{m.alpha_min_deg:.2f}, {m.alpha_max_deg:.2f}]"
        + f" deg, criteria {'met' if m.meets_criteria['all'] else 'not met'}"
    )
    return EXIT_OK


def _cmd_bibo(args: argparse.Namespace) -> int:
    from rfl_msgs_tools import api

    record = api.read_run(args.bag, require_reference=True)
    _note_skipped(record)
    result = api.bibo(record, args.dt, **_given(na=args.na, nb=args.nb, delay=args.delay))
    if args.json:
        write_json(args.json, result.to_dict())
    if args.plot:
        from rfl_msgs_tools.present.plots import plot_poles

        plot_poles(result.poles, args.plot, title=str(args.bag))
    mags = ", ".join(f"{m:.4f}" for m in result.pole_magnitudes)
    print(
        f"{args.bag}: G(z) fit {result.fit_pct:.2f} %, |p| = {mags} -> "
        + ("BIBO stable" if result.bibo_stable else "NOT BIBO stable")
    )
    return EXIT_OK


def _cmd_identify(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from rfl_msgs_tools import api
    from rfl_msgs_tools.analysis.identification.profile import (
        DEFAULT_PROFILE_CONFIDENCE,
        identified_profile,
    )
    from rfl_msgs_tools.present.identification import uncertainty_lines
    from rfl_plant_sim.common.files import check_output_path
    from rfl_plant_sim.plant.model import save_model_file
    from rfl_plant_sim.plant.profile import save_profile

    profile_conf = (DEFAULT_PROFILE_CONFIDENCE if args.profile_confidence is None
                    else args.profile_confidence)
    if args.profile_out:
        check_output_path(args.profile_out, "--profile-out")
    record = api.read_run(args.bag)
    _note_skipped(record)
    start = time.perf_counter()
    orders = parse_orders(args.orders) if args.orders is not None else None
    found = api.identify_run(record, orders, discretization=args.discretization,
                             effects=not args.no_effects,
                             progress=lambda line: print(line, flush=True),
                             **_given(split=args.split, confidence=args.confidence))
    result, effects = found.result, found.effects
    data = found.to_dict()
    data["bag"] = str(args.bag)
    data["seconds"] = round(time.perf_counter() - start, 2)
    if args.json:
        write_json(args.json, data)
    chosen = result.selected
    if args.model_out:
        save_model_file(chosen.model, args.model_out,
                        comment=f"identified from {args.bag} (order {chosen.n}) by rfl identify")
    if args.plot:
        from rfl_msgs_tools.present.plots import plot_identification

        plot_identification(result, args.plot)
    print(f"selected order {result.selected_order}: {result.selection_reason}")
    for line in uncertainty_lines(result):
        print(line)
    for line in effects.lines() if effects is not None else []:
        print(line)
    if args.profile_out:
        sensors, actuator = (effects.profile_sections() if effects is not None
                             else (None, None))
        profile = identified_profile(result, profile_conf, name=Path(args.profile_out).stem,
                                     source=str(args.bag), sensors=sensors, actuator=actuator)
        save_profile(profile, args.profile_out,
                     comment=f"plant profile identified from {args.bag} (order {chosen.n}) by "
                             "rfl identify; docs/profiles.md, Model parameters")
        print(f"profile ({profile_conf:g} region of the parameters) -> {args.profile_out}")
    return EXIT_OK


def _cmd_excite(args: argparse.Namespace) -> int:
    from rfl_inverse_controller.training.data import (
        open_loop_record,
        pseudo_random_square_voltage,
        random_step_voltage,
    )
    from rfl_msgs_tools.bag import record_to_bag
    from rfl_plant_sim.common.files import check_output_path
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    check_output_path(args.out, "--out")
    if args.arrays:
        check_output_path(npz_path(args.arrays), "--arrays")
    if args.profile is not None and args.noise_deg is not None:
        raise RflError("--noise-deg: the noise of a --profile plant is its sensors' "
                       "(leave --noise-deg out)")
    model = load_model_file(args.model or paper_model_path())
    if args.signal == "prbs":
        u = pseudo_random_square_voltage(args.seconds, model.dt, seed=args.seed)
    else:
        u = random_step_voltage(args.seconds, model.dt, seed=args.seed)
    if args.profile is not None:
        from rfl_inverse_controller.training.data import spec_open_loop_record
        from rfl_plant_sim.plant.profile import load_profile

        concrete, spec = load_profile(args.profile).realise(model, args.seed)
        record = spec_open_loop_record(spec, u)
        plant = concrete.describe()
    else:
        noise = EXCITE_NOISE_DEG if args.noise_deg is None else args.noise_deg
        record = open_loop_record(model, u, noise_std_deg=noise, noise_seed=args.seed)
        plant = f"noise {noise:g} deg"
    path = record_to_bag(record, args.out, compression=args.compression)
    if args.arrays:
        import numpy as np

        from rfl_inverse_controller.policy.regressor import PAPER_REGRESSOR
        from rfl_inverse_controller.training.data import inverse_training_set

        X, target = inverse_training_set(record, PAPER_REGRESSOR, model.dt)
        write_npz(args.arrays, {
            "t_s": record.t_s, "theta_deg": record.theta_deg,
            "alpha_deg": record.alpha_deg, "theta_rate_deg_s": record.theta_rate_deg_s,
            "alpha_rate_deg_s": record.alpha_rate_deg_s, "voltage_v": record.command_v,
            "paper_regressor": X, "paper_target_v": target,
            "paper_regressor_labels": np.array(PAPER_REGRESSOR.labels),
        }, compressed=True)
        print(f"arrays (signals and the eq. 13 regressor, {X.shape[0]} rows) -> {args.arrays}")
    print(f"{args.signal}: {record.n_samples} samples ({args.seconds:g} s), {plant}, "
          f"seed {args.seed} -> {path}")
    return EXIT_OK


def _cmd_certificate(args: argparse.Namespace) -> int:
    from rfl_msgs_tools import api
    from rfl_plant_sim.plant.model import load_model_file

    data = api.certificate(
        args.controller,
        include_origin=args.origin,
        model=load_model_file(args.model) if args.model else None,
        delay_samples=args.delay,
        jacobian=args.jacobian,
        saturation_v=args.saturation,
        **_given(theta_ref_deg=args.theta_ref),
    )
    print(data["summary"])
    if "origin" in data:
        print(data["origin"]["summary"])
    for note in data["notes"]:
        print(f"  note: {note}")
    if args.json:
        write_json(args.json, data)
    return EXIT_OK


def _cmd_robustness(args: argparse.Namespace) -> int:
    from rfl_msgs_tools.analysis.robustness import run_robustness
    from rfl_msgs_tools.present.robustness_report import write_robustness
    from rfl_msgs_tools.present.robustness_tables import summary_table
    from rfl_plant_sim.common.files import check_output_path
    from rfl_plant_sim.plant.model import load_model_file

    check_output_path(args.out, "--out")
    if args.monte_carlo is not None:
        return _monte_carlo(args)
    result = run_robustness(
        args.controllers,
        scenario=args.scenario,
        sweeps=args.sweeps,
        values=parse_sweep_values(args.values),
        model=load_model_file(args.model) if args.model else None,
        duration_s=args.duration,
        noise_seed=args.noise_seed,
        linear=not args.no_linear,
        scenarios_file=args.scenarios_file,
        progress=not args.quiet,
    )
    paths = write_robustness(result, args.out, plots=not args.no_plots)
    summary = summary_table(result)
    print(summary.title)
    for row in summary.rows:
        print("  " + " | ".join(row))
    print(f"wrote {paths['json']}, {paths['markdown']} and {len(paths['figures'])} figures")
    return EXIT_OK


def _monte_carlo(args: argparse.Namespace) -> int:
    """``rfl robustness --monte-carlo N``: the robust evaluation over a plant profile."""
    from rfl_msgs_tools import api
    from rfl_msgs_tools.present.monte_carlo_report import monte_carlo_tables, write_monte_carlo

    # the profile's own model (model.file or model.parameters) unless --model names one
    record = api.monte_carlo(
        args.controllers, args.profile, args.monte_carlo, args.seed, model=args.model,
        chunk=args.chunk, workers=args.workers, scheduler=args.scheduler,
        progress=None if args.quiet else (lambda line: print(line, flush=True)))
    paths = write_monte_carlo(record, args.out, plots=not args.no_plots)
    goal = monte_carlo_tables(record)[1]
    print(goal.title)
    print("  " + " | ".join(goal.header))
    for row in goal.rows:
        print("  " + " | ".join(row))
    print(f"wrote {paths['json']} and {paths['markdown']}")
    return EXIT_OK
