# SPDX-License-Identifier: BSD-3-Clause
r"""Threshold rules on the collision-free norms of a recording.

The paper's rule, :math:`\sigma = f \max \|\tau_n\|` with the safety factor
:data:`~nullspace_collision.core.detector.PAPER_SAFETY_FACTOR` (Okabe and Honda 2026, §4),
beside a quantile rule, :math:`f` times a high quantile of :math:`\|\tau_n\|`, which one
outlier does not move. ``calibrate``, ``analyze`` and ``demo`` all take their thresholds from
:func:`calibration_from_norms`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from .core.detector import PAPER_SAFETY_FACTOR
from .core.runs import true_runs
from .exceptions import InvalidValue

__all__ = ['Calibration', 'calibration_from_norms']


@dataclass(frozen=True)
class Calibration:
    """Both threshold rules on one collision-free recording.

    Attributes:
        samples: samples used.
        excluded: samples left out (ground-truth collisions in the bag).
        duration: time covered [s].
        max_norm: ``max ||tau_n||`` [N·m].
        max_time: when it occurred [s after the first sample].
        quantile: the quantile level [-] (0.999).
        quantile_norm: that quantile of ``||tau_n||`` [N·m].
        factor: the safety factor [-] (the paper's, :data:`PAPER_SAFETY_FACTOR`).
        paper_threshold: ``factor * max_norm`` [N·m].
        quantile_threshold: ``factor * quantile_norm`` [N·m].
        above_paper: samples above the paper threshold (0 by construction).
        above_quantile: samples above the quantile threshold.
        longest_run_quantile: longest run of consecutive samples above it.
        mean_norm: mean ``||tau_n||`` [N·m].
        max_gain: largest projector gain seen [-] (set ``gain_limit`` about here).
    """

    samples: int
    excluded: int
    duration: float
    max_norm: float
    max_time: float
    quantile: float
    quantile_norm: float
    factor: float
    paper_threshold: float
    quantile_threshold: float
    above_paper: int
    above_quantile: int
    longest_run_quantile: int
    mean_norm: float
    max_gain: float

    def threshold(self, rule: str) -> float:
        """Return the threshold of ``rule`` (``'paper'`` or ``'quantile'``) [N·m]."""
        if rule == 'paper':
            return self.paper_threshold
        if rule == 'quantile':
            return self.quantile_threshold
        raise InvalidValue('rule', repr(rule), "'paper' or 'quantile'")


def calibration_from_norms(t: Any, norms: Any, *, factor: float = PAPER_SAFETY_FACTOR,
                           quantile: float = 0.999, gain: Any | None = None,
                           excluded: int = 0) -> Calibration:
    """Return both threshold rules for the norms ``||tau_n||`` of a collision-free run.

    Args:
        t: sample times [s], (T,).
        norms: ``||tau_n||`` [N·m], (T,).
        factor: safety factor (> 1 keeps a margin above the calibration data).
        quantile: quantile level in (0.5, 1).
        gain: projector gains [-], (T,), or None.
        excluded: samples the caller left out.

    Raises:
        InvalidValue: a factor below 1, a quantile outside (0.5, 1), or no samples.
    """
    if not (math.isfinite(factor) and factor >= 1.0):
        raise InvalidValue('--factor', factor, 'a number >= 1')
    if not (0.5 < quantile < 1.0):
        raise InvalidValue('--quantile', quantile, 'a level in (0.5, 1), e.g. 0.999')
    values = np.asarray(norms, dtype=float).reshape(-1)
    times = np.asarray(t, dtype=float).reshape(-1)
    if values.size == 0:
        raise InvalidValue('bag', 'no collision-free samples', 'a collision-free recording')
    k = int(np.argmax(values))
    peak = float(values[k])
    q_norm = float(np.quantile(values, quantile))
    paper, by_quantile = factor * peak, factor * q_norm
    above_q = values > by_quantile
    runs = true_runs(above_q)
    longest = int(np.max(runs[:, 1] - runs[:, 0], initial=0))
    return Calibration(
        samples=int(values.size), excluded=int(excluded),
        duration=float(times[-1] - times[0]) if times.size > 1 else 0.0,
        max_norm=peak, max_time=float(times[k] - times[0]), quantile=float(quantile),
        quantile_norm=q_norm, factor=float(factor), paper_threshold=paper,
        quantile_threshold=by_quantile, above_paper=int(np.count_nonzero(values > paper)),
        above_quantile=int(np.count_nonzero(above_q)), longest_run_quantile=longest,
        mean_norm=float(values.mean()),
        max_gain=float(np.max(gain)) if gain is not None and np.size(gain) else math.nan)
