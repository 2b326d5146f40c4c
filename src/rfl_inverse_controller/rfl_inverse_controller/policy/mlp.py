"""MLP weights container and its numpy forward pass (no torch).

One object, :class:`MlpWeights`, describes a trained inverse model completely: the layer
weights and biases, the per-layer transfer functions, and the ``mapminmax`` ranges of the raw
inputs and of the raw output.  The ONNX export, the controller-node bench and the training code
all use it, and :meth:`MlpWeights.forward` is the reference implementation of the network::

    x_n   = mapminmax(x, input_min, input_max)            # raw inputs -> [-1, 1]
    a_0   = x_n
    a_l   = f_l(W_l a_{l-1} + b_l),  l = 1 .. L           # f_l = logsig or linear (last: linear)
    u     = mapminmax_reverse(a_L, output_min, output_max) # [-1, 1] -> raw output (V)

with ``logsig(z) = 1 / (1 + exp(-z))`` (MATLAB ``logsig``) and ``linear(z) = z`` (``purelin``).

``mapminmax`` follows MATLAB's Neural Network Toolbox (``mapminmax.m``, ``apply_process``)::

    y = (ymax - ymin) (x - xmin) / (xmax - xmin) + ymin,     ymin = -1, ymax = +1

For a constant row (``xmax == xmin``) MATLAB replaces the zero range by 1 to avoid the
division, so the row's training value maps to ``ymin = -1`` (in general
``y = 2 (x - xmin) - 1`` for that row).  The reverse map uses the true range, so a constant
output row always maps back to ``xmin``.  Both rules are reproduced here exactly.

The initial weights of training are drawn by
:func:`rfl_inverse_controller.training.initialisation.init_weights`.

Examples
--------
>>> import numpy as np
>>> w = linear_law([1.0, -2.0, 0.5])
>>> w.hidden, w.n_inputs, w.n_params
((), 3, 4)
>>> float(w.forward(np.array([2.0, 1.0, 4.0])))
2.0
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rfl_plant_sim.common.errors import RflError

__all__ = [
    "ACTIVATIONS",
    "ARCHITECTURES",
    "MAPMINMAX_YMAX",
    "MAPMINMAX_YMIN",
    "MlpError",
    "MlpWeights",
    "linear_law",
    "logsig",
    "mapminmax",
    "mapminmax_affine",
    "mapminmax_ranges",
    "mapminmax_reverse",
    "mlp_architecture",
]

FloatArray = NDArray[np.float64]

#: Hidden-layer sizes of the paper's configurations C1-C6 (Table 2); output layer is 1 linear unit.
ARCHITECTURES: dict[str, tuple[int, ...]] = {
    "C1": (15,),
    "C2": (20,),
    "C3": (20, 10),
    "C4": (25, 15),
    "C5": (12, 2),
    "C6": (30, 20),
}

#: Transfer functions understood by :class:`MlpWeights` (MATLAB ``logsig`` and ``purelin``).
ACTIVATIONS: tuple[str, ...] = ("logsig", "linear")

#: Target interval of ``mapminmax`` (MATLAB defaults ``ymin = -1``, ``ymax = +1``).
MAPMINMAX_YMIN: float = -1.0
MAPMINMAX_YMAX: float = 1.0

_FORMAT_VERSION = 1


class MlpError(RflError):
    """Invalid MLP weights, ranges, shapes or serialised data."""


# --------------------------------------------------------------------------------------------
# mapminmax
# --------------------------------------------------------------------------------------------


def _safe_range(xmin: FloatArray, xmax: FloatArray) -> FloatArray:
    """``xmax - xmin`` with zero ranges replaced by 1 (MATLAB ``apply_process``)."""
    span = np.asarray(xmax - xmin, dtype=np.float64)
    return np.where(span == 0.0, 1.0, span)


def mapminmax(x: ArrayLike, xmin: ArrayLike, xmax: ArrayLike) -> FloatArray:
    """Map raw values to [-1, 1] exactly like MATLAB ``mapminmax('apply', ...)``.

    ``y = 2 (x - xmin) / (xmax - xmin) - 1`` per column (variable).  A column with
    ``xmax == xmin`` uses a range of 1, so its constant value maps to -1.

    Parameters
    ----------
    x : array_like, shape (..., n)
        Raw values, one variable per last-axis entry.
    xmin, xmax : array_like, shape (n,) or scalar
        Ranges of the variables (from :func:`mapminmax_ranges`).

    Returns
    -------
    ndarray, same shape as ``x``
        Normalised values (float64).

    Examples
    --------
    >>> mapminmax([[1.0, 5.0], [3.0, 5.0]], [1.0, 5.0], [3.0, 5.0]).tolist()
    [[-1.0, -1.0], [1.0, -1.0]]
    """
    xa = np.asarray(x, dtype=np.float64)
    lo = np.asarray(xmin, dtype=np.float64)
    hi = np.asarray(xmax, dtype=np.float64)
    yrange = MAPMINMAX_YMAX - MAPMINMAX_YMIN
    result: FloatArray = yrange * (xa - lo) / _safe_range(lo, hi) + MAPMINMAX_YMIN
    return result


def mapminmax_reverse(y: ArrayLike, xmin: ArrayLike, xmax: ArrayLike) -> FloatArray:
    """Map normalised values back to raw units like MATLAB ``mapminmax('reverse', ...)``.

    ``x = (xmax - xmin) (y + 1) / 2 + xmin``; a constant variable (``xmax == xmin``) maps
    back to ``xmin`` whatever ``y`` is.

    Parameters
    ----------
    y : array_like, shape (..., n) or (...) for a scalar range
        Normalised values.
    xmin, xmax : array_like, shape (n,) or scalar
        Ranges of the variables.

    Returns
    -------
    ndarray, same shape as ``y``
        Raw values (float64).
    """
    ya = np.asarray(y, dtype=np.float64)
    lo = np.asarray(xmin, dtype=np.float64)
    hi = np.asarray(xmax, dtype=np.float64)
    yrange = MAPMINMAX_YMAX - MAPMINMAX_YMIN
    result: FloatArray = (hi - lo) * (ya - MAPMINMAX_YMIN) / yrange + lo
    return result


def mapminmax_ranges(x: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Column minima and maxima of ``x`` (shape (n_samples, n) or (n_samples,)).

    Raises
    ------
    MlpError
        If ``x`` is empty or holds non-finite values (MATLAB refuses them too).
    """
    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim not in (1, 2) or xa.shape[0] == 0:
        raise MlpError(f"mapminmax_ranges needs a non-empty (n_samples, n) array, got {xa.shape}")
    if not np.all(np.isfinite(xa)):
        raise MlpError("mapminmax_ranges: data holds non-finite values")
    return xa.min(axis=0), xa.max(axis=0)


def mapminmax_affine(xmin: ArrayLike, xmax: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """``(scale, offset)`` with ``x * scale + offset`` equal to :func:`mapminmax` of ``x``.

    The affine form the ONNX export writes into the graph; a constant variable
    (``xmax == xmin``) uses a range of 1, as MATLAB's ``mapminmax`` does.

    Parameters
    ----------
    xmin, xmax : array_like, shape (n,)
        Ranges of the variables (raw units).

    Returns
    -------
    scale, offset : ndarray, shape (n,)
        Per variable, 1/unit and dimensionless.
    """
    lo = np.asarray(xmin, dtype=np.float64)
    hi = np.asarray(xmax, dtype=np.float64)
    scale = (MAPMINMAX_YMAX - MAPMINMAX_YMIN) / _safe_range(lo, hi)
    offset = MAPMINMAX_YMIN - lo * scale
    return scale, offset


def logsig(z: ArrayLike) -> FloatArray:
    """MATLAB ``logsig``: ``1 / (1 + exp(-z))`` (overflow of ``exp`` gives the exact limit 0)."""
    za = np.asarray(z, dtype=np.float64)
    with np.errstate(over="ignore"):
        result: FloatArray = 1.0 / (1.0 + np.exp(-za))
    return result


# --------------------------------------------------------------------------------------------
# weights container
# --------------------------------------------------------------------------------------------


def _frozen_array(value: ArrayLike, name: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise MlpError(f"{name} is not a numeric array: {exc}") from exc
    if not np.all(np.isfinite(arr)):
        raise MlpError(f"{name} holds non-finite values")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class MlpWeights:
    """Weights, transfer functions and normalisation of one single-output MLP.

    Attributes
    ----------
    weights : tuple of ndarray
        ``W_l`` with shape (n_out_l, n_in_l); ``W_1`` has ``n_inputs`` columns and the last
        layer has one row.
    biases : tuple of ndarray
        ``b_l`` with shape (n_out_l,).
    activations : tuple of str
        Per layer ``'logsig'`` (``1 / (1 + exp(-z))``) or ``'linear'``; the last is ``'linear'``.
    input_min, input_max : ndarray, shape (n_inputs,)
        ``mapminmax`` ranges of the raw inputs (units of the regressor signals).
    output_min, output_max : float
        ``mapminmax`` range of the raw output (V).

    Arrays are copied to read-only float64 arrays at construction.

    Raises
    ------
    MlpError
        On any inconsistent size, unknown activation, non-finite value or inverted range.
    """

    weights: tuple[FloatArray, ...]
    biases: tuple[FloatArray, ...]
    activations: tuple[str, ...]
    input_min: FloatArray
    input_max: FloatArray
    output_min: float
    output_max: float

    def __post_init__(self) -> None:
        weights = tuple(
            _frozen_array(w, f"weights[{i}]") for i, w in enumerate(self.weights)
        )
        biases = tuple(_frozen_array(b, f"biases[{i}]") for i, b in enumerate(self.biases))
        activations = tuple(str(a) for a in self.activations)
        n_layers = len(weights)
        if n_layers == 0:
            raise MlpError("an MLP needs at least one layer, got 0 weight matrices")
        if len(biases) != n_layers or len(activations) != n_layers:
            raise MlpError(
                f"got {n_layers} weight matrices, {len(biases)} bias vectors and "
                f"{len(activations)} activations; they must be equal"
            )
        for i, (w, b) in enumerate(zip(weights, biases)):
            if w.ndim != 2:
                raise MlpError(f"weights[{i}] must be 2-D (out, in), got shape {w.shape}")
            if b.shape != (w.shape[0],):
                raise MlpError(
                    f"biases[{i}] has shape {b.shape}, expected ({w.shape[0]},) "
                    f"to match weights[{i}] of shape {w.shape}"
                )
            if i > 0 and w.shape[1] != weights[i - 1].shape[0]:
                raise MlpError(
                    f"weights[{i}] has shape {w.shape}: {w.shape[1]} inputs, but layer {i - 1} "
                    f"has {weights[i - 1].shape[0]} outputs"
                )
            if min(w.shape) == 0:
                raise MlpError(f"weights[{i}] has an empty shape {w.shape}")
        if weights[-1].shape[0] != 1:
            raise MlpError(
                f"the output layer must have 1 unit, weights[{n_layers - 1}] has shape "
                f"{weights[-1].shape}"
            )
        for i, act in enumerate(activations):
            if act not in ACTIVATIONS:
                raise MlpError(f"activations[{i}] = {act!r}, expected one of {ACTIVATIONS}")
        if activations[-1] != "linear":
            raise MlpError(f"the output layer must be 'linear', got {activations[-1]!r}")
        n_in = weights[0].shape[1]
        input_min = _frozen_array(self.input_min, "input_min")
        input_max = _frozen_array(self.input_max, "input_max")
        for name, arr in (("input_min", input_min), ("input_max", input_max)):
            if arr.shape != (n_in,):
                raise MlpError(
                    f"{name} has shape {arr.shape}, expected ({n_in},) for {n_in} inputs"
                )
        if np.any(input_max < input_min):
            bad = np.flatnonzero(input_max < input_min).tolist()
            raise MlpError(f"input_max < input_min for inputs {bad}")
        try:
            output_min = float(self.output_min)
            output_max = float(self.output_max)
        except (TypeError, ValueError) as exc:
            raise MlpError(f"output_min/output_max must be scalars: {exc}") from exc
        if not (np.isfinite(output_min) and np.isfinite(output_max)):
            raise MlpError(f"output range [{output_min}, {output_max}] is not finite")
        if output_max < output_min:
            raise MlpError(f"output_max {output_max} < output_min {output_min}")
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "biases", biases)
        object.__setattr__(self, "activations", activations)
        object.__setattr__(self, "input_min", input_min)
        object.__setattr__(self, "input_max", input_max)
        object.__setattr__(self, "output_min", output_min)
        object.__setattr__(self, "output_max", output_max)

    # ---------------------------------------------------------------- properties
    @property
    def n_inputs(self) -> int:
        """Number of raw inputs (regressor length)."""
        return int(self.weights[0].shape[1])

    @property
    def hidden(self) -> tuple[int, ...]:
        """Hidden-layer sizes, e.g. ``(12, 2)`` for C5."""
        return tuple(int(w.shape[0]) for w in self.weights[:-1])

    @property
    def n_params(self) -> int:
        """Number of weights and biases."""
        return int(sum(w.size + b.size for w, b in zip(self.weights, self.biases)))

    # ---------------------------------------------------------------- evaluation
    def normalise_inputs(self, x: ArrayLike) -> FloatArray:
        """``mapminmax`` of raw inputs (shape (batch, n_inputs)) with this model's ranges."""
        return mapminmax(x, self.input_min, self.input_max)

    def forward_normalised(self, x_normalised: ArrayLike) -> FloatArray:
        """Normalised output (batch,) for normalised inputs (batch, n_inputs)."""
        a = np.asarray(x_normalised, dtype=np.float64)
        for w, b, act in zip(self.weights, self.biases, self.activations):
            z = a @ w.T + b
            a = logsig(z) if act == "logsig" else z
        out: FloatArray = a[:, 0]
        return out

    def forward(self, x: ArrayLike) -> FloatArray | float:
        """Evaluate the network on raw inputs.

        Parameters
        ----------
        x : array_like, shape (batch, n_inputs) or (n_inputs,)
            Raw regressor values.

        Returns
        -------
        ndarray, shape (batch,), or float
            Raw output (V): an array for a batch, a float for a single regressor vector.

        Raises
        ------
        MlpError
            If the last axis of ``x`` is not ``n_inputs`` long.
        """
        xa = np.asarray(x, dtype=np.float64)
        single = xa.ndim == 1
        batch = xa[None, :] if single else xa
        if batch.ndim != 2 or batch.shape[1] != self.n_inputs:
            raise MlpError(
                f"forward expects shape (batch, {self.n_inputs}) or ({self.n_inputs},), "
                f"got {xa.shape}"
            )
        y_n = self.forward_normalised(self.normalise_inputs(batch))
        y = mapminmax_reverse(y_n, self.output_min, self.output_max)
        return float(y[0]) if single else y

    # ---------------------------------------------------------------- parameters
    def flat_params(self) -> FloatArray:
        """All parameters as one vector, layer by layer: ``W_l`` row-major, then ``b_l``."""
        parts: list[FloatArray] = []
        for w, b in zip(self.weights, self.biases):
            parts.append(w.ravel())
            parts.append(b)
        return np.concatenate(parts)

    def with_flat_params(self, params: ArrayLike) -> MlpWeights:
        """Copy with parameters taken from a vector in :meth:`flat_params` order."""
        vec = np.asarray(params, dtype=np.float64)
        if vec.shape != (self.n_params,):
            raise MlpError(f"parameter vector has shape {vec.shape}, expected ({self.n_params},)")
        weights: list[FloatArray] = []
        biases: list[FloatArray] = []
        offset = 0
        for w, b in zip(self.weights, self.biases):
            weights.append(vec[offset:offset + w.size].reshape(w.shape))
            offset += w.size
            biases.append(vec[offset:offset + b.size])
            offset += b.size
        return MlpWeights(
            weights=tuple(weights),
            biases=tuple(biases),
            activations=self.activations,
            input_min=self.input_min,
            input_max=self.input_max,
            output_min=self.output_min,
            output_max=self.output_max,
        )

    # ---------------------------------------------------------------- serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (nested lists of floats); inverse of :meth:`from_dict`."""
        return {
            "format_version": _FORMAT_VERSION,
            "n_inputs": self.n_inputs,
            "hidden": list(self.hidden),
            "activations": list(self.activations),
            "weights": [w.tolist() for w in self.weights],
            "biases": [b.tolist() for b in self.biases],
            "input_min": self.input_min.tolist(),
            "input_max": self.input_max.tolist(),
            "output_min": self.output_min,
            "output_max": self.output_max,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> MlpWeights:
        """Build from :meth:`to_dict` output.

        Raises
        ------
        MlpError
            On a missing key, an unknown format version or inconsistent content.
        """
        version = data.get("format_version", _FORMAT_VERSION)
        if version != _FORMAT_VERSION:
            raise MlpError(f"unknown MLP format_version {version!r}, expected {_FORMAT_VERSION}")
        try:
            weights = tuple(np.asarray(w, dtype=np.float64) for w in data["weights"])
            biases = tuple(np.asarray(b, dtype=np.float64) for b in data["biases"])
            result = cls(
                weights=weights,
                biases=biases,
                activations=tuple(data["activations"]),
                input_min=np.asarray(data["input_min"], dtype=np.float64),
                input_max=np.asarray(data["input_max"], dtype=np.float64),
                output_min=data["output_min"],
                output_max=data["output_max"],
            )
        except KeyError as exc:
            raise MlpError(f"MLP dictionary lacks key {exc}") from exc
        except (TypeError, ValueError) as exc:
            if isinstance(exc, MlpError):
                raise
            raise MlpError(f"MLP dictionary has malformed content: {exc}") from exc
        if "hidden" in data and tuple(data["hidden"]) != result.hidden:
            raise MlpError(
                f"MLP dictionary says hidden={tuple(data['hidden'])} but its weights give "
                f"{result.hidden}"
            )
        return result


def linear_law(gains: ArrayLike) -> MlpWeights:
    """A linear control law ``u = gains . phi`` as a one-layer MLP with identity normalisation.

    This is how the LQR and PID baselines go through the same ONNX export and policy wrapper
    as the networks.
    """
    w = np.asarray(gains, dtype=np.float64).ravel()
    n = w.size
    return MlpWeights(
        weights=(w.reshape(1, n),),
        biases=(np.zeros(1),),
        activations=("linear",),
        input_min=-np.ones(n),
        input_max=np.ones(n),
        output_min=-1.0,
        output_max=1.0,
    )


def mlp_architecture(hidden: Sequence[int]) -> dict[str, Any]:
    """The sidecar's ``architecture`` of a logsig MLP with a linear output.

    Parameters
    ----------
    hidden
        Hidden-layer sizes.
    """
    return {
        "type": "mlp",
        "hidden": list(hidden),
        "activations": ["logsig"] * len(hidden) + ["purelin"],
        "normalisation": "mapminmax [-1, 1] on inputs and output, inside the ONNX graph",
    }
