#!/usr/bin/env python3
"""Real-time soak of the node graph: memory stays flat over a long run.

Starts plant, reference, controller and recorder as separate processes (the installed
executables) in real time for ``--minutes`` (default 10), samples each process's resident set
size (VmRSS from /proc) every ``--interval`` seconds, then stops them with SIGINT and checks the
bag. Writes ``bench/results/soak_<UTC time>.json``: the RSS series, a least-squares slope per
process over the second half of the run (after the warm-up: the controller's bounded compute
history fills in its first ~200 s), the plant's final line (late commands, watchdog trips), the
bag's message counts, and the verdict ``flat``: every process grew by less than
``--tolerance-mb`` over the second half, by the fitted slope and by its samples.

With ``--flood-hz H`` a hostile publisher (``bench/flood.py``) floods ``/rfl/voltage`` with
H commands per second of ``FLOOD_V`` for the whole run, and the result adds what the flood
must not change: the achieved rate of the plant's samples (overall and per 1 s window, from the
bag's log times) against the nominal 500 Hz, every command of the real controller in the bag
and none of the flood's, and the plant's count of the commands it refused. ``flood_held`` is
the verdict: the rate within 1 % overall and in 99 % of the windows, every sample but the
last answered in the bag, no flood command recorded or applied.

Not a test (10 minutes of wall clock): ``python bench/soak.py [--minutes 10] [--flood-hz 5000]``
from the repo root with the virtual environment active. ``--minutes 0.5`` is a quick smoke run.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from rfl_msgs_tools.hil.children import stop_child
from rfl_plant_sim.common.exit_codes import EXIT_BAD_INPUT, EXIT_FAULT, EXIT_OK
from rfl_plant_sim.common.ros_env import claim_process_environment

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
#: How long a node gets to exit after SIGINT before it is killed, s.
STOP_TIMEOUT_S = 20.0
#: stderr lines kept per process.
KEPT_LINES = 200
#: Time allowed on top of the run for start-up and the plant's own end, s.
END_SLACK_S = 60.0
#: Longest sleep of the sampling loop, s.
POLL_S = 0.5
#: kB per MB.
KB_PER_MB = 1024.0
#: Seconds per minute.
S_PER_MIN = 60.0
#: The flood's command, V: a value the soak's controller never sends.
FLOOD_V = 9.99
#: The flood starts this long after the nodes, s (the run has started by then).
FLOOD_AFTER_S = 10.0
#: The rate goal under a flood: within this fraction of the nominal rate.
RATE_TOLERANCE = 0.01
#: ... overall and in at least this fraction of the 1 s windows.
RATE_WINDOWS_WITHIN = 0.99
#: The nominal sample rate, Hz.
NOMINAL_RATE_HZ = 500.0


def rss_kb(pid: int) -> int | None:
    """Resident set size of ``pid`` in kB (None once it exited)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


class Proc:
    """A node process with its stderr kept (last lines) for the result."""

    def __init__(self, name: str, args: list[str], env: dict[str, str]) -> None:
        self.name = name
        self.lines: list[str] = []
        self.p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                  text=True, env=env)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.p.stderr or ():
            self.lines.append(line.rstrip())
            del self.lines[:-KEPT_LINES]

    def stop(self) -> int:
        """SIGINT, then kill after :data:`STOP_TIMEOUT_S`; the exit code."""
        return stop_child(self.p, STOP_TIMEOUT_S)


def slope_mb_per_min(series: list[tuple[float, float]]) -> float:
    """Least-squares slope of (t s, rss kB) in MB/min."""
    n = len(series)
    if n < 2:
        return 0.0
    mt = sum(t for t, _ in series) / n
    mr = sum(r for _, r in series) / n
    var = sum((t - mt) ** 2 for t, _ in series)
    if var == 0:
        return 0.0
    cov = sum((t - mt) * (r - mr) for t, r in series)
    return cov / var * S_PER_MIN / KB_PER_MB


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--interval", type=float, default=10.0, help="RSS sampling period, s")
    parser.add_argument("--controller", default="lqr")
    parser.add_argument("--scenario", default="constant_periodic_step")
    parser.add_argument("--tolerance-mb", type=float, default=5.0,
                        help="allowed growth per process over the second half, MB")
    parser.add_argument("--out", default=None, help="result JSON (default bench/results/...)")
    parser.add_argument("--keep-bag", action="store_true")
    parser.add_argument("--flood-hz", type=float, default=0.0,
                        help="flood /rfl/voltage from a second publisher at this rate (0: none)")
    args = parser.parse_args(argv)
    for exe in ("plant_node", "reference_node", "controller_node", "recorder_node"):
        if not (BIN / exe).exists():
            print(f"soak: {exe} is not installed in {BIN}", file=sys.stderr)
            return EXIT_BAD_INPUT

    duration_s = args.minutes * S_PER_MIN
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    out = Path(args.out) if args.out else ROOT / "bench" / "results" / f"soak_{stamp}.json"
    workdir = Path(tempfile.mkdtemp(prefix="rfl_soak_"))
    bag = workdir / "bag"
    claim_process_environment()  # a free domain of this host unless ROS_DOMAIN_ID is set
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}

    def node(exe: str, *params: str) -> list[str]:
        return [str(BIN / exe), "--ros-args", *[a for p in params for a in ("-p", p)]]

    procs = {
        "recorder": Proc("recorder", node("recorder_node", f"output:={bag}"), env),
        "reference": Proc("reference", node("reference_node", f"scenario:={args.scenario}",
                                            "mode:=realtime"), env),
        "controller": Proc("controller", node("controller_node",
                                              f"controller:={args.controller}",
                                              "mode:=realtime"), env),
        "plant": Proc("plant", node("plant_node", "mode:=realtime", f"duration_s:={duration_s}",
                                    "min_subscribers:=3", "shutdown_when_done:=true"), env),
    }
    series: dict[str, list[tuple[float, float]]] = {name: [] for name in procs}
    if args.flood_hz > 0:  # once the run is under way: an intruder that turns up mid-run
        time.sleep(FLOOD_AFTER_S)
        procs["flood"] = Proc("flood", [sys.executable, str(ROOT / "bench" / "flood.py"),
                                        "--hz", str(args.flood_hz), "--value", str(FLOOD_V)],
                              env)
        series["flood"] = []
    t0 = time.monotonic()
    print(f"soak: {args.minutes:g} min real time, RSS every {args.interval:g} s -> {out}",
          flush=True)
    try:
        deadline = t0 + duration_s + END_SLACK_S
        next_sample = t0
        while time.monotonic() < deadline and procs["plant"].p.poll() is None:
            now = time.monotonic()
            if now >= next_sample:
                for name, proc in procs.items():
                    value = rss_kb(proc.p.pid)
                    if value is not None:
                        series[name].append((round(now - t0, 2), value))
                next_sample += args.interval
                line = ", ".join(f"{n} {s[-1][1] / KB_PER_MB:.1f}" for n, s in series.items() if s)
                print(f"  t={now - t0:6.0f} s  RSS MB: {line}", flush=True)
            time.sleep(min(POLL_S, max(0.0, next_sample - time.monotonic())))
    finally:
        codes = {name: procs[name].stop() for name in
                 ("plant", "controller", "reference", "recorder", "flood") if name in procs}

    from rfl_msgs_tools.bag import bag_info

    try:
        counts = {t: m["count"] for t, m in bag_info(bag).topics.items()}
        bag_ok = True
    except ValueError as exc:
        counts, bag_ok = {"error": str(exc)}, False
    flood = flood_report(bag, procs, args.flood_hz) if args.flood_hz > 0 and bag_ok else None
    half = duration_s / 2
    report: dict[str, dict] = {}
    flat = True
    for name, points in series.items():
        late = [(t, r) for t, r in points if t >= half]
        slope = slope_mb_per_min(late)
        growth_fit = slope * (duration_s - half) / S_PER_MIN
        growth_obs = (max(r for _, r in late) - late[0][1]) / KB_PER_MB if late else 0.0
        ok = bool(late) and growth_fit < args.tolerance_mb and growth_obs < args.tolerance_mb
        flat &= ok
        report[name] = {
            "rss_mb_first": points[0][1] / KB_PER_MB if points else None,
            "rss_mb_at_half": late[0][1] / KB_PER_MB if late else None,
            "rss_mb_last": points[-1][1] / KB_PER_MB if points else None,
            "rss_mb_max": max(r for _, r in points) / KB_PER_MB if points else None,
            "slope_mb_per_min_second_half": round(slope, 4),
            "growth_mb_second_half_fit": round(growth_fit, 3),
            "growth_mb_second_half_observed": round(growth_obs, 3),
            "flat": ok,
            "exit_code": codes[name],
        }
    plant_final = next((line for line in reversed(procs["plant"].lines)
                        if "finished after" in line), None)
    result = {
        "benchmark": "soak",
        "utc": stamp,
        "minutes": args.minutes,
        "interval_s": args.interval,
        "controller": args.controller,
        "scenario": args.scenario,
        "tolerance_mb": args.tolerance_mb,
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "cpus": os.cpu_count(), "load_avg": os.getloadavg()},
        "flat": flat and bag_ok,
        "processes": report,
        "plant_final_line": plant_final,
        "bag_counts": counts,
        "bag_closed": bag_ok,
        "flood": flood,
        "rss_kb_series": {name: points for name, points in series.items()},
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    if not args.keep_bag:
        shutil.rmtree(workdir, ignore_errors=True)
    for name, r in report.items():
        print(f"soak: {name:<10} RSS {r['rss_mb_first']:.1f} -> {r['rss_mb_last']:.1f} MB, "
              f"second half {r['slope_mb_per_min_second_half']:+.3f} MB/min "
              f"({'flat' if r['flat'] else 'GROWING'})")
    print(f"soak: bag {counts}; {plant_final}")
    if flood is not None:
        print(f"soak: flood {args.flood_hz:g} Hz: rate {flood['rate_hz']:.2f} Hz "
              f"({flood['rate_error_pct']:+.3f} %), {flood['windows_within_pct']:.1f} % of 1 s "
              f"windows within {RATE_TOLERANCE:.0%}; {flood['commands_recorded']} of "
              f"{flood['samples'] - 1} samples answered in the bag, flood commands recorded "
              f"{flood['flood_commands_recorded']}, applied {flood['flood_commands_applied']}; "
              f"{flood['plant_refused_line']} ({'held' if flood['held'] else 'NOT held'})")
    print(f"soak: {'memory flat' if result['flat'] else 'NOT flat'} -> {out}")
    held = flood is None or flood["held"]
    return EXIT_OK if result["flat"] and held else EXIT_FAULT


def flood_report(bag: Path, procs: dict[str, Proc], flood_hz: float) -> dict:
    """What the flood changed: the sample rate from the bag's log times, the commands in the
    bag (the controller's, and any of the flood's), the plant's refused-command line.
    """
    import numpy as np

    from rfl_msgs_tools.bag import read_run
    from rfl_msgs_tools.bag.reader import iter_messages

    times = np.array([t for _topic, t, _msg in iter_messages(bag, ["/rfl/joint_states"])],
                     dtype=float)
    times = (times - times[0]) / 1e9
    samples = times.size
    rate = (samples - 1) / times[-1] if samples > 1 else float("nan")
    edges = np.arange(0.0, np.floor(times[-1]) + 1e-9, 1.0)
    per_window = np.diff(np.searchsorted(times, edges))  # samples per whole 1 s window
    within = np.abs(per_window / NOMINAL_RATE_HZ - 1.0) <= RATE_TOLERANCE
    commands = np.array([msg.data for _t, _ns, msg in iter_messages(bag, ["/rfl/voltage"])],
                        dtype=float)
    recorded = int(commands.size)
    flood_recorded = int(np.count_nonzero(np.isclose(commands, FLOOD_V)))
    applied = np.asarray(read_run(bag).u_prev_v, dtype=float)  # the plant's applied voltages
    flood_applied = int(np.count_nonzero(np.isclose(applied, FLOOD_V)))
    refused = next((line for line in reversed(procs["plant"].lines)
                    if "refused" in line and "other publishers" in line), None)
    sent = next((line for line in reversed(procs["flood"].lines) if "flood: sent" in line),
                None)
    error = abs(rate / NOMINAL_RATE_HZ - 1.0)
    windows_pct = 100.0 * float(np.mean(within)) if within.size else 0.0
    return {
        "flood_hz": flood_hz,
        "flood_sent_line": sent,
        "samples": samples,
        "rate_hz": rate,
        "rate_error_pct": 100.0 * (rate / NOMINAL_RATE_HZ - 1.0),
        "window_rate_hz": {"min": float(per_window.min()), "median": float(np.median(per_window)),
                           "max": float(per_window.max())} if per_window.size else None,
        "windows_within_pct": windows_pct,
        "commands_recorded": recorded,
        "flood_commands_recorded": flood_recorded,
        "flood_commands_applied": flood_applied,
        "plant_refused_line": refused,
        "held": bool(error <= RATE_TOLERANCE and windows_pct >= 100.0 * RATE_WINDOWS_WITHIN
                     and recorded >= samples - 1 and flood_recorded == 0
                     and flood_applied == 0),
    }


if __name__ == "__main__":
    sys.exit(main())
