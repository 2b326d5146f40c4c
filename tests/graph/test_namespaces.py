"""Two rigs in two namespaces on one ROS domain at once: neither sees the other.

``rfl hil --namespace /rig1`` (every node in this process) and ``--namespace /rig2 --layout
multi`` (plant and controller as node processes with ``-r __ns:=/rig2``) run the lock-step step
side by side. Each bag is exactly the bag of a lone run without a namespace, and each rig's
topics are in its namespace only. The node executables started as hil.launch.py starts them
(``-r __ns:=NS -r /clock:=clock``, the recorder on ``use_sim_time``) record the bag of a run
without a namespace too.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from node_processes import (
    SIGINT_EXITS,
    finish_rfl,
    launch_file_lockstep,
    run_rfl,
    start_rfl,
    until_the_plant_finishes,
)

from rfl_msgs_tools.bag import bag_info, iter_messages, read_run
from rfl_plant_sim.common.records import SIGNAL_FIELDS

pytestmark = pytest.mark.graph

#: Namespace -> layout of each rig.
RIGS = {"/rig1": "single", "/rig2": "multi"}
#: The graph's topics as a rig without a namespace has them.
RIG_TOPICS = {"/rfl/joint_states", "/rfl/voltage", "/rfl/reference", "/clock",
              "/rfl/loop_stats", "/rfl/controller_stats", "/rfl/plant_start"}
#: Upper bound for one 20 s lock-step run (two at once on a loaded 2-core machine), s.
RUN_TIMEOUT_S = 240.0
#: How often the probe lists the domain's topics, s.
PROBE_PERIOD_S = 0.05


def _hil(out, *extra: str) -> list[str]:
    return ["hil", "--controller", "lqr", "--scenario", "step", "--out", out, *extra]


def test_two_namespaced_rigs_share_a_domain(tmp_path, context) -> None:
    import rclpy

    lone = run_rfl(_hil(tmp_path / "lone"), RUN_TIMEOUT_S)
    assert lone.returncode == 0, lone.stderr[-3000:]
    probe = rclpy.create_node("rfl_test_topic_probe", context=context)
    procs = {ns: start_rfl(_hil(tmp_path / ns.strip("/"), "--namespace", ns, "--layout", layout))
             for ns, layout in RIGS.items()}
    seen: set[str] = set()
    both_at_once = False
    try:
        while any(p.poll() is None for p in procs.values()):
            now = {name for name, _types in probe.get_topic_names_and_types()}
            seen |= now
            both_at_once |= {f"{ns}/rfl/joint_states" for ns in RIGS} <= now
            time.sleep(PROBE_PERIOD_S)
    finally:
        done = {ns: finish_rfl(p, RUN_TIMEOUT_S) for ns, p in procs.items()}
        probe.destroy_node()
    for ns, run in done.items():
        assert run.returncode == 0, (ns, run.stderr[-3000:])
        assert "lqr/step lockstep: 10000 samples" in run.stdout
    assert both_at_once  # the rigs were on the domain at the same time
    for ns in RIGS:
        assert {f"{ns}{topic}" for topic in RIG_TOPICS} <= seen, sorted(seen)
    assert not seen & RIG_TOPICS, sorted(seen & RIG_TOPICS)  # nothing in the root namespace
    assert not [t for t in seen if t.startswith("/rig") and not t.startswith(tuple(RIGS))]

    expected, counts = read_run(tmp_path / "lone"), bag_info(tmp_path / "lone").topics
    for ns in RIGS:
        bag = tmp_path / ns.strip("/")
        assert bag_info(bag).topics == counts  # recorded under the names without the namespace
        run = read_run(bag)
        for field in SIGNAL_FIELDS:
            assert np.array_equal(getattr(run, field), getattr(expected, field),
                                  equal_nan=True), (ns, field)


#: The remappings hil.launch.py gives every node in a namespace.
LAUNCH_REMAPS = ("-r", "__ns:=/rig3", "-r", "/clock:=clock")


def test_node_executables_in_a_namespace_as_the_launch_file_starts_them(tmp_path) -> None:
    lone = run_rfl(_hil(tmp_path / "lone", "--duration", "0.6"), RUN_TIMEOUT_S)
    assert lone.returncode == 0, lone.stderr[-3000:]
    bag = tmp_path / "rig3"
    params = tmp_path / "plant.yaml"
    params.write_text("/**/rfl_plant:\n  ros__parameters:\n    mode: lockstep\n"
                      "    duration_s: 0.6\n    min_subscribers: 2\n")
    codes = until_the_plant_finishes(launch_file_lockstep(bag, params, *LAUNCH_REMAPS),
                                     RUN_TIMEOUT_S)
    assert all(code in SIGINT_EXITS for code in codes), codes
    info = bag_info(bag).topics
    assert info["/rfl/joint_states"]["count"] == info["/rfl/voltage"]["count"] == 300
    # use_sim_time followed /rig3/clock (the remapping): log times are simulated, 0 .. 0.6 s.
    log_times = [t for _topic, t, _msg in iter_messages(bag, ["/rfl/joint_states"])]
    assert 0 < max(log_times) <= 600_000_000
    run, expected = read_run(bag), read_run(tmp_path / "lone")
    for field in SIGNAL_FIELDS:
        assert np.array_equal(getattr(run, field), getattr(expected, field), equal_nan=True), field
