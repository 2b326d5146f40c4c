"""Dask distributed against Ray on this machine: the measurements behind docs/scale_out.md.

Usage::

    python3.11 bench/engine_choice.py --setup      # scratch venvs /tmp/venv-{empty,dask,ray}
    python3.11 bench/engine_choice.py [--tasks 200] [--repeats 3]

Each engine is installed alone (with tqdm) into a scratch venv of its own; an empty venv is the
baseline of the install size. The script then runs itself inside each venv (``--child
ENGINE``), ``--repeats`` times, and measures there:

1. install size: ``du`` of the venv's site-packages, and the same less the empty venv's, MB;
2. import time of the client API, s;
3. cluster start-up: a local cluster of 2 worker processes (one CPU each) until both workers
   have answered one task, s; and its shutdown, s;
4. overhead per trivial task: submit one task returning its argument and wait for it, median
   over ``--tasks`` tasks, ms; and the same tasks submitted at once, total time per task, ms;
5. resident memory of the driver and every process it started, with the cluster up, MB;
6. the client API: per-task futures, a task that fails once retried by the engine, and a
   progress bar over the driver's futures.

Writes ``bench/results/engine_choice.json`` and prints a Markdown table (docs/scale_out.md).
The child mode needs only the engine and the standard library.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rfl_plant_sim.common.markdown import markdown_grid

RESULTS = Path(__file__).resolve().parent / "results" / "engine_choice.json"
#: The scratch venvs, one per engine, and the empty baseline.
VENV_ROOT = Path("/tmp")
#: What ``--setup`` installs into each engine's venv (the newest releases when measured).
ENGINES: dict[str, list[str]] = {
    "dask": ["dask==2026.11.0", "distributed==2026.11.0", "tqdm"],
    "ray": ["ray==2.61.0", "tqdm"],
}
WORKERS = 2


def _venv(name: str) -> Path:
    return VENV_ROOT / f"venv-{name}"


def _site_packages(venv: Path) -> Path:
    return next((venv / "lib").glob("python3*/site-packages"))


def _du_mb(path: Path) -> float:
    out = subprocess.run(["du", "-sk", str(path)], check=True, capture_output=True, text=True)
    return int(out.stdout.split()[0]) / 1024.0


def setup() -> None:
    """Create the empty venv and one venv per engine with its pinned packages."""
    for name in ("empty", *ENGINES):
        venv = _venv(name)
        if not (venv / "bin" / "python").exists():
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        if name in ENGINES:
            subprocess.run([str(venv / "bin" / "pip"), "install", "--quiet", *ENGINES[name]],
                           check=True)


# --- child mode: runs inside one engine's venv ---------------------------------------------

def _descendants_rss_mb() -> float:
    """Resident memory of this process and all its descendants, MB (from /proc)."""
    parents: dict[int, int] = {}
    rss: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            status = (entry / "status").read_text()
        except OSError:
            continue
        parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
        for line in status.splitlines():
            if line.startswith("VmRSS:"):
                rss[int(entry.name)] = int(line.split()[1])
    keep, frontier = {os.getpid()}, [os.getpid()]
    while frontier:
        pid = frontier.pop()
        for child, parent in parents.items():
            if parent == pid and child not in keep:
                keep.add(child)
                frontier.append(child)
    return sum(rss.get(p, 0) for p in keep) / 1024.0


def _echo(x: int) -> int:
    return x


def _pid(_: int) -> int:
    return os.getpid()


def _fail_once(marker: str) -> str:
    """Fails the first time it runs (creates ``marker``), succeeds the second."""
    if not os.path.exists(marker):
        Path(marker).write_text("failed once")
        raise RuntimeError("first attempt fails")
    return "ok"


def _latencies_ms(submit_wait: Any, n: int) -> list[float]:
    times = []
    for i in range(n):
        t0 = time.perf_counter()
        submit_wait(i)
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def child_dask(n_tasks: int) -> dict[str, Any]:
    """The measurements with Dask distributed."""
    t0 = time.perf_counter()
    import dask
    import distributed
    from distributed import Client, LocalCluster
    import_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=WORKERS, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address="127.0.0.1:0")
    client = Client(cluster)
    client.wait_for_workers(WORKERS)
    pids = {client.submit(_pid, i, workers=[w], pure=False).result()
            for i, w in enumerate(client.scheduler_info()["workers"])}
    start_s = time.perf_counter() - t0
    rss_mb = _descendants_rss_mb()
    client.submit(_echo, 0, pure=False).result()  # warm
    latency = _latencies_ms(lambda i: client.submit(_echo, i, pure=False).result(), n_tasks)
    t0 = time.perf_counter()
    client.gather(client.map(_echo, range(n_tasks), pure=False))
    batch_ms = (time.perf_counter() - t0) * 1e3 / n_tasks
    with tempfile.TemporaryDirectory() as tmp:
        marker = str(Path(tmp) / "marker")
        future = client.submit(_fail_once, marker, retries=1, pure=False)
        retried = future.result() == "ok"
    t0 = time.perf_counter()
    client.close()
    cluster.close()
    stop_s = time.perf_counter() - t0
    return {
        "versions": {"dask": dask.__version__, "distributed": distributed.__version__},
        "import_s": import_s, "start_s": start_s, "worker_processes": len(pids),
        "stop_s": stop_s, "rss_mb": rss_mb, "latency_ms": latency, "batch_ms_per_task": batch_ms,
        "api": {
            "per_task_futures": "Client.submit / Client.map -> distributed.Future",
            "retries": "Client.submit(..., retries=N) re-runs a task that raised",
            "retry_of_a_failing_task_works": retried,
            "progress_bar": "distributed.progress(futures) (console bar); as_completed(futures) "
                            "feeds tqdm",
            "progress_builtin": hasattr(distributed, "progress"),
            "connect_to_cluster": "Client('tcp://host:8786'); dask scheduler / dask worker",
        },
    }


def child_ray(n_tasks: int) -> dict[str, Any]:
    """The measurements with Ray."""
    t0 = time.perf_counter()
    import ray
    import_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    ray.init(num_cpus=WORKERS, include_dashboard=False, log_to_driver=False,
             configure_logging=False)
    pid = ray.remote(num_cpus=1)(_pid)
    pids = set(ray.get([pid.remote(i) for i in range(WORKERS)]))
    start_s = time.perf_counter() - t0
    rss_mb = _descendants_rss_mb()
    echo = ray.remote(num_cpus=1)(_echo)
    ray.get(echo.remote(0))  # warm
    latency = _latencies_ms(lambda i: ray.get(echo.remote(i)), n_tasks)
    t0 = time.perf_counter()
    ray.get([echo.remote(i) for i in range(n_tasks)])
    batch_ms = (time.perf_counter() - t0) * 1e3 / n_tasks
    with tempfile.TemporaryDirectory() as tmp:
        marker = str(Path(tmp) / "marker")
        fail_once = ray.remote(num_cpus=1, max_retries=1, retry_exceptions=True)(_fail_once)
        retried = ray.get(fail_once.remote(marker)) == "ok"
    t0 = time.perf_counter()
    ray.shutdown()
    stop_s = time.perf_counter() - t0
    try:
        import ray.experimental.tqdm_ray  # noqa: F401
        tqdm_ray = True
    except ImportError:
        tqdm_ray = False
    return {
        "versions": {"ray": ray.__version__},
        "import_s": import_s, "start_s": start_s, "worker_processes": len(pids),
        "stop_s": stop_s, "rss_mb": rss_mb, "latency_ms": latency, "batch_ms_per_task": batch_ms,
        "api": {
            "per_task_futures": "f.remote(...) -> ObjectRef (ray.get, ray.wait)",
            "retries": "@ray.remote(max_retries=N, retry_exceptions=True)",
            "retry_of_a_failing_task_works": retried,
            "progress_bar": "none over the driver's refs (tqdm over ray.wait by hand); "
                            "ray.experimental.tqdm_ray draws bars from inside tasks",
            "progress_builtin": False,
            "tqdm_ray_inside_tasks": tqdm_ray,
            "connect_to_cluster": "ray.init(address='host:6379'); ray start --head / "
                                  "ray start --address",
        },
    }


CHILDREN = {"dask": child_dask, "ray": child_ray}


# --- driver --------------------------------------------------------------------------------

def _run_child(engine: str, n_tasks: int) -> dict[str, Any]:
    python = _venv(engine) / "bin" / "python"
    out = subprocess.run([str(python), __file__, "--child", engine, "--tasks", str(n_tasks)],
                         check=True, capture_output=True, text=True, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(n_tasks: int, repeats: int) -> dict[str, Any]:
    """Every measurement of every engine; medians over ``repeats`` runs where timed."""
    load_1min = os.getloadavg()[0]
    baseline_mb = _du_mb(_site_packages(_venv("empty")))
    engines: dict[str, Any] = {}
    for engine in ENGINES:
        runs = [_run_child(engine, n_tasks) for _ in range(repeats)]
        site_mb = _du_mb(_site_packages(_venv(engine)))
        latency = [x for r in runs for x in r["latency_ms"]]
        engines[engine] = {
            "versions": runs[0]["versions"],
            "install": ENGINES[engine],
            "site_packages_mb": round(site_mb, 1),
            "install_mb": round(site_mb - baseline_mb, 1),
            "import_s": round(statistics.median(r["import_s"] for r in runs), 3),
            "cluster_start_s": round(statistics.median(r["start_s"] for r in runs), 3),
            "cluster_start_s_runs": [round(r["start_s"], 3) for r in runs],
            "cluster_stop_s": round(statistics.median(r["stop_s"] for r in runs), 3),
            "worker_processes": runs[0]["worker_processes"],
            "rss_mb": round(statistics.median(r["rss_mb"] for r in runs), 1),
            "task_overhead_ms_median": round(statistics.median(latency), 3),
            "task_overhead_ms_p90": round(statistics.quantiles(latency, n=10)[-1], 3),
            "batch_ms_per_task": round(statistics.median(r["batch_ms_per_task"] for r in runs),
                                       3),
            "api": runs[0]["api"],
        }
    return {
        "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "platform": platform.platform(),
                    "load_average_1min_at_start": round(load_1min, 2)},
        "tasks": n_tasks, "repeats": repeats, "workers": WORKERS,
        "baseline_site_packages_mb": round(baseline_mb, 1),
        "engines": engines,
    }


def table(result: dict[str, Any]) -> str:
    """The Markdown table of docs/scale_out.md."""
    rows = [
        ("version", lambda e: ", ".join(f"{k} {v}" for k, v in e["versions"].items())),
        ("install size, site-packages less an empty venv's [MB]",
         lambda e: f"{e['install_mb']:.0f}"),
        ("import of the client API [s]", lambda e: f"{e['import_s']:.2f}"),
        ("local cluster of 2 worker processes up and answering [s]",
         lambda e: f"{e['cluster_start_s']:.2f}"),
        ("cluster shutdown [s]", lambda e: f"{e['cluster_stop_s']:.2f}"),
        ("resident memory, driver + cluster [MB]", lambda e: f"{e['rss_mb']:.0f}"),
        ("one trivial task, submit and wait, median [ms]",
         lambda e: f"{e['task_overhead_ms_median']:.2f}"),
        ("the same, 90th percentile [ms]", lambda e: f"{e['task_overhead_ms_p90']:.2f}"),
        ("trivial tasks submitted at once, per task [ms]",
         lambda e: f"{e['batch_ms_per_task']:.2f}"),
        ("engine retries a task that raised", lambda e: "yes" if e["api"][
            "retry_of_a_failing_task_works"] else "no"),
        ("progress bar over the client's futures",
         lambda e: "built in" if e["api"]["progress_builtin"] else "by hand"),
    ]
    names = list(result["engines"])
    lines = markdown_grid(("", *names),
                          [(label, *(cell(result["engines"][n]) for n in names))
                           for label, cell in rows], "l" + "r" * len(names))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--setup", action="store_true", help="create the scratch venvs")
    parser.add_argument("--child", choices=sorted(CHILDREN), help=argparse.SUPPRESS)
    parser.add_argument("--tasks", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(CHILDREN[args.child](args.tasks)))
        return
    if args.setup:
        setup()
        return
    result = measure(args.tasks, args.repeats)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(table(result))


if __name__ == "__main__":
    main()
