"""A policy's batch form: many regressor vectors at once."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ["as_batch"]

FloatArray = NDArray[np.float64]


def as_batch(policy: Callable[[FloatArray], float]) -> Callable[[FloatArray], FloatArray]:
    """``policy.batch`` where the policy has one, else ``policy`` applied row by row.

    Parameters
    ----------
    policy
        Maps one regressor vector (the sidecar's units) to a voltage, V.

    Returns
    -------
    callable
        Maps a (batch, L) matrix of regressors to (batch,) voltages, V.
    """
    if hasattr(policy, "batch"):
        return policy.batch  # type: ignore[no-any-return]
    return lambda X: np.array([float(policy(row)) for row in np.atleast_2d(X)])
