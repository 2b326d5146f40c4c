"""The closed loop of plant and controller, linearised: one exact state-space realisation.

The loop is exactly what :func:`rfl_inverse_controller.loop.simulate.simulate_closed_loop` runs
(and, with ``delay_samples = 0``, the lock-step graph):

* plant ``x(k+1) = Ad x(k) + Bd a(k)`` with the model's own integrator (``Ad, Bd`` from
  :meth:`PlantModel.discrete`, Euler by default), ``a(k)`` the applied voltage;
* measurements ``theta(k) = C[0] x(k)``, ``alpha(k) = C[1] x(k)`` and the rates from the left
  ``ydot(k) = C A x(k) + C B a(k-1)`` (docs/conventions.md, Sample timing: the rates map is
  ``C A`` on the state and ``C B`` on the previous voltage);
* the regressor window of the sidecar: every term ``(signal, delay)``; ``u`` terms are the
  applied voltages ``a(k - delay)``; ``e_int(k) = e_int(k-1) + (theta_ref(k) - theta(k)) Ts``;
  ``theta_ref`` terms (past or previewed) are exogenous inputs, not states;
* the controller's gain ``J = du/dphi`` (a linear law, or a nonlinear controller linearised at
  an operating point: ``c = c* + J (phi - phi*)``) and an optional computation delay,
  ``a(k) = c(k - delay_samples)``.

The augmented state ``xi(k)`` holds, in this order (labels in :attr:`LinearLoop.state_labels`):
the plant state ``x(k)`` (n); the applied voltages ``a(k-1) .. a(k-Na)`` with
``Na = max(1, largest u delay)``; for each measured signal ``s`` in theta, alpha, theta_dot,
alpha_dot that the window uses with a delay, ``s(k-1) .. s(k-Ds)``; ``e_int(k-1) ..
e_int(k-De)`` when the window uses ``e_int`` (``De = max(1, largest e_int delay)``); and the
computation-delay line ``c(k-1) .. c(k-d)``. This realisation is exact (the linearised loop
reproduces the simulator sample for sample for a linear controller, see the tests), though
not minimal: the extra shift-register states add eigenvalues at or near 0.

The loop is broken at the plant input: ``v`` (the applied voltage) drives the plant, the window
(its ``u`` terms then hold ``v``), the controller and the delay line; the loop output is
``c(k - d)``. The closed-loop matrix is ``A_ol + B_ol C_ol``
(:mod:`rfl_inverse_controller.loop.margins` evaluates the open loop's margins).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rfl_inverse_controller.policy.regressor import MEASURED_SIGNALS, RegressorSpec
from rfl_plant_sim.common.bounds import check_delay_samples
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.plant.model import PlantModel

__all__ = ["LinearLoop", "LinearisationError", "build_linear_loop"]

FloatArray = NDArray[np.float64]


class LinearisationError(RflError):
    """The loop cannot be built: a gain that does not fit the regressor, or a bad delay."""


@dataclass(frozen=True)
class LinearLoop:
    """The linearised loop (perturbation variables about the operating point).

    Open loop, broken at the plant input: ``xi(k+1) = A_ol xi + B_ol v + B_ref_ol rho``,
    loop output ``c(k-d) = C_ol xi + D_ref_ol rho``. Closed loop (``v = c(k-d)``):
    ``xi(k+1) = A_cl xi + B_ref_cl rho``. ``rho(k)`` stacks ``theta_ref(k + o)`` for the
    offsets :attr:`ref_offsets`; :attr:`command_row` and :attr:`command_ref` give ``c(k)``;
    :attr:`theta_row` gives ``theta(k)``.
    """

    A_ol: FloatArray
    B_ol: FloatArray
    C_ol: FloatArray
    B_ref_ol: FloatArray
    D_ref_ol: FloatArray
    command_row: FloatArray
    command_ref: FloatArray
    theta_row: FloatArray
    ref_offsets: tuple[int, ...]
    state_labels: tuple[str, ...]
    delay_samples: int
    dt: float

    @property
    def A_cl(self) -> FloatArray:
        """Closed-loop matrix ``A_ol + B_ol C_ol``."""
        return self.A_ol + np.outer(self.B_ol, self.C_ol)

    @property
    def B_ref_cl(self) -> FloatArray:
        """Closed-loop reference input matrix."""
        return self.B_ref_ol + np.outer(self.B_ol, self.D_ref_ol)

    def closed_loop_poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of :attr:`A_cl`, largest magnitude first."""
        poles = np.linalg.eigvals(self.A_cl)
        return poles[np.argsort(-np.abs(poles), kind="stable")]

    def spectral_radius(self) -> float:
        """``max |eig(A_cl)|``."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A_cl))))

    def loop_transfer(self, w_rad_per_sample: FloatArray) -> NDArray[np.complex128]:
        """``L(exp(j w)) = -C_ol (zI - A_ol)^-1 B_ol`` (unity negative-feedback convention)."""
        w = np.atleast_1d(np.asarray(w_rad_per_sample, dtype=np.float64))
        z = np.exp(1j * w)
        n = self.A_ol.shape[0]
        M = z[:, None, None] * np.eye(n)[None] - self.A_ol[None]
        rhs = np.broadcast_to(self.B_ol.astype(complex)[:, None], (w.size, n, 1))
        x = np.linalg.solve(M, rhs)[:, :, 0]
        return -(x @ self.C_ol)

    def dc_gain_ref_to_theta(self) -> float | None:
        """Steady-state ``delta theta / delta theta_ref`` of the linearised closed loop."""
        n = self.A_ol.shape[0]
        try:
            xi = np.linalg.solve(np.eye(n) - self.A_cl, self.B_ref_cl.sum(axis=1))
        except np.linalg.LinAlgError:
            return None
        value = float(self.theta_row @ xi)
        return value if math.isfinite(value) else None

    def simulate(self, ref: FloatArray, n: int) -> tuple[FloatArray, FloatArray]:
        """Closed-loop perturbation response to ``ref`` (samples 0 .. n + max offset).

        Returns ``(theta(k), c(k))`` for ``k = 0 .. n-1``, zero initial state; ``rho(k)``
        takes ``ref[k + o]`` (``ref[0]`` for negative indices).
        """
        ref = np.asarray(ref, dtype=np.float64)
        offsets = np.array(self.ref_offsets)
        A, Br = self.A_cl, self.B_ref_cl
        xi = np.zeros(A.shape[0])
        theta, command = np.empty(n), np.empty(n)
        for k in range(n):
            rho = ref[np.clip(k + offsets, 0, ref.size - 1)]
            theta[k] = self.theta_row @ xi
            command[k] = self.command_row @ xi + self.command_ref @ rho
            xi = A @ xi + Br @ rho
        return theta, command


def build_linear_loop(
    model: PlantModel,
    spec: RegressorSpec,
    jacobian: FloatArray,
    delay_samples: int = 0,
    integrator: str | None = None,
) -> LinearLoop:
    """The augmented linear loop for the controller gain ``jacobian`` (see the module notes).

    Kept as one function: it is one assembly, the augmented state-space matrices (plant, input and
    measurement delays, the regressor's window and integrator, the controller's gain) in the order
    the module notes derive them; split, the parts would pass the same state indices and block
    offsets between them.

    Parameters
    ----------
    model
        The plant; its own integrator unless ``integrator`` names another.
    spec
        The controller's regressor.
    jacobian
        ``du/dphi`` in the order of ``spec`` (V per regressor unit).
    delay_samples
        Computation delay d: the command computed at sample k is applied over ``k + d``.
    integrator
        ``"euler"`` or ``"zoh"`` instead of the model's own discretisation.

    Returns
    -------
    LinearLoop
        The open and closed loop in perturbation variables.

    Raises
    ------
    LinearisationError
        If ``jacobian`` does not have one entry per regressor term or ``delay_samples`` is not
        a whole number >= 0.
    """
    J = np.asarray(jacobian, dtype=np.float64).ravel()
    if J.size != len(spec):
        raise LinearisationError(f"jacobian has {J.size} entries, the regressor {len(spec)} terms")
    if isinstance(delay_samples, bool) or int(delay_samples) != delay_samples or delay_samples < 0:
        raise LinearisationError(f"delay_samples must be a non-negative integer, got "
                               f"{delay_samples!r}")
    d = check_delay_samples("delay_samples", delay_samples, LinearisationError)
    Ad, Bd = model.discrete(integrator)
    A, B, C = model.A, model.B[:, 0], model.C
    dt = model.dt
    n = model.order
    terms = spec.terms
    n_a = max([1] + [t.delay for t in terms if t.signal == "u"])
    depth = {s: max([0] + [t.delay for t in terms if t.signal == s]) for s in MEASURED_SIGNALS}
    uses_e = any(t.signal == "e_int" for t in terms)
    n_e = max([1] + [t.delay for t in terms if t.signal == "e_int"]) if uses_e else 0

    labels: list[str] = [f"x{i + 1}(k)" for i in range(n)]
    slot: dict[tuple[str, int], int] = {}

    def add(name: str, count: int) -> None:
        for j in range(1, count + 1):
            slot[(name, j)] = len(labels)
            labels.append(f"{name}(k-{j})")

    add("u", n_a)
    for s in MEASURED_SIGNALS:
        add(s, depth[s])
    if uses_e:
        add("e_int", n_e)
    add("c", d)
    N = len(labels)
    offsets = sorted({0} | {-t.delay for t in terms if t.signal == "theta_ref"})
    off_index = {o: i for i, o in enumerate(offsets)}
    R = len(offsets)

    def row() -> FloatArray:
        return np.zeros(N)

    current: dict[str, tuple[FloatArray, FloatArray]] = {}
    for i, s in enumerate(("theta", "alpha")):
        r = row()
        r[:n] = C[i]
        current[s] = (r, np.zeros(R))
    for i, s in enumerate(("theta_dot", "alpha_dot")):
        r = row()
        r[:n] = C[i] @ A
        r[slot[("u", 1)]] = C[i] @ B
        current[s] = (r, np.zeros(R))
    if uses_e:
        r = row()
        r[slot[("e_int", 1)]] = 1.0
        r[:n] = -dt * C[0]
        q = np.zeros(R)
        q[off_index[0]] = dt
        current["e_int"] = (r, q)

    P = np.zeros((len(terms), N))
    Q = np.zeros((len(terms), R))
    for i, t in enumerate(terms):
        if t.signal == "theta_ref":
            Q[i, off_index[-t.delay]] = 1.0
        elif t.signal == "u":
            P[i, slot[("u", t.delay)]] = 1.0
        elif t.delay == 0:
            P[i], Q[i] = current[t.signal]
        else:
            P[i, slot[(t.signal, t.delay)]] = 1.0
    k_row, k_ref = J @ P, J @ Q

    A_ol = np.zeros((N, N))
    B_ol = np.zeros(N)
    B_ref = np.zeros((N, R))
    A_ol[:n, :n] = Ad
    B_ol[:n] = Bd[:, 0]

    def shift(name: str, count: int, first: tuple[FloatArray, FloatArray] | None) -> None:
        if count == 0:
            return
        if first is not None:
            A_ol[slot[(name, 1)]], B_ref[slot[(name, 1)]] = first
        for j in range(2, count + 1):
            A_ol[slot[(name, j)], slot[(name, j - 1)]] = 1.0

    shift("u", n_a, None)
    B_ol[slot[("u", 1)]] = 1.0
    for s in MEASURED_SIGNALS:
        shift(s, depth[s], current[s])
    if uses_e:
        shift("e_int", n_e, current["e_int"])
    shift("c", d, (k_row, k_ref))
    if d:
        C_ol = row()
        C_ol[slot[("c", d)]] = 1.0
        D_ref = np.zeros(R)
    else:
        C_ol, D_ref = k_row.copy(), k_ref.copy()
    theta_row = row()
    theta_row[:n] = C[0]
    return LinearLoop(A_ol, B_ol, C_ol, B_ref, D_ref, k_row, k_ref, theta_row,
                      tuple(offsets), tuple(labels), d, dt)
