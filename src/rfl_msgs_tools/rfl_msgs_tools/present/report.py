"""``rfl report DIR``: one self-contained HTML page of a campaign (tables and figures inline)."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

from rfl_msgs_tools.analysis.robustness import find_robustness_json
from rfl_msgs_tools.present.campaign_tables import campaign_tables
from rfl_msgs_tools.present.html import ReportError, image_html, read_figure, table_html
from rfl_msgs_tools.present.monte_carlo_report import monte_carlo_html
from rfl_msgs_tools.present.robustness_report import robustness_html
from rfl_plant_sim.common.files import content_of, read_json_file, write_atomic

__all__ = ["STYLE", "ReportError", "render_report"]

#: The page's CSS.
STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 3px 8px; text-align: right; }
th { background: #eee; } td:first-child { text-align: left; font-weight: bold; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }
.note { color: #555; font-size: 0.85em; }
"""


def render_report(folder: str | Path, extra_sections: list[tuple[str, str]] | None = None) -> Path:
    """Write ``folder/report.html`` from ``folder/campaign.json`` and its figures.

    Every figure path (``campaign.json``'s ``figures``, ``robustness.json``'s) is resolved
    against the folder of the JSON file that names it and must be a PNG inside ``folder``.

    Raises
    ------
    ReportError
        Naming the file and the field or figure: ``campaign.json`` missing or malformed; a
        figure that resolves outside ``folder`` (after following symlinks) or is not a PNG.
    """
    folder = Path(folder)
    source = folder / "campaign.json"
    if not source.is_file():
        raise ReportError(f"{source}: not found; run 'rfl campaign --out {folder}' first")
    campaign = read_json_file(source, "campaign", ReportError)
    if not isinstance(campaign, dict):
        raise ReportError(f"{source}: expected a JSON object")
    for key in ("runs", "paper"):
        if key not in campaign:
            raise ReportError(f"{source}: missing field '{key}'")
    with content_of(source, ReportError):
        parts = _campaign_parts(folder, source, campaign)
    for title, body in extra_sections or []:
        parts.append(f"<h2>{html.escape(title)}</h2>{body}")
    parts.append("</body></html>")
    out = folder / "report.html"
    write_atomic(out, "\n".join(parts))
    return out


def _campaign_parts(folder: Path, source: Path, campaign: dict[str, Any]) -> list[str]:
    """The report's HTML up to its extra sections, from ``campaign`` (read from ``source``)."""
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>RFL-HIL campaign</title>",
        f"<style>{STYLE}</style></head><body>",
        "<h1>RFL-HIL campaign</h1>",
        f"<p>Controllers: {html.escape(', '.join(campaign.get('controllers', {})))}. "
        f"Best neural controller (step, criteria then IAE): "
        f"<b>{html.escape(str(campaign.get('best_neural')))}</b>. "
        "Every number below is computed from the run's bag; the paper's values stand beside "
        "ours.</p>",
    ]
    if campaign.get("robust_best_neural") is not None:
        parts.append(f"<p>Robust best neural controller (over the plant profile): "
                     f"<b>{html.escape(str(campaign['robust_best_neural']))}</b>: "
                     f"{html.escape(str(campaign.get('robust_best_neural_rule')))}.</p>")
    parts += [table_html(t) for t in campaign_tables(campaign["runs"], campaign["paper"])]
    if campaign.get("monte_carlo"):
        mc = (folder / str(campaign["monte_carlo"])).resolve()
        if not mc.is_relative_to(folder.resolve()) or not mc.is_file():
            raise ReportError(f"{source}: monte_carlo {campaign['monte_carlo']!r} is not a file "
                              "inside the campaign folder")
        parts.append("<h2>Over uncertain plants: Monte-Carlo and corners</h2>")
        parts.append(monte_carlo_html(mc, folder))
    parts.append("<h2>Figures (analogues of the paper's Figures 5–10)</h2>")
    for scenario, rel in campaign.get("figures", {}).items():
        png = read_figure(rel, folder, folder, source)
        if png is not None:
            parts.append(f"<h3>{html.escape(scenario)}</h3>{image_html(png, scenario)}")
    robustness = find_robustness_json(folder)  # DIR/robustness.json or DIR/robustness/...
    if robustness is not None:
        parts.append("<h2>Robustness sweeps (paper §3.13, future work)</h2>")
        parts.append(robustness_html(robustness, root=folder))
    return parts
