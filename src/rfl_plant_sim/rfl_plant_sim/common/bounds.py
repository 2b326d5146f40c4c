"""The bench's resource bounds, stated once (docs/conventions.md, Limits).

Every input that sizes a loop or an allocation (a duration, a sample period, a sample count, a
regressor delay or preview, a model order, a file) is checked against these bounds before
anything is allocated, and refused with one line naming the value and the bound
(:class:`LimitError`, or the caller's own :class:`~rfl_plant_sim.common.errors.RflError`
subclass). The bounds are far above what the bench needs (the paper's runs: 20-61 s at 2 ms,
regressors reaching 3 samples back and 200 ahead, a fourth-order model, files of a few kB) and
far below what would exhaust a machine.
"""

from __future__ import annotations

import math
import numbers
import os
from pathlib import Path

from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.wire import NS_PER_S, QOS_DEPTH

__all__ = [
    "MAX_DELAY_SAMPLES",
    "MAX_DT_S",
    "MAX_DURATION_S",
    "MAX_EXTERNAL_WAIT_S",
    "MAX_JSON_BYTES",
    "MAX_MODEL_ORDER",
    "MAX_ONNX_BYTES",
    "MAX_PLANTS",
    "MAX_PORT",
    "MAX_PREVIEW_SAMPLES",
    "MAX_RATE_HZ",
    "MAX_REGRESSOR_TERMS",
    "MAX_SAMPLES",
    "MAX_SEED",
    "MAX_STAMP_JUMP_SAMPLES",
    "MAX_WORKERS",
    "MAX_YAML_ALIASES",
    "MAX_YAML_BYTES",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "MIN_DT_S",
    "PARAMETER_UNIT_BOUNDS",
    "LimitError",
    "check_delay_samples",
    "check_dt_s",
    "check_duration_s",
    "check_file_size",
    "check_seed",
    "sample_count",
]

MIB = 1024 * 1024

#: The longest run, scenario or time parameter, s (11.6 days).
MAX_DURATION_S = 1.0e6
#: The most samples a run held in memory may have (``rfl sim``, ``rfl excite``, the offline
#: closed loops, training data): 4000 s at 2 ms. A run through the graph streams to its bag and
#: is bounded by :data:`MAX_DURATION_S` only.
MAX_SAMPLES = 2_000_000
#: The shortest and the longest sample period, s (a model's ``dt``, a node's ``dt_s``).
MIN_DT_S = 1.0e-6
MAX_DT_S = 1.0
#: The highest step rate, Hz (the plant's ``rate_hz``, any ``*_hz`` parameter): 1 / MIN_DT_S.
MAX_RATE_HZ = 1.0 / MIN_DT_S
#: The largest state dimension of a plant model (the paper's is 4; identification tries 2-6).
MAX_MODEL_ORDER = 64
#: The oldest sample a regressor term may reach back to, and the longest computation delay of
#: an offline loop or a linearised one, samples.
MAX_DELAY_SAMPLES = 1000
#: The longest reference preview, samples (a sidecar's ``theta_ref`` lead, the reference node's
#: ``preview_s``): half the reference topic's queue (:data:`~rfl_plant_sim.common.wire.QOS_DEPTH`),
#: so the reference node's first burst (preview + 2 samples) never overruns it.
MAX_PREVIEW_SAMPLES = QOS_DEPTH // 2
#: The most terms a regressor may have.
MAX_REGRESSOR_TERMS = 1024
#: How far ahead of the newest accepted one a message's stamp may jump, samples (0.5 s at
#: 2 ms); with the preview it stays within the reference queue.
MAX_STAMP_JUMP_SAMPLES = QOS_DEPTH // 4
#: The largest YAML file (model, scenarios, parameters, profiles, configurations), bytes.
MAX_YAML_BYTES = 1 * MIB
#: The most aliases (``*name``) one YAML document may use.
MAX_YAML_ALIASES = 64
#: The deepest nesting of one YAML document.
MAX_YAML_DEPTH = 64
#: The most nodes one YAML document may expand to, aliases counted at each use.
MAX_YAML_NODES = 1_000_000
#: The largest JSON input (a controller's sidecar), bytes.
MAX_JSON_BYTES = 16 * MIB
#: The largest ONNX file, bytes.
MAX_ONNX_BYTES = 64 * MIB
#: The largest seed (of a plant profile, the noise, a Monte-Carlo, training data): a ROS integer
#: parameter (int64) holds it, and ``numpy.random.SeedSequence`` takes it.
MAX_SEED = 2**63 - 1
#: The most plants of one Monte-Carlo evaluation (``--monte-carlo``; the demo draws 200) and
#: the most plants of one of its batches (``--chunk``).
MAX_PLANTS = 100_000
#: The most worker processes of a local Dask cluster (``--workers``): each is a Python process
#: of 100-200 MiB, and a task of a campaign also starts its ROS graph.
MAX_WORKERS = 64
#: The highest TCP port (``rfl hil --live-port``).
MAX_PORT = 65535
#: The longest wait for an outside controller to connect (``rfl hil --external-wait``), s.
MAX_EXTERNAL_WAIT_S = 3600.0
#: ``{unit: bound}``: a ROS parameter with this unit must lie within [-bound, bound]
#: (:func:`rfl_plant_sim.common.parameters.declare_parameters`), on top of its own range.
PARAMETER_UNIT_BOUNDS: dict[str, float] = {"s": MAX_DURATION_S, "Hz": MAX_RATE_HZ}


class LimitError(RflError):
    """An input beyond one of the bench's resource bounds."""


def _number(name: str, value: object, unit: str, error: type[Exception]) -> float:
    if isinstance(value, bool):
        raise error(f"{name} must be a number of {unit}, got {value!r}")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise error(f"{name} must be a number of {unit}, got {value!r}") from None
    if not math.isfinite(number):
        raise error(f"{name} must be a finite number of {unit}, got {value!r}")
    return number


def check_duration_s(
    name: str, value: object, error: type[Exception] = LimitError
) -> float:
    """``value`` as a duration in (0, :data:`MAX_DURATION_S`] s.

    Raises
    ------
    error
        Not a number, not finite, not positive, or longer than the bound; the message names
        ``name`` and the value.
    """
    seconds = _number(name, value, "seconds", error)
    if seconds <= 0.0:
        raise error(f"{name} must be positive, got {value!r} s")
    if seconds > MAX_DURATION_S:
        raise error(f"{name} {seconds:g} s is longer than the limit of {MAX_DURATION_S:g} s")
    return seconds


def check_seed(name: str, value: object, error: type[Exception] = LimitError) -> int:
    """``value`` as a seed in [0, :data:`MAX_SEED`].

    Raises
    ------
    error
        Not a whole number, negative, or above the bound; the message names ``name``.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise error(f"{name} must be a whole number, got {value!r}")
    if not 0 <= value <= MAX_SEED:
        raise error(f"{name} must be in [0, {MAX_SEED}] (2**63 - 1, a ROS integer parameter), "
                    f"got {value}")
    return int(value)


def check_dt_s(name: str, value: object, error: type[Exception] = LimitError) -> float:
    """``value`` as a sample period in [:data:`MIN_DT_S`, :data:`MAX_DT_S`] s.

    Raises
    ------
    error
        Not a number, not finite, or outside the bounds; the message names ``name``.
    """
    seconds = _number(name, value, "seconds", error)
    if not MIN_DT_S <= seconds <= MAX_DT_S:
        raise error(
            f"{name} must be a sample period in [{MIN_DT_S:g}, {MAX_DT_S:g}] s, got {value!r}"
        )
    return seconds


def check_delay_samples(
    name: str, value: object, error: type[Exception] = LimitError
) -> int:
    """``value`` as a delay in [0, :data:`MAX_DELAY_SAMPLES`] whole samples.

    Raises
    ------
    error
        Not a whole number, negative, or beyond the bound; the message names ``name``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
        raise error(f"{name} must be a whole number of samples, got {value!r}")
    if not 0 <= value <= MAX_DELAY_SAMPLES:
        raise error(f"{name} must be in [0, {MAX_DELAY_SAMPLES}] samples, got {value!r}")
    return int(value)


def sample_count(
    name: str,
    duration_s: object,
    dt_s: float,
    error: type[Exception] = LimitError,
    max_samples: int | None = MAX_SAMPLES,
) -> int:
    """How many samples of ``dt_s`` fill ``duration_s``, at least 1 and at most ``max_samples``.

    Parameters
    ----------
    name
        What the duration is, for messages (``--duration``, ``scenario 'step'``).
    duration_s
        The duration, s: :func:`check_duration_s`.
    dt_s
        The sample period, s: :func:`check_dt_s`.
    error
        The exception class to raise.
    max_samples
        The bound on the count; :data:`MAX_SAMPLES` for a run held in memory, None for one
        that streams (the bound is then :data:`MAX_DURATION_S`).

    Returns
    -------
    int
        ``round(duration_s / dt_s)`` on integer nanoseconds, as the sample clock counts.
    """
    duration = check_duration_s(name, duration_s, error)
    dt = check_dt_s("the sample period", dt_s, error)
    n = int(round(round(duration * NS_PER_S) / round(dt * NS_PER_S)))
    if n < 1:
        raise error(f"{name} {duration:g} s holds no sample of {dt:g} s")
    if max_samples is not None and n > max_samples:
        raise error(
            f"{name} {duration:g} s is {n:.3g} samples of {dt:g} s; a run held in memory has at "
            f"most {max_samples} ({max_samples * dt:g} s)"
        )
    return n


def check_file_size(
    path: str | Path, limit: int, what: str, error: type[Exception] = LimitError
) -> int:
    """The size of the file ``path`` in bytes, refused above ``limit`` before it is read.

    Raises
    ------
    error
        ``<path>: <what> of N bytes is larger than the limit of M bytes``.
    """
    size = os.stat(path).st_size
    if size > limit:
        raise error(f"{path}: {what} of {size} bytes is larger than the limit of {limit} bytes")
    return size
