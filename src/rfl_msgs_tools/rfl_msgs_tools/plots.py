"""PNG figures of runs (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from rfl_plant_sim.records import RunRecord

__all__ = ["plot_run", "plot_runs"]

FIGURE_DPI = 110


def _pyplot():  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_run(record: RunRecord, path: str | Path, title: str = "") -> Path:
    """θ with θ_ref, α, and u against time, one PNG."""
    plt = _pyplot()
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
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)
    return path


def plot_runs(
    records: Sequence[tuple[str, RunRecord]], path: str | Path, title: str = ""
) -> Path:
    """θ (with θ_ref) and α of several labelled runs of one scenario, one PNG."""
    plt = _pyplot()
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
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=FIGURE_DPI)
    plt.close(fig)
    return path
