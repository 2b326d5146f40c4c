"""The real modal form of an identified model: its parameterisation, simulation and Jacobian.

1x1 blocks for real poles, 2x2 blocks ``[[sigma, omega], [-omega, sigma]]`` for complex pairs;
``B`` is normalised to ``dt`` (first state of each block), which removes the modal similarity
freedom. Simulation runs one first-order recursion per mode through
:func:`scipy.signal.lfilter`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

from rfl_msgs_tools.analysis.identification.shapes import N_OUT, ComplexArray, FloatArray

__all__ = ["Modal", "estimate_x0", "modal_from_poles", "modal_from_subspace", "powers"]

# ZOH: a real discrete pole at or below this has no real continuous equivalent; it is moved here
_ZOH_MIN_REAL_POLE = 1e-3


def powers(lam: Any, n: int) -> NDArray[Any]:
    """``lam**k`` for ``k = 0 .. n-1``: (n,) for one base, (n, m) for an array of m bases.

    Complex bases as ``exp(k log lam)``, a quarter of the cost of numpy's complex power to
    integer exponents and within a few 1e-14 of it (relative, over 10^5 samples); real bases
    through numpy's own power. A base of 0 gives 1, 0, 0, ...
    """
    lam = np.asarray(lam)
    k = np.arange(n).reshape((n,) + (1,) * lam.ndim)
    if not np.iscomplexobj(lam):
        return np.power(lam, k)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.exp(k * np.log(lam))
    zero = lam == 0
    if np.any(zero):  # exp(0 * log 0) is not a number
        out[1:, zero] = 0
        out[0] = 1
    return out


class Modal:
    """Real modal form with B normalised to ``dt`` (first state of each block).

    Pole parameters share the state offsets: a real mode ``i`` has the continuous pole ``s``;
    a complex block at ``i, i+1`` has ``sigma, omega`` (poles ``sigma +- j omega``, A-block
    ``[[sigma, omega], [-omega, sigma]]``). In discrete time the block's complex state
    ``z = x_i + j x_{i+1}`` obeys ``z(k+1) = mu z(k) + dt u(k)`` with ``mu = phi(sigma - j omega)``,
    ``phi(s) = 1 + dt s`` (Euler) or ``exp(dt s)`` (ZOH).
    """

    def __init__(self, kinds: tuple[str, ...], dt: float, method: str) -> None:
        self.kinds = kinds
        self.dt = dt
        self.method = method
        self.offsets: list[int] = []
        i = 0
        for kind in kinds:
            self.offsets.append(i)
            i += 1 if kind == "r" else 2
        self.n = i

    # pole maps --------------------------------------------------------------------------
    def phi(self, s: complex) -> complex:
        """The discrete pole of the continuous pole ``s``."""
        return np.exp(self.dt * s) if self.method == "zoh" else 1.0 + self.dt * s

    def dphi(self, s: complex) -> complex:
        """``d phi / d s``."""
        return self.dt * np.exp(self.dt * s) if self.method == "zoh" else self.dt

    def phi_inv(self, lam: complex) -> complex:
        """The continuous pole of the discrete pole ``lam``, 1/s."""
        if self.method == "zoh":
            if abs(lam.imag) == 0.0 and lam.real <= _ZOH_MIN_REAL_POLE:
                lam = _ZOH_MIN_REAL_POLE  # a non-positive real pole has no real ZOH equivalent
            return complex(np.log(complex(lam))) / self.dt
        return (lam - 1.0) / self.dt

    def discrete_eigs(self, p: FloatArray) -> list[complex]:
        """Per mode: real ``lambda`` or the block's ``mu`` (complex)."""
        out: list[complex] = []
        for kind, i in zip(self.kinds, self.offsets):
            if kind == "r":
                out.append(float(np.real(self.phi(p[i]))))
            else:
                out.append(complex(self.phi(complex(p[i], -p[i + 1]))))
        return out

    def poles(self, p: FloatArray) -> ComplexArray:
        """Continuous poles, one per state (both members of each pair), rad/s."""
        out: list[complex] = []
        for kind, i in zip(self.kinds, self.offsets):
            if kind == "r":
                out.append(complex(p[i]))
            else:
                out += [complex(p[i], p[i + 1]), complex(p[i], -p[i + 1])]
        return np.array(out, dtype=np.complex128)

    def continuous_A(self, p: FloatArray) -> FloatArray:
        """The continuous state matrix in the real modal form, 1/s."""
        A = np.zeros((self.n, self.n))
        for kind, i in zip(self.kinds, self.offsets):
            if kind == "r":
                A[i, i] = p[i]
            else:
                A[i : i + 2, i : i + 2] = [[p[i], p[i + 1]], [-p[i + 1], p[i]]]
        return A

    def discrete_AB(self, p: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The discrete ``(Ad, Bd)``, ``Bd`` normalised to ``dt`` per mode."""
        Ad = np.zeros((self.n, self.n))
        Bd = np.zeros((self.n, 1))
        for kind, i, lam in zip(self.kinds, self.offsets, self.discrete_eigs(p)):
            Bd[i, 0] = self.dt
            if kind == "r":
                Ad[i, i] = float(np.real(lam))
            else:
                a, b = lam.real, -lam.imag  # lam = mu = a - j b
                Ad[i : i + 2, i : i + 2] = [[a, b], [-b, a]]
        return Ad, Bd

    # simulation ---------------------------------------------------------------------------
    def states(
        self, p: FloatArray, u: FloatArray, x0: FloatArray
    ) -> tuple[FloatArray, list[NDArray[Any]]]:
        """State trajectory (N, n) and the per-mode raw trajectories (real or complex)."""
        N = u.shape[0]
        X = np.empty((N, self.n))
        raw: list[NDArray[Any]] = []
        dt = self.dt
        with np.errstate(over="ignore", invalid="ignore"):
            for kind, i, lam in zip(self.kinds, self.offsets, self.discrete_eigs(p)):
                if kind == "r":
                    x = lfilter([0.0, dt], [1.0, -lam], u, zi=[x0[i]])[0]
                    X[:, i] = x
                else:
                    x = lfilter(
                        [0.0, dt], [1.0, -lam], u.astype(np.complex128),
                        zi=[complex(x0[i], x0[i + 1])],
                    )[0]
                    X[:, i] = x.real
                    X[:, i + 1] = x.imag
                raw.append(x)
        return X, raw

    def free_basis(self, p: FloatArray, N: int) -> FloatArray:
        """Free responses: ``F[j]`` (N, n) is the state trajectory from ``x0 = e_j``, u = 0."""
        F = np.zeros((self.n, N, self.n))
        for kind, i, lam in zip(self.kinds, self.offsets, self.discrete_eigs(p)):
            pw = powers(lam, N)
            if kind == "r":
                F[i, :, i] = pw
            else:
                F[i, :, i], F[i, :, i + 1] = pw.real, pw.imag  # z0 = 1
                F[i + 1, :, i], F[i + 1, :, i + 1] = -pw.imag, pw.real  # z0 = j
        return F

    def jacobian(
        self,
        p: FloatArray,
        C: FloatArray,
        X: FloatArray,
        raw: list[NDArray[Any]],
        w: FloatArray,
    ) -> FloatArray:
        """Jacobian (2N, 4n) of the weighted residual ``w_l (y_l - (X C^T)_l)``.

        Built column by column in a (4n, 2, N) array, returned as its (Fortran-ordered)
        transposed view.
        """
        N, n = X.shape
        JT = np.zeros((4 * n, N_OUT, N))
        for kind, i, lam, x in zip(self.kinds, self.offsets, self.discrete_eigs(p), raw):
            pw = powers(lam, N)
            if kind == "r":
                dx = lfilter([0.0, 1.0], [1.0, -lam], x) * self.dphi(p[i])
                for o in range(N_OUT):
                    JT[i, o] = (-w[o] * C[o, i]) * dx
                    JT[3 * n + i, o] = (-w[o] * C[o, i]) * pw
            else:
                q = complex(p[i], -p[i + 1])
                dz = lfilter([0.0, 1.0], [1.0, -lam], x) * self.dphi(q)
                # d/dsigma = dz, d/domega = -j dz, d/dx0_re = pw, d/dx0_im = j pw, as (Re, Im)
                parts = (
                    (i, dz.real, dz.imag),
                    (i + 1, dz.imag, -dz.real),
                    (3 * n + i, pw.real, pw.imag),
                    (3 * n + i + 1, -pw.imag, pw.real),
                )
                for col, re, im in parts:
                    for o in range(N_OUT):
                        JT[col, o] = -w[o] * (C[o, i] * re + C[o, i + 1] * im)
        for o in range(N_OUT):
            JT[n + o * n : n + (o + 1) * n, o] = (-w[o]) * X.T
        return JT.reshape(4 * n, N_OUT * N).T


def modal_from_subspace(
    A: FloatArray, C: FloatArray, dt: float, method: str
) -> tuple[Modal, FloatArray, FloatArray]:
    """Real modal structure, continuous pole parameters and ``C T`` in the modal basis ``T``.

    Unstable discrete eigenvalues are reflected into the unit disc (``1 / conj(lambda)``).
    """
    eig, V = np.linalg.eig(A)
    modes: list[tuple[str, complex, NDArray[Any]]] = []
    for lam, v in zip(eig, V.T):
        if lam.imag < 0:
            continue
        if abs(lam) > 1.0:
            lam = lam / abs(lam) ** 2
        modes.append(("r" if lam.imag == 0 else "c", complex(lam), v))
    structure_probe = Modal(tuple(m[0] for m in modes), dt, method)
    keyed = []
    for kind, lam, v in modes:
        s = structure_probe.phi_inv(lam)
        keyed.append((abs(s), kind, s, v))
    keyed.sort(key=lambda item: (item[0], item[1]))
    kinds = tuple(item[1] for item in keyed)
    modal = Modal(kinds, dt, method)
    n = A.shape[0]
    p = np.zeros(n)
    T = np.zeros((n, n))
    for (_, kind, s, v), i in zip(keyed, modal.offsets):
        if kind == "r":
            p[i] = s.real
            T[:, i] = v.real
        else:
            p[i], p[i + 1] = s.real, abs(s.imag)
            T[:, i], T[:, i + 1] = v.real, v.imag
    return modal, p, C @ T


def modal_from_poles(poles: list[complex], dt: float, method: str) -> tuple[Modal, FloatArray]:
    """Structure and parameters from continuous poles (one entry per real pole or pair)."""
    ordered = sorted(poles, key=lambda s: (abs(s), s.imag != 0))
    modal = Modal(tuple("r" if s.imag == 0 else "c" for s in ordered), dt, method)
    p = np.zeros(modal.n)
    for s, kind, i in zip(ordered, modal.kinds, modal.offsets):
        if kind == "r":
            p[i] = s.real
        else:
            p[i], p[i + 1] = s.real, abs(s.imag)
    return modal, p


def estimate_x0(
    modal: Modal, p: FloatArray, C: FloatArray, resid: FloatArray, w: FloatArray
) -> FloatArray:
    """Least-squares initial state explaining ``resid`` (output minus forced response)."""
    F = modal.free_basis(p, resid.shape[0])
    G = np.stack([((Fj @ C.T) * w).T.ravel() for Fj in F], axis=1)
    return np.linalg.lstsq(G, (resid * w).T.ravel(), rcond=None)[0]
