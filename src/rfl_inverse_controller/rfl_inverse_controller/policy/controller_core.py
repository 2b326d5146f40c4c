"""One control step, without ROS: measurement + reference preview -> voltage.

:class:`ControllerCore` is the step of one loop, shared by the controller node and the single
offline closed loop, so a lock-step run through the graph and an offline run compute the same
voltages. :class:`BatchControllerCore` is the same step for P loops at once (the batched
closed loop). Both build phi(k) with the one regressor window
(:class:`~rfl_inverse_controller.policy.regressor.BatchRegressorWindow`) and follow one rule
for bad samples: a loop whose measurement or reference is non-finite, or whose policy output
is, holds its last good output (0 V before the first), counts the event, and keeps the bad
sample out of its window.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.regressor import (
    BatchRegressorWindow,
    RegressorSpec,
    RegressorWindow,
)

__all__ = ["BatchControllerCore", "ControllerCore"]

FloatArray = NDArray[np.float64]


class ControllerCore:
    """Builds phi(k) with a :class:`RegressorWindow` and evaluates the policy on it.

    Parameters
    ----------
    policy
        Maps one regressor vector (the spec's units) to a voltage, V.
    spec
        The policy's regressor.
    dt_s
        Sample period, s.

    Notes
    -----
    If a measurement, a reference value or the policy output is non-finite, the controller
    holds its last good output (0 V before the first one), counts the event in
    ``non_finite_events`` and does not let the bad sample into its window.
    """

    def __init__(
        self, policy: Callable[[FloatArray], float], spec: RegressorSpec, dt_s: float
    ) -> None:
        self.policy = policy
        self.spec = spec
        self.window = RegressorWindow(spec, dt_s)
        self.last_output_v = 0.0
        self.non_finite_events = 0
        self.steps = 0
        self.last_compute_s = 0.0
        self._ones = np.ones(spec.max_lead + 1)  # a preview's sum as one dot product

    @property
    def preview_samples(self) -> int:
        """How many samples of reference preview the policy needs."""
        return self.spec.max_lead

    def reset(self) -> None:
        """Forget the window and the held output."""
        self.window.reset()
        self.last_output_v = 0.0
        self.non_finite_events = 0
        self.steps = 0

    def step(
        self,
        theta_deg: float,
        alpha_deg: float,
        theta_dot_deg_s: float,
        alpha_dot_deg_s: float,
        u_prev_v: float,
        reference_deg: Sequence[float] | FloatArray,
    ) -> float:
        """The voltage u(k) for sample k (V); ``reference_deg`` is theta_ref(k .. k + lead)."""
        start = time.perf_counter()
        self.steps += 1
        isfinite = math.isfinite
        ref = np.asarray(reference_deg, dtype=np.float64).ravel()
        ones = self._ones
        if not (
            isfinite(theta_deg)
            and isfinite(alpha_deg)
            and isfinite(theta_dot_deg_s)
            and isfinite(alpha_dot_deg_s)
            and isfinite(u_prev_v)
            and (isfinite(ref[0]) if ref.size == 1
                 # a sum is finite only when every term is (one that overflowed: each term)
                 else (ref.size == ones.size and isfinite(ref.dot(ones)))
                 or bool(np.isfinite(ref).all()))
        ):
            self.non_finite_events += 1
            return self.last_output_v
        self.window.push(theta_deg, alpha_deg, theta_dot_deg_s, alpha_dot_deg_s, u_prev_v, ref)
        u = float(self.policy(self.window.vector()))
        if math.isfinite(u):
            self.last_output_v = u
        else:
            self.non_finite_events += 1
        self.last_compute_s = time.perf_counter() - start
        return self.last_output_v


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
        reference_finite: bool = False,
    ) -> FloatArray:
        """The voltages u(k) of every loop, (P,), V.

        ``reference_finite`` tells that the caller checked the whole reference beforehand (the
        batched closed loop does, once), so the preview is not checked again at every sample.
        """
        # a sum is finite only when every term is: one reduction per input in the common case
        sums = y_deg.sum() + ydot_deg_s.sum() + u_prev_v.sum()
        if not reference_finite:
            sums += reference_deg.sum()
        if math.isfinite(sums):
            good = None
        else:  # find the loops with a bad sample (or a finite sum that overflowed)
            good = (
                np.isfinite(y_deg).all(axis=1)
                & np.isfinite(ydot_deg_s).all(axis=1)
                & np.isfinite(u_prev_v)
            )
            if not reference_finite:
                good &= np.isfinite(reference_deg).all(axis=1)
        self.window.push(y_deg, ydot_deg_s, u_prev_v, reference_deg, accept=good)
        u = np.asarray(self.policy(self.window.vectors()), dtype=np.float64).reshape(-1)
        if good is None and math.isfinite(u.sum()):
            self.last_output_v = u
        else:
            fresh = np.isfinite(u) if good is None else good & np.isfinite(u)
            self.non_finite_events += ~fresh
            self.last_output_v = np.where(fresh, u, self.last_output_v)
        return self.last_output_v.copy()
