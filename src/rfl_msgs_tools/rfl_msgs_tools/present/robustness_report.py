"""A robustness result as files and report sections: ``robustness.json``, ``robustness.md``, the
PNGs, and the HTML section of the campaign report.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

from rfl_msgs_tools.analysis.robustness import RobustnessResult
from rfl_msgs_tools.present.html import ReportError, image_html, read_figure, table_html
from rfl_msgs_tools.present.markdown import table_markdown
from rfl_msgs_tools.present.robustness_plots import plot_robustness
from rfl_msgs_tools.present.robustness_tables import robustness_tables
from rfl_plant_sim.common.files import content_of, read_json_file, write_atomic

__all__ = ["robustness_html", "robustness_markdown", "write_robustness"]

# heading level of the tables in robustness.md (under the page's title)
_TABLE_LEVEL = 2


def robustness_markdown(result: RobustnessResult) -> str:
    """``robustness.md``: the tables, then the definitions."""
    intro = (f"# Robustness sweeps ({result.scenario}, {result.duration_s:g} s, "
             f"model {result.model})\n\n"
             "Controllers are fixed (designed or trained on the nominal model); only the "
             "plant changes, one parameter at a time.\n")
    definitions = "\n".join(["## Definitions", "",
                             *(f"- **{k}**: {v}" for k, v in result.definitions.items())])
    tables = [table_markdown(t, _TABLE_LEVEL) for t in robustness_tables(result)]
    return "\n".join([intro, *tables, definitions]) + "\n"


def write_robustness(
    result: RobustnessResult, out_dir: str | Path, plots: bool = True
) -> dict[str, Any]:
    """Write ``robustness.json``, ``robustness.md`` and (``plots``) the PNGs into ``out_dir``.

    Returns
    -------
    dict
        ``json`` and ``markdown``: the two files; ``figures``: the PNGs (empty without plots).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    data = result.to_dict()
    if plots:
        data["figures"] = {p.stem.removeprefix("robustness_"): p.name
                           for p in plot_robustness(result, out_dir)}
    write_atomic(out_dir / "robustness.json", json.dumps(data, indent=2, allow_nan=False) + "\n")
    write_atomic(out_dir / "robustness.md", robustness_markdown(result))
    return {"json": out_dir / "robustness.json", "markdown": out_dir / "robustness.md",
            "figures": [out_dir / f for f in data.get("figures", {}).values()]}


def robustness_html(path: str | Path, root: str | Path | None = None) -> str:
    """HTML body of the report's robustness section (tables and inline PNGs).

    Parameters
    ----------
    path
        The ``robustness.json``; its figures are resolved against its folder.
    root
        The folder every figure must lie in (the campaign folder); ``path``'s folder by
        default.

    Raises
    ------
    ReportError
        A figure resolves outside ``root`` or is not a PNG (see
        :func:`~rfl_msgs_tools.present.html.read_figure`).
    """
    path = Path(path)
    root = path.parent if root is None else Path(root)
    data = read_json_file(path, "robustness result", ReportError)
    with content_of(path, ReportError):
        result = RobustnessResult.from_dict(data)
    parts = [f"<p>Scenario <b>{html.escape(result.scenario)}</b>, "
             f"{result.duration_s:g} s, offline simulator (the lock-step graph's code). "
             "Controllers fixed, one plant parameter perturbed at a time.</p>"]
    summary, *per_sweep = robustness_tables(result)
    parts.append(table_html(summary))
    figures = data.get("figures", {})
    for sweep, table in zip(result.sweeps, per_sweep):
        parts.append(table_html(table))
        fig = figures.get(sweep["name"])
        png = read_figure(fig, path.parent, root, path) if fig else None
        if png is not None:
            parts.append(image_html(png, sweep["name"]))
    return "\n".join(parts)
