# SPDX-License-Identifier: BSD-3-Clause
r"""The methods users have today, on the same inputs and compensation as the null-space detector.

* **Direct residual** (current / torque monitoring): flag when :math:`|\tau_{ext,i}| >
  \sigma_i` on any joint.
* **Generalized momentum observer** (De Luca and Mattone, 2003): the residual ``r`` of
  :class:`~nullspace_collision.core.dynamics.MomentumObserver` (the one the detector projects
  with ``dynamics: momentum_observer``), thresholded per joint.

Both flag per joint against thresholds calibrated like ours: ``factor * max |r_i|`` over a
collision-free run. Neither can tell a terminal-link collision from the tool force: that is
the comparison the benchmarks make.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import FloatArray
from ..exceptions import DimensionMismatch, InvalidValue
from .detector import PAPER_SAFETY_FACTOR
from .dynamics import MomentumObserver

__all__ = [
    'MomentumObserver',  # re-exported: the baseline thresholds its residual per joint
    'ResidualThresholdDetector',
    'calibrate_joint_thresholds',
]



def calibrate_joint_thresholds(residuals: ArrayLike,
                               factor: float = PAPER_SAFETY_FACTOR) -> FloatArray:
    """Return per-joint thresholds ``factor * max_t |r_i(t)|`` from a collision-free run.

    Args:
        residuals: residual torques [N·m], shape (N, n).
        factor: safety factor (default: the one the paper uses for its own threshold).

    Raises:
        InvalidValue: ``factor`` not positive, or the residuals are empty or non-finite.
    """
    r = np.asarray(residuals, dtype=float)
    if r.ndim != 2 or r.shape[0] == 0:
        raise DimensionMismatch('residuals', '(N, n) with N >= 1', r.shape)
    if not np.all(np.isfinite(r)):
        raise InvalidValue('residuals', 'a non-finite value', 'finite torques')
    if not factor > 0.0:
        raise InvalidValue('factor', factor, 'a positive number')
    return factor * np.max(np.abs(r), axis=0)


class ResidualThresholdDetector:
    """Flags a sample when any joint's residual exceeds that joint's threshold.

    Args:
        thresholds: per-joint thresholds [N·m], shape (n,), positive.
    """

    def __init__(self, thresholds: ArrayLike) -> None:
        sigma = np.array(thresholds, dtype=float).reshape(-1)
        if sigma.size == 0 or not np.all(np.isfinite(sigma)) or np.any(sigma <= 0.0):
            raise InvalidValue('thresholds', sigma.tolist(), 'positive finite torques [N·m]')
        sigma.setflags(write=False)
        self.thresholds = sigma

    def decide(self, residual: ArrayLike) -> NDArray[np.bool_]:
        """Return the collision flag for one residual (n,) or a batch (..., n)."""
        r = np.asarray(residual, dtype=float)
        if r.shape[-1:] != self.thresholds.shape:
            raise DimensionMismatch('residual', f'(..., {self.thresholds.size})', r.shape)
        return np.any(np.abs(r) > self.thresholds, axis=-1)
