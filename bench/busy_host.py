#!/usr/bin/env python3
"""Run a command on a busy host: every core kept busy, and a foreign ROS 2 graph running.

``python bench/busy_host.py [--burners N] [--domain D] -- make test`` starts ``N`` busy loops
(default: one per core), and a real-time graph of the project's node executables (plant,
reference, LQR controller) started alone on domain ``D`` (default: a random one of the
50-101 that launchers and the tests pick from), the way another user's ROS 2 work would run:
no domain lock, only its DDS participants on the host. It then runs the command, ends
everything it started, checks that the foreign graph ran for the whole command, and exits
with the command's exit code (1 when the foreign graph died on the way).

This is how the suite is shown to hold on a loaded machine: a test may not assert a rate, and
no test graph may meet the foreign one.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from rfl_plant_sim.common.ros_domain import PICKED_DOMAINS

BIN = Path(sys.executable).parent
#: The foreign graph: node executable and parameters (real time, runs until ended).
FOREIGN_GRAPH = (
    ("plant_node", "mode:=realtime", "min_subscribers:=2"),
    ("reference_node", "scenario:=variable_periodic_step", "mode:=realtime"),
    ("controller_node", "controller:=lqr", "mode:=realtime", "min_command_subscribers:=1"),
)
#: A busy loop that ends quietly on the SIGINT of :func:`_end` (no traceback in the log).
BURN = "import signal\nsignal.signal(signal.SIGINT, signal.SIG_DFL)\nwhile True: pass"


def _start_graph(domain: int, log_dir: Path) -> list[subprocess.Popen]:
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    procs = []
    for exe, *params in FOREIGN_GRAPH:
        args = [str(BIN / exe), "--ros-args", *[a for p in params for a in ("-p", p)]]
        log = open(log_dir / f"{exe}.log", "w")  # noqa: SIM115 - closed with the process
        procs.append(subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, start_new_session=True))
    return procs


def _end(procs: list[subprocess.Popen]) -> None:
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--burners", type=int, default=os.cpu_count() or 1,
                        help="busy loops beside the command (default: one per core)")
    parser.add_argument("--domain", type=int, default=None,
                        help="the foreign graph's ROS domain (default: random in 50-101)")
    parser.add_argument("--logs", default="results/busy_host",
                        help="folder of the foreign graph's logs")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- COMMAND [ARG ...]")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give the command to run after --")
    if args.burners < 0:
        parser.error("--burners must be 0 or more")
    domain = args.domain if args.domain is not None else random.choice(list(PICKED_DOMAINS))
    log_dir = Path(args.logs)
    log_dir.mkdir(parents=True, exist_ok=True)
    burners = [subprocess.Popen([sys.executable, "-c", BURN], start_new_session=True)
               for _ in range(args.burners)]
    graph = _start_graph(domain, log_dir)
    print(f"busy host: {args.burners} busy loops, a foreign real-time graph on ROS domain "
          f"{domain} (logs in {log_dir})", flush=True)
    t0 = time.monotonic()
    try:
        code = subprocess.call(command)
    finally:
        died = [proc.args[0] for proc in graph if proc.poll() is not None]
        _end(graph)
        _end(burners)
    print(f"busy host: the command exited {code} after {time.monotonic() - t0:.0f} s; the "
          f"foreign graph {'ran throughout' if not died else 'lost ' + ', '.join(died)}",
          flush=True)
    return code if not died else (code or 1)


if __name__ == "__main__":
    sys.exit(main())
