# SPDX-License-Identifier: BSD-3-Clause
"""Runs of True in a boolean series: detection events, collision phases, motion segments.

One function, :func:`true_runs`, shared by the identification (motion segments), the offline
analysis (detection events and ground-truth collisions), the calibration (the longest run above
a threshold) and the demo.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ['true_runs']


def true_runs(mask: ArrayLike) -> NDArray[np.int64]:
    """Return the runs of True in a 1-D mask as rows ``[start, stop)`` of sample indices.

    Args:
        mask: the series, (T,) (anything :func:`numpy.asarray` turns into booleans).

    Returns:
        (k, 2) int64, one row per run, in order; ``stop - start`` is the run's length and
        ``runs[1:, 0] > runs[:-1, 1]`` (runs are separated by at least one False).
    """
    values = np.asarray(mask, dtype=bool).reshape(-1)
    padded = np.concatenate([[False], values, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return np.asarray(edges.reshape(-1, 2), dtype=np.int64)
