"""The regressor window: which delayed (or previewed) signals a controller sees, in what order.

One implementation serves the controller node, the offline closed-loop simulator and training.

Signals and units (the paper's; docs/conventions.md, Regressor and Units): ``theta``,
``alpha`` (deg), ``theta_dot``, ``alpha_dot`` (deg/s), ``u`` (V), ``theta_ref`` (deg), and
``e_int`` (deg·s, the running sum ``Σ (theta_ref - theta) · dt`` up to and including sample k,
for controllers with integral action). A term ``(signal, delay)`` is the signal's value at
sample ``k - delay``; a negative delay is a preview and is allowed for ``theta_ref`` only. The
voltage ``u(k)`` is what the controller computes, so ``u`` terms need ``delay >= 1``.

At sample k the window receives the measurement of sample k, the voltage applied over the
previous sample ``u(k-1)`` and the reference ``theta_ref(k .. k + max_lead)``. Before enough
history exists the oldest available value is repeated (the plant starts at rest).

The paper's regressor, eq. (13) with ``theta(k)`` replaced by ``theta_ref(k)`` in closed loop,
is :data:`PAPER_REGRESSOR`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_plant_sim.common.bounds import (
    MAX_DELAY_SAMPLES,
    MAX_PREVIEW_SAMPLES,
    MAX_REGRESSOR_TERMS,
)
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.wire import QOS_DEPTH

__all__ = [
    "CURRENT_STATE_TERMS",
    "MEASURED_SIGNALS",
    "PAPER_REGRESSOR",
    "SIGNALS",
    "SIGNAL_UNITS",
    "RegressorError",
    "RegressorSpec",
    "RegressorWindow",
    "BatchRegressorWindow",
    "Term",
    "build_regressor_matrix",
]

FloatArray = NDArray[np.float64]

SIGNAL_UNITS: dict[str, str] = {
    "theta": "deg",
    "alpha": "deg",
    "theta_dot": "deg/s",
    "alpha_dot": "deg/s",
    "u": "V",
    "theta_ref": "deg",
    "e_int": "deg*s",
}
SIGNALS = tuple(SIGNAL_UNITS)
MEASURED_SIGNALS = ("theta", "alpha", "theta_dot", "alpha_dot")
#: The current measurement and the last applied voltage, as ``signal@delay`` terms: what the
#: preview and closed-loop trained controllers see besides the reference.
CURRENT_STATE_TERMS = ("theta@0", "alpha@0", "theta_dot@0", "alpha_dot@0", "u@1")


class RegressorError(RflError):
    """A regressor specification or its input data is invalid."""


@dataclass(frozen=True)
class Term:
    """One regressor entry: ``signal`` at sample ``k - delay``."""

    signal: str
    delay: int

    def __post_init__(self) -> None:
        if self.signal not in SIGNAL_UNITS:
            raise RegressorError(f"unknown signal {self.signal!r}; known: {', '.join(SIGNALS)}")
        if isinstance(self.delay, bool) or not isinstance(self.delay, int):
            raise RegressorError(f"delay of {self.signal} must be an integer, got {self.delay!r}")
        if self.delay < 0 and self.signal != "theta_ref":
            raise RegressorError(f"only theta_ref may be previewed, got {self.signal}@{self.delay}")
        if self.signal == "u" and self.delay < 1:
            raise RegressorError(f"u needs delay >= 1 (u(k) is the output), got {self.delay}")
        if self.delay > MAX_DELAY_SAMPLES:
            raise RegressorError(
                f"{self.signal}@{self.delay}: a delay of {self.delay} samples is beyond the "
                f"limit of {MAX_DELAY_SAMPLES} (docs/conventions.md, Limits)"
            )
        if -self.delay > MAX_PREVIEW_SAMPLES:
            raise RegressorError(
                f"{self.signal}@{self.delay}: a preview of {-self.delay} samples is beyond the "
                f"limit of {MAX_PREVIEW_SAMPLES}, half the reference queue of {QOS_DEPTH} "
                "samples (docs/conventions.md, Limits)"
            )

    @property
    def label(self) -> str:
        """``theta(k-1)``-style name."""
        if self.delay == 0:
            return f"{self.signal}(k)"
        sign = "-" if self.delay > 0 else "+"
        return f"{self.signal}(k{sign}{abs(self.delay)})"


@dataclass(frozen=True)
class RegressorSpec:
    """An ordered tuple of terms; its JSON form lives in the controller's sidecar."""

    terms: tuple[Term, ...]

    def __post_init__(self) -> None:
        if not self.terms:
            raise RegressorError("a regressor needs at least one term")
        if len(self.terms) > MAX_REGRESSOR_TERMS:
            raise RegressorError(
                f"a regressor of {len(self.terms)} terms is beyond the limit of "
                f"{MAX_REGRESSOR_TERMS}"
            )

    def __len__(self) -> int:
        return len(self.terms)

    @property
    def max_lead(self) -> int:
        """How many samples of reference preview the window needs (0 without preview)."""
        return max([0] + [-t.delay for t in self.terms if t.signal == "theta_ref"])

    @property
    def max_lag(self) -> int:
        """The oldest sample any term reaches back to."""
        return max([0] + [t.delay for t in self.terms])

    @property
    def labels(self) -> list[str]:
        """Human-readable names of the terms, in order."""
        return [t.label for t in self.terms]

    def to_dict(self) -> dict[str, Any]:
        """Sidecar form: ``{"terms": [{"signal", "delay", "unit"}, ...], "length": L}``."""
        return {
            "terms": [
                {"signal": t.signal, "delay": t.delay, "unit": SIGNAL_UNITS[t.signal]}
                for t in self.terms
            ],
            "length": len(self.terms),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RegressorSpec:
        """Inverse of :meth:`to_dict`; checks units and the declared length."""
        raw_terms = data.get("terms") if isinstance(data, Mapping) else None
        if not isinstance(raw_terms, list):
            raise RegressorError("regressor needs a 'terms' list")
        if len(raw_terms) > MAX_REGRESSOR_TERMS:
            raise RegressorError(
                f"regressor lists {len(raw_terms)} terms, beyond the limit of "
                f"{MAX_REGRESSOR_TERMS}"
            )
        terms = []
        for i, raw in enumerate(raw_terms):
            if not isinstance(raw, Mapping) or "signal" not in raw or "delay" not in raw:
                raise RegressorError(f"regressor.terms[{i}] needs 'signal' and 'delay'")
            term = Term(str(raw["signal"]), raw["delay"])
            unit = raw.get("unit", SIGNAL_UNITS[term.signal])
            if unit != SIGNAL_UNITS[term.signal]:
                raise RegressorError(
                    f"regressor.terms[{i}]: {term.signal} must be in "
                    f"{SIGNAL_UNITS[term.signal]}, got {unit!r}"
                )
            terms.append(term)
        spec = cls(tuple(terms))
        if "length" in data and data["length"] != len(spec):
            raise RegressorError(
                f"regressor declares length {data['length']} but lists {len(spec)} terms"
            )
        return spec

    @classmethod
    def parse(cls, text: Sequence[str]) -> RegressorSpec:
        """Build from ``"signal@delay"`` strings, e.g. ``["theta_ref@-50", "theta@0", "u@1"]``."""
        terms = []
        for item in text:
            name, _, delay = item.partition("@")
            try:
                terms.append(Term(name.strip(), int(delay or 0)))
            except ValueError as exc:
                raise RegressorError(f"bad regressor term {item!r}: {exc}") from exc
        return cls(tuple(terms))


PAPER_REGRESSOR = RegressorSpec.parse(
    [
        "theta_ref@0",  # theta(k) in training, theta_ref(k) in closed loop
        "theta@1",
        "theta@2",
        "alpha@1",
        "alpha@2",
        "theta_dot@1",
        "theta_dot@2",
        "alpha_dot@1",
        "u@1",
        "u@2",
        "u@3",
    ]
)


class BatchRegressorWindow:
    """Streaming regressor windows of P closed loops with one :class:`RegressorSpec`.

    Loop-last: one (rows, P) buffer holds, per signal, a ring of ``max_lag + 1`` ages, then the
    previewed reference values the spec uses; each row is one value of every loop, contiguous.
    A sample writes one slot of each ring (no history moves) and phi(k) of every loop is one
    gather of L rows, the row of term (signal, age) at slot ``(phase - age) % depth``. The
    ``u`` ring holds ``u(k-1-age)``. :meth:`push` adds a sample to every loop (or to those
    ``accept`` selects: the others keep their history as it was); :meth:`push_one` is the
    same for a batch of one loop, on scalars (the controller node's per-sample path).
    """

    def __init__(self, spec: RegressorSpec, dt_s: float, size: int = 1) -> None:
        if size < 1:
            raise RegressorError(f"a batch needs at least one loop, got {size}")
        self.spec = spec
        self.dt_s = float(dt_s)
        self.size = int(size)
        depth = spec.max_lag + 1
        self._depth = depth
        n_sig = len(SIGNALS)
        self._lead = spec.max_lead
        leads = {-term.delay for term in spec.terms if term.delay < 0}  # only theta_ref has one
        preview_at = sorted(leads)
        self._preview_at = np.array(preview_at, dtype=np.intp)
        width = n_sig * depth
        self._buf = np.zeros((width + len(preview_at), self.size))
        self._hist = self._buf[:width].reshape(n_sig, depth, self.size)
        self._preview = self._buf[width:]
        row = {s: i for i, s in enumerate(SIGNALS)}
        slot = {lead: width + i for i, lead in enumerate(preview_at)}

        def rows(phase: int) -> list[int]:  # the buffer row of every term at this phase
            out = []
            for term in spec.terms:
                if term.delay < 0:
                    out.append(slot[-term.delay])
                else:
                    age = term.delay - 1 if term.signal == "u" else term.delay
                    out.append(row[term.signal] * depth + (phase - age) % depth)
            return out

        self._gather = np.array([rows(phase) for phase in range(depth)], dtype=np.intp)
        # loop 0: the slot of age 0 of every signal by phase (push_one's writes), its column
        self._slots_one = [self._hist[:, phase, 0] for phase in range(depth)]
        self._column_one = self._buf[:, 0]
        self._e_int = np.zeros(self.size)
        self.counts = np.zeros(self.size, dtype=np.int64)
        self._phase = 0
        self._all_started = False  # every loop has had a sample
        self._current = np.zeros((n_sig, self.size))

    def reset(self) -> None:
        """Forget all history of every loop."""
        self._buf[:] = 0.0
        self._e_int[:] = 0.0
        self.counts[:] = 0
        self._phase = 0
        self._all_started = False

    def _check_preview(self, width: int) -> None:
        if width != self._lead + 1:
            raise RegressorError(
                f"reference preview needs {self._lead + 1} samples, got {width}"
            )

    def push_one(
        self,
        theta_deg: float,
        alpha_deg: float,
        theta_dot_deg_s: float,
        alpha_dot_deg_s: float,
        u_prev_v: float,
        reference_deg: Sequence[float] | FloatArray,
    ) -> None:
        """Add sample k to a batch of one loop; ``reference_deg`` is theta_ref(k .. k + lead)."""
        if self.size != 1:
            raise RegressorError(f"push_one fills a batch of one loop; this one has {self.size}")
        ref = np.asarray(reference_deg, dtype=np.float64).ravel()
        self._check_preview(ref.size)
        ref0 = float(ref[0])
        e_int = float(self._e_int[0]) + (ref0 - theta_deg) * self.dt_s
        self._e_int[0] = e_int
        phase = self._phase = (self._phase + 1) % self._depth
        # Order of SIGNALS: theta, alpha, theta_dot, alpha_dot, u, theta_ref, e_int.
        now = self._slots_one[phase]
        now[0] = theta_deg
        now[1] = alpha_deg
        now[2] = theta_dot_deg_s
        now[3] = alpha_dot_deg_s
        now[4] = u_prev_v
        now[5] = ref0
        now[6] = e_int
        if self.counts[0] == 0:  # the first sample fills every age
            self._hist[:, :, 0] = now[:, None]
        if self._preview_at.size:
            self._preview[:, 0] = ref[self._preview_at]
        self.counts[0] += 1

    def push(
        self,
        y_deg: FloatArray,
        ydot_deg_s: FloatArray,
        u_prev_v: FloatArray,
        reference_deg: FloatArray,
        accept: NDArray[np.bool_] | None = None,
    ) -> None:
        """Add sample k to the loops where ``accept`` holds (all when None).

        Parameters
        ----------
        y_deg, ydot_deg_s
            (P, 2): theta and alpha, deg; their rates, deg/s.
        u_prev_v
            (P,): the voltage applied over the previous sample, V.
        reference_deg
            (P, max_lead + 1): ``theta_ref(k) .. theta_ref(k + max_lead)``, deg.
        accept
            (P,) bool: the loops whose sample enters the window.
        """
        ref = np.asarray(reference_deg, dtype=np.float64)
        if ref.ndim != 2 or ref.shape[0] != self.size:
            raise RegressorError(
                f"reference preview needs shape ({self.size}, {self._lead + 1}), got {ref.shape}"
            )
        self._check_preview(ref.shape[1])
        every = accept is None or bool(np.all(accept))
        e_int = self._e_int + (ref[:, 0] - y_deg[:, 0]) * self.dt_s
        phase = self._phase = (self._phase + 1) % self._depth
        if every and self._all_started:  # the common case: the sample straight into its slot
            self._e_int = e_int
            self._write(self._hist[:, phase], y_deg, ydot_deg_s, u_prev_v, ref, e_int)
            self._push_preview(ref, slice(None))
            self.counts += 1
            return
        take = np.ones(self.size, dtype=bool) if every else np.asarray(accept, dtype=bool)
        self._e_int = np.where(take, e_int, self._e_int)
        current = self._current
        self._write(current, y_deg, ydot_deg_s, u_prev_v, ref, self._e_int)
        hist = self._hist
        first = take & (self.counts == 0)
        later = take & (self.counts > 0)
        hist[:, phase, later] = current[:, later]
        hist[:, :, first] = current[:, None, first]
        if not every:  # the ages of a skipped loop stay: its ring turns with the phase
            hist[:, :, ~take] = np.roll(hist[:, :, ~take], 1, axis=1)
        self._push_preview(ref, take)
        self.counts[take] += 1
        if not self._all_started:
            self._all_started = bool(np.all(self.counts > 0))

    @staticmethod
    def _write(rows: FloatArray, y_deg: FloatArray, ydot_deg_s: FloatArray,
               u_prev_v: FloatArray, ref: FloatArray, e_int: FloatArray) -> None:
        """The (signals, P) values of one sample into ``rows``, in the order of SIGNALS."""
        rows[0:2] = y_deg.T
        rows[2:4] = ydot_deg_s.T
        rows[4] = u_prev_v
        rows[5] = ref[:, 0]
        rows[6] = e_int

    def _push_preview(self, ref: FloatArray, take: slice | NDArray[np.bool_]) -> None:
        """The previewed reference values of the loops ``take`` selects."""
        if not self._preview_at.size:
            return
        if isinstance(take, slice) and ref.strides[0] == 0:  # one reference for every loop
            self._preview[:] = ref[0, self._preview_at][:, None]
        else:
            self._preview[:, take] = ref[take][:, self._preview_at].T

    def vectors(self) -> FloatArray:
        """phi(k) of every loop, (P, L), in the spec's order and units: the transpose of a
        C-ordered (L, P) block.
        """
        return self._buf[self._gather[self._phase]].T

    def vector_one(self) -> FloatArray:
        """phi(k) of the first loop, (L,) (the one loop of :meth:`push_one`)."""
        return self._column_one[self._gather[self._phase]]


class RegressorWindow:
    """The regressor window of one closed loop: a :class:`BatchRegressorWindow` of one loop.

    Call :meth:`push` once per sample with the measurement of sample k, ``u(k-1)`` and the
    reference preview ``theta_ref(k .. k + max_lead)``; :meth:`vector` then returns phi(k).
    """

    def __init__(self, spec: RegressorSpec, dt_s: float) -> None:
        self.spec = spec
        self.dt_s = float(dt_s)
        self._batch = BatchRegressorWindow(spec, dt_s, 1)
        self.push = self._batch.push_one

    @property
    def samples_seen(self) -> int:
        """How many samples have been pushed."""
        return int(self._batch.counts[0])

    def reset(self) -> None:
        """Forget all history."""
        self._batch.reset()

    def vector(self) -> FloatArray:
        """phi(k), in the spec's order and units."""
        if self._batch.counts[0] == 0:
            raise RegressorError("the window is empty: push a sample first")
        return self._batch.vector_one()


def build_regressor_matrix(
    spec: RegressorSpec, signals: Mapping[str, FloatArray], dt_s: float
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Batch form of :class:`RegressorWindow` over whole records, for training.

    Parameters
    ----------
    signals
        Arrays of equal length N at samples 0..N-1: ``theta``, ``alpha``, ``theta_dot``,
        ``alpha_dot`` (deg, deg/s), ``u`` (V, the voltage applied over sample k), and
        ``theta_ref`` (deg; for inverse-model training the plant's own theta). ``e_int`` is
        computed from theta_ref and theta when a term needs it.

    Returns
    -------
    X
        (M, L) regressors for the samples k with full history and preview.
    target
        (M,) ``u(k)`` for those samples, V.
    k
        (M,) their sample indices.
    """
    needed = {t.signal for t in spec.terms} | {"u"}
    if "e_int" in needed:
        needed |= {"theta", "theta_ref"}
    missing = sorted(s for s in needed - {"e_int"} if s not in signals)
    if missing:
        raise RegressorError(f"missing signals for the regressor: {', '.join(missing)}")
    arrays = {s: np.asarray(signals[s], dtype=np.float64).ravel() for s in needed - {"e_int"}}
    lengths = {a.size for a in arrays.values()}
    if len(lengths) != 1:
        sizes = {s: a.size for s, a in arrays.items()}
        raise RegressorError(f"signals differ in length: {sizes}")
    n = lengths.pop()
    for name, arr in arrays.items():
        if not np.all(np.isfinite(arr)):
            raise RegressorError(f"signal {name} holds non-finite values")
    if "e_int" in needed:
        arrays["e_int"] = np.cumsum((arrays["theta_ref"] - arrays["theta"]) * dt_s)
    k = np.arange(spec.max_lag, n - spec.max_lead, dtype=np.int64)
    if k.size == 0:
        raise RegressorError(
            f"{n} samples are too few for lag {spec.max_lag} and lead {spec.max_lead}"
        )
    X = np.column_stack([arrays[t.signal][k - t.delay] for t in spec.terms])
    return X, arrays["u"][k], k
