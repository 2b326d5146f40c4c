"""The drain after a run: it lasts while the recorder makes progress, not a fixed time."""

from __future__ import annotations

import pytest

from rfl_msgs_tools.hil import session as session_module
from rfl_msgs_tools.hil.options import LoopOptions
from rfl_msgs_tools.hil.session import GraphSession

#: Simulated time one spin takes, s.
SPIN_S = 0.01


class _Recorder:
    """Takes one message per spin until it has ``total``, none once it has ``stall_at``; each
    spin moves a simulated clock by :data:`SPIN_S` (the test holds on any host).
    """

    def __init__(self, total: int, stall_at: int | None = None) -> None:
        self.taken, self.total, self.stall_at, self.now = 0, total, stall_at, 0.0

    def spin_once(self) -> None:
        self.now += SPIN_S
        if self.taken < self.total and self.taken != self.stall_at:
            self.taken += 1


def _drain(recorder: _Recorder, stall_s: float, monkeypatch: pytest.MonkeyPatch) -> float:
    """Simulated seconds the drain took."""
    session = GraphSession(LoopOptions())
    monkeypatch.setattr(session, "spin_once", recorder.spin_once)
    monkeypatch.setattr(session_module.time, "monotonic", lambda: recorder.now)
    session.spin_while_progressing(lambda: recorder.taken < recorder.total,
                                   lambda: recorder.taken, stall_s)
    return recorder.now


def test_a_slow_recorder_drains_past_the_stall_time(monkeypatch) -> None:
    recorder = _Recorder(total=500)  # 5 s of taking, ten times the stall time
    assert _drain(recorder, 0.5, monkeypatch) == pytest.approx(500 * SPIN_S)
    assert recorder.taken == 500


def test_a_stalled_recorder_is_given_up_on(monkeypatch) -> None:
    recorder = _Recorder(total=500, stall_at=5)
    waited = _drain(recorder, 0.5, monkeypatch)
    assert recorder.taken == 5
    assert waited == pytest.approx(5 * SPIN_S + 0.5, abs=2 * SPIN_S)
