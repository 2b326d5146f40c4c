"""The physical limits and the nominal sample period of the rotary flexible link, defined once.

Every tool that needs the amplifier limit, the tip-deflection bound or the bench's sample period
imports it from here; plant profiles, model files and ROS parameters may change them per run.
"""

from __future__ import annotations

__all__ = ["ALPHA_LIMIT_RAD", "COMMAND_SANITY_V", "NOMINAL_DT_S", "SATURATION_V"]

#: The amplifier's output limit, V: commands are saturated to [-SATURATION_V, SATURATION_V].
SATURATION_V = 10.0
#: Sanity bound of a command, V: a hundred times the amplifier's limit. Controllers command
#: beyond the limit and the plant saturates them (the shipped LQR asks up to 162 V on a 30°
#: step); a command beyond this bound comes from a broken or hostile publisher. The plant
#: applies it saturated like any other and counts it apart from the saturated ones.
COMMAND_SANITY_V = 1000.0
#: Safety bound on the tip deflection |alpha|, rad (the paper's criterion, eq. 17).
ALPHA_LIMIT_RAD = 0.15
#: The bench's sample period (500 Hz), s: the shipped paper model's ``dt`` and the default
#: ``dt_s`` of the nodes that do not load the model (docs/conventions.md, Sample timing).
NOMINAL_DT_S = 0.002
