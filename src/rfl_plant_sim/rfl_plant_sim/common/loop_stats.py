"""Real-time loop statistics of the HIL plant, without ROS (pure Python, bounded memory).

The plant node feeds three events into :class:`LoopStats`, with wall times from one monotonic
clock (``time.perf_counter``, seconds):

``published(k, t)``
    sample k left the plant at t (taken just before ``publish``);
``command(t)``
    a ``/rfl/voltage`` message arrived at t;
``tick(k, t)``
    the plant is about to apply the command for sample k (the tick that produces sample k + 1).

Definitions (docs/realtime.md; ``T`` is the nominal period)

- **achieved rate**: ``(n - 1) / (t_last - t_first)`` over the publish times, Hz, and its error
  against ``1 / T`` in percent.
- **period deviation**: ``|(t_k - t_{k-1}) - T|`` for consecutive published samples: p50, p99,
  max, mean (ms).
- **deadline lateness**: ``t_k - (t_0 + k T)``, clipped at 0 (how far behind its absolute
  deadline the plant published sample k; a drifting timer shows here, not in the deviation).
- **round trip**: from publishing sample k to receiving the command ``u(k)`` (ms).
- **late command**: the plant's tick for sample k + 1 found no ``u(k)`` (it applied the held
  ``u(k-1)``: zero-order hold). A late command that arrives later still counts for its round
  trip.
- **missing command**: a ticked sample whose command never arrived, counted as ticks minus
  commands received (robust to the matching below); the final count includes the end.

``std_msgs/Float64`` carries no stamp, so commands are matched to samples in order: the
controller answers each sample exactly once, in order (true for the RFL controller node over
reliable QoS). Two rules keep the matching from drifting after lost commands: more than
``max_backlog`` samples waiting (a dead controller) drops the oldest; and when
``resync_after`` consecutive commands each find the same number (two or more) of samples
waiting, a constant offset that only lost commands produce (a restarted controller; a
controller that merely lags catches up in bursts and the number varies), matching restarts at
the newest sample. Until then round trips and late flags are attributed with the offset.

Distributions are kept as fixed-resolution histograms (:class:`Histogram`), so memory does not
grow with the run length (a 10-minute soak stays flat); percentiles are exact to the bin width
(1 us by default). :meth:`LoopStats.snapshot` also returns the statistics of the window since the
previous snapshot (the 1 Hz ``/rfl/loop_stats`` message).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = ["Histogram", "LoopStats", "summarize"]

#: Histogram bin width, s.
DEFAULT_RESOLUTION_S = 1e-6
#: :meth:`Histogram.percentiles` scans this many bins first (5 ms at 1 us).
SCAN_BINS = 5000
#: Values above this are counted in the last bin (their maximum is still exact), s.
DEFAULT_RANGE_S = 0.05
#: Samples that may wait for their command before the oldest are declared missing.
DEFAULT_MAX_BACKLOG = 50
#: Consecutive commands that each find the same number (>= 2) of samples waiting before
#: matching resyncs (0.5 s at 500 Hz).
DEFAULT_RESYNC_AFTER = 250


class Histogram:
    """Streaming distribution of non-negative values (s) with exact count, mean and maximum.

    Percentiles are read from bins of ``resolution_s``: the returned value is the upper edge of
    the bin holding the requested rank, capped at the exact maximum.
    """

    def __init__(
        self, resolution_s: float = DEFAULT_RESOLUTION_S, range_s: float = DEFAULT_RANGE_S
    ) -> None:
        if not (resolution_s > 0 and range_s > resolution_s):
            raise ValueError("need 0 < resolution_s < range_s")
        self.resolution_s = float(resolution_s)
        self._scale = 1.0 / self.resolution_s
        self._nbins = int(math.ceil(range_s / resolution_s)) + 1
        self.reset()

    def reset(self) -> None:
        """Forget every value."""
        self._bins = np.zeros(self._nbins, dtype=np.int64)
        self._top = 0  # highest bin holding a value
        self.count = 0
        self.total = 0.0
        self.max = 0.0

    def add(self, value_s: float) -> None:
        """Add one value; negative values count as 0, non-finite ones are ignored."""
        if not math.isfinite(value_s):
            return
        if value_s < 0.0:
            value_s = 0.0
        i = int(value_s * self._scale)
        if i >= self._nbins:
            i = self._nbins - 1
        self._bins[i] += 1
        if i > self._top:
            self._top = i
        self.count += 1
        self.total += value_s
        if value_s > self.max:
            self.max = value_s

    def extend(self, values: Iterable[float]) -> None:
        """Add several values."""
        for v in values:
            self.add(v)

    def percentile(self, q: float) -> float:
        """The q-th percentile (0..100), s; NaN when empty."""
        return self.percentiles((q,))[0]

    def percentiles(self, qs: Iterable[float]) -> list[float]:
        """The percentiles ``qs`` (0..100), s, from one scan of the bins; NaN when empty."""
        qs = list(qs)
        if self.count == 0:
            return [math.nan] * len(qs)
        # The statistics are read on the real-time thread, between two ticks: a vectorised
        # scan of the first SCAN_BINS bins (where p50 and p99 of a healthy loop lie), and of
        # every bin in use only when a rank lies beyond them.
        ranks = [max(1, math.ceil(q / 100.0 * self.count)) for q in qs]
        cum = np.cumsum(self._bins[: min(self._top + 1, SCAN_BINS)])
        if cum[-1] < max(ranks):
            cum = np.cumsum(self._bins[: self._top + 1])
        out = []
        for i in np.searchsorted(cum, ranks).tolist():
            out.append(self.max if i >= self._nbins - 1 else min((i + 1) * self.resolution_s,
                                                                   self.max))
        return out

    @property
    def mean(self) -> float:
        """Mean value, s; NaN when empty."""
        return self.total / self.count if self.count else math.nan

    def to_dict(self, scale: float = 1e3) -> dict[str, Any]:
        """``{n, p50, p99, max, mean}`` in ``scale`` units per second (ms by default)."""
        return summarize_histogram(self, scale)


def _num(value: float, digits: int = 4) -> float | None:
    """JSON-friendly rounding: None for NaN."""
    return None if not math.isfinite(value) else round(value, digits)


def summarize_histogram(h: Histogram, scale: float = 1e3) -> dict[str, Any]:
    """Summary dictionary of a histogram (values times ``scale``)."""
    p50, p99 = h.percentiles((50, 99))
    return {
        "n": h.count,
        "p50": _num(p50 * scale),
        "p99": _num(p99 * scale),
        "max": _num(h.max * scale) if h.count else None,
        "mean": _num(h.mean * scale),
    }


def summarize(values: Iterable[float], scale: float = 1e3) -> dict[str, Any]:
    """Exact ``{n, p50, p99, max, mean}`` of a sequence (linear-interpolated percentiles).

    Plain Python: for the few hundred values of a statistics window it is twice as fast as
    numpy's percentile (measured, 35 against 76 us for 500 values).
    """
    data = sorted([float(v) for v in values if math.isfinite(v)])
    n = len(data)
    if n == 0:
        return {"n": 0, "p50": None, "p99": None, "max": None, "mean": None}

    def pct(q: float) -> float:
        pos = (n - 1) * q / 100.0
        lo = int(pos)
        hi = min(lo + 1, n - 1)
        return data[lo] + (data[hi] - data[lo]) * (pos - lo)

    return {
        "n": n,
        "p50": _num(pct(50) * scale),
        "p99": _num(pct(99) * scale),
        "max": _num(data[-1] * scale),
        "mean": _num(sum(data) / n * scale),
    }


class _Window:
    """The raw values of one snapshot window (a second of samples: small)."""

    def __init__(self) -> None:
        self.first_t = math.nan
        self.last_t = math.nan
        self.samples = 0
        self.period_dev: list[float] = []
        self.lateness: list[float] = []
        self.round_trip: list[float] = []
        self.late = 0
        self.ticks = 0
        self.commands = 0


class LoopStats:
    """Accumulates the plant's loop statistics; see the module docstring for the definitions.

    Parameters
    ----------
    period_s
        The nominal sample period T, s.
    max_backlog
        Samples allowed to wait for their command before the oldest are declared missing.
    """

    def __init__(
        self,
        period_s: float,
        max_backlog: int = DEFAULT_MAX_BACKLOG,
        resync_after: int = DEFAULT_RESYNC_AFTER,
    ) -> None:
        if not (period_s > 0 and math.isfinite(period_s)):
            raise ValueError(f"period_s must be positive, got {period_s!r}")
        if max_backlog < 1:
            raise ValueError(f"max_backlog must be >= 1, got {max_backlog!r}")
        self.period_s = float(period_s)
        self.max_backlog = int(max_backlog)
        self.resync_after = max(1, int(resync_after))
        self._lagged = 0
        self._lag_len = 0
        self.dropped = 0
        self.resyncs = 0
        self.period_dev = Histogram()
        self.lateness = Histogram()
        self.round_trip = Histogram()
        self.samples = 0
        self.commands = 0
        self.late_commands = 0
        self.unmatched_commands = 0
        self.ticks = 0
        self.first_t = math.nan
        self.last_t = math.nan
        self._t0 = math.nan
        self._k0 = 0
        self._last_k = -1
        self._last_ticked = -1
        self._pending: deque[tuple[int, float]] = deque()
        self._window = _Window()
        self.controller: dict[str, Any] | None = None

    # -- events --------------------------------------------------------------------------
    def published(self, k: int, t: float) -> None:
        """Sample k was published at wall time t (s)."""
        T = self.period_s
        w = self._window
        if self.samples == 0:
            self._t0, self._k0, self.first_t = t, k, t
        else:
            dev = abs((t - self.last_t) - T * (k - self._last_k))
            self.period_dev.add(dev)
            w.period_dev.append(dev)
        late = t - (self._t0 + (k - self._k0) * T)
        late = late if late > 0.0 else 0.0
        self.lateness.add(late)
        w.lateness.append(late)
        if w.samples == 0:
            w.first_t = t
        w.last_t = t
        w.samples += 1
        self.samples += 1
        self.last_t = t
        self._last_k = k
        self._pending.append((k, t))
        while len(self._pending) > self.max_backlog:
            self._pending.popleft()  # too old to be answered: matching recovers
            self.dropped += 1

    def reanchor(self, offset_s: float) -> None:
        """The plant moved its deadlines ``offset_s`` later (it fell far behind): lateness is
        measured against the new schedule from now on.
        """
        self._t0 += offset_s

    def command(self, t: float) -> None:
        """A command arrived at wall time t (s); it answers the oldest unanswered sample."""
        self.commands += 1
        pending = self._pending
        if not pending:
            self.unmatched_commands += 1
            return
        n = len(pending)
        if n >= 2:
            self._lagged = self._lagged + 1 if n == self._lag_len else 1
            self._lag_len = n
            if self._lagged >= self.resync_after:
                while len(pending) > 1:
                    pending.popleft()
                    self.dropped += 1
                self._lagged = self._lag_len = 0
                self.resyncs += 1
        else:
            self._lagged = self._lag_len = 0
        _, t_pub = pending.popleft()
        rtt = t - t_pub
        self.round_trip.add(rtt)
        self._window.round_trip.append(rtt)
        self._window.commands += 1

    def tick(self, k: int, t: float | None = None) -> bool:
        """The plant applies the command for sample k now; returns True if it is late."""
        del t  # kept for symmetry; lateness is judged by whether u(k) has arrived
        self.ticks += 1
        self._window.ticks += 1
        self._last_ticked = k
        late = bool(self._pending) and self._pending[0][0] <= k
        if late:
            self.late_commands += 1
            self._window.late += 1
        return late

    # -- reports -------------------------------------------------------------------------
    def missing(self, final: bool = False) -> int:
        """Ticks without a command so far (``final``: the run ended; else one may be in flight)."""
        return max(0, self.ticks - self.commands - (0 if final else 1))

    def rate_hz(self) -> float:
        """Achieved publish rate over the whole run, Hz (NaN with fewer than 2 samples)."""
        span = self.last_t - self.first_t
        return (self.samples - 1) / span if self.samples > 1 and span > 0 else math.nan

    def summary(self, final: bool = False) -> dict[str, Any]:
        """Cumulative statistics (JSON-ready; times in ms).

        With ``final`` every ticked sample still without a command counts as missing.
        """
        rate = self.rate_hz()
        nominal = 1.0 / self.period_s
        missing = self.missing(final)
        ticks = max(self.ticks, 1)
        out: dict[str, Any] = {
            "samples": self.samples,
            "nominal_rate_hz": _num(nominal),
            "rate_hz": _num(rate),
            "rate_error_pct": _num((rate - nominal) / nominal * 100.0) if math.isfinite(rate)
            else None,
            "period_dev_ms": self.period_dev.to_dict(),
            "deadline_lateness_ms": self.lateness.to_dict(),
            "round_trip_ms": self.round_trip.to_dict(),
            "commands": self.commands,
            "ticks": self.ticks,
            "late_commands": self.late_commands,
            "late_pct": _num(100.0 * self.late_commands / ticks),
            "missing_commands": missing,
            "missing_pct": _num(100.0 * missing / ticks),
            "unmatched_commands": self.unmatched_commands,
            "matching_resyncs": self.resyncs,
            "unmatched_samples": self.dropped,
        }
        if self.controller is not None:
            out["controller"] = self.controller
        return out

    def snapshot(self) -> dict[str, Any]:
        """Cumulative statistics plus those of the window since the previous snapshot."""
        w, self._window = self._window, _Window()
        span = w.last_t - w.first_t
        rate = (w.samples - 1) / span if w.samples > 1 and span > 0 else math.nan
        out = self.summary()
        out["window"] = {
            "samples": w.samples,
            "rate_hz": _num(rate),
            "period_dev_ms": summarize(w.period_dev),
            "deadline_lateness_ms": summarize(w.lateness),
            "round_trip_ms": summarize(w.round_trip),
            "late_commands": w.late,
            "missing_commands": max(0, w.ticks - w.commands),
        }
        return out
