"""The linear response of an identified model to an input, and its free-response basis.

Pure numerics for the estimates of :mod:`.sensors` and :mod:`.actuator`: the discrete model
``x(k+1) = Ad x(k) + Bd u(k)``, ``y(k) = C x(k)`` (the model's own integrator) is simulated in
its eigenbasis, one first-order recursion per mode through :func:`scipy.signal.lfilter`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

from rfl_msgs_tools.analysis.identification.modal import powers
from rfl_plant_sim.plant.model import PlantModel

__all__ = ["ModelResponse"]

FloatArray = NDArray[np.float64]


class ModelResponse:
    """Forced and free responses of one model, over records of ``N`` samples.

    Parameters
    ----------
    model
        The model (outputs deg, input V), its ``dt`` and integrator.
    """

    def __init__(self, model: PlantModel) -> None:
        Ad, Bd = model.discrete()
        lam, V = np.linalg.eig(Ad)
        self._lam = lam
        self._CV = model.C @ V                      # (2, n) complex
        self._Winv = np.linalg.inv(V)
        self._b = self._Winv @ Bd[:, 0]             # (n,) complex

    def forced(self, u: FloatArray) -> FloatArray:
        """``y(k)`` from ``x(0) = 0`` driven by ``u`` (N,), V; (N, 2), deg."""
        u = np.asarray(u, dtype=np.float64)
        z = np.empty((u.size, self._lam.size), dtype=np.complex128)
        for i, (lam, b) in enumerate(zip(self._lam, self._b, strict=True)):
            z[:, i] = lfilter([0.0, b], [1.0, -lam], u)
        return (z @ self._CV.T).real

    def columns(self, u: FloatArray) -> FloatArray:
        """The regression columns of a fit with a free gain and a free initial state: the forced
        response to ``u`` (N,), V, then the free-response basis; (N, 2, 1 + n), deg.
        """
        return np.concatenate([self.forced(u)[:, :, None], self.free_basis(np.size(u))], axis=2)

    def free_basis(self, n_samples: int) -> FloatArray:
        """``C Ad^k e_j`` for k < ``n_samples``: (N, 2, n), the response to each initial state."""
        out = np.einsum("kn,on,nj->koj", powers(self._lam, n_samples), self._CV, self._Winv)
        return out.real
