"""What a record says about its sensors: the quantisation step and the noise of each channel.

Pure numerics (numpy/scipy), one channel at a time (theta or alpha, deg).

**Quantisation** (:func:`quantisation_step`). A quantised channel takes values on a grid
``c + q n``. The candidate step is the smallest gap between the channel's distinct values;
it is accepted when every gap between neighbouring distinct values is a whole multiple of it
to within :data:`GRID_TOLERANCE` of a step (a continuous channel's gaps are not), and refined
by least squares of the gaps on their multiples. Its standard deviation is that fit's (the
storage rounding: tiny). A channel with fewer than :data:`MIN_DISTINCT` distinct values has
too few to tell.

**Noise** (:func:`noise_level`). The third difference ``d(k) = Δ³y(k) / √20`` of white noise
of standard deviation σ has variance σ² (``C(6, 3) = 20``); a signal sampled fast enough
contributes almost nothing to it (the *floor*, measured on the model's own noise-free response
when one is given and subtracted). The estimate is ``σ̂² = mean d² − floor²``; its standard
deviation follows from the Bartlett long-run variance of ``d²`` (the differences of white noise
are correlated over three samples). On a quantised channel, ``mean d²`` also holds the rounding
error, which is not white when the noise is smaller than a step. There σ is found by
inversion: the same statistic is computed on the model's noise-free response plus noise σ,
rounded to the estimated step, for a grid of σ (a few noise seeds each), and the measured
statistic is read off that curve, its standard deviation through the curve's slope. A
statistic at or below the curve's σ = 0 value gives σ̂ = 0 and an upper bound.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_msgs_tools.analysis.identification.covariance import bartlett_long_run, newey_west_lag
from rfl_msgs_tools.analysis.identification.uncertainty import z_value

__all__ = [
    "GRID_TOLERANCE",
    "MIN_DISTINCT",
    "NoiseEstimate",
    "QuantisationEstimate",
    "noise_level",
    "quantisation_step",
]

FloatArray = NDArray[np.float64]

#: A gap is a whole multiple of the candidate step when within this fraction of a step of one.
GRID_TOLERANCE = 1e-3
#: Fewer distinct values than this cannot show a grid.
MIN_DISTINCT = 8
#: Order of the difference that isolates the noise, and its variance gain C(2m, m).
_ORDER = 3
_GAIN = comb(2 * _ORDER, _ORDER)
#: The noise grid of the inversion, in steps q (up to 1.5 q: beyond it rounding is white).
_SIGMA_GRID_Q = np.concatenate([[0.0], np.geomspace(0.01, 1.5, 24)])
_INVERSION_SEEDS = 3


@dataclass(frozen=True)
class QuantisationEstimate:
    """The quantisation step of one channel.

    Attributes
    ----------
    detected
        Whether the values lie on a grid.
    step_deg, std_deg
        The step and its standard deviation, deg (0 and 0 when none is detected).
    distinct_values
        How many distinct values the channel takes.
    reason
        One line: what was found.
    """

    detected: bool
    step_deg: float
    std_deg: float
    distinct_values: int
    reason: str

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"detected": self.detected, "step_deg": self.step_deg, "std_deg": self.std_deg,
                "distinct_values": self.distinct_values, "reason": self.reason}


@dataclass(frozen=True)
class NoiseEstimate:
    """The white-noise standard deviation of one channel.

    Attributes
    ----------
    std_deg, std_std_deg
        The estimate σ̂ and its standard deviation, deg.
    upper_deg
        The upper end of σ's interval at ``confidence``, deg.
    floor_deg
        What the signal itself leaves in the third difference, deg (subtracted).
    method
        ``'third difference'`` or ``'third difference, inverted through the quantisation'``.
    confidence
        Of ``upper_deg``.
    """

    std_deg: float
    std_std_deg: float
    upper_deg: float
    floor_deg: float
    method: str
    confidence: float

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"std_deg": self.std_deg, "std_std_deg": self.std_std_deg,
                "upper_deg": self.upper_deg, "floor_deg": self.floor_deg,
                "method": self.method, "confidence": self.confidence}


def quantisation_step(y: FloatArray) -> QuantisationEstimate:
    """The quantisation step of one channel's values (module docstring).

    Parameters
    ----------
    y
        (N,) the channel's measured values, deg (non-finite ones are ignored).

    Returns
    -------
    QuantisationEstimate
    """
    values = np.unique(np.asarray(y, dtype=np.float64)[np.isfinite(y)])
    n = int(values.size)
    if n < MIN_DISTINCT:
        return QuantisationEstimate(False, 0.0, 0.0, n, f"only {n} distinct values: too few "
                                    "to tell a grid")
    gaps = np.diff(values)
    scale = max(float(np.max(np.abs(values))), 1e-300)
    gaps = gaps[gaps > 1e-12 * scale]
    q0 = float(np.min(gaps))
    multiples = np.round(gaps / q0)
    off = np.abs(gaps / q0 - multiples)
    if float(np.max(off)) > GRID_TOLERANCE:
        share = float(np.mean(off > GRID_TOLERANCE))
        return QuantisationEstimate(
            False, 0.0, 0.0, n, f"none detected: {n} distinct values, {100 * share:.0f} % of "
            f"their gaps are not multiples of the smallest ({q0:.3g} deg): continuous")
    q = float(multiples @ gaps / (multiples @ multiples))
    resid = gaps - q * multiples
    dof = max(gaps.size - 1, 1)
    std = float(np.sqrt((resid @ resid) / dof / (multiples @ multiples)))
    return QuantisationEstimate(True, q, std, n, f"{n} distinct values on a grid of "
                                f"{q:.6g} deg (every gap a whole multiple)")


def _third_difference(y: FloatArray) -> FloatArray:
    return np.diff(y, n=_ORDER) / np.sqrt(_GAIN)


def _mean_square_and_std(d: FloatArray) -> tuple[float, float]:
    """``mean d²`` and its standard deviation from the Bartlett long-run variance."""
    s = d * d
    m = float(np.mean(s))
    c = (s - m)[:, None]
    lag, _, _ = newey_west_lag(c)
    lrv = float(bartlett_long_run(c, max(lag, 2 * _ORDER))[0, 0])
    return m, float(np.sqrt(max(lrv, 0.0)) / s.size)


def noise_level(
    y: FloatArray,
    clean: FloatArray | None = None,
    step_deg: float = 0.0,
    confidence: float = 0.95,
    seed: int = 0,
) -> NoiseEstimate:
    """The white-noise standard deviation of one channel (module docstring).

    Parameters
    ----------
    y
        (N,) the channel's measured values, deg.
    clean
        (N,) the model's noise-free response for the same record, deg, or None (no floor
        subtracted, and no inversion: the rounding error then counts as noise).
    step_deg
        The channel's quantisation step, deg (0: none).
    confidence
        In (0, 1): of the upper bound.
    seed
        Of the inversion's noise.

    Returns
    -------
    NoiseEstimate
    """
    y = np.asarray(y, dtype=np.float64)
    z = z_value(confidence)
    m, m_std = _mean_square_and_std(_third_difference(y))
    floor2 = float(np.mean(_third_difference(clean) ** 2)) if clean is not None else 0.0
    if step_deg > 0 and clean is not None:
        return _inverted(m, m_std, np.asarray(clean, dtype=np.float64), step_deg, z,
                         confidence, seed, floor2)
    var = m - floor2
    sigma = float(np.sqrt(max(var, 0.0)))
    upper = float(np.sqrt(max(var + z * m_std, 0.0)))
    std = m_std / (2 * sigma) if sigma > 0 else upper / z
    return NoiseEstimate(sigma, float(std), upper, float(np.sqrt(floor2)), "third difference",
                         confidence)


def _inverted(m: float, m_std: float, clean: FloatArray, q: float, z: float,
              confidence: float, seed: int, floor2: float) -> NoiseEstimate:
    rng = np.random.default_rng(seed)
    sigmas = _SIGMA_GRID_Q * q
    curve = np.empty(sigmas.size)
    for i, s in enumerate(sigmas):
        vals = []
        for _ in range(_INVERSION_SEEDS if s > 0 else 1):
            noisy = clean + s * rng.standard_normal(clean.size)
            vals.append(np.mean(_third_difference(np.round(noisy / q) * q) ** 2))
        curve[i] = float(np.mean(vals))
    curve = np.maximum.accumulate(curve)  # monotone (the seeds' scatter aside)

    def read(stat: float) -> float:
        if stat <= curve[0]:
            return 0.0
        if stat >= curve[-1]:  # rounding white beyond: sigma^2 = stat - q^2/12 - floor
            return float(np.sqrt(max(stat - q * q / 12 - floor2, sigmas[-1] ** 2)))
        return float(np.interp(stat, curve, sigmas))

    sigma = read(m)
    upper = read(m + z * m_std)
    lower = read(m - z * m_std)
    std = (upper - lower) / (2 * z)
    return NoiseEstimate(sigma, float(std), upper, float(np.sqrt(curve[0])),
                         "third difference, inverted through the quantisation", confidence)
