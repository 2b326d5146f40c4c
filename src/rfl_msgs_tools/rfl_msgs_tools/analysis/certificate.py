"""Local stability certificate of a controller in closed loop with the plant model.

``rfl certificate --controller NAME`` linearises the closed loop at an operating point and
reports the spectral radius of the linearised closed-loop matrix and the loop margins. Pure
numpy/scipy (onnx only to read an MLP's weights); no ROS.

What is linearised
------------------
The loop is exactly what :func:`rfl_inverse_controller.loop.simulate.simulate_closed_loop` runs
(and, with ``delay_samples = 0``, the lock-step graph):

* plant ``x(k+1) = Ad x(k) + Bd a(k)`` with the model's own integrator (``Ad, Bd`` from
  :meth:`PlantModel.discrete`, Euler by default), ``a(k)`` the applied voltage;
* measurements ``theta(k) = C[0] x(k)``, ``alpha(k) = C[1] x(k)`` and the rates from the left
  ``ydot(k) = C A x(k) + C B a(k-1)`` (SPEC §1: the rates map is ``C A`` on the state and
  ``C B`` on the previous voltage);
* the regressor window of the sidecar: every term ``(signal, delay)``; ``u`` terms are the
  applied voltages ``a(k - delay)``; ``e_int(k) = e_int(k-1) + (theta_ref(k) - theta(k)) Ts``;
  ``theta_ref`` terms (past or previewed) are exogenous inputs, not states;
* the controller ``c(k) = f(phi(k))`` and an optional computation delay,
  ``a(k) = c(k - delay_samples)``.

The augmented state ``xi(k)`` holds, in this order (labels in :attr:`LinearLoop.state_labels`):
the plant state ``x(k)`` (n); the applied voltages ``a(k-1) .. a(k-Na)`` with
``Na = max(1, largest u delay)``; for each measured signal ``s`` in theta, alpha, theta_dot,
alpha_dot that the window uses with a delay, ``s(k-1) .. s(k-Ds)``; ``e_int(k-1) ..
e_int(k-De)`` when the window uses ``e_int`` (``De = max(1, largest e_int delay)``); and the
computation-delay line ``c(k-1) .. c(k-d)``. This realisation is exact (the linearised loop
reproduces the simulator sample for sample for a linear controller, see the tests), though
not minimal: the extra shift-register states add eigenvalues at or near 0.

Around an equilibrium ``phi*`` the controller is replaced by ``c = c* + J (phi - phi*)`` with
``J = du/dphi``. For an MLP exported by :mod:`rfl_inverse_controller.policy.onnx_export` ``J`` is
computed **analytically** from the ONNX initializers (``in_scale, in_offset, W0, b0, ...,
out_half_span, out_min``; the chain Mul, Add, Gemm, [Sigmoid], ..., Add, Mul, Add is walked
and differentiated; Sigmoid, Tanh, Relu and Identity are understood). Any other graph falls
back to **central finite differences** through :class:`OnnxPolicy` (step
``1e-5 max(1, |phi_i|)``). When both are possible both are computed and their largest
difference is reported (``jacobian.analytic_vs_fd_max_abs``).

Operating point
---------------
The equilibrium for a constant reference ``theta_ref = r`` (default: the scenario's final
value, 20 deg for ``step``): every signal constant, rates 0, ``x* = (I - Ad)^-1 Bd a*``. For a
controller without ``e_int`` the applied voltage ``a*`` solves ``sat(f(phi(a*))) = a*`` on
``[-sat, sat]`` (a root always exists; all roots on an 801-point grid are refined with
``brentq`` and the one whose ``theta*`` is closest to ``r`` is taken). With ``e_int``,
equilibrium forces ``theta* = r``, so ``a* = r / (dtheta/du)_DC`` and ``e_int*`` solves
``f(phi(a*, e_int*)) = a*``. At a saturated equilibrium the loop gain is 0 (``sat'`` = 0);
this is flagged. ``theta_ref = 0`` gives the certificate at the origin.

Margins
-------
The loop is broken at the plant input: ``v`` (the applied voltage) drives the plant, the
window (its ``u`` terms then hold ``v``), the controller and the delay line; the loop output
is ``c(k - d)``. With ``G(z)`` the map ``v -> c(k-d)``, the loop transfer function for
unity *negative* feedback is ``L(z) = -G(z)`` (for a state feedback ``u = -K x`` this is the
usual ``K (zI - Ad)^-1 Bd``). ``L`` is evaluated on ``z = exp(j w)``, ``w`` from 1e-7 to
``pi`` rad/sample (the Nyquist range), 6000 log-spaced points, and every crossing is refined
with ``brentq``: gain margin(s) ``-1/L`` at the phase crossovers (``Im L = 0``, ``Re L < 0``,
including ``w = pi``), phase margin(s) ``180 deg + angle L`` at the gain crossovers
(``|L| = 1``; the headline ``phase_margin_deg`` is the smallest, signed, over all crossovers),
delay margin ``PM / w_c`` (samples and s; the smallest over the crossovers with PM > 0), and
the stability (modulus) margin ``min |1 + L|``. ``gain_margin`` is the smallest factor above 1 (``None``: the loop gain can
grow without bound), ``lower_gain_margin`` the largest factor below 1 (a conditionally stable
loop). For a loop that is unstable at the operating point these numbers are crossing
distances, not margins: the certificate then sets ``margins.valid = false`` and says so. The closed-loop matrix is ``A_ol + B_ol C_ol``; the verdict ``stable`` is its spectral
radius below 1 (margins are reported beside it, never instead of it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq, minimize_scalar

from rfl_inverse_controller.policy.regressor import MEASURED_SIGNALS, RegressorSpec
from rfl_plant_sim.plant.model import PlantModel

__all__ = [
    "Certificate",
    "CertificateError",
    "LinearLoop",
    "OnnxJacobian",
    "OperatingPoint",
    "build_linear_loop",
    "certificate_record",
    "certify",
    "certify_points",
    "controller_jacobian",
    "find_operating_point",
    "loop_margins",
]

FloatArray = NDArray[np.float64]

#: Saturation of the bench amplifier, V (SPEC §1).
DEFAULT_SATURATION_V = 10.0
#: Spectral radius below which the linearised loop is called stable.
STABILITY_LIMIT = 1.0
FD_RELATIVE_STEP = 1e-5
_GRID_POINTS = 6000
_W_MIN = 1e-7


class CertificateError(ValueError):
    """The closed loop cannot be linearised (bad spec, no equilibrium, unusable policy)."""


# --------------------------------------------------------------------------- Jacobian

_ACTIVATIONS = ("Sigmoid", "Tanh", "Relu", "Identity")


class OnnxJacobian:
    """Forward pass and exact input Jacobian of a layered ONNX graph, read from its weights.

    Understands a single chain from the graph input to its output made of ``Mul``/``Add``/
    ``Sub`` with a constant initializer, ``Gemm`` (``transA = 0``, any ``transB``, ``alpha``,
    ``beta``), ``MatMul`` with a constant, and the element-wise ``Sigmoid``, ``Tanh``,
    ``Relu``, ``Identity``. Raises :class:`CertificateError` for anything else.
    """

    def __init__(self, onnx_path: str | Path) -> None:
        import onnx
        from onnx import numpy_helper

        model = onnx.load(str(onnx_path))
        graph = model.graph
        if len(graph.input) != 1 or len(graph.output) != 1:
            raise CertificateError(f"{onnx_path}: expected one input and one output")
        inits = {i.name: numpy_helper.to_array(i).astype(np.float64) for i in graph.initializer}
        current = graph.input[0].name
        ops: list[tuple[str, Any]] = []
        for node in graph.node:
            if current not in node.input:
                raise CertificateError(f"{onnx_path}: node {node.op_type} is off the main chain")
            others = [n for n in node.input if n != current]
            attrs = {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}
            op = node.op_type
            if op in ("Mul", "Add", "Sub") and len(others) == 1 and others[0] in inits:
                const = inits[others[0]].ravel()
                if op == "Sub" and node.input[0] != current:
                    ops.append(("Mul", -np.ones(1)))
                    ops.append(("Add", const))
                else:
                    ops.append((op if op != "Sub" else "Add", -const if op == "Sub" else const))
            elif op == "Gemm" and node.input[0] == current and all(o in inits for o in others):
                if attrs.get("transA", 0):
                    raise CertificateError(f"{onnx_path}: Gemm with transA is not supported")
                W = inits[node.input[1]]
                W = W if attrs.get("transB", 0) else W.T  # now (out, in)
                b = inits[node.input[2]].ravel() if len(node.input) > 2 else np.zeros(W.shape[0])
                ops.append(("Gemm", (float(attrs.get("alpha", 1.0)) * W,
                                     float(attrs.get("beta", 1.0)) * b)))
            elif op == "MatMul" and node.input[0] == current and others[0] in inits:
                W = inits[others[0]].T
                ops.append(("Gemm", (W, np.zeros(W.shape[0]))))
            elif op in _ACTIVATIONS and len(node.input) == 1:
                ops.append((op, None))
            else:
                raise CertificateError(f"{onnx_path}: unsupported node {op} for the analytic "
                                       "Jacobian")
            if len(node.output) != 1:
                raise CertificateError(f"{onnx_path}: node {op} has several outputs")
            current = node.output[0]
        if current != graph.output[0].name:
            raise CertificateError(f"{onnx_path}: the chain does not end at the graph output")
        self._ops = ops

    def value_and_jacobian(self, phi: FloatArray) -> tuple[float, FloatArray]:
        """``(u, du/dphi)`` at one regressor vector (raw units)."""
        h = np.asarray(phi, dtype=np.float64).ravel().copy()
        jac = np.eye(h.size)  # d h / d phi
        for op, data in self._ops:
            if op == "Mul":
                c = np.broadcast_to(data, h.shape)
                h, jac = h * c, jac * c[:, None]
            elif op == "Add":
                h = h + np.broadcast_to(data, h.shape)
            elif op == "Gemm":
                W, b = data
                h, jac = W @ h + b, W @ jac
            elif op == "Sigmoid":
                h = 1.0 / (1.0 + np.exp(-h))
                jac = (h * (1.0 - h))[:, None] * jac
            elif op == "Tanh":
                h = np.tanh(h)
                jac = (1.0 - h * h)[:, None] * jac
            elif op == "Relu":
                mask = (h > 0).astype(np.float64)
                h, jac = h * mask, mask[:, None] * jac
        if h.size != 1:
            raise CertificateError(f"the graph has {h.size} outputs, expected 1")
        return float(h[0]), jac[0].copy()


def _batch(policy: Callable[[FloatArray], float]) -> Callable[[FloatArray], FloatArray]:
    if hasattr(policy, "batch"):
        return policy.batch  # type: ignore[no-any-return]
    return lambda X: np.array([float(policy(row)) for row in np.atleast_2d(X)])


def _fd_jacobian(policy: Callable[[FloatArray], float], phi: FloatArray) -> FloatArray:
    phi = np.asarray(phi, dtype=np.float64)
    h = FD_RELATIVE_STEP * np.maximum(1.0, np.abs(phi))
    eye = np.diag(h)
    out = _batch(policy)(np.vstack([phi + eye, phi - eye]))
    L = phi.size
    return np.asarray((out[:L] - out[L:]) / (2.0 * h))


def controller_jacobian(
    policy: Callable[[FloatArray], float], phi: FloatArray, method: str = "auto"
) -> tuple[FloatArray, str, float | None]:
    """``du/dphi`` at ``phi``: ``(J, method_used, analytic_vs_fd_max_abs)``.

    ``method``: ``"analytic"`` (ONNX weights; error if the graph is not understood or its
    forward pass disagrees with onnxruntime), ``"fd"`` (central differences through the
    policy) or ``"auto"`` (analytic when possible, else fd). The third element compares both
    when both were computed.
    """
    if method not in ("auto", "analytic", "fd"):
        raise CertificateError(f"jacobian method must be auto, analytic or fd, got {method!r}")
    phi = np.asarray(phi, dtype=np.float64)
    fd = _fd_jacobian(policy, phi)
    if method == "fd":
        return fd, "fd", None
    onnx_path = getattr(policy, "onnx_path", None)
    try:
        if onnx_path is None:
            raise CertificateError("the policy has no ONNX file")
        analytic = _jacobian_cache(Path(onnx_path))
        u, J = analytic.value_and_jacobian(phi)
        u_ref = float(policy(phi))
        if abs(u - u_ref) > 1e-8 * max(1.0, abs(u_ref)):
            raise CertificateError(
                f"analytic forward pass gives {u!r} V, onnxruntime {u_ref!r} V")
    except CertificateError:
        if method == "analytic":
            raise
        return fd, "fd", None
    return J, "analytic", float(np.max(np.abs(J - fd)))


_JAC_CACHE: dict[tuple[str, float], OnnxJacobian] = {}


def _jacobian_cache(path: Path) -> OnnxJacobian:
    key = (str(path.resolve()), path.stat().st_mtime)
    if key not in _JAC_CACHE:
        _JAC_CACHE[key] = OnnxJacobian(path)
    return _JAC_CACHE[key]


# --------------------------------------------------------------------------- linear loop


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
    """The augmented linear loop for controller gain ``jacobian`` (du/dphi, spec order)."""
    J = np.asarray(jacobian, dtype=np.float64).ravel()
    if J.size != len(spec):
        raise CertificateError(f"jacobian has {J.size} entries, the regressor {len(spec)} terms")
    if isinstance(delay_samples, bool) or int(delay_samples) != delay_samples or delay_samples < 0:
        raise CertificateError(f"delay_samples must be a non-negative integer, got "
                               f"{delay_samples!r}")
    d = int(delay_samples)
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


# --------------------------------------------------------------------------- margins


def _refine(fun: Callable[[float], float], lo: float, hi: float) -> float:
    try:
        return float(brentq(fun, lo, hi, xtol=1e-14, rtol=1e-12, maxiter=200))
    except ValueError:
        return 0.5 * (lo + hi)


def loop_margins(loop: LinearLoop, points: int = _GRID_POINTS) -> dict[str, Any]:
    """Gain, phase, delay and stability margins of ``L(z)`` over ``w`` in (0, pi] rad/sample.

    Frequencies are reported in rad/sample (``*_w``) and Hz (``*_hz``). ``None`` marks a
    margin that does not exist (no crossing).
    """
    dt = loop.dt
    w = np.concatenate([np.geomspace(_W_MIN, math.pi, points - 1)[:-1], [math.pi]])
    L = loop.loop_transfer(w)

    def L1(x: float) -> complex:
        return complex(loop.loop_transfer(np.array([x]))[0])

    def hz(x: float) -> float:
        return x / (2.0 * math.pi * dt)

    # phase crossovers: Im L = 0 with Re L < 0 (k L = -1 for k = -1/L)
    phase_x: list[dict[str, float]] = []
    im = L.imag
    for i in np.flatnonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0):
        wc = _refine(lambda x: L1(x).imag, w[i], w[i + 1])
        val = L1(wc)
        if val.real < 0:
            phase_x.append({"w": wc, "hz": hz(wc), "factor": -1.0 / val.real})
    for wc in (0.0, math.pi):  # L is real at z = 1 (if finite) and at z = -1
        try:
            val = L1(wc)
        except np.linalg.LinAlgError:
            continue
        if math.isfinite(val.real) and val.real < 0:
            phase_x.append({"w": wc, "hz": hz(wc), "factor": -1.0 / val.real})
    upper = [p for p in phase_x if p["factor"] > 1.0]
    lower = [p for p in phase_x if p["factor"] < 1.0]
    gm = min(upper, key=lambda p: p["factor"]) if upper else None
    lgm = max(lower, key=lambda p: p["factor"]) if lower else None

    # gain crossovers: |L| = 1
    mag = np.abs(L)
    gain_x: list[dict[str, float]] = []
    f = np.log(np.maximum(mag, 1e-300))
    for i in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0):
        wc = _refine(lambda x: math.log(max(abs(L1(x)), 1e-300)), w[i], w[i + 1])
        pm = math.degrees(math.remainder(np.angle(L1(wc)) + math.pi, 2.0 * math.pi))
        entry = {"w": wc, "hz": hz(wc), "phase_margin_deg": pm}
        if pm > 0:
            entry["delay_margin_samples"] = math.radians(pm) / wc
            entry["delay_margin_s"] = entry["delay_margin_samples"] * dt
        gain_x.append(entry)
    pm_entry = min(gain_x, key=lambda g: g["phase_margin_deg"]) if gain_x else None
    delays = [g["delay_margin_samples"] for g in gain_x if "delay_margin_samples" in g]

    # stability (modulus) margin
    dist = np.abs(1.0 + L)
    i = int(np.argmin(dist))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    if hi > lo:
        res = minimize_scalar(lambda x: abs(1.0 + L1(x)), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-12})
        w_sm, sm = (float(res.x), float(res.fun)) if res.fun < dist[i] else (w[i], dist[i])
    else:
        w_sm, sm = w[i], dist[i]

    def db(x: float | None) -> float | None:
        return None if x is None else 20.0 * math.log10(x)

    return {
        "gain_margin": None if gm is None else gm["factor"],
        "gain_margin_db": None if gm is None else db(gm["factor"]),
        "phase_crossover_hz": None if gm is None else gm["hz"],
        "lower_gain_margin": None if lgm is None else lgm["factor"],
        "lower_gain_margin_db": None if lgm is None else db(lgm["factor"]),
        "phase_margin_deg": None if pm_entry is None else pm_entry["phase_margin_deg"],
        "gain_crossover_hz": None if pm_entry is None else pm_entry["hz"],
        "delay_margin_samples": min(delays) if delays else None,
        "delay_margin_s": min(delays) * dt if delays else None,
        "stability_margin": float(sm),
        "stability_margin_hz": hz(float(w_sm)),
        "phase_crossovers": phase_x,
        "gain_crossovers": gain_x,
        "convention": "L(z) = -(v -> c(k-d)), loop broken at the plant input, unity negative "
                      "feedback; margins over w in (0, pi] rad/sample",
    }


# --------------------------------------------------------------------------- operating point


@dataclass(frozen=True)
class OperatingPoint:
    """A closed-loop equilibrium for a constant reference."""

    theta_ref_deg: float
    u_v: float
    command_v: float
    theta_deg: float
    alpha_deg: float
    e_int: float | None
    saturated: bool
    residual_v: float
    phi: FloatArray
    labels: tuple[str, ...]
    equilibria: tuple[dict[str, Any], ...] = ()
    equilibrium_phis: tuple[FloatArray, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "theta_ref_deg": self.theta_ref_deg,
            "u_v": self.u_v,
            "command_v": self.command_v,
            "theta_deg": self.theta_deg,
            "alpha_deg": self.alpha_deg,
            "e_int": self.e_int,
            "saturated": self.saturated,
            "residual_v": self.residual_v,
            "phi": {lab: float(v) for lab, v in zip(self.labels, self.phi)},
            "equilibria": list(self.equilibria),
        }


def _phi_at(spec: RegressorSpec, values: dict[str, FloatArray]) -> FloatArray:
    cols = [np.broadcast_to(values[t.signal], values["u"].shape) for t in spec.terms]
    return np.column_stack(cols)


def find_operating_point(
    policy: Callable[[FloatArray], float],
    spec: RegressorSpec,
    model: PlantModel,
    theta_ref_deg: float,
    saturation_v: float = DEFAULT_SATURATION_V,
    integrator: str | None = None,
    grid: int = 801,
) -> OperatingPoint:
    """The equilibrium of the closed loop at constant ``theta_ref_deg`` (see module notes)."""
    Ad, Bd = model.discrete(integrator)
    n = model.order
    try:
        x_per_v = np.linalg.solve(np.eye(n) - Ad, Bd[:, 0])
    except np.linalg.LinAlgError as exc:
        raise CertificateError("the plant has a pole at z = 1: no unique equilibrium") from exc
    y_per_v = model.C @ x_per_v
    ydot_per_v = model.C @ (model.A @ x_per_v + model.B[:, 0])
    batch = _batch(policy)
    r = float(theta_ref_deg)
    sat = float(saturation_v)
    uses_e = any(t.signal == "e_int" for t in spec.terms)

    def values(u: FloatArray, e: FloatArray | float = 0.0) -> dict[str, FloatArray]:
        u = np.atleast_1d(np.asarray(u, dtype=np.float64))
        return {"theta": u * y_per_v[0], "alpha": u * y_per_v[1],
                "theta_dot": u * ydot_per_v[0], "alpha_dot": u * ydot_per_v[1], "u": u,
                "theta_ref": np.full(u.shape, r), "e_int": np.broadcast_to(e, u.shape)}

    if uses_e:
        if abs(y_per_v[0]) < 1e-12:
            raise CertificateError("the plant has no DC gain to theta: no equilibrium")
        u_star = r / y_per_v[0]
        if abs(u_star) >= sat:
            raise CertificateError(f"holding theta = {r} deg needs {u_star:.3f} V, beyond the "
                                   f"{sat} V limit")

        def h_e(e: FloatArray) -> FloatArray:
            e = np.atleast_1d(np.asarray(e, dtype=np.float64))
            phi = _phi_at(spec, values(np.full(e.shape, u_star), e))
            return batch(phi) - u_star

        e_grid = np.concatenate([-np.geomspace(1e6, 1e-3, 200), [0.0], np.geomspace(1e-3, 1e6,
                                                                                     200)])
        hv = h_e(e_grid)
        idx = np.flatnonzero(np.sign(hv[:-1]) * np.sign(hv[1:]) <= 0)
        if idx.size == 0:
            raise CertificateError(f"no e_int in [-1e6, 1e6] deg*s makes the controller hold "
                                   f"{u_star:.4f} V at theta = {r} deg")
        roots = [_refine(lambda e: float(h_e(e)[0]), e_grid[i], e_grid[i + 1]) for i in idx]
        e_star = min(roots, key=abs)
        phi = _phi_at(spec, values(np.array([u_star]), e_star))[0]
        command = float(policy(phi))
        return OperatingPoint(r, float(u_star), command, float(u_star * y_per_v[0]),
                              float(u_star * y_per_v[1]), float(e_star), False,
                              abs(command - u_star), phi, tuple(spec.labels),
                              tuple({"u_v": float(u_star), "theta_deg": float(r),
                                     "e_int": float(e), "saturated": False} for e in roots),
                              tuple(_phi_at(spec, values(np.array([u_star]), e))[0]
                                    for e in roots))

    def h(u: FloatArray) -> FloatArray:
        return np.clip(batch(_phi_at(spec, values(u))), -sat, sat) - np.atleast_1d(u)

    u_grid = np.linspace(-sat, sat, grid)
    hv = h(u_grid)
    cands: list[float] = []
    for i in np.flatnonzero(hv == 0.0):
        cands.append(float(u_grid[i]))
    for i in np.flatnonzero(np.sign(hv[:-1]) * np.sign(hv[1:]) < 0):
        cands.append(_refine(lambda u: float(h(np.array([u]))[0]), u_grid[i], u_grid[i + 1]))
    if not cands:  # cannot happen for a continuous policy (h(-sat) >= 0 >= h(sat))
        raise CertificateError("no closed-loop equilibrium found")
    cands = sorted(set(cands))
    eq = tuple({"u_v": u, "theta_deg": float(u * y_per_v[0]),
                "saturated": bool(abs(u) >= sat * (1 - 1e-12))} for u in cands)
    u_star = min(cands, key=lambda u: abs(u * y_per_v[0] - r))
    phi = _phi_at(spec, values(np.array([u_star])))[0]
    command = float(policy(phi))
    applied = min(max(command, -sat), sat)
    return OperatingPoint(r, float(u_star), command, float(u_star * y_per_v[0]),
                          float(u_star * y_per_v[1]), None, bool(abs(command) >= sat),
                          abs(applied - u_star), phi, tuple(spec.labels), eq,
                          tuple(_phi_at(spec, values(np.array([u])))[0] for u in cands))


# --------------------------------------------------------------------------- certificate


@dataclass(frozen=True)
class Certificate:
    """The local stability certificate of one controller at one operating point."""

    controller: str
    kind: str
    model: str
    discretization: str
    dt: float
    delay_samples: int
    operating_point: OperatingPoint
    jacobian: FloatArray
    jacobian_method: str
    jacobian_check: float | None
    loop: LinearLoop
    spectral_radius: float
    poles: NDArray[np.complex128]
    margins: dict[str, Any]
    dc_gain: float | None
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def stable(self) -> bool:
        """Spectral radius of the linearised closed loop below 1."""
        return bool(self.spectral_radius < STABILITY_LIMIT)

    def summary(self) -> str:
        """One line for the console."""
        m = self.margins

        def f(x: float | None, fmt: str, none: str = "n/a") -> str:
            return none if x is None else format(x, fmt)

        head = (f"{self.controller}: theta_ref {self.operating_point.theta_ref_deg:g} deg, "
                f"rho = {self.spectral_radius:.6f} -> ")
        if not self.stable:
            return (head + f"NOT locally stable; worst PM {f(m['phase_margin_deg'], '.1f')} "
                    f"deg, min|1+L| {m['stability_margin']:.3f} (J: {self.jacobian_method})")
        return (head + "locally stable; GM "
                f"{f(m['gain_margin_db'], '.2f', 'inf')} dB, "
                f"PM {f(m['phase_margin_deg'], '.1f')} deg, "
                f"delay margin {f(m['delay_margin_samples'], '.2f')} samples, "
                f"min|1+L| {m['stability_margin']:.3f} (J: {self.jacobian_method})")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (finite numbers or None only)."""
        ol_poles = np.linalg.eigvals(self.loop.A_ol)
        return _finite({
            "controller": self.controller,
            "kind": self.kind,
            "model": self.model,
            "discretization": self.discretization,
            "dt": self.dt,
            "delay_samples": self.delay_samples,
            "operating_point": self.operating_point.to_dict(),
            "jacobian": {
                "method": self.jacobian_method,
                "analytic_vs_fd_max_abs": self.jacobian_check,
                "du_dphi": {lab: float(v) for lab, v in
                            zip(self.operating_point.labels, self.jacobian)},
            },
            "state_dimension": len(self.loop.state_labels),
            "state_labels": list(self.loop.state_labels),
            "spectral_radius": self.spectral_radius,
            "stable": self.stable,
            "dominant_poles_z": [[float(p.real), float(p.imag)] for p in self.poles[:6]],
            "open_loop_unstable_poles": int(np.sum(np.abs(ol_poles) > 1.0 + 1e-12)),
            "closed_loop_dc_gain_ref_to_theta": self.dc_gain,
            "margins": self.margins,
            "notes": list(self.notes),
        })


def _finite(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def certify(
    controller: str | Path | Any,
    model: PlantModel | None = None,
    theta_ref_deg: float = 20.0,
    delay_samples: int = 0,
    jacobian: str = "auto",
    saturation_v: float = DEFAULT_SATURATION_V,
    spec: RegressorSpec | None = None,
    name: str | None = None,
) -> Certificate:
    """Linearise ``controller`` (name, path, or a policy object) in closed loop and certify it.

    ``controller`` may be a shipped name (``lqr``, ``C5``), a sidecar path, an
    :class:`OnnxPolicy`, or any callable ``phi -> u`` together with ``spec``.
    """
    from rfl_plant_sim.plant.model import load_model_file, paper_model_path

    if isinstance(controller, (str, Path)):
        from rfl_inverse_controller.policy.exported import load_policy

        policy: Any = load_policy(controller)
    else:
        policy = controller
    spec = spec or getattr(policy, "regressor", None)
    if spec is None:
        raise CertificateError("a callable controller needs its RegressorSpec (spec=...)")
    sidecar = getattr(policy, "sidecar", None)
    label = name or (sidecar.name if sidecar is not None else str(controller))
    kind = sidecar.kind if sidecar is not None else "callable"
    model = model or load_model_file(paper_model_path())
    op = find_operating_point(policy, spec, model, theta_ref_deg, saturation_v)
    J, method, check = controller_jacobian(policy, op.phi, jacobian)
    notes: list[str] = []
    if op.saturated:
        notes.append("the equilibrium command is saturated: sat' = 0, the loop is open there")
        J = np.zeros_like(J)
    if abs(op.theta_deg - op.theta_ref_deg) > 0.02 * max(abs(op.theta_ref_deg), 1.0):
        notes.append(f"the equilibrium theta* = {op.theta_deg:.4g} deg is not at the reference "
                     f"{op.theta_ref_deg:g} deg")
    if len(op.equilibria) > 1:
        notes.append(f"{len(op.equilibria)} equilibria; certified the one closest to the "
                     "reference")
    loop = build_linear_loop(model, spec, J, delay_samples)
    if len(op.equilibria) > 1:  # the local verdict of every equilibrium, for context
        rated = []
        for eq, phi in zip(op.equilibria, op.equilibrium_phis):
            J_eq = np.zeros_like(J) if eq.get("saturated") else \
                controller_jacobian(policy, phi, jacobian)[0]
            rho_eq = build_linear_loop(model, spec, J_eq, delay_samples).spectral_radius()
            rated.append({**eq, "spectral_radius": rho_eq})
        op = replace(op, equilibria=tuple(rated))
    poles = loop.closed_loop_poles()
    rho = float(np.max(np.abs(poles)))
    margins = loop_margins(loop)
    margins["valid"] = rho < STABILITY_LIMIT
    if not margins["valid"]:
        notes.append("the linearised loop is unstable here: the listed gain/phase crossings "
                     "are distances to crossings, not stability margins")
    return Certificate(
        controller=label, kind=kind, model=model.name, discretization=model.discretization,
        dt=model.dt, delay_samples=int(delay_samples), operating_point=op, jacobian=J,
        jacobian_method=method, jacobian_check=check, loop=loop, spectral_radius=rho,
        poles=poles, margins=margins, dc_gain=loop.dc_gain_ref_to_theta(), notes=tuple(notes))


def certify_points(
    controller: str | Path | Any,
    theta_refs: Sequence[float] = (20.0, 0.0),
    **kwargs: Any,
) -> list[Certificate]:
    """:func:`certify` at several operating points (default: the step's final value, origin)."""
    from rfl_inverse_controller.policy.exported import load_policy

    policy = load_policy(controller) if isinstance(controller, (str, Path)) else controller
    return [certify(policy, theta_ref_deg=r, **kwargs) for r in theta_refs]


def certificate_record(
    controller: str | Path | Any,
    theta_ref_deg: float = 20.0,
    include_origin: bool = True,
    **kwargs: Any,
) -> dict[str, Any]:
    """JSON form of the certificate at ``theta_ref_deg``, with ``"origin"`` (theta_ref = 0)
    nested when ``include_origin`` (the form ``campaign.json`` stores beside the BIBO fit).
    """
    from rfl_inverse_controller.policy.exported import load_policy

    policy = load_policy(controller) if isinstance(controller, (str, Path)) else controller
    main = certify(policy, theta_ref_deg=theta_ref_deg, **kwargs)
    data = main.to_dict()
    data["summary"] = main.summary()
    if include_origin and theta_ref_deg != 0.0:
        origin = certify(policy, theta_ref_deg=0.0, **kwargs)
        data["origin"] = origin.to_dict() | {"summary": origin.summary()}
    return data
