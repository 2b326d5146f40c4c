"""The check of the stamps of one per-sample stream from the wire, before they drive a loop.

A node that turns a received stamp into a sample index (the reference node on ``/clock`` or
``/rfl/joint_states``, the controller on ``/rfl/joint_states`` and ``/rfl/reference``) passes
it through a :class:`StampGuard` first. The plant stamps sample k with ``k * dt`` from the start
of the run and the reference node stamps reference sample k the same way, one message per
sample in order, so a stamp is refused when it

- is negative or malformed (``nanosec`` of a second or more);
- does not come after the newest accepted one (backwards, or a repeat);
- jumps ahead of the newest accepted one by more than
  :data:`~rfl_plant_sim.common.bounds.MAX_STAMP_JUMP_SAMPLES`; before the first, ahead of 0
  in lock-step (simulated time starts at 0), anywhere in real time (the plant stamps sample k
  with the ROS time of its start plus ``k * dt``, so the first stamp sets the time base).

Without it one message stamped 1e6 s made the reference node publish 5e8 samples in one
callback. So that a real change of time base is followed (a node started into a running
real-time plant, a network outage of best-effort samples longer than the jump bound), a run of
:data:`RESYNC_SAMPLES` refused stamps that follow each other sample by sample is accepted from
its last one on; a single bad message never forms such a run. Pure Python, no ROS.
"""

from __future__ import annotations

from rfl_plant_sim.common.bounds import MAX_STAMP_JUMP_SAMPLES
from rfl_plant_sim.common.wire import NS_PER_S

__all__ = ["RESYNC_SAMPLES", "StampGuard"]

#: How many consecutive refused stamps, one sample apart, move the guard to their time base.
RESYNC_SAMPLES = 10


class StampGuard:
    """Accepts the stamps of one stream whose samples come in order, one per sample.

    Parameters
    ----------
    dt_ns
        The sample period, ns (at least 1).
    first_anywhere
        Accept any first stamp (real time: ROS time); False: the first must be within the
        jump bound of 0 (lock-step: simulated time).
    max_jump_samples
        The largest jump ahead of the newest accepted sample, samples.

    Attributes
    ----------
    newest
        The newest accepted sample index, -1 before the first.
    refusal
        Why the last refused stamp was refused (one phrase), "" before any.
    resyncs
        How many times a run of :data:`RESYNC_SAMPLES` moved the time base.
    """

    def __init__(
        self,
        dt_ns: int,
        first_anywhere: bool = False,
        max_jump_samples: int = MAX_STAMP_JUMP_SAMPLES,
    ) -> None:
        if dt_ns < 1:
            raise ValueError(f"dt_ns must be at least 1, got {dt_ns}")
        self.dt_ns = int(dt_ns)
        self.first_anywhere = bool(first_anywhere)
        self.max_jump = int(max_jump_samples)
        self.resyncs = 0
        self.reset()

    def reset(self) -> None:
        """Forget the stream's stamps: the next one is taken as a first (a new publisher)."""
        self.newest = -1
        self.refusal = ""
        self._run_last = -2
        self._run_length = 0

    def accept(self, sec: int, nanosec: int) -> int | None:
        """The sample index of the stamp ``sec`` s + ``nanosec`` ns, or None when refused
        (:attr:`refusal` says why).
        """
        if sec < 0 or not 0 <= nanosec < NS_PER_S:
            self.refusal = f"malformed or negative stamp {sec} s {nanosec} ns"
            return None
        k = (sec * NS_PER_S + nanosec) // self.dt_ns
        newest = self.newest
        if newest < 0 and self.first_anywhere:
            self.newest = k
            return k
        if k > newest and k - max(newest, 0) <= self.max_jump:
            self.newest = k
            self._run_length = 0
            return k
        if k == self._run_last + 1:
            self._run_length += 1
        else:
            self._run_length = 1
        self._run_last = k
        if self._run_length >= RESYNC_SAMPLES:
            self.newest = k
            self._run_length = 0
            self.resyncs += 1
            return k
        t_s = (sec * NS_PER_S + nanosec) / NS_PER_S
        if k <= newest:
            self.refusal = f"stamp {t_s:.9g} s (sample {k}) is not after sample {newest}"
        else:
            self.refusal = (
                f"stamp {t_s:.9g} s (sample {k}) jumps more than {self.max_jump} samples "
                f"ahead of sample {max(newest, 0)}"
            )
        return None
