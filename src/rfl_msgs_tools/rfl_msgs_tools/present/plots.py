"""PNG figures of runs (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rfl_plant_sim.common.files import write_atomic
from rfl_plant_sim.common.records import RunRecord

__all__ = [
    "FIGURE_DPI",
    "plot_identification",
    "plot_poles",
    "plot_run",
    "plot_runs",
    "pyplot",
    "save_figure",
]

#: Resolution of every PNG, dots per inch.
FIGURE_DPI = 110


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: str | Path) -> Path:
    """Lay out, write the PNG (creating its folder) and release the figure."""
    plt = pyplot()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=FIGURE_DPI)
    plt.close(fig)
    write_atomic(path, buffer.getvalue())
    return path


def plot_run(record: RunRecord, path: str | Path, title: str = "") -> Path:
    """θ with θ_ref, α, and u against time, one PNG."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(record.t_s, record.ref_deg, "k--", lw=1, label="θ_ref")
    axes[0].plot(record.t_s, record.theta_deg, lw=1.2, label="θ")
    axes[0].set_ylabel("θ [deg]")
    axes[0].legend(loc="best")
    axes[1].plot(record.t_s, record.alpha_deg, lw=1.0, color="tab:orange")
    axes[1].set_ylabel("α [deg]")
    axes[2].plot(record.t_s, record.command_v, lw=0.8, color="tab:green", label="commanded")
    axes[2].plot(record.t_s, record.applied_v, lw=0.8, color="tab:red", alpha=0.6,
                 label="applied")
    axes[2].set_ylabel("u [V]")
    axes[2].set_xlabel("t [s]")
    axes[2].legend(loc="best")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if title:
        axes[0].set_title(title)
    return save_figure(fig, path)


def plot_runs(
    records: Sequence[tuple[str, RunRecord]], path: str | Path, title: str = ""
) -> Path:
    """θ (with θ_ref) and α of several labelled runs of one scenario, one PNG."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    if records:
        first = records[0][1]
        axes[0].plot(first.t_s, first.ref_deg, "k--", lw=1, label="θ_ref")
    for label, rec in records:
        axes[0].plot(rec.t_s, rec.theta_deg, lw=1.0, label=label)
        axes[1].plot(rec.t_s, rec.alpha_deg, lw=0.8, label=label)
    axes[0].set_ylabel("θ [deg]")
    axes[1].set_ylabel("α [deg]")
    axes[1].set_xlabel("t [s]")
    axes[0].legend(loc="best", fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if title:
        axes[0].set_title(title)
    return save_figure(fig, path)


_INTERVAL_LABELS = (
    ("flex_natural_frequency_hz", "f_n"), ("flex_damping_ratio", "ζ"),
    ("motor_pole_rad_s", "motor pole"), ("slow_pole_rad_s", "rigid-body pole"),
    ("motor_velocity_gain_deg_s_per_v", "motor gain"), ("dc_gain_theta_deg_per_v", "DC θ"),
    ("dc_gain_alpha_deg_per_v", "DC α"),
)


def _plot_intervals(ax: Any, unc: Any) -> None:
    """Error bars: each named quantity's interval as % of its estimate."""
    labels, lows, highs = [], [], []
    for key, label in _INTERVAL_LABELS:
        q = unc.quantities.get(key)
        if q is None or q.value == 0:
            continue
        labels.append(f"{label} = {q.value:.4g} {'' if q.unit == '-' else q.unit}")
        lows.append(100 * (q.low - q.value) / abs(q.value))
        highs.append(100 * (q.high - q.value) / abs(q.value))
    y = list(range(len(labels)))
    ax.errorbar([0.0] * len(y), y, xerr=[[-v for v in lows], highs], fmt="o", color="C1",
                capsize=4)
    ax.set_yticks(y, labels, fontsize=8)
    ax.invert_yaxis()
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set_xlabel(f"{100 * unc.confidence:g} % interval, % of the estimate")
    ax.grid(True, axis="x", alpha=0.3)


def plot_poles(poles: Sequence[complex], path: str | Path, title: str = "") -> Path:
    """Poles in the z-plane with the unit circle, one PNG."""
    import numpy as np

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 5))
    angle = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(angle), np.sin(angle), "k-", lw=0.8, label="|z| = 1")
    p = np.asarray(poles, dtype=complex)
    ax.plot(p.real, p.imag, "rx", ms=10, mew=2, label="poles")
    ax.set_aspect("equal")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left")
    if title:
        ax.set_title(title, fontsize=9)
    return save_figure(fig, path)


def plot_identification(result: Any, path: str | Path) -> Path:
    """Measured against free-run simulated θ and α on the validation part, per order.

    With the selected order's uncertainty: its free run gets the band ``± z std`` of the
    parameters' covariance, and a third panel shows each named quantity's interval relative to
    its estimate (%), as error bars.
    """
    plt = pyplot()
    sel = result.selected
    unc = getattr(sel, "uncertainty", None)
    rows = 3 if unc is not None else 2
    fig, axes = plt.subplots(rows, 1, figsize=(10, 3 * rows),
                             gridspec_kw={"height_ratios": [1] * 2 + [0.9] * (rows - 2)})
    axes[1].sharex(axes[0])
    first = result.orders[0]
    for i, name in enumerate(("θ", "α")):
        axes[i].plot(first.t_val, first.y_val[:, i], "k-", lw=1.2, label="measured")
        for order in result.orders:
            style = "-" if order.n == result.selected_order else ":"
            fit = order.fit_free_run_pct["theta" if i == 0 else "alpha"]
            axes[i].plot(order.t_val, order.y_val_free_run[:, i], style, lw=0.8,
                         label=f"n={order.n} ({fit:.1f} %)")
        if unc is not None and unc.free_run_std.shape[0] == sel.t_val.shape[0]:
            from rfl_msgs_tools.analysis.identification.uncertainty import z_value

            half = z_value(unc.confidence) * unc.free_run_std[:, i]
            axes[i].fill_between(sel.t_val, sel.y_val_free_run[:, i] - half,
                                 sel.y_val_free_run[:, i] + half, color="C1", alpha=0.35,
                                 lw=0, label=f"n={sel.n} {100 * unc.confidence:g} % band")
        axes[i].set_ylabel(f"{name} [deg]")
        axes[i].grid(True, alpha=0.3)
        axes[i].legend(loc="upper right", fontsize=7, ncol=3)
    axes[1].set_xlabel("t [s]")
    axes[0].set_title(f"validation, free run; selected order {result.selected_order}")
    if unc is not None:
        _plot_intervals(axes[2], unc)
    fig.tight_layout()
    return save_figure(fig, path)
