"""The regressor window and the control step over a batch of closed loops at once.

:class:`BatchRegressorWindow` keeps, for each of P loops, the history that
:class:`~rfl_inverse_controller.policy.regressor.RegressorWindow` keeps for one
(docs/conventions.md, Regressor): the measurement of sample k, ``u(k-1)``, the reference
preview, the running error integral, and the oldest value repeated until enough history
exists. :class:`BatchControllerCore` adds the controller's rule for bad samples: a loop whose
measurement or reference is non-finite, or whose policy output is, holds its last good output
(0 V before the first) and keeps the bad sample out of its window.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.regressor import SIGNALS, RegressorError, RegressorSpec

__all__ = ["BatchControllerCore", "BatchRegressorWindow"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_ROW = {s: i for i, s in enumerate(SIGNALS)}


class BatchRegressorWindow:
    """Streaming regressor windows of P loops with one :class:`RegressorSpec`.

    Call :meth:`push` once per sample; :meth:`vectors` then returns phi(k) of every loop, (P, L).
    """

    def __init__(self, spec: RegressorSpec, dt_s: float, size: int) -> None:
        if size < 1:
            raise RegressorError(f"a batch needs at least one loop, got {size}")
        self.spec = spec
        self.dt_s = float(dt_s)
        self.size = int(size)
        depth = spec.max_lag + 1
        self._depth = depth
        self._lead = spec.max_lead
        self._hist = np.zeros((self.size, len(SIGNALS), depth))
        self._preview = np.zeros((self.size, self._lead + 1))
        self._e_int = np.zeros(self.size)
        self.counts = np.zeros(self.size, dtype=np.int64)
        # phi(k) = history terms gathered from the (signal x age) block, preview terms from the
        # reference preview (u(k-1-j) sits at age j of the u row).
        hist_cols, hist_flat, preview_cols, preview_at = [], [], [], []
        for col, term in enumerate(spec.terms):
            if term.signal == "theta_ref" and term.delay <= 0:
                preview_cols.append(col)
                preview_at.append(-term.delay)
            else:
                age = term.delay - 1 if term.signal == "u" else term.delay
                hist_cols.append(col)
                hist_flat.append(_ROW[term.signal] * depth + age)
        self._hist_cols = np.array(hist_cols, dtype=np.intp)
        self._hist_flat = np.array(hist_flat, dtype=np.intp)
        self._preview_cols = np.array(preview_cols, dtype=np.intp)
        self._preview_at = np.array(preview_at, dtype=np.intp)
        self._current = np.zeros((self.size, len(SIGNALS)))

    def reset(self) -> None:
        """Forget all history of every loop."""
        self._hist[:] = 0.0
        self._preview[:] = 0.0
        self._e_int[:] = 0.0
        self.counts[:] = 0

    def push(
        self,
        y_deg: FloatArray,
        ydot_deg_s: FloatArray,
        u_prev_v: FloatArray,
        reference_deg: FloatArray,
        accept: BoolArray | None = None,
    ) -> None:
        """Add sample k to the loops where ``accept`` holds (all when None).

        Parameters
        ----------
        y_deg, ydot_deg_s
            (P, 2): theta and alpha, deg; their rates, deg/s.
        u_prev_v
            (P,): the voltage applied over the previous sample, V.
        reference_deg
            (P, max_lead + 1): ``theta_ref(k) .. theta_ref(k + max_lead)``, deg.
        accept
            (P,) bool: the loops whose sample enters the window.
        """
        ref = np.asarray(reference_deg, dtype=np.float64)
        if ref.shape != self._preview.shape:
            raise RegressorError(
                f"reference preview needs shape {self._preview.shape}, got {ref.shape}"
            )
        every = accept is None or bool(np.all(accept))
        take = slice(None) if every else np.asarray(accept, dtype=bool)
        e_int = self._e_int + (ref[:, 0] - y_deg[:, 0]) * self.dt_s
        if every:
            self._e_int = e_int
        else:
            self._e_int = np.where(take, e_int, self._e_int)
        current = self._current
        current[:, 0:2] = y_deg
        current[:, 2:4] = ydot_deg_s
        current[:, 4] = u_prev_v
        current[:, 5] = ref[:, 0]
        current[:, 6] = self._e_int
        hist = self._hist
        if every and self.counts[0] > 0 and bool(np.all(self.counts > 0)):
            if self._depth > 1:
                hist[:, :, 1:] = hist[:, :, :-1]
            hist[:, :, 0] = current
        else:
            mask = np.ones(self.size, dtype=bool) if every else take
            first = mask & (self.counts == 0)
            later = mask & (self.counts > 0)
            if later.any():
                if self._depth > 1:
                    hist[later, :, 1:] = hist[later, :, :-1]
                hist[later, :, 0] = current[later]
            if first.any():
                hist[first] = current[first, :, None]
        if self._preview_cols.size:
            self._preview[take] = ref[take]
        self.counts[take] += 1

    def vectors(self) -> FloatArray:
        """phi(k) of every loop, (P, L), in the spec's order and units."""
        phi = np.empty((self.size, len(self.spec)))
        phi[:, self._hist_cols] = self._hist.reshape(self.size, -1)[:, self._hist_flat]
        if self._preview_cols.size:
            phi[:, self._preview_cols] = self._preview[:, self._preview_at]
        return phi


class BatchControllerCore:
    """One control step for P loops: build phi(k), evaluate the policy, hold on bad samples.

    Parameters
    ----------
    policy
        Maps a (P, L) block of regressors (the spec's units) to (P,) voltages, V.
    spec
        The policy's regressor.
    dt_s
        Sample period, s.
    size
        How many loops.
    """

    def __init__(
        self,
        policy: Callable[[FloatArray], FloatArray],
        spec: RegressorSpec,
        dt_s: float,
        size: int,
    ) -> None:
        self.policy = policy
        self.spec = spec
        self.window = BatchRegressorWindow(spec, dt_s, size)
        self.last_output_v = np.zeros(size)
        self.non_finite_events = np.zeros(size, dtype=np.int64)

    def reset(self) -> None:
        """Forget the windows and the held outputs."""
        self.window.reset()
        self.last_output_v[:] = 0.0
        self.non_finite_events[:] = 0

    def step(
        self,
        y_deg: FloatArray,
        ydot_deg_s: FloatArray,
        u_prev_v: FloatArray,
        reference_deg: FloatArray,
    ) -> FloatArray:
        """The voltages u(k) of every loop, (P,), V."""
        good = (
            np.isfinite(y_deg).all(axis=1)
            & np.isfinite(ydot_deg_s).all(axis=1)
            & np.isfinite(u_prev_v)
            & np.isfinite(reference_deg).all(axis=1)
        )
        self.window.push(y_deg, ydot_deg_s, u_prev_v, reference_deg, accept=good)
        u = np.asarray(self.policy(self.window.vectors()), dtype=np.float64).reshape(-1)
        fresh = good & np.isfinite(u)
        self.non_finite_events += ~fresh
        self.last_output_v = np.where(fresh, u, self.last_output_v)
        return self.last_output_v.copy()
