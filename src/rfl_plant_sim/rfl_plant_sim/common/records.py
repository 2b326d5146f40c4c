"""The record of one closed-loop run, as the analysis sees it (from a bag or the offline sim)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["SIGNAL_FIELDS", "RunRecord"]

FloatArray = NDArray[np.float64]

#: The sampled signals of a record, each (N,) or (P, N).
SIGNAL_FIELDS = (
    "theta_deg",
    "alpha_deg",
    "theta_rate_deg_s",
    "alpha_rate_deg_s",
    "u_prev_v",
    "command_v",
    "ref_deg",
)


@dataclass(frozen=True)
class RunRecord:
    """Samples k = 0 .. N-1 of a run, in the analysis units (s, deg, deg/s, V).

    A record of P runs at once (the batched simulator's) holds every signal as a (P, N) array
    over one ``t_s``; :meth:`loop` takes out run i.

    Attributes
    ----------
    t_s
        Sample times from the run start, s.
    theta_deg, alpha_deg
        Published base angle and tip deflection, deg.
    theta_rate_deg_s, alpha_rate_deg_s
        Published rates (from the left), deg/s.
    u_prev_v
        ``u(k-1)``, the voltage applied over the previous sample (``effort[0]``), V.
    command_v
        ``u(k)`` as the controller commanded it for sample k (before saturation), V.
    ref_deg
        theta_ref(k), deg (NaN where no reference was recorded).
    """

    t_s: FloatArray
    theta_deg: FloatArray
    alpha_deg: FloatArray
    theta_rate_deg_s: FloatArray
    alpha_rate_deg_s: FloatArray
    u_prev_v: FloatArray
    command_v: FloatArray
    ref_deg: FloatArray
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t_s)
        shape = np.shape(self.theta_deg)
        if shape not in ((n,), (shape[0], n)):
            raise ValueError(f"theta_deg has shape {shape}, expected ({n},) or (P, {n}) like t_s")
        for name in SIGNAL_FIELDS:
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.shape != shape:
                raise ValueError(f"{name} has shape {arr.shape}, expected {shape} like theta_deg")
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "t_s", np.asarray(self.t_s, dtype=np.float64))

    @property
    def batch_size(self) -> int | None:
        """How many runs a batched record holds; None for the record of one run."""
        return None if self.theta_deg.ndim == 1 else int(self.theta_deg.shape[0])

    def loop(self, i: int) -> RunRecord:
        """Run ``i`` of a batched record, as the record of one run."""
        if self.batch_size is None:
            raise ValueError("loop() takes a run out of a batched record; this holds one run")
        return replace(self, **{name: getattr(self, name)[i].copy() for name in SIGNAL_FIELDS},
                       t_s=self.t_s.copy(), meta=dict(self.meta))

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t_s.size)

    @property
    def applied_v(self) -> FloatArray:
        """u(k) as applied by the plant over sample k (from u_prev of k+1; last one NaN)."""
        out = np.full(self.u_prev_v.shape, np.nan)
        out[..., :-1] = self.u_prev_v[..., 1:]
        return out

    def replace(self, **changes: Any) -> RunRecord:
        """A copy with some fields replaced (shapes are checked again)."""
        return replace(self, **changes)

    def head(self, n: int) -> RunRecord:
        """The first ``n`` samples."""
        return replace(
            self,
            **{f.name: getattr(self, f.name)[..., :n] for f in fields(self) if f.name != "meta"},
        )
