#!/usr/bin/env python3
"""How long Fast DDS takes to connect node processes that start a few seconds apart.

Starts ``--processes`` probe processes (one rclpy node each: a 100 Hz publisher on a topic of
its own, a subscription on every other probe's topic, reliable volatile QoS as the RFL topics)
whose start times are spread uniformly over ``--stagger`` seconds, as Python nodes importing
numpy, onnxruntime and rclpy start on a loaded 2-core machine. Each probe reports when it first
received each other probe's message; the *lag* of a pair is that time minus the later of the
two probes' ready times. A trial's result is its worst pair.

Runs ``--trials`` trials with Fast DDS's default participant profile and as many with the
RFL profile (``src/rfl_plant_sim/config/fastdds_discovery.xml``, used by every RFL node unless
you configure your own), both with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``. Writes
``bench/results/discovery.json`` and the table of docs/discovery.md.

Not a test (a few minutes of wall clock): ``python bench/discovery.py`` from the repo root with
the virtual environment active.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import random
import statistics
import subprocess
import sys
import time
from pathlib import Path

from rfl_plant_sim.common.markdown import markdown_grid
from rfl_plant_sim.common.ros_domain import claim_domain
from rfl_plant_sim.common.ros_env import LOCALHOST, RANGE_VARIABLE

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results" / "discovery.json"
DOC = ROOT / "docs" / "discovery.md"
#: A trial whose worst pair waited longer than this is "slow", s.
SLOW_S = 1.0
#: Each probe publishes at 100 Hz and spins in steps of the same period, s.
PROBE_PERIOD_S = 0.01


def probe(name: str, names: list[str], delay_s: float, duration_s: float) -> None:
    """Child process: sleep ``delay_s``, then publish and listen for ``duration_s``; print JSON."""
    time.sleep(delay_s)
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from rfl_plant_sim.common.qos import rfl_qos

    rclpy.init()
    node = Node(f"probe_{name}")
    qos = rfl_qos(False)
    pub = node.create_publisher(Float64, f"/probe_{name}", qos)
    first: dict[str, float] = {}

    def on_message(other: str) -> None:
        first.setdefault(other, time.time())

    subs = [  # noqa: F841 (kept alive)
        node.create_subscription(Float64, f"/probe_{n}", lambda _m, n=n: on_message(n), qos)
        for n in names
        if n != name
    ]
    ready = time.time()
    node.create_timer(PROBE_PERIOD_S, lambda: pub.publish(Float64(data=1.0)))
    while time.time() < ready + duration_s:
        rclpy.spin_once(node, timeout_sec=PROBE_PERIOD_S)
    print(json.dumps({"name": name, "ready": ready, "first": first}))
    node.destroy_node()
    rclpy.shutdown()


def trial(n: int, stagger_s: float, duration_s: float, profile: str | None) -> float:
    """One trial: the worst pair's lag, s (``duration_s`` when a pair never connected)."""
    names = [chr(ord("a") + i) for i in range(n)]
    claim = claim_domain(None)  # a free domain of this host, held for the trial
    env = {**os.environ, "ROS_DOMAIN_ID": str(claim.domain), RANGE_VARIABLE: LOCALHOST}
    env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    if profile:
        env["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
    procs = [
        subprocess.Popen(
            [sys.executable, __file__, "--probe", name, ",".join(names),
             str(random.uniform(0.0, stagger_s)), str(duration_s)],
            stdout=subprocess.PIPE, text=True, env=env, cwd="/tmp",
        )
        for name in names
    ]
    reports = [json.loads(p.communicate()[0]) for p in procs]
    claim.release()
    ready = {r["name"]: r["ready"] for r in reports}
    worst = 0.0
    for r in reports:
        for other in names:
            if other != r["name"]:
                got = r["first"].get(other)
                lag = duration_s if got is None else got - max(ready[other], r["ready"])
                worst = max(worst, lag)
    return worst


def summarize(lags: list[float]) -> dict[str, float]:
    return {"median_s": statistics.median(lags), "max_s": max(lags),
            "slow_fraction": sum(lag > SLOW_S for lag in lags) / len(lags)}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--probe":
        _, _, name, names, delay, duration = sys.argv
        probe(name, names.split(","), float(delay), float(duration))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--processes", type=int, default=6)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--stagger", type=float, default=3.0, help="start spread, s")
    parser.add_argument("--duration", type=float, default=6.0, help="probe run time, s")
    args = parser.parse_args()
    profile = str(ROOT / "src" / "rfl_plant_sim" / "config" / "fastdds_discovery.xml")
    results = {}
    for label, path in (("fastdds_default", None), ("rfl_profile", profile)):
        lags = []
        for i in range(args.trials):
            lags.append(trial(args.processes, args.stagger, args.duration, path))
            print(f"{label} trial {i + 1}/{args.trials}: worst pair {lags[-1]:.2f} s", flush=True)
        results[label] = {"worst_pair_lag_s": lags, **summarize(lags)}
    out = {"utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
           "processes": args.processes, "trials": args.trials, "stagger_s": args.stagger,
           "load_average": os.getloadavg(), "results": results}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    table = "\n".join(markdown_grid(
        ("participant profile", "worst pair, median [s]", "worst pair, max [s]",
         f"trials with a pair > {SLOW_S:g} s"),
        [(label, f"{r['median_s']:.2f}", f"{r['max_s']:.2f}",
          f"{round(r['slow_fraction'] * args.trials)} of {args.trials}")
         for label, r in results.items()], "lrrr")) + "\n"
    text = DOC.read_text() if DOC.exists() else ""
    begin, end = "<!-- bench/discovery.py begin -->", "<!-- bench/discovery.py end -->"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = f"{head}{begin}\n{table}{end}{rest.split(end, 1)[1]}"
        DOC.write_text(text)
    print(table)
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
