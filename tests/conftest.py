"""Test-wide set-up: the run gets a free ROS 2 domain of this host and keeps discovery on it."""

from __future__ import annotations

import gc
import os

import pytest

# One BLAS and OpenMP thread per test process (a caller's own setting wins). The workers already
# fill the cores, and OpenBLAS' extra threads spin while they wait: with two of them per worker
# the suite's CPU time grows by more than the threads save (docs/testing.md). Set before any
# test module loads numpy or torch; the worker processes and the processes they start inherit it.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# No cyclic garbage collection in the test processes. An rclpy node that an earlier test left to
# the collector, finalised in the middle of a later test, destroys its DDS participant with the
# GIL held, while a Fast DDS listener thread of that participant waits for the GIL: the process
# hangs for good (seen as rcl_node_fini -> destroy_participant -> DomainParticipant::
# set_listener under gc_collect_main). Reference counting still frees everything else; what
# sits in reference cycles stays until the worker exits (docs/testing.md).
gc.disable()

# Before any rclpy import: a domain that no other ROS 2 program of this host uses (the lock
# files and the port probe `rfl hil` uses), held by this process for the whole run, so that
# test runs side by side (pytest-xdist's workers among them) and other ROS 2 work on the host
# never meet. A domain set in the caller's shell is not the tests' to use.
from rfl_plant_sim.common.ros_env import claim_process_environment  # noqa: E402

os.environ.pop("ROS_DOMAIN_ID", None)
os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
SESSION_ROS = claim_process_environment()

# The nodes' Fast DDS discovery profile, for the test process's own participants and the node
# processes it starts (the node mains set it too; docs/discovery.md).
from rfl_plant_sim.common.node_main import use_discovery_profile  # noqa: E402

use_discovery_profile()


@pytest.fixture
def context():
    """An rclpy context of the test's own, shut down after it."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Keep the tests that share a module- or session-scoped fixture on one pytest-xdist
    worker (``--dist loadgroup``), so that an expensive set-up runs once, not once per worker.
    """
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        shared = any(d.scope in ("module", "package", "session") and d.baseid != ""
                     for defs in info.name2fixturedefs.values() for d in defs)
        if shared and not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Remove the Fast DDS shared-memory segments and ports that no live process holds.

    The fault tests SIGKILL node processes on purpose, and a killed participant leaves its
    segments in /dev/shm (several MB each). Fast DDS' own ``fastdds shm clean`` removes only
    those whose lock no process holds, so other ROS 2 work on the host keeps its own. Run once,
    by the controlling process, after every worker has ended.
    """
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(sys.prefix) / "tools" / "fastdds" / "fastdds.py"
    if hasattr(session.config, "workerinput") or not tool.is_file():
        return
    try:  # a clean-up: whatever it meets, the run's outcome stays the tests'
        subprocess.run([sys.executable, str(tool), "shm", "clean"], capture_output=True,
                       timeout=60, check=False)
    except (OSError, subprocess.SubprocessError):
        pass
