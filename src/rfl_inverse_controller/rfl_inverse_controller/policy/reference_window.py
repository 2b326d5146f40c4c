"""The reference samples a controller holds: θ_ref(k .. k + lead) for each sample k it answers.

The controller node puts each accepted ``rfl/reference`` sample here by its sample index (the
stamp over the period) and reads the preview of sample k from it (docs/conventions.md, Timing):
a missing sample holds the newest earlier one. Samples older than
:data:`KEEP_BEHIND` behind the answered sample are dropped, in amortised O(1). No ROS.

The samples are a dict by index. The common case, samples arriving in order without gaps, also
fills a *line*: a ring of the newest consecutive samples, written twice (at slot ``i mod N`` and
``i mod N + N``) so that any ``lead + 1`` of them are one contiguous slice. A preview inside the
line is that slice, a view without a copy (a preview of 201 samples built from the dict cost
12 us, as a view under 1 us); any other preview (a gap, a sample missing, one put out of order)
is built from the dict, as it always was. Both give the same values.
"""

from __future__ import annotations

import numpy as np

__all__ = ["KEEP_BEHIND", "ReferenceWindow"]

#: Reference samples kept behind the current sample (older ones are dropped).
KEEP_BEHIND = 4


class ReferenceWindow:
    """The reference samples by index, deg, with a preview of ``lead`` samples.

    Parameters
    ----------
    lead
        Samples of preview the controller reads (θ_ref(k + lead) is the last).
    """

    def __init__(self, lead: int) -> None:
        self.lead = int(lead)
        #: {sample index: θ_ref, deg}; NaN where the sample said NaN (held, counted elsewhere)
        self.samples: dict[int, float] = {}
        #: The newest index put, -1 before the first.
        self.newest = -1
        self._oldest = 0
        # the line (module docstring): samples _first .. _last, consecutive, at i % size
        self._size = 2 * (self.lead + 1) + 2 * KEEP_BEHIND
        self._line = np.empty(2 * self._size)
        self._first = 0
        self._last = -2  # no line yet: a put at _last + 1 cannot start it

    def put(self, index: int, value_deg: float) -> None:
        """Hold θ_ref of sample ``index``, deg."""
        self.samples[index] = value_deg
        if index > self.newest:
            self.newest = index
        last = self._last
        if index != last + 1:  # a gap, or one put again or out of order: the line starts here
            if self._first <= index <= last:  # put again, inside the line: overwrite in it
                self._write(index, value_deg)
                return
            self._first = index
        self._last = index
        self._write(index, value_deg)

    def _write(self, index: int, value_deg: float) -> None:
        slot = index % self._size
        self._line[slot] = self._line[slot + self._size] = value_deg

    def ready(self, k: int) -> bool:
        """Whether the preview of sample ``k`` has arrived (its last sample or a later one)."""
        return self.newest >= k + self.lead

    def preview(self, k: int) -> np.ndarray | list[float] | None:
        """θ_ref(k .. k + lead) in deg, holding the newest earlier sample where one is missing;
        None before any sample at or before ``k``. An array may be a view of the window's
        own memory: it holds until the next :meth:`put`.
        """
        last = self._last
        if k + self.lead <= last and k >= self._first and k > last - self._size:
            slot = k % self._size
            return self._line[slot : slot + self.lead + 1]
        samples = self.samples
        try:  # every sample is there
            return [samples[i] for i in range(k, k + self.lead + 1)]
        except KeyError:
            pass
        if not samples:
            return None
        values = np.empty(self.lead + 1)
        last_value = None
        for j in range(self.lead + 1):
            value = samples.get(k + j)
            if value is None:
                if last_value is None:
                    earlier = [i for i in samples if i <= k + j]
                    if not earlier:
                        return None
                    value = samples[max(earlier)]
                else:
                    value = last_value
            values[j] = value
            last_value = value
        return values

    def drop_before(self, k: int) -> None:
        """Forget the samples older than ``k - KEEP_BEHIND`` (amortised O(1))."""
        keep_from = k - KEEP_BEHIND
        self._first = max(self._first, keep_from)  # the line holds no more than the dict
        samples = self.samples
        if keep_from - self._oldest > 4 * len(samples) + 64:
            for old in [i for i in samples if i < keep_from]:
                del samples[old]
            self._oldest = keep_from
            return
        while self._oldest < keep_from:
            samples.pop(self._oldest, None)
            self._oldest += 1
