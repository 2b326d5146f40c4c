"""The text summary of an identification's intervals (``rfl identify``)."""

from __future__ import annotations

from rfl_msgs_tools.analysis.identification import IdentificationResult
from rfl_msgs_tools.analysis.identification.uncertainty import Interval

__all__ = ["uncertainty_lines"]


def _iv(q: Interval, digits: int = 5) -> str:
    unit = "" if q.unit == "-" else f" {q.unit}"
    return f"{q.value:.{digits}g}{unit} [{q.low:.{digits}g}, {q.high:.{digits}g}]"


def uncertainty_lines(result: IdentificationResult) -> list[str]:
    """Lines of text: the selected order's intervals, poles, fit and the residuals' whiteness.

    Empty when the selected order has no uncertainty.
    """
    unc = result.selected.uncertainty
    if unc is None:
        return []
    q = unc.quantities
    pct = f"{100 * unc.confidence:g} %"
    lines = [f"order {result.selected_order}, {pct} intervals (output-error covariance, "
             "delta method):"]
    if "flex_natural_frequency_hz" in q:
        lines.append(f"  flexible mode   f_n {_iv(q['flex_natural_frequency_hz'])} "
                     f"(w_n {_iv(q['flex_natural_frequency_rad_s'])}), "
                     f"damping ratio {_iv(q['flex_damping_ratio'], 4)}")
    if "motor_pole_rad_s" in q:
        lines.append(f"  motor           pole {_iv(q['motor_pole_rad_s'])}, time constant "
                     f"{_iv(q['motor_time_constant_s'], 4)}")
    if "slow_pole_rad_s" in q:
        lines.append(f"  rigid body      pole {_iv(q['slow_pole_rad_s'])}, motor velocity "
                     f"gain {_iv(q['motor_velocity_gain_deg_s_per_v'])}")
    lines.append(f"  DC gain         theta {_iv(q['dc_gain_theta_deg_per_v'])}, "
                 f"alpha {_iv(q['dc_gain_alpha_deg_per_v'], 4)}")
    poles = []
    for kind, name in zip(unc.structure, [n for n in unc.names if not n.startswith("C_")
                                          and not n.startswith("omega")]):
        if kind == "real":
            poles.append(_iv(q[name], 5))
        else:
            i = name.removeprefix("sigma")
            poles.append(f"{_iv(q[f'sigma{i}'], 5)} +- j {_iv(q[f'omega{i}'], 5)}")
    lines.append("  poles           " + "; ".join(poles))
    fit = unc.fit_free_run_pct
    lines.append(f"  free-run fit    theta {_iv(fit['theta'])}, alpha {_iv(fit['alpha'])}")
    ratio = max(float(r) for r in unc.naive_std_ratio)
    rho = ", ".join(f"{k} {v:.3f}" for k, v in unc.autocorrelation_lag1.items())
    lines.append(f"  residuals       lag-1 autocorrelation {rho}; white after {unc.white_lag} "
                 f"samples; Newey-West lag {unc.lag}; sandwich / naive std up to {ratio:.2f}")
    return lines
