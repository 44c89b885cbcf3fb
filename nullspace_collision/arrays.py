# SPDX-License-Identifier: BSD-3-Clause
"""The array types the package's signatures name: one definition instead of one per module."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ['BoolArray', 'FloatArray', 'IntArray']

#: A float64 array (positions, torques, norms...).
FloatArray = NDArray[np.float64]
#: A boolean array (masks, decisions).
BoolArray = NDArray[np.bool_]
#: An int64 array (stamps in nanoseconds, sample indices).
IntArray = NDArray[np.int64]
