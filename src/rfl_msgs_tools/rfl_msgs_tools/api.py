"""The bench's analyses for a Python script: what ``rfl metrics``, ``rfl bibo``,
``rfl identify``, ``rfl certificate`` and ``rfl robustness --monte-carlo`` do, as functions.

Each takes a bag folder (or a :class:`~rfl_plant_sim.common.records.RunRecord` already read
with :func:`read_run`) and returns the result object the command prints and writes as JSON
(each has ``to_dict()``); the commands call these same functions. Heavy imports wait for the
call. docs/scripting.md walks through them; docs/examples/analyse_bags.py is a whole script.

Example
-------
>>> from rfl_msgs_tools import api
>>> record = api.read_run("bags/lqr_step")          # arrays: t_s, theta_deg, ref_deg, ...
>>> api.run_metrics(record).settling_time_s          # s
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rfl_plant_sim.plant.limits import NOMINAL_DT_S

if TYPE_CHECKING:
    from rfl_msgs_tools.analysis.bibo import BiboResult
    from rfl_msgs_tools.analysis.identification.effects import BagEffects
    from rfl_msgs_tools.analysis.identification.result import IdentificationResult
    from rfl_plant_sim.common.records import RunRecord
    from rfl_reference.tracking.metrics import RunMetrics

__all__ = [
    "IdentifiedRun",
    "bibo",
    "certificate",
    "identify_run",
    "monte_carlo",
    "plot_run",
    "read_run",
    "run_metrics",
]


def read_run(bag: str | Path, require_reference: bool = False) -> RunRecord:
    """One recorded run as arrays (θ, α, the reference and the voltages in deg and V, the
    sample times in s), its CRCs verified (``rfl_msgs_tools.bag.read_run``).

    Parameters
    ----------
    bag
        The bag's folder (or its ``.mcap`` file).
    require_reference
        Refuse a bag without ``/rfl/reference`` (a closed-loop analysis needs it).

    Raises
    ------
    rfl_msgs_tools.bag.errors.BagError
        The bag is missing, damaged, or lacks what the run needs (one line naming it).
    """
    from rfl_msgs_tools.bag import read_run as _read_run

    return _read_run(bag, require_reference=require_reference)


def _record(run: str | Path | RunRecord, require_reference: bool) -> RunRecord:
    if isinstance(run, (str, Path)):
        return read_run(run, require_reference=require_reference)
    return run


def run_metrics(run: str | Path | RunRecord, dt_s: float = NOMINAL_DT_S) -> RunMetrics:
    """Tracking metrics of a closed-loop run (docs/metrics.md): RMSE, IAE, ITAE, overshoot,
    settling, e_ss, the α range and criteria (15)-(17), per step and overall.

    Parameters
    ----------
    run
        A bag folder or a record of :func:`read_run`.
    dt_s
        Sample period, s.
    """
    record = _record(run, require_reference=True)
    from rfl_reference.tracking.metrics import compute_metrics

    return compute_metrics(record.t_s, record.theta_deg, record.alpha_deg, record.ref_deg, dt_s)


def bibo(run: str | Path | RunRecord, dt_s: float = NOMINAL_DT_S, **options: int) -> BiboResult:
    """The paper's BIBO fit of G(z) from θ_ref to θ and its verdict from the poles.

    Parameters
    ----------
    run
        A bag folder or a record of :func:`read_run`.
    dt_s
        Sample period, s.
    **options
        ``na``, ``nb``, ``delay`` of :func:`rfl_msgs_tools.analysis.bibo.fit_bibo`.
    """
    import numpy as np

    from rfl_msgs_tools.analysis.bibo import fit_bibo

    record = _record(run, require_reference=True)
    ok = np.isfinite(record.ref_deg)
    return fit_bibo(record.ref_deg[ok], record.theta_deg[ok], dt_s, **options)


@dataclass(frozen=True)
class IdentifiedRun:
    """What :func:`identify_run` found: the models per order (``result``, the selected one with
    its uncertainty) and the sensors and actuator (``effects``, None when not asked for).
    """

    result: IdentificationResult
    effects: BagEffects | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, as ``rfl identify --json`` writes it (without its ``bag`` and
        ``seconds``).
        """
        data = self.result.to_dict()
        data["effects"] = self.effects.to_dict() if self.effects is not None else None
        return data


def identify_run(
    run: str | Path | RunRecord,
    orders: Sequence[int] | None = None,
    *,
    discretization: str = "euler",
    effects: bool = True,
    progress: Callable[[str], None] | None = None,
    **options: Any,
) -> IdentifiedRun:
    """Prediction-error identification of an open-loop run (docs/identification.md), as
    ``rfl identify`` does it: the applied voltage to θ and α, one model per order, the order
    chosen on validation data, its intervals and what the run says about the sensors and the
    actuator.

    Parameters
    ----------
    run
        A bag folder or a record of :func:`read_run`.
    orders
        Model orders to fit (None: the identification's default).
    discretization
        How the continuous-time model meets the samples: ``euler`` (the plant simulator's
        integrator) or ``zoh``.
    effects
        Also identify noise, quantisation, input delay, deadzone and friction.
    progress
        Called with one line per stage, or None.
    **options
        ``split`` and ``confidence`` of
        :func:`rfl_msgs_tools.analysis.identification.identify`.
    """
    import numpy as np

    from rfl_msgs_tools.analysis.identification import identify
    from rfl_msgs_tools.analysis.identification.effects import record_effects

    record = _record(run, require_reference=False)
    u = record.applied_v[:-1]
    y = np.column_stack([record.theta_deg, record.alpha_deg])[:-1]
    dt = float(np.median(np.diff(record.t_s)))
    if orders is not None:
        options["orders"] = list(orders)
    result = identify(u, y, dt, discretization=discretization, progress=progress, **options)
    found = None
    if effects:
        confidence = {k: v for k, v in options.items() if k == "confidence"}
        found = record_effects(result, record, **confidence)
    return IdentifiedRun(result, found)


def certificate(controller: str | Path, **options: Any) -> dict[str, Any]:
    """The local stability certificate of a controller on a plant (``rfl certificate``): the
    spectral radius of the loop linearised at an operating point and its margins.

    Parameters
    ----------
    controller
        A shipped controller's name (``lqr``, ``R200``, ...) or an exported ONNX path.
    **options
        ``model`` (a :class:`~rfl_plant_sim.plant.model.PlantModel`), ``theta_ref_deg``,
        ``delay_samples``, ``saturation_v``, ``include_origin``, ``jacobian`` of
        :func:`rfl_msgs_tools.analysis.certificate.certificate_record`.
    """
    from rfl_msgs_tools.analysis.certificate import certificate_record

    return certificate_record(str(controller), **options)


def monte_carlo(
    controllers: Sequence[str],
    profile: str | Path = "uncertain",
    plants: int = 1000,
    seed: int = 0,
    *,
    model: str | Path | None = None,
    chunk: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The controllers over ``plants`` plants drawn from a plant profile and its corners, on
    the three paper scenarios (``rfl robustness --monte-carlo``, docs/robustness.md): per
    controller the criteria, settling and IAE distributions and the robust goal.

    Parameters
    ----------
    controllers
        Shipped names or exported ONNX paths.
    profile
        A shipped profile's name or a profile YAML (e.g. one ``rfl identify --profile-out``
        wrote).
    plants
        Plants drawn from the profile (its corners come on top).
    seed
        Seed of the draw.
    model
        A plant model YAML in place of the profile's own model (None: the profile's).
    chunk
        Plants per batch (None: the Monte-Carlo's default).
    workers
        Processes of a local Dask cluster (None: this process).
    scheduler
        Address of a running Dask scheduler (``tcp://host:8786``) instead.
    progress
        Called with one line per stage, or None.
    """
    from rfl_msgs_tools.analysis.robustness.evaluation import evaluate_robustness
    from rfl_msgs_tools.analysis.robustness.monte_carlo import DEFAULT_CHUNK
    from rfl_plant_sim.plant.profile import load_profile

    plant = load_profile(profile).load_model(model)
    return evaluate_robustness(list(controllers), profile, plants, seed, plant,
                               chunk=chunk or DEFAULT_CHUNK, workers=workers,
                               scheduler=scheduler, progress=progress)


def plot_run(run: str | Path | RunRecord, path: str | Path, title: str = "") -> Path:
    """θ against its reference, α and the voltage of a run, as a PNG at ``path``."""
    from rfl_msgs_tools.present.plots import plot_run as _plot_run

    return _plot_run(_record(run, require_reference=False), path, title)
