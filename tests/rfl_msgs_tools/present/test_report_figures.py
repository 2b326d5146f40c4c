"""``rfl report`` embeds only PNG files inside the campaign folder."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import pytest

from rfl_msgs_tools.present.report import ReportError, render_report
from rfl_plant_sim.common.errors import RflError

PNG = b"\x89PNG\r\n\x1a\n" + b"\x00\x00\x00\rIHDR fake image body"
SECRET = b"\x89PNG\r\n\x1a\n secret outside the campaign"


def _campaign(folder: Path, figures: dict[str, object]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "campaign.json").write_text(
        json.dumps({"runs": [], "paper": {}, "figures": figures}))
    return folder


@pytest.fixture
def layout(tmp_path) -> tuple[Path, Path]:
    """``tmp_path/a/b/campaign`` and a PNG-looking file outside it."""
    outside = tmp_path / "outside.png"
    outside.write_bytes(SECRET)
    return tmp_path / "a" / "b" / "campaign", outside


def _refused(folder: Path, shown: str, reason: str) -> None:
    with pytest.raises(ReportError) as info:
        render_report(folder)
    text = str(info.value)
    assert isinstance(info.value, RflError) and "\n" not in text
    assert text.startswith(f"{folder / 'campaign.json'}: figure ") and shown in text, text
    assert reason in text, text
    assert not (folder / "report.html").exists()


def test_a_png_inside_the_folder_is_embedded(layout) -> None:
    folder, _ = layout
    (folder / "figs").mkdir(parents=True)
    (folder / "figs" / "step.png").write_bytes(PNG)
    report = render_report(_campaign(folder, {"step": "figs/step.png",
                                              "missing": "figs/none.png"})).read_text()
    assert base64.b64encode(PNG).decode("ascii") in report
    assert report.count("<img") == 1  # a missing figure is left out, as before


def test_a_relative_path_out_of_the_folder_is_refused(layout) -> None:
    folder, _ = layout
    _campaign(folder, {"step": "../../../outside.png"})
    _refused(folder, "../../../outside.png", "outside the campaign folder")


def test_a_traversal_to_a_system_file_is_refused(layout) -> None:
    folder, _ = layout
    _campaign(folder, {"step": "../../../../../../../../../../etc/passwd"})
    _refused(folder, "etc/passwd", "outside the campaign folder")


def test_an_absolute_path_is_refused(layout) -> None:
    folder, outside = layout
    _campaign(folder, {"step": str(outside)})
    _refused(folder, str(outside), "outside the campaign folder")


def test_a_symlink_out_of_the_folder_is_refused(layout) -> None:
    folder, outside = layout
    folder.mkdir(parents=True)
    (folder / "step.png").symlink_to(outside)
    _campaign(folder, {"step": "step.png"})
    _refused(folder, "step.png", "outside the campaign folder")


@pytest.mark.parametrize(("name", "content"), [("notes.txt", PNG), ("fake.png", b"#!/bin/sh")])
def test_a_file_that_is_not_a_png_is_refused(layout, name: str, content: bytes) -> None:
    folder, _ = layout
    folder.mkdir(parents=True)
    (folder / name).write_bytes(content)
    _campaign(folder, {"step": name})
    _refused(folder, name, "not a PNG")


def test_a_figure_that_is_not_a_path_is_refused(layout) -> None:
    folder, _ = layout
    _campaign(folder, {"step": 3})
    _refused(folder, "3", "must be a path")


def test_a_robustness_figure_out_of_the_folder_is_refused(layout) -> None:
    folder, _ = layout
    _campaign(folder, {})
    robustness = folder / "robustness"
    robustness.mkdir()
    (robustness / "robustness.json").write_text(json.dumps({
        "format": "rfl-hil-robustness", "version": 1, "controllers": {}, "scenario": "step",
        "duration_s": 1.0, "model": "m", "sweeps": [{"name": "gain", "title": "Gain",
                                                     "unit": "x"}],
        "points": [], "figures": {"gain": "../../../../outside.png"}}))
    with pytest.raises(ReportError) as info:
        render_report(folder)
    text = str(info.value)
    assert text.startswith(f"{robustness / 'robustness.json'}: figure "), text
    assert "../../../../outside.png" in text and "outside the campaign folder" in text
