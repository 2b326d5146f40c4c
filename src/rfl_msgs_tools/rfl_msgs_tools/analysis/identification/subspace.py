"""The PO-MOESP subspace step (Verhaegen & Dewilde 1992): the starting ``(A, C)`` of each order.

The lower-triangular factor L of the LQ decomposition of the stacked block-Hankel matrix
``[U_f; U_p; Y_p; Y_f]`` is computed in covariance form, ``L = chol(H H^T)``, with the small
product accumulated over chunks of Hankel columns: memory stays at a few MB whatever the record
length. The SVD of the block ``L32`` gives the extended observability matrix, hence ``(A, C)``.
The factor is computed once and shared by all orders.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from rfl_msgs_tools.analysis.identification.errors import IdentificationError
from rfl_msgs_tools.analysis.identification.shapes import N_IN, FloatArray

__all__ = ["DEFAULT_HORIZON", "lq_factor", "observability", "subspace_AC"]

#: Default past and future block rows of the subspace step.
DEFAULT_HORIZON = 40

_CHUNK = 8192  # Hankel columns per chunk of the data product (16 MB at horizon 40)
# relative jitters of the mean diagonal tried when H H^T is numerically singular
_CHOLESKY_JITTERS = (0.0, 1e-12, 1e-10, 1e-8)


def lq_factor(u: FloatArray, y: FloatArray, s: int) -> FloatArray:
    """Lower-triangular L with ``[U_f; U_p; Y_p; Y_f] = L Q`` (Q with orthonormal rows).

    Covariance (normal-equation) form: ``L = chol(H H^T)`` with the 240 x 240 product (at
    ``s = 40``) accumulated over chunks of Hankel columns, so only one chunk of the Hankel
    matrix exists at a time. ``u`` (N,), ``y`` (N, n_out) already scaled; ``s`` block rows past and
    future. Hankel column ``j`` holds samples ``j .. j + 2s - 1``; output block rows are
    ordered sample-major. Noise-free data make ``H H^T`` singular: a jitter of 1e-12 (then
    1e-10, 1e-8) of its mean diagonal is then added, far below anything a noisy record holds.
    """
    n_out = y.shape[1]
    n_cols = u.shape[0] - 2 * s + 1
    uw = sliding_window_view(u, 2 * s)  # (M, 2s), view
    yw = sliding_window_view(y, 2 * s, axis=0)  # (M, n_out, 2s), view
    rows = 2 * s * (N_IN + n_out)
    G = np.zeros((rows, rows))
    for j0 in range(0, n_cols, _CHUNK):
        j1 = min(n_cols, j0 + _CHUNK)
        ych = np.ascontiguousarray(yw[j0:j1].transpose(0, 2, 1)).reshape(j1 - j0, 2 * s * n_out)
        chunk = np.hstack([uw[j0:j1, s:], uw[j0:j1, :s], ych[:, : s * n_out], ych[:, s * n_out :]])
        G += chunk.T @ chunk
    scale = float(np.trace(G)) / rows
    for jitter in _CHOLESKY_JITTERS:
        try:
            return np.linalg.cholesky(G + (jitter * scale) * np.eye(rows))
        except np.linalg.LinAlgError:
            continue
    raise IdentificationError("the data matrix of the subspace step is numerically singular")


def observability(
    L: FloatArray, s: int, n_out: int, n_in: int
) -> tuple[FloatArray, FloatArray]:
    """Left singular vectors and singular values of L32 (the PO-MOESP weighted projection)."""
    a = s * n_in
    b = a + s * (n_in + n_out)
    L32 = L[b : b + s * n_out, a:b]
    U, sv, _ = np.linalg.svd(L32, full_matrices=False)
    return U, sv


def subspace_AC(
    U: FloatArray, sv: FloatArray, n: int, n_out: int
) -> tuple[FloatArray, FloatArray]:
    """``(A, C)`` of order ``n`` from the extended observability matrix (shift invariance)."""
    gamma = U[:, :n] * np.sqrt(sv[:n])
    C = gamma[:n_out, :]
    A = np.linalg.lstsq(gamma[:-n_out, :], gamma[n_out:, :], rcond=None)[0]
    return A, C
