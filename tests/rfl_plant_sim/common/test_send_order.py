"""Which sample a lock-step command answers: a command sent before the plant published its
current sample answers an earlier one (:mod:`rfl_plant_sim.common.send_order`).
"""

from __future__ import annotations

from rfl_plant_sim.common.send_order import sent_before, source_timestamp_ns


def test_a_command_sent_before_the_sample_answers_an_earlier_one() -> None:
    published = 1_798_000_000_000_000_000
    assert sent_before({"source_timestamp": published - 1}, published)
    assert not sent_before({"source_timestamp": published}, published)
    assert not sent_before({"source_timestamp": published + 85_000}, published)


def test_without_a_source_timestamp_a_command_is_taken() -> None:
    for info in (None, {}, {"source_timestamp": 0}, {"source_timestamp": None}):
        assert source_timestamp_ns(info) is None
        assert not sent_before(info, 10**18)
