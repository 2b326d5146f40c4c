"""Every QoS profile of the bench, from rfl_plant_sim.common.qos (no nodes are built)."""

from __future__ import annotations

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rfl_plant_sim.common.qos import loop_qos, rfl_qos, start_qos, stats_qos
from rfl_plant_sim.common.wire import QOS_DEPTH


@pytest.mark.parametrize("lockstep", [False, True])
def test_rfl_topics_are_reliable_and_deep(lockstep: bool) -> None:
    qos = rfl_qos(lockstep)
    assert (qos.history, qos.depth, qos.reliability) == (
        HistoryPolicy.KEEP_LAST, QOS_DEPTH, ReliabilityPolicy.RELIABLE
    )
    durability = DurabilityPolicy.TRANSIENT_LOCAL if lockstep else DurabilityPolicy.VOLATILE
    assert qos.durability == durability


def test_loop_topics_take_the_reliability_in_real_time_only() -> None:
    assert loop_qos("reliable", False) == rfl_qos(False)
    best = loop_qos("best_effort", False)
    assert best.reliability == ReliabilityPolicy.BEST_EFFORT and best.depth == QOS_DEPTH
    assert loop_qos("best_effort", True) == rfl_qos(True)  # lock-step stays reliable
    with pytest.raises(ValueError, match="reliability must be one of"):
        loop_qos("fast", False)


def test_statistics_and_start_profiles() -> None:
    assert stats_qos() == QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    assert start_qos() == QoSProfile(depth=10)  # what rclpy makes of a bare depth 10
