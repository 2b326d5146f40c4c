"""The results of an identification: one :class:`OrderResult` per order, and the selection."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rfl_msgs_tools.analysis.identification.shapes import N_OUT, ComplexArray, FloatArray
from rfl_msgs_tools.analysis.identification.subspace import DEFAULT_HORIZON
from rfl_msgs_tools.analysis.identification.uncertainty import ModelUncertainty
from rfl_plant_sim.common.numeric import finite_or_none
from rfl_plant_sim.plant.model import PlantModel

__all__ = ["IdentificationResult", "OrderResult", "readonly"]


def readonly(a: NDArray[Any]) -> NDArray[Any]:
    """A read-only copy of ``a``."""
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class OrderResult:
    """The identified model of one order and its figures of merit.

    Attributes
    ----------
    n : int
        Model order (state dimension).
    fit_free_run_pct, fit_one_step_pct : dict
        ``{'theta': %, 'alpha': %}`` validation fits of the free-run simulation and of the
        one-step-ahead innovation predictor.
    mse : float
        ``trace(E^T E)/N`` of the free-run residual on the identification part, deg^2.
    fpe, aic, mdl : float
        Akaike's final prediction error (deg^4), AIC and MDL (dimensionless), from
        ``V = det(E^T E / N)`` on the identification part with ``d = n_params``.
    model : PlantModel
        Continuous-time model in real modal form (outputs deg, input V), with the record's ``dt``
        and discretisation.
    poles : ndarray of complex, shape (n,)
        Continuous-time poles, rad/s, sorted by real then imaginary part.
    dc_gain : ndarray, shape (2,)
        Steady-state output per volt ``-C A^-1 B``, deg/V (inf for a pole at 0).
    t_val : ndarray, shape (Nv,)
        Time of the validation samples from the record start, s.
    y_val, y_val_free_run, y_val_one_step : ndarray, shape (Nv, 2)
        Measured validation outputs, free-run simulation and one-step-ahead prediction, deg.
    n_params : int
        ``d``, free parameters of the model (``3 n``; the initial state is not counted).
    predictor_gain : ndarray, shape (n, 2)
        Innovation gain ``K`` of the one-step predictor, in the model's (modal, discrete) basis.
    seconds : float
        Wall time spent on this order, s.
    uncertainty : ModelUncertainty or None
        The covariance of the model's parameters and the confidence intervals it gives
        (:mod:`.uncertainty`); computed for the selected order only, None for the others.
    """

    n: int
    fit_free_run_pct: dict[str, float]
    fit_one_step_pct: dict[str, float]
    mse: float
    fpe: float
    aic: float
    mdl: float
    model: PlantModel
    poles: ComplexArray
    dc_gain: FloatArray
    t_val: FloatArray = field(repr=False)
    y_val: FloatArray = field(repr=False)
    y_val_free_run: FloatArray = field(repr=False)
    y_val_one_step: FloatArray = field(repr=False)
    n_params: int = 0
    predictor_gain: FloatArray = field(default_factory=lambda: np.zeros((0, N_OUT)), repr=False)
    seconds: float = 0.0
    uncertainty: ModelUncertainty | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no time series).

        Returns
        -------
        dict
            Keys ``n, fit_free_run_pct, fit_one_step_pct, mse, fpe, aic, mdl, model`` (``A, B, C,
            D, dt`` as nested lists), ``poles`` (``[[re, im], ...]``, rad/s) and ``dc_gain``
            (deg/V), and ``uncertainty`` (:meth:`ModelUncertainty.to_dict`, or None). Non-finite
            numbers become ``None``.
        """
        return {
            "n": int(self.n),
            "fit_free_run_pct": {k: finite_or_none(v) for k, v in self.fit_free_run_pct.items()},
            "fit_one_step_pct": {k: finite_or_none(v) for k, v in self.fit_one_step_pct.items()},
            "mse": finite_or_none(self.mse),
            "fpe": finite_or_none(self.fpe),
            "aic": finite_or_none(self.aic),
            "mdl": finite_or_none(self.mdl),
            "model": {
                "A": self.model.A.tolist(),
                "B": self.model.B.tolist(),
                "C": self.model.C.tolist(),
                "D": self.model.D.tolist(),
                "dt": float(self.model.dt),
            },
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "dc_gain": [finite_or_none(g) for g in self.dc_gain],
            "uncertainty": None if self.uncertainty is None else self.uncertainty.to_dict(),
        }


@dataclass(frozen=True)
class IdentificationResult:
    """Models of every order tried and the selected one.

    Attributes
    ----------
    orders : list of OrderResult
        One per order, in the order tried.
    selected_order : int
        The chosen order (see the package docstring for the rule).
    selection_reason : str
        Human-readable justification with the numbers.
    split : float
        Fraction of the samples used for identification (the first part).
    n_samples : int
        Samples in the record.
    dt : float
        Sample period, s.
    discretization : str
        ``'euler'`` or ``'zoh'``, the integrator the models assume.
    horizon : int
        Block rows (past and future) of the subspace step.
    n_identification, n_validation : int
        Samples in each part.
    singular_values : ndarray
        Singular values of the PO-MOESP block ``L32`` (scaled data), largest first: a gap after
        the n-th hints at order n.
    seconds : float
        Wall time of the whole identification, s.
    """

    orders: list[OrderResult]
    selected_order: int
    selection_reason: str
    split: float
    n_samples: int
    dt: float
    discretization: str
    horizon: int = DEFAULT_HORIZON
    n_identification: int = 0
    n_validation: int = 0
    singular_values: FloatArray = field(default_factory=lambda: np.zeros(0), repr=False)
    seconds: float = 0.0

    @property
    def selected(self) -> OrderResult:
        """The :class:`OrderResult` of the selected order."""
        return self.order(self.selected_order)

    def order(self, n: int) -> OrderResult:
        """The :class:`OrderResult` of order ``n`` (``KeyError`` if it was not tried)."""
        for res in self.orders:
            if res.n == n:
                return res
        raise KeyError(f"order {n} was not identified; tried {[r.n for r in self.orders]}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary without time series.

        Returns
        -------
        dict
            ``orders`` (each :meth:`OrderResult.to_dict`), ``selected_order``,
            ``selection_reason``, ``split``, ``n_samples``, ``dt``, ``discretization``,
            ``horizon``, ``n_identification``, ``n_validation``, ``singular_values`` and
            ``seconds``.
        """
        return {
            "orders": [res.to_dict() for res in self.orders],
            "selected_order": int(self.selected_order),
            "selection_reason": self.selection_reason,
            "split": float(self.split),
            "n_samples": int(self.n_samples),
            "dt": float(self.dt),
            "discretization": self.discretization,
            "horizon": int(self.horizon),
            "n_identification": int(self.n_identification),
            "n_validation": int(self.n_validation),
            "singular_values": [float(v) for v in self.singular_values],
            "seconds": float(self.seconds),
        }
