"""Gain, phase, delay and stability margins of a linearised loop (:class:`LinearLoop`).

The loop is broken at the plant input (:mod:`rfl_inverse_controller.loop.linearise`). With
``G(z)`` the map ``v -> c(k-d)``, the loop transfer function for unity *negative* feedback is
``L(z) = -G(z)`` (for a state feedback ``u = -K x`` this is the usual ``K (zI - Ad)^-1 Bd``).
``L`` is evaluated on ``z = exp(j w)``, ``w`` from 1e-7 to ``pi`` rad/sample (the Nyquist
range), 6000 log-spaced points, and every crossing is refined with ``brentq``: gain margin(s)
``-1/L`` at the phase crossovers (``Im L = 0``, ``Re L < 0``, including ``w = pi``), phase
margin(s) ``180 deg + angle L`` at the gain crossovers (``|L| = 1``; the headline
``phase_margin_deg`` is the smallest, signed, over all crossovers), delay margin ``PM / w_c``
(samples and s; the smallest over the crossovers with PM > 0), and the stability (modulus)
margin ``min |1 + L|``. ``gain_margin`` is the smallest factor above 1 (``None``: the loop gain
can grow without bound), ``lower_gain_margin`` the largest factor below 1 (a conditionally
stable loop). For a loop that is unstable these numbers are crossing distances, not margins.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from rfl_inverse_controller.loop.linearise import LinearLoop

__all__ = ["GRID_POINTS", "W_MIN_RAD_PER_SAMPLE", "loop_margins", "python_control_margins",
           "refine_root"]

#: Frequency grid of the margin search: points, and the lowest frequency (rad/sample).
GRID_POINTS = 6000
W_MIN_RAD_PER_SAMPLE = 1e-7
#: Tolerances of the root refinement (absolute, relative) and its iteration limit.
ROOT_XTOL = 1e-14
ROOT_RTOL = 1e-12
ROOT_MAXITER = 200
#: Tolerance of the bounded search of the stability margin, rad/sample.
MODULUS_XTOL = 1e-12
#: A python-control crossing is confirmed within these of |L| = 1 (relative) and of the
#: negative real axis (deg) (:func:`python_control_margins`).
CROSSING_RTOL = 1e-2
CROSSING_ANGLE_DEG = 1.0
#: A python-control crossing is refined within this factor of its frequency, both ways, on
#: python-control's own frequency response (:func:`python_control_margins`).
REFINE_SPAN = 1.25
#: Grid points of that bracket search.
REFINE_POINTS = 41
#: Floor of |L| before its logarithm (a loop gain of exactly 0).
_MAG_FLOOR = 1e-300


def refine_root(fun: Callable[[float], float], lo: float, hi: float) -> float:
    """A root of ``fun`` in ``[lo, hi]`` by ``brentq``; the midpoint if the bracket fails.

    ``fun`` changes sign over the bracket (a crossing found on a grid); units are those of
    ``lo`` and ``hi``.
    """
    try:
        return float(brentq(fun, lo, hi, xtol=ROOT_XTOL, rtol=ROOT_RTOL, maxiter=ROOT_MAXITER))
    except ValueError:
        return 0.5 * (lo + hi)


def loop_margins(loop: LinearLoop, points: int = GRID_POINTS) -> dict[str, Any]:
    """Gain, phase, delay and stability margins of ``L(z)`` over ``w`` in (0, pi] rad/sample.

    Kept as one function: one algorithm, a sweep of ``L(e^{jw})`` and the margins read from its
    crossings of the unit circle and the negative real axis.

    Frequencies are reported in rad/sample (``*_w``) and Hz (``*_hz``). ``None`` marks a
    margin that does not exist (no crossing).
    """
    dt = loop.dt
    w = np.concatenate([np.geomspace(W_MIN_RAD_PER_SAMPLE, math.pi, points - 1)[:-1], [math.pi]])
    L = loop.loop_transfer(w)

    def L1(x: float) -> complex:
        return complex(loop.loop_transfer(np.array([x]))[0])

    def hz(x: float) -> float:
        return x / (2.0 * math.pi * dt)

    # phase crossovers: Im L = 0 with Re L < 0 (k L = -1 for k = -1/L)
    phase_x: list[dict[str, float]] = []
    im = L.imag
    for i in np.flatnonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0):
        wc = refine_root(lambda x: L1(x).imag, w[i], w[i + 1])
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
    f = np.log(np.maximum(mag, _MAG_FLOOR))
    for i in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0):
        wc = refine_root(lambda x: math.log(max(abs(L1(x)), _MAG_FLOOR)), w[i], w[i + 1])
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
                              options={"xatol": MODULUS_XTOL})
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


def python_control_margins(loop: LinearLoop) -> dict[str, Any]:
    """The same loop's margins from python-control's ``stability_margins`` (a cross-check).

    ``L`` is given to python-control as the discrete state-space system
    ``(A_ol, B_ol, -C_ol, 0, dt)``; every crossing it reports (``returnall``) is refined to the
    nearest root on python-control's own frequency response of that system (within
    :data:`REFINE_SPAN` of it), its margin read there, and checked against ``L`` evaluated
    here: a gain crossover is *confirmed* when ``|L|`` there is within
    :data:`CROSSING_RTOL` of 1, a phase crossover when ``L`` is within
    :data:`CROSSING_ANGLE_DEG` of the negative real axis. python-control finds the crossings
    as roots of polynomials of the loop's transfer function; for loops of a few hundred states
    with poles and zeros that nearly cancel (the regressor's shift registers) some of those
    roots are not crossings at all, so only the confirmed ones make its headline:
    ``gain_margin`` (the factor above 1 closest to 1), ``phase_margin_deg`` (the smallest),
    ``stability_margin``; ``unconfirmed`` counts the rest. Frequencies in rad/s.
    """
    import control

    system = control.ss(loop.A_ol, loop.B_ol[:, None], -loop.C_ol[None, :], 0.0, loop.dt)
    gm, pm, sm, wpc, wgc, wms = control.stability_margins(system, returnall=True)
    w_nyquist = math.pi / loop.dt

    def value_at(w_rad_s: float) -> complex:
        return complex(loop.loop_transfer(np.array([w_rad_s * loop.dt]))[0])

    def theirs_at(w_rad_s: float) -> complex:
        return complex(system(np.exp(1j * w_rad_s * loop.dt)))

    def refined(fun: Callable[[float], float], w_rad_s: float) -> float:
        """The root of ``fun`` (of python-control's response) nearest ``w_rad_s``: its
        polynomial roots can sit a few percent off the crossing on some BLAS kernels.
        """
        grid = np.geomspace(w_rad_s / REFINE_SPAN, min(w_rad_s * REFINE_SPAN, w_nyquist),
                            REFINE_POINTS)
        f = np.array([fun(x) for x in grid])
        changes = np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)
        if changes.size == 0:
            return w_rad_s
        i = changes[np.argmin(np.abs(np.log(grid[changes] / w_rad_s)))]
        return refine_root(fun, float(grid[i]), float(grid[i + 1]))

    def on_axis(w_rad_s: float) -> float:
        return math.remainder(np.angle(theirs_at(w_rad_s)) - math.pi, 2.0 * math.pi)

    def on_circle(w_rad_s: float) -> float:
        return math.log(max(abs(theirs_at(w_rad_s)), _MAG_FLOOR))

    phase = []
    for g, w in zip(np.atleast_1d(gm), np.atleast_1d(wpc)):
        if math.isfinite(g) and math.isfinite(w) and w > 0:
            w = refined(on_axis, float(w))
            g = 1.0 / abs(theirs_at(w))
            if g > 1.0:
                phase.append((g, w))
    gain = []
    for p, w in zip(np.atleast_1d(pm), np.atleast_1d(wgc)):
        if math.isfinite(p) and math.isfinite(w) and w > 0:
            w = refined(on_circle, float(w))
            p = math.degrees(math.remainder(np.angle(theirs_at(w)) + math.pi, 2.0 * math.pi))
            gain.append((p, w))
    ok_phase = [(g, w) for g, w in phase if abs(math.degrees(math.remainder(
        np.angle(value_at(w)) - math.pi, 2.0 * math.pi))) <= CROSSING_ANGLE_DEG]
    ok_gain = [(p, w) for p, w in gain if abs(abs(value_at(w)) - 1.0) <= CROSSING_RTOL]
    best_gm = min(ok_phase) if ok_phase else None
    best_pm = min(ok_gain) if ok_gain else None
    sms = [float(x) for x in np.atleast_1d(sm) if math.isfinite(x)]
    return {
        "gain_margin": None if best_gm is None else best_gm[0],
        "gain_margin_db": None if best_gm is None else 20.0 * math.log10(best_gm[0]),
        "phase_crossover_rad_s": None if best_gm is None else best_gm[1],
        "phase_margin_deg": None if best_pm is None else best_pm[0],
        "gain_crossover_rad_s": None if best_pm is None else best_pm[1],
        "stability_margin": min(sms) if sms else None,
        "unconfirmed": len(phase) - len(ok_phase) + len(gain) - len(ok_gain),
        "version": control.__version__,
    }
