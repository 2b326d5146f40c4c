"""The excitation docs/commissioning.md prescribes pins the flexible mode down to +-2 % (95 %)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np

from rfl_plant_sim.plant.model import load_model_file, paper_model_path

RFL = [sys.executable, "-m", "rfl_msgs_tools.cli.main"]
#: The documented length for +-2 % at up to 0.1 deg of noise (docs/commissioning.md), s.
SECONDS = "30"


def rfl(*args: str) -> subprocess.CompletedProcess[str]:
    result = subprocess.run([*RFL, *args], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return result


def test_documented_excitation_gives_the_flexible_mode_within_two_percent(tmp_path) -> None:
    """30 s of ``rfl excite``'s PRBS at 0.1 deg of noise (ten times the bench's), a seed used
    nowhere else: the 95 % half-width of f_n is at most 2 % and the interval holds the truth.
    """
    bag = tmp_path / "excite"
    rfl("excite", "--seconds", SECONDS, "--noise-deg", "0.1", "--seed", "31337", "--out", str(bag))
    out = tmp_path / "ident.json"
    rfl("identify", str(bag), "--json", str(out), "--no-effects")
    data = json.loads(out.read_text())
    sel = next(o for o in data["orders"] if o["n"] == data["selected_order"])
    f = sel["uncertainty"]["quantities"]["flex_natural_frequency_hz"]
    assert sel["uncertainty"]["confidence"] == 0.95
    assert (f["high"] - f["low"]) / 2 <= 0.02 * f["value"]
    lam = np.linalg.eigvals(load_model_file(paper_model_path()).A)
    true_hz = abs(lam[np.argmax(lam.imag)]) / (2 * math.pi)
    assert f["low"] <= true_hz <= f["high"]
