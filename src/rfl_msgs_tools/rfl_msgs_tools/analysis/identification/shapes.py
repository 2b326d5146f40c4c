"""The shape of the identified system: one input (V), two outputs (theta, alpha in deg)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["N_IN", "N_OUT", "OUTPUT_NAMES", "ComplexArray", "FloatArray"]

#: Names of the outputs, in the column order of ``y``.
OUTPUT_NAMES = ("theta", "alpha")
#: Number of inputs (the voltage).
N_IN = 1
#: Number of outputs.
N_OUT = len(OUTPUT_NAMES)

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
