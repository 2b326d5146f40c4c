"""The physical limits of the rotary flexible link, defined once.

Every tool that needs the amplifier limit or the tip-deflection bound imports it from here;
plant profiles and ROS parameters may lower or change them per run.
"""

from __future__ import annotations

__all__ = ["ALPHA_LIMIT_RAD", "SATURATION_V"]

#: The amplifier's output limit, V: commands are saturated to [-SATURATION_V, SATURATION_V].
SATURATION_V = 10.0
#: Safety bound on the tip deflection |alpha|, rad (the paper's criterion, eq. 17).
ALPHA_LIMIT_RAD = 0.15
