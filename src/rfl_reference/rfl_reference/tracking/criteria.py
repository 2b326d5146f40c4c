"""What a run must reach: the paper's acceptance criteria and the bench's nominal goal.

Both are defined once here and read by the metrics, training, the campaign, robustness and the
reports. docs/metrics.md defines every quantity.
"""

from __future__ import annotations

__all__ = ["ACCEPTANCE", "GOAL"]

#: Acceptance thresholds of the paper, eq. (15)-(17), all strict: ``|e_ss| < 2 deg``,
#: ``t_s(+-2 %) < 6 s``, ``|alpha|peak < 0.15 rad ~ 8.6 deg``.
ACCEPTANCE: dict[str, float] = {"ess_deg": 2.0, "settling_time_s": 6.0, "alpha_peak_deg": 8.6}

#: The goal of the best neural controller on every plateau of every scenario: settling (+-2 %)
#: within ``settling_time_s``, overshoot at most ``overshoot_pct``, ``|e_ss|`` at most
#: ``ess_deg``, ``|alpha|peak`` below ``alpha_peak_deg``, and IAE at most ``iae_ratio_to_lqr``
#: times the shipped LQR's on the same scenario.
GOAL: dict[str, float] = {
    "settling_time_s": 2.0,
    "overshoot_pct": 2.0,
    "ess_deg": 0.2,
    "alpha_peak_deg": 8.6,
    "iae_ratio_to_lqr": 1.3,
}
