"""``rfl campaign``: every controller × every scenario through the lock-step graph.

Writes ``DIR/<controller>/<scenario>/bag`` per run, ``DIR/campaign.json`` (``runs``,
``best_neural``), ``DIR/tables.md`` (the analogues of the paper's Tables 3–8 and its BIBO
result, with the paper's values beside ours) and ``DIR/figures/<scenario>.png`` (θ and α of
every controller, the analogues of Figures 5–10). Every number is recomputed from the bags.

An outside controller (``externals``: a name and the command that starts it) runs every
scenario like the exported ones: each run starts its command, which closes the loop over the
lock-step protocol (docs/external_controller.md). Its runs get metrics and the BIBO fit, but no
certificate (there is no exported model to linearise).

By default the runs go one after the other in this process. With ``workers`` or ``scheduler``
each run is a task of :func:`rfl_msgs_tools.scale.run_tasks` (an ``rfl hil`` process of its own
on a worker, with a ROS domain of its own: :mod:`rfl_msgs_tools.campaign.hil_tasks`); the bags
land in the same places and everything after the runs is the same (docs/scale_out.md).

SIGINT or SIGTERM stops the campaign: the run in progress closes its bag, no later run starts,
no table is written, and ``rfl campaign`` exits 130.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rfl_inverse_controller.policy.exported import Sidecar, resolve_controller
from rfl_msgs_tools.analysis.bibo import BiboError, fit_bibo
from rfl_msgs_tools.bag import read_run
from rfl_msgs_tools.campaign.ranking import (
    STEP_SCENARIO,
    best_neural,
    goal_checks,
    robust_best_neural,
)
from rfl_msgs_tools.hil.errors import HilError
from rfl_msgs_tools.hil.external import EXTERNAL_KIND, ExternalController, parse_external
from rfl_msgs_tools.hil.options import MODE_LOCKSTEP
from rfl_msgs_tools.hil.request import HilRequest
from rfl_msgs_tools.hil.runner import run_hil
from rfl_msgs_tools.hil.summary import HilSummary
from rfl_msgs_tools.present.campaign_tables import SCENARIO_TITLES, campaign_tables
from rfl_msgs_tools.present.markdown import table_markdown
from rfl_msgs_tools.present.plots import plot_poles, plot_runs
from rfl_plant_sim.common.files import package_data_dir, write_atomic
from rfl_plant_sim.common.numeric import json_ready
from rfl_plant_sim.plant.model import load_model_file, paper_model_path
from rfl_reference.scenarios import PAPER_SCENARIOS
from rfl_reference.tracking.metrics import compute_metrics

__all__ = [
    "load_paper_results",
    "run_campaign",
]

#: The plant's ``alpha_limit_rad`` that turns its alpha safety stop off.
ALPHA_LIMIT_OFF = 0.0


def load_paper_results() -> dict[str, Any]:
    """The paper's Tables 3–8 and BIBO result (``config/paper_results.yaml``)."""
    path = package_data_dir("rfl_msgs_tools", "config") / "paper_results.yaml"
    return dict(yaml.safe_load(path.read_text()))


def _add_certificate(entry: dict[str, Any], controller: str, ref_deg: Any) -> None:
    """Put the local stability certificate beside the BIBO fit."""
    from rfl_msgs_tools.analysis.certificate import CertificateError, certificate_record

    finals = np.asarray(ref_deg)[np.isfinite(ref_deg)]
    try:
        entry["certificate"] = certificate_record(controller, theta_ref_deg=float(finals[-1]))
    except (CertificateError, ValueError, IndexError, np.linalg.LinAlgError) as exc:
        entry["certificate"] = None
        entry["certificate_error"] = str(exc)


def _robust_evaluation(out: Path, controllers: Sequence[str], kinds: Mapping[str, str],
                       scenarios: Sequence[str], count: int, profile: str, seed: int,
                       workers: int | None, scheduler: str | None,
                       progress: Callable[[str], None] | None) -> dict[str, Any]:
    """The robust evaluation into ``out/monte_carlo``; campaign.json's part of it."""
    from rfl_msgs_tools.analysis.robustness.evaluation import evaluate_robustness
    from rfl_msgs_tools.present.monte_carlo_report import write_monte_carlo

    record = evaluate_robustness(controllers, profile, count, seed,
                                 load_model_file(paper_model_path()), scenarios,
                                 workers=workers, scheduler=scheduler, progress=progress)
    paths = write_monte_carlo(record, out / "monte_carlo")
    best, rule = robust_best_neural(record, kinds)
    return {"robust_best_neural": best, "robust_best_neural_rule": rule,
            "monte_carlo": str(paths["json"].relative_to(out))}


def _fresh_run_dir(out: Path, controller: str, scenario: str) -> Path:
    """``out/controller/scenario``, emptied; returns the run's bag path inside it."""
    run_dir = out / controller / scenario
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    return run_dir / "bag"


def _request(controller: str, scenario: str, bag: Path, command: str | None = None) -> HilRequest:
    """The lock-step run of one pair; ``command`` starts an outside controller (None: the
    exported controller ``controller``).
    """
    # The paper's controllers exceed eq. 17 (C6: alpha down to -20.5 deg), and the tables
    # compare whole runs: the plant's alpha safety stop is off here; the metrics report the
    # eq. 17 criterion instead.
    external = ExternalController(command=command) if command is not None else None
    return HilRequest(controller, scenario, MODE_LOCKSTEP, bag, alpha_limit_rad=ALPHA_LIMIT_OFF,
                      external=external)


def _check_externals(controllers: Sequence[str], externals: Mapping[str, str]) -> None:
    """Raise :class:`HilError` on an outside controller without a command or a clash of names."""
    for name, command in externals.items():
        parse_external(f"{name}={command}")
        if name in controllers:
            raise HilError(f"outside controller {name}: the name is also one of the controllers")


def _runs_in_process(
    out: Path, pairs: Sequence[tuple[str, str]], externals: Mapping[str, str]
) -> Iterator[HilSummary]:
    """Each pair's run in this process, one after the other, as the caller asks for it.

    Raises
    ------
    KeyboardInterrupt
        SIGINT or SIGTERM ended a run (its bag is closed): the campaign stops there.
    HilError
        A run was stopped from outside (a lifecycle transition of its plant or controller):
        cut short, it is no result to compare; the campaign stops there.
    """
    for controller, scenario in pairs:
        bag = _fresh_run_dir(out, controller, scenario)
        summary = run_hil(_request(controller, scenario, bag, externals.get(controller)))
        if summary.interrupted:
            raise KeyboardInterrupt(f"campaign stopped in {controller}/{scenario}; its bag "
                                    f"{bag} is closed")
        if summary.stopped_by:  # cut short: not a result to compare (docs/security.md)
            raise HilError(f"campaign stopped in {controller}/{scenario}: the run was stopped "
                           f"from outside ({summary.stopped_by}); its bag {bag} is closed")
        yield summary


def _runs_as_tasks(
    out: Path,
    pairs: Sequence[tuple[str, str]],
    externals: Mapping[str, str],
    workers: int | None,
    scheduler: str | None,
    show_progress: bool,
) -> list[HilSummary]:
    """Every pair's run as a task (:mod:`rfl_msgs_tools.campaign.hil_tasks`), bags written.

    Each request is checked here first, so bad input fails before any task starts. Each task's
    ``rfl hil`` claims a ROS domain free on the host that runs it.
    """
    from rfl_msgs_tools.campaign.hil_tasks import (
        HilTask,
        run_hil_task,
        task_timeout_s,
        write_bag,
    )
    from rfl_msgs_tools.scale import run_tasks
    from rfl_msgs_tools.scale.ros_env import task_ros_env

    ros_env = task_ros_env()
    bags, tasks = [], []
    for controller, scenario in pairs:
        bag = _fresh_run_dir(out, controller, scenario)
        command = externals.get(controller)
        plan = _request(controller, scenario, bag, command).resolve()
        bags.append(bag)
        tasks.append(HilTask(controller, scenario, ros_env=ros_env,
                             alpha_limit_rad=ALPHA_LIMIT_OFF,
                             timeout_s=task_timeout_s(plan.duration_s),
                             external_command=command))
    results = run_tasks(tasks, run_hil_task, workers=workers, scheduler=scheduler,
                        progress=show_progress, names=[t.name for t in tasks],
                        desc="campaign runs")
    return [result.hil_summary(write_bag(result, bag)) for result, bag in zip(results, bags)]


def _run_entry(out: Path, controller: str, kind: str, scenario: str, summary: HilSummary,
               dt_s: float, external: bool) -> tuple[dict[str, Any], Any]:
    """campaign.json's entry of one run, from its bag (metrics; on the step the BIBO fit, its
    poles' figure and the certificate), and the run's record.
    """
    run_dir = out / controller / scenario
    bag = run_dir / "bag"
    record = read_run(bag, require_reference=True)
    metrics = compute_metrics(record.t_s, record.theta_deg, record.alpha_deg,
                              record.ref_deg, dt_s).to_dict()
    entry: dict[str, Any] = {
        "controller": controller, "kind": kind, "scenario": scenario,
        "bag": str(bag.relative_to(out)), "samples": summary.samples,
        "wall_s": round(summary.wall_s, 2), "metrics": metrics, "bibo": None,
    }
    if scenario != STEP_SCENARIO:
        return entry, record
    try:
        ok = np.isfinite(record.ref_deg)
        bibo = fit_bibo(record.ref_deg[ok], record.theta_deg[ok], dt_s)
        entry["bibo"] = bibo.to_dict()
        plot_poles(bibo.poles, run_dir / "poles.png",
                   title=f"{controller}: closed-loop G(z) poles")
    except BiboError as exc:
        entry["bibo_error"] = str(exc)
    if external:
        entry["certificate"] = None
        entry["certificate_error"] = "an outside controller: no exported model"
    else:
        _add_certificate(entry, controller, record.ref_deg)
    return entry, record


def _figures(out: Path, records: Mapping[str, list[tuple[str, Any]]]) -> dict[str, str]:
    """θ and α of every controller, one figure per scenario: ``{scenario: path in out}``."""
    figures = {}
    for scenario, recs in records.items():
        if recs:
            path = plot_runs(recs, out / "figures" / f"{scenario}.png",
                             title=f"θ and α, {SCENARIO_TITLES.get(scenario, scenario)}")
            figures[scenario] = str(path.relative_to(out))
    return figures


def _kinds(controllers: Sequence[str], externals: Mapping[str, str], workers: int | None,
           scheduler: str | None) -> dict[str, str]:
    """Every controller's sidecar kind (``external`` for the outside ones), after the checks
    that come before any run: the placement of the tasks, the outside controllers' names.
    """
    if workers is not None or scheduler is not None:
        from rfl_msgs_tools.scale.tasks import check_placement

        check_placement(workers, scheduler)
    _check_externals(controllers, externals)
    kinds = {c: Sidecar.read(resolve_controller(c)).kind for c in controllers}
    kinds.update(dict.fromkeys(externals, EXTERNAL_KIND))
    return kinds


def _write_campaign(out: Path, result: dict[str, Any]) -> dict[str, Any]:
    """``result`` with the paper's values, written as ``out/campaign.json`` and its tables as
    ``out/tables.md``.
    """
    paper = load_paper_results()
    write_atomic(out / "tables.md", "\n".join(table_markdown(t)
                                              for t in campaign_tables(result["runs"], paper)))
    result = {**result, "paper": paper}
    # a value that is not a number (a run's RMSE without a reference) as null: standard JSON
    write_atomic(out / "campaign.json",
                 json.dumps(json_ready(result), indent=2, allow_nan=False) + "\n")
    return result


def run_campaign(
    out: str | Path,
    controllers: Sequence[str],
    scenarios: Sequence[str] = PAPER_SCENARIOS,
    progress: Callable[[str], None] | None = print,
    workers: int | None = None,
    scheduler: str | None = None,
    externals: Mapping[str, str] | None = None,
    monte_carlo: int | None = None,
    profile: str = "uncertain",
    seed: int = 0,
) -> dict[str, Any]:
    """Run the campaign into ``out`` and write its JSON, tables and figures.

    Every run is a lock-step ``rfl hil`` run of the paper model; its metrics and BIBO fit use
    the model's sample period.

    Parameters
    ----------
    out
        The campaign folder.
    controllers, scenarios
        Every controller runs every scenario.
    progress
        Called with one line per finished run and one at the end; None for silence (and no
        progress bar over the tasks).
    workers
        Run the runs as tasks on a local cluster of this many worker processes.
    scheduler
        Run the runs as tasks on the running Dask cluster at this address.
    externals
        Outside controllers, ``{name: command that starts it}``; they run after
        ``controllers``, with kind ``external`` (docs/external_controller.md).
    monte_carlo, profile, seed
        Also evaluate the exported controllers over ``monte_carlo`` plants drawn from the
        plant profile ``profile`` with ``seed``, plus its corners
        (:func:`~rfl_msgs_tools.analysis.robustness.evaluation.evaluate_robustness`, into
        ``DIR/monte_carlo/``), and name ``robust_best_neural``.

    Raises
    ------
    RflError
        Bad input (checked before any run starts when the runs are tasks), or
        :class:`~rfl_msgs_tools.scale.errors.TaskError` for a run that failed twice.
    """
    externals = dict(externals or {})
    kinds = _kinds(controllers, externals, workers, scheduler)
    out, dt_s = Path(out), load_model_file(paper_model_path()).dt
    out.mkdir(parents=True, exist_ok=True)
    runs: list[dict[str, Any]] = []
    records: dict[str, list[tuple[str, Any]]] = {s: [] for s in scenarios}
    start, pairs = time.perf_counter(), [(c, s) for c in kinds for s in scenarios]
    summaries: Iterator[HilSummary] = (
        iter(_runs_as_tasks(out, pairs, externals, workers, scheduler, progress is not None))
        if workers is not None or scheduler is not None
        else _runs_in_process(out, pairs, externals))
    for done, ((controller, scenario), summary) in enumerate(zip(pairs, summaries), 1):
        entry, record = _run_entry(out, controller, kinds[controller], scenario, summary, dt_s,
                                   controller in externals)
        runs.append(entry)
        records[scenario].append((controller, record))
        if progress:
            progress(f"[{done}/{len(pairs)}] {summary.line()}  "
                     f"({time.perf_counter() - start:.0f} s elapsed)")
    figures = _figures(out, records)
    goal = goal_checks(runs)
    best, rule = best_neural(runs, goal)
    robust: dict[str, Any] = {} if monte_carlo is None else _robust_evaluation(
        out, [c for c in kinds if c not in externals], kinds, scenarios, monte_carlo, profile,
        seed, workers, scheduler, progress)
    result = _write_campaign(out, {
        "controllers": kinds, "scenarios": list(scenarios), "runs": runs,
        "best_neural": best, "best_neural_rule": rule, **robust, "goal": goal,
        "figures": figures,
    })
    if progress:
        progress(f"campaign: {len(runs)} runs in {time.perf_counter() - start:.0f} s -> "
                 f"{out / 'campaign.json'}")
    return result
