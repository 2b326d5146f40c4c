"""The machine a benchmark ran on: CPU, cores, Python, package versions and load."""

from __future__ import annotations

import math
import os
import platform
import time
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["PACKAGES", "load_average", "machine_info", "matmul_gflops"]

#: Packages whose versions go with the results.
PACKAGES = ("ros-rclpy", "ros-rmw-fastrtps-cpp", "numpy", "onnxruntime", "onnx", "rosbags")
#: Decimals of the load averages.
LOAD_DIGITS = 2
#: Size of the square float64 matmul that gauges the host's speed.
MATMUL_N = 2000


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages now (NaN where the OS has none)."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    return [round(v, LOAD_DIGITS) for v in load]


def matmul_gflops(repeats: int = 3) -> float:
    """The host's speed for the record: the best of ``repeats`` float64 MATMUL_N² matmuls,
    GFLOP/s. The same 2-core machine has measured 73 to 166 on different days, so absolute
    timings are comparable only between runs with similar figures.
    """
    import numpy as np

    a = np.random.default_rng(0).random((MATMUL_N, MATMUL_N))
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ a
        best = min(best, time.perf_counter() - t0)
    return round(2 * MATMUL_N**3 / best / 1e9, 1)


def _cpu_model() -> str:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return cpu


def machine_info() -> dict[str, Any]:
    """CPU model, cores, Python, package versions and the load average now."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": versions,
        "load_average": load_average(),
        "matmul_gflops": matmul_gflops(),
        "ros_domain_id": os.environ.get("ROS_DOMAIN_ID"),
        "time": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
