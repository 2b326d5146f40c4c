"""From the identified discrete model to continuous time, with the plant's own integrator.

Euler, ``A_c = (A_d - I)/dt``, ``B_c = B_d/dt``; zero-order hold, ``A_c = logm(A_d)/dt``. So
``PlantModel.discrete()`` of the result gives back the identified discrete model exactly.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm, logm

from rfl_msgs_tools.analysis.identification.errors import IdentificationError
from rfl_msgs_tools.analysis.identification.shapes import FloatArray
from rfl_plant_sim.plant.model import DISCRETIZATIONS

__all__ = ["discrete_to_continuous"]

# an eigenvalue with |Im| below this fraction of its magnitude counts as real
_REAL_EIG_TOL = 1e-12
# the matrix logarithm counts as real when its imaginary part is below this fraction
_REAL_LOG_TOL = 1e-8


def discrete_to_continuous(
    Ad: FloatArray, Bd: FloatArray, dt: float, method: str = "euler"
) -> tuple[FloatArray, FloatArray]:
    """Convert a discrete model ``(Ad, Bd)`` to continuous time, inverting
    :func:`rfl_plant_sim.plant.model.discretize`.

    Parameters
    ----------
    Ad : ndarray, shape (n, n)
        Discrete state matrix (per sample).
    Bd : ndarray, shape (n,) or (n, m)
        Discrete input matrix (per sample and per V).
    dt : float
        Sample period, s.
    method : {'euler', 'zoh'}
        ``'euler'``: ``Ac = (Ad - I)/dt``, ``Bc = Bd/dt`` (forward Euler, the plant default).
        ``'zoh'``: ``Ac = logm(Ad)/dt`` (principal logarithm) and ``Bc`` solves
        ``Bd = (int_0^dt expm(Ac t) dt) Bc``.

    Returns
    -------
    Ac : ndarray, shape (n, n)
        Continuous state matrix, 1/s.
    Bc : ndarray, shape (n, m)
        Continuous input matrix.

    Raises
    ------
    IdentificationError
        ``zoh`` and ``Ad`` has no real logarithm (an eigenvalue on the closed negative real axis),
        or the input integral is singular.
    """
    Ad = np.asarray(Ad, dtype=np.float64)
    n = Ad.shape[0]
    Bd = np.asarray(Bd, dtype=np.float64).reshape(n, -1)
    if not (np.isfinite(dt) and dt > 0):
        raise IdentificationError(f"dt must be a positive number of seconds, got {dt!r}")
    if method == "euler":
        return (Ad - np.eye(n)) / dt, Bd / dt
    if method != "zoh":
        raise IdentificationError(
            f"unknown discretization {method!r}; use one of {DISCRETIZATIONS}"
        )
    eig = np.linalg.eigvals(Ad)
    bad = eig[(np.abs(eig.imag) <= _REAL_EIG_TOL * np.maximum(1.0, np.abs(eig)))
              & (eig.real <= 0)]
    if bad.size:
        raise IdentificationError(
            f"zoh: Ad has eigenvalue(s) {np.round(bad.real, 6).tolist()} on the negative real "
            "axis, which no real continuous-time model produces"
        )
    Ac = logm(Ad)
    if np.iscomplexobj(Ac):
        if np.max(np.abs(Ac.imag)) > _REAL_LOG_TOL * max(1.0, float(np.max(np.abs(Ac.real)))):
            raise IdentificationError("zoh: the matrix logarithm of Ad is not real")
        Ac = Ac.real
    Ac = np.asarray(Ac, dtype=np.float64) / dt
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = Ac
    block[:n, n:] = np.eye(n)
    psi = expm(block * dt)[:n, n:]  # int_0^dt expm(Ac t) dt
    try:
        Bc = np.linalg.solve(psi, Bd)
    except np.linalg.LinAlgError as exc:
        raise IdentificationError("zoh: the input integral of Ad is singular") from exc
    return Ac, Bc
