"""The bags of a commissioning: which are open loop, and whether they can support it.

Commissioning identifies from one open-loop excitation record: the first open-loop bag given
(a bag with no reference topic, as ``rfl excite`` and a recorder on an open-loop driver write
it). Its identification is one record: bags are not concatenated, since each starts from its
own initial state and a joint record would hold a jump the model cannot explain. Every further
open-loop bag validates the identified model instead (its free-run fit,
:func:`free_run_fit`); closed-loop bags are listed and not used. :func:`check_excitation`
refuses a record that is too short, mostly saturated, or whose tip deflection never rises
above its noise floor (no excitation of the flexible mode).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_msgs_tools.bag import read_run
from rfl_msgs_tools.commission.errors import CommissionError
from rfl_plant_sim.common.records import RunRecord
from rfl_plant_sim.plant.limits import SATURATION_V
from rfl_plant_sim.plant.model import PlantModel

__all__ = ["CommissionBags", "alpha_noise_floor", "check_excitation", "free_run_fit",
           "io_arrays", "read_bags"]

FloatArray = NDArray[np.float64]
#: A sample whose applied voltage is within this fraction of the limit counts as saturated.
SATURATED_AT = 0.999


@dataclass(frozen=True)
class CommissionBags:
    """The bags read: the excitation record, the other open-loop ones, the closed-loop paths."""

    excitation_path: Path
    excitation: RunRecord
    validation: tuple[tuple[Path, RunRecord], ...]
    closed_loop: tuple[Path, ...]


def _open_loop(record: RunRecord) -> bool:
    return not bool(np.any(np.isfinite(record.ref_deg)))


def read_bags(paths: Sequence[str | Path]) -> CommissionBags:
    """Read every bag; the first open-loop one is the excitation (module docstring).

    Raises
    ------
    CommissionError
        No bag given, or none of them is open loop.
    """
    if not paths:
        raise CommissionError("no bag given")
    open_loop: list[tuple[Path, RunRecord]] = []
    closed: list[Path] = []
    for p in paths:
        record = read_run(p)
        (open_loop.append((Path(p), record)) if _open_loop(record) else closed.append(Path(p)))
    if not open_loop:
        raise CommissionError(
            f"open loop missing: none of {', '.join(str(p) for p in paths)} is an open-loop "
            "excitation (a bag without /rfl/reference, e.g. recorded while rfl excite drives "
            "the rig)")
    (first, record), *rest = open_loop
    return CommissionBags(first, record, tuple(rest), tuple(closed))


def io_arrays(record: RunRecord) -> tuple[FloatArray, FloatArray, float]:
    """``u`` (applied voltage, V), ``y`` ([theta, alpha], deg) and ``dt`` (s) of a record, as
    ``rfl identify`` takes them (the last sample, whose applied voltage the bag lacks, dropped).
    """
    u = np.asarray(record.applied_v[:-1], dtype=np.float64)
    y = np.column_stack([record.theta_deg, record.alpha_deg])[:-1]
    dt = float(np.median(np.diff(record.t_s)))
    return u, y, dt


def alpha_noise_floor(alpha_deg: FloatArray) -> float:
    """The noise of alpha, deg: the robust standard deviation (1.4826 x the median absolute
    deviation) of its second difference over ``sqrt(6)``. White noise of std s has a second
    difference of std ``sqrt(6) s``; a mode sampled far above its frequency adds little to it,
    and the median ignores the few samples where a voltage step jerks the link. Quantisation
    alone (no noise) counts as its uniform error, ``q / sqrt(12)`` at most.
    """
    d2 = np.diff(np.asarray(alpha_deg, dtype=np.float64), 2)
    if not d2.size:
        return 0.0
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return 1.4826 * mad / np.sqrt(6.0)


def check_excitation(path: Path, record: RunRecord, ident: Mapping[str, Any]) -> dict[str, Any]:
    """The checks of the excitation record, as measured; raises on the first that fails.

    Raises
    ------
    CommissionError
        Shorter than ``min_seconds``; a constant voltage; more than ``max_saturated_fraction``
        of samples at the limit; alpha's RMS below ``min_alpha_to_noise`` x its noise floor.
    """
    u, y, dt = io_arrays(record)
    seconds = u.size * dt
    if seconds < float(ident["min_seconds"]):
        raise CommissionError(f"{path}: too short: {seconds:.1f} s of open loop, commissioning "
                              f"needs at least {float(ident['min_seconds']):g} s")
    if not np.all(np.isfinite(u)) or float(np.std(u)) == 0.0:
        raise CommissionError(f"{path}: no excitation: the applied voltage is constant")
    saturated = float(np.mean(np.abs(u) >= SATURATED_AT * SATURATION_V))
    if saturated > float(ident["max_saturated_fraction"]):
        raise CommissionError(
            f"{path}: saturated: {100 * saturated:.1f} % of samples at the {SATURATION_V:g} V "
            f"limit (at most {100 * float(ident['max_saturated_fraction']):g} %)")
    alpha = y[:, 1]
    rms = float(np.std(alpha))
    floor = alpha_noise_floor(alpha)
    ratio = rms / floor if floor > 0 else (np.inf if rms > 0 else 0.0)
    if ratio < float(ident["min_alpha_to_noise"]):
        raise CommissionError(
            f"{path}: no excitation of the flexible mode: alpha's RMS {rms:.3g} deg is "
            f"{ratio:.2g} x its noise floor {floor:.3g} deg (at least "
            f"{float(ident['min_alpha_to_noise']):g} x)")
    return {"bag": str(path), "seconds": seconds, "samples": int(u.size), "dt_s": dt,
            "saturated_fraction": saturated, "alpha_rms_deg": rms,
            "alpha_noise_floor_deg": floor, "alpha_to_noise": float(ratio)}


def free_run_fit(model: PlantModel, record: RunRecord) -> dict[str, float]:
    """Free-run fit of ``model`` on an open-loop record (from rest at its first sample), %:
    ``100 (1 - |y - y_sim| / |y - mean y|)`` per output.
    """
    u, y, _dt = io_arrays(record)
    Ad, Bd = model.discrete()
    x = np.zeros(model.order)
    ysim = np.empty_like(y)
    for k in range(u.size):
        ysim[k] = model.C @ x
        x = Ad @ x + Bd[:, 0] * u[k]
    ysim += y[0] - ysim[0]
    fit = {}
    for j, name in enumerate(("theta", "alpha")):
        den = float(np.linalg.norm(y[:, j] - y[:, j].mean()))
        fit[name] = 100.0 * (1.0 - float(np.linalg.norm(y[:, j] - ysim[:, j])) / den) \
            if den > 0 else float("nan")
    return fit
