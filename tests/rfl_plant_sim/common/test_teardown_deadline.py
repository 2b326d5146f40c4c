"""The teardown deadline of a node process's main (``NodeLifecycle.release``).

A stopping node process whose ROS teardown hangs in C with the GIL held (seen in
``rcl_node_fini`` under load) must still end: faulthandler's watchdog prints the stacks and
exits 1, after the node's own ``close()`` ran. Each case runs in its own interpreter, since the
deadline stays armed until the process exits.
"""

from __future__ import annotations

import subprocess
import sys

SCRIPT = """
import ctypes
import rfl_plant_sim.common.node_main as node_main

node_main.TEARDOWN_DEADLINE_S = 1.0


class Node:
    def close(self):
        print("closed", flush=True)

    def destroy_node(self):
        print("destroying", flush=True)
        if {hang}:
            ctypes.PyDLL(None).sleep(60)  # blocks in C and keeps the GIL, as rcl_node_fini did


node_main.NodeLifecycle().release(Node())
print("released", flush=True)
"""


def run(hang: bool) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", SCRIPT.format(hang=hang)],
                          capture_output=True, text=True, timeout=30)


def test_hung_teardown_ends_the_process_with_its_stacks() -> None:
    r = run(hang=True)
    assert r.returncode == 1
    assert r.stdout.split() == ["closed", "destroying"]  # close() ran first; never released
    assert r.stderr.startswith("Timeout (0:00:01)!")
    assert "in destroy_node" in r.stderr and "in release" in r.stderr


def test_normal_teardown_is_untouched() -> None:
    r = run(hang=False)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["closed", "destroying", "released"]
    assert "Timeout" not in r.stderr
