#!/usr/bin/env python3
"""The front between nominal speed and robustness over U, for the LQR family, P50 and S200.

The robust goal asks for a controller that settles every nominal plateau within 2.0 s and,
over the uncertainty set U, keeps 99 % of the plants within 2.5 s / 5 % overshoot, with 6 dB /
45° of nominal margin. This script measures where the controllers we can build stand between
those demands:

- **the LQR family**: the shipped LQR recipe with the weight on θ scaled (``--q-theta``), from
  sluggish to aggressive, each designed and exported as the shipped one is;
- **the shipped neural controllers** (``--controllers``, default P50, S200, R200);
- optionally **a trained family** (``--family DIR``): every round of a closed-loop training
  run, as ``rfl train-specialized --keep-rounds DIR`` exports them.

For each: the nominal slowest plateau over the three scenarios (the nominal goal: ≤ 2.0 s),
over ``--plants`` plants drawn from ``uncertain`` (plant i = ``--profile-seed i``) plus U's 16
corners the share of plants with every plateau within 2.5 s and 5 % overshoot and the share
meeting the criteria on all scenarios, and the nominal gain and phase margins. All runs use
the batched offline loop (equal to the lock-step graph to 1e-9).

Writes ``bench/results/robust_front.json``, ``docs/robustness_front.md`` and
``docs/figures/robust_front.png``. ``python bench/robust_front.py [--plants 200]
[--family DIR]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import yaml

from rfl_plant_sim.common.markdown import markdown_grid

ROOT = Path(__file__).resolve().parent.parent
#: θ weights of the LQR family, in units of the shipped recipe's (30 /deg²).
Q_THETA_SCALES = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0)


def lqr_member(scale: float, out_dir: Path) -> str:
    """Export the shipped LQR recipe with its θ weight scaled; the sidecar path."""
    from rfl_inverse_controller.design.lqr import export_lqr
    from rfl_inverse_controller.policy.exported import models_dir

    recipe = yaml.safe_load((models_dir().parent / "config" / "lqr.yaml").read_text())
    recipe["q_output"][0] *= scale
    recipe["name"] = f"lqr_q{scale:g}".replace(".", "p")
    path = out_dir / f"{recipe['name']}.yaml"
    path.write_text(yaml.safe_dump(recipe))
    return str(export_lqr(path, out_dir))


def evaluate(controller: str, plants, model) -> dict:
    """Nominal slowest plateau, the robust shares over ``plants`` and the nominal margins."""
    from rfl_inverse_controller.loop.batched import scenario_metrics
    from rfl_inverse_controller.policy.batch import BatchPolicy
    from rfl_inverse_controller.policy.exported import load_policy
    from rfl_msgs_tools.analysis.robustness.evaluation import nominal_margins
    from rfl_plant_sim.plant.profile import load_profile
    from rfl_reference.scenarios import PAPER_SCENARIOS
    from rfl_reference.tracking.criteria import ROBUST_GOAL

    policy = load_policy(controller)
    batch, spec = BatchPolicy(policy.onnx_path), policy.sidecar.regressor
    nominal = [load_profile("nominal").plant_spec(model)]
    specs = [p.plant_spec(model, noise_seed=s) for p, s in zip(plants.profiles, plants.noise_seeds)]
    slowest = 0.0
    in_goal = [True] * len(specs)
    criteria = [True] * len(specs)
    for scenario in PAPER_SCENARIOS:
        (m,) = scenario_metrics(batch, spec, nominal, scenario, model.dt)
        times = [s.settling_time_s for s in m.steps]
        slowest = float("inf") if None in times or slowest == float("inf") else \
            max(slowest, *times)
        for i, r in enumerate(scenario_metrics(batch, spec, specs, scenario, model.dt)):
            criteria[i] &= bool(r.meets_criteria["all"])
            in_goal[i] &= all(s.settling_time_s is not None
                              and s.settling_time_s <= ROBUST_GOAL["settling_time_s"]
                              and s.overshoot_pct <= ROBUST_GOAL["overshoot_pct"]
                              for s in r.steps)
    margins = nominal_margins(controller, model)
    return {
        "controller": policy.name,
        "nominal_slowest_plateau_s": None if slowest == float("inf") else slowest,
        "in_robust_goal_pct": 100.0 * sum(in_goal) / len(in_goal),
        "criteria_all_scenarios_pct": 100.0 * sum(criteria) / len(criteria),
        "gain_margin_db": margins.get("gain_margin_db"),
        "phase_margin_deg": margins.get("phase_margin_deg"),
    }


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    family = [r for r in rows if r["controller"].startswith("lqr_q")]
    ax.plot([r["nominal_slowest_plateau_s"] for r in family],
            [r["in_robust_goal_pct"] for r in family], "o-", label="LQR family (θ weight ×0.1–30)")
    for r in family:
        ax.annotate(r["controller"].removeprefix("lqr_q").replace("p", ".") + "×",
                    (r["nominal_slowest_plateau_s"], r["in_robust_goal_pct"]),
                    textcoords="offset points", xytext=(4, 4), fontsize=8)
    trained = [r for r in rows if r.get("family") and r["nominal_slowest_plateau_s"]]
    if trained:
        ax.plot([r["nominal_slowest_plateau_s"] for r in trained],
                [r["in_robust_goal_pct"] for r in trained], ".:", color="purple",
                label="robust training, round by round")
    for r in rows:
        if not r["controller"].startswith("lqr_q") and not r.get("family") \
                and r["nominal_slowest_plateau_s"]:
            ax.plot(r["nominal_slowest_plateau_s"], r["in_robust_goal_pct"], "s",
                    label=r["controller"])
    ax.axvline(2.0, color="grey", ls="--", lw=0.8)
    ax.axhline(99.0, color="grey", ls="--", lw=0.8)
    ax.fill_between([0, 2.0], 99.0, 101.0, color="green", alpha=0.12, label="robust goal")
    ax.set_xlim(left=min(1.5, *(r["nominal_slowest_plateau_s"] or 9 for r in rows)) - 0.05)
    ax.set_ylim(0, 101)
    ax.set_xlabel("nominal: slowest plateau of the three scenarios, s")
    ax.set_ylabel("over U: plants with every plateau ≤ 2.5 s, ≤ 5 % OS, %")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def render(result: dict, out: Path, figure: Path) -> str:
    def num(v, fmt):  # noqa: ANN001, ANN202
        return "never" if v is None else format(v, fmt)

    source = out.relative_to(ROOT) if out.is_relative_to(ROOT) else out
    lines = [
        "# The front between nominal speed and robustness over U",
        "",
        f"Generated by `bench/robust_front.py --plants {result['plants']}`; raw data in "
        f"`{source}`. Each controller runs the three scenarios on the nominal "
        f"plant and on {result['plants']} plants drawn from `uncertain` (seed 0) plus U's "
        f"{result['corners']} corners, in the batched offline loop.",
        "",
        *markdown_grid(
            ("controller", "nominal slowest plateau [s]",
             "over U: every plateau ≤ 2.5 s, ≤ 5 % OS", "over U: criteria on all scenarios",
             "nominal GM / PM"),
            [(r["controller"], num(r["nominal_slowest_plateau_s"], ".3f"),
              f"{r['in_robust_goal_pct']:.1f} %", f"{r['criteria_all_scenarios_pct']:.1f} %",
              f"{num(r['gain_margin_db'], '.1f')} dB / {num(r['phase_margin_deg'], '.1f')}°")
             for r in result["rows"]], "lrrrl"),
    ]
    lines += [
        "",
        "The goal is the corner up and left of (2.0 s, 99 %).",
        "",
        f"![front]({figure.relative_to(ROOT / 'docs')})",
        "",
        "Why P50 and the LQR family stop near 91–94 % and which plants they miss: "
        "docs/robustness.md,",
        '"The front, and what the bound says" (the LP settling bound of '
        "`bench/settling_bound_u.py`).",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", type=int, default=200)
    parser.add_argument("--controllers", nargs="+", default=["P50", "S200", "R200"])
    parser.add_argument("--family", default=None, metavar="DIR",
                        help="sidecars of a trained family (rfl train-specialized --keep-rounds)")
    parser.add_argument("--out", default=str(ROOT / "bench" / "results" / "robust_front.json"))
    args = parser.parse_args(argv)
    from tqdm import tqdm

    from rfl_msgs_tools.analysis.robustness.monte_carlo import sample_plants
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path
    from rfl_plant_sim.plant.profile import load_profile

    model = load_model_file(paper_model_path())
    plants = sample_plants(load_profile("uncertain"), args.plants, seed=0)
    work = Path(tempfile.mkdtemp(prefix="rfl_front_"))
    controllers = [lqr_member(s, work) for s in Q_THETA_SCALES] + list(args.controllers)
    family = sorted(str(p) for p in Path(args.family).glob("*.json")) if args.family else []
    started = time.perf_counter()
    rows = [evaluate(c, plants, model) for c in tqdm(controllers, desc="controllers")]
    rows += [{**evaluate(c, plants, model), "family": True}
             for c in tqdm(family, desc="trained family")]
    result = {"benchmark": "robust_front", "plants": args.plants,
              "corners": len(plants.profiles) - plants.sampled, "q_theta_scales": Q_THETA_SCALES,
              "wall_s": round(time.perf_counter() - started, 1), "rows": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    figure = ROOT / "docs" / "figures" / "robust_front.png"
    plot(rows, figure)
    (ROOT / "docs" / "robustness_front.md").write_text(render(result, out, figure))
    for r in rows:
        print(r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
