"""Robustness figures: per sweep, six metrics against the perturbation, a line per controller."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rfl_msgs_tools.analysis.robustness import RobustnessResult
from rfl_msgs_tools.present.plots import pyplot, save_figure
from rfl_reference.tracking.criteria import ACCEPTANCE

__all__ = ["PANELS", "plot_robustness"]

#: The panels of each figure: the point's key and the axis label.
PANELS = (("settling_time_s", "t_s ±2 % [s]"), ("overshoot_pct", "overshoot [%]"),
          ("ess_deg", "|e_ss| [°]"), ("alpha_peak_deg", "|α| peak [°]"),
          ("iae", "IAE [°·s]"), ("spectral_radius", "ρ linearised loop"))
# dashed limit lines: the stability bound of rho and the acceptance limits
_LIMITS = {"spectral_radius": 1.0, "settling_time_s": ACCEPTANCE["settling_time_s"],
           "alpha_peak_deg": ACCEPTANCE["alpha_peak_deg"]}


def plot_robustness(result: RobustnessResult, out_dir: str | Path) -> list[Path]:
    """One PNG per sweep, ``out_dir/robustness_<sweep>.png``; returns their paths.

    A red x marks a point that is not stable; a gap, a metric that is not defined (not
    settled); dashed lines are the limits.
    """
    plt = pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for sweep in result.sweeps:
        fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
        for c in result.controllers:
            pts = result.select(c, sweep["name"])
            x = np.array([p["value"] for p in pts])
            stable = np.array([bool(p["stable"]) for p in pts])
            for ax, (key, label) in zip(axes.ravel(), PANELS):
                if key == "spectral_radius":
                    y = [(p.get("linear") or {}).get(key) for p in pts]
                else:
                    y = [(p["metrics"] or {}).get(key) for p in pts]
                y = np.array([np.nan if v is None else abs(v) if key == "ess_deg" else v
                              for v in y], dtype=float)
                ax.plot(x, y, "o-", ms=4, lw=1.2, label=c)
                bad = ~stable & np.isfinite(y)
                if bad.any():
                    ax.plot(x[bad], y[bad], "x", color="red", ms=9, mew=2)
                ax.set_ylabel(label)
        for ax, (key, _) in zip(axes.ravel(), PANELS):
            ax.grid(True, alpha=0.3)
            ax.set_xlabel(sweep["unit"])
            if key in _LIMITS:
                ax.axhline(_LIMITS[key], color="k", lw=0.8, ls="--")
        axes[0, 0].legend(loc="best", fontsize=8)
        fig.suptitle(f"Robustness: {sweep['title']} ({result.scenario}); red x: not stable, "
                     "gaps: not settled; dashed: limits")
        paths.append(save_figure(fig, out_dir / f"robustness_{sweep['name']}.png"))
    return paths
