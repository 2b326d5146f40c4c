"""The reference samples a controller holds: θ_ref(k .. k + lead) for each sample k it answers.

The controller node puts each accepted ``rfl/reference`` sample here by its sample index (the
stamp over the period) and reads the preview of sample k from it (docs/conventions.md, Timing):
a missing sample holds the newest earlier one. Samples older than
:data:`KEEP_BEHIND` behind the answered sample are dropped, in amortised O(1). No ROS.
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

    def put(self, index: int, value_deg: float) -> None:
        """Hold θ_ref of sample ``index``, deg."""
        self.samples[index] = value_deg
        self.newest = max(self.newest, index)

    def ready(self, k: int) -> bool:
        """Whether the preview of sample ``k`` has arrived (its last sample or a later one)."""
        return self.newest >= k + self.lead

    def preview(self, k: int) -> np.ndarray | list[float] | None:
        """θ_ref(k .. k + lead) in deg, holding the newest earlier sample where one is missing;
        None before any sample at or before ``k``.
        """
        samples = self.samples
        try:  # fast path: every sample is there
            return [samples[i] for i in range(k, k + self.lead + 1)]
        except KeyError:
            pass
        if not samples:
            return None
        values = np.empty(self.lead + 1)
        last = None
        for j in range(self.lead + 1):
            value = samples.get(k + j)
            if value is None:
                if last is None:
                    earlier = [i for i in samples if i <= k + j]
                    if not earlier:
                        return None
                    value = samples[max(earlier)]
                else:
                    value = last
            values[j] = value
            last = value
        return values

    def drop_before(self, k: int) -> None:
        """Forget the samples older than ``k - KEEP_BEHIND`` (amortised O(1))."""
        keep_from = k - KEEP_BEHIND
        samples = self.samples
        if keep_from - self._oldest > 4 * len(samples) + 64:
            for old in [i for i in samples if i < keep_from]:
                del samples[old]
            self._oldest = keep_from
            return
        while self._oldest < keep_from:
            samples.pop(self._oldest, None)
            self._oldest += 1
