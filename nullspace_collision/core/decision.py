# SPDX-License-Identifier: BSD-3-Clause
"""The decision on a statistic: threshold, debounce and latch, per sample or for a batch.

:class:`CollisionDetector` is the last stage of the
:class:`~nullspace_collision.core.detector.DetectionPipeline` (which re-exports it), and the
domains of its settings are declared here once.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike

from ..arrays import BoolArray
from ..exceptions import DimensionMismatch, InvalidValue
from ..values import NumberRange

__all__ = [
    'DEBOUNCE_RANGE',
    'GAIN_LIMIT_RANGE',
    'MAX_DEBOUNCE',
    'THRESHOLD_RANGE',
    'CollisionDetector',
    'DetectorState',
]

#: Largest ``debounce_samples`` accepted (10 s at 1 kHz).
MAX_DEBOUNCE = 10_000

#: The domains of the detector's settings, declared here once: the configuration's parameters
#: (:data:`nullspace_collision.config.PARAMETERS`) take theirs from these.
#: ``threshold`` sigma: positive and finite, with no upper cap (a calibration near a
#: singularity or of another statistic may need any value) [N·m, or - for a whitened one].
THRESHOLD_RANGE = NumberRange(low=0.0, low_open=True, unit='N·m')
#: ``debounce_samples``: consecutive samples above the threshold before a flag.
DEBOUNCE_RANGE = NumberRange(low=1, high=MAX_DEBOUNCE, integer=True)
#: ``gain_limit`` [-]: a projector's gain is at least 1.
GAIN_LIMIT_RANGE = NumberRange(low=1.0, high=1.0e6)


def _check_threshold(value: float) -> float:
    return THRESHOLD_RANGE.check('threshold', value)


def _check_debounce(value: int) -> int:
    return int(DEBOUNCE_RANGE.check('debounce_samples', value))


def _check_latch(value: bool) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidValue('latch', repr(value), 'true or false')
    return bool(value)


def _check_gain_limit(value: float) -> float:
    return GAIN_LIMIT_RANGE.check('gain_limit', value)


@dataclass(frozen=True)
class DetectorState:
    """A snapshot of :class:`CollisionDetector`'s state.

    Attributes:
        count: consecutive samples above the threshold, up to and including the last one.
        latched: whether a latched collision is being held (only with ``latch``).
        collision: the last decision.
        samples: samples seen since construction or the last :meth:`CollisionDetector.reset`.
    """

    count: int
    latched: bool
    collision: bool
    samples: int


class CollisionDetector:
    r"""The decision: ``||tau_n|| > sigma`` for ``debounce_samples`` samples in a row.

    With ``latch`` the decision stays true, once reached, until :meth:`reset`. The same
    decision is available per sample (:meth:`update`) and for a batch (:meth:`run`); a batch
    continues from the current state, so ``run(a); run(b)`` equals ``run(a + b)`` equals
    ``update`` over every sample.

    Args:
        threshold: ``sigma`` [N·m], > 0 (the paper sets :data:`PAPER_SAFETY_FACTOR`
            ``max ||tau_n||`` of a collision-free run).
        debounce_samples: ``k >= 1``; a collision is flagged once ``k`` consecutive samples
            are above the threshold (1: on the first one).
        latch: hold a flagged collision until :meth:`reset`.

    Raises:
        InvalidValue: a parameter out of its domain.
    """

    def __init__(self, threshold: float, debounce_samples: int = 1, latch: bool = False) -> None:
        self._threshold = _check_threshold(threshold)
        self._debounce = _check_debounce(debounce_samples)
        self._latch = _check_latch(latch)
        self._count = 0
        self._latched = False
        self._collision = False
        self._samples = 0

    # -- parameters (change live, validated) ---------------------------------------------
    @property
    def threshold(self) -> float:
        """The threshold ``sigma`` [N·m]."""
        return self._threshold

    @threshold.setter
    def threshold(self, value: float) -> None:
        self._threshold = _check_threshold(value)

    @property
    def debounce_samples(self) -> int:
        """Consecutive samples above the threshold needed to flag a collision."""
        return self._debounce

    @debounce_samples.setter
    def debounce_samples(self, value: int) -> None:
        self._debounce = _check_debounce(value)

    @property
    def latch(self) -> bool:
        """Whether a flagged collision is held until :meth:`reset`.

        Turning the latch off releases a held collision (the next sample decides alone).
        """
        return self._latch

    @latch.setter
    def latch(self, value: bool) -> None:
        self._latch = _check_latch(value)
        if not self._latch:
            self._latched = False

    # -- state -----------------------------------------------------------------------------
    @property
    def state(self) -> DetectorState:
        """The current state (a snapshot)."""
        return DetectorState(self._count, self._latched, self._collision, self._samples)

    @property
    def collision(self) -> bool:
        """The last decision."""
        return self._collision

    def reset(self) -> None:
        """Forget the history: no count, no latched collision, no collision."""
        self._count = 0
        self._latched = False
        self._collision = False
        self._samples = 0

    # -- decisions -------------------------------------------------------------------------
    def update(self, norm: float, scale: float = 1.0, extra: bool = False) -> bool:
        """Decide on one sample.

        Args:
            norm: ``||tau_n||`` [N·m], finite and >= 0.
            scale: factor >= 1 on the threshold for this sample (the conditioning guard's
                ``max(1, gain / gain_limit)``); may be ``inf``.
            extra: another channel found this sample above its limit (it counts as above).

        Returns:
            Whether a collision is flagged after this sample.

        Raises:
            InvalidValue: ``norm`` is negative or not finite, or ``scale`` is below 1 or NaN.
        """
        if not (math.isfinite(norm) and norm >= 0.0):
            raise InvalidValue('norm', norm, 'a finite number >= 0 [N·m]')
        if not scale >= 1.0:
            raise InvalidValue('scale', scale, 'a number >= 1')
        above = norm > self._threshold * scale or bool(extra)
        self._count = self._count + 1 if above else 0
        active = self._count >= self._debounce
        if self._latch:
            self._latched = self._latched or active
            active = self._latched
        self._collision = active
        self._samples += 1
        return active

    def run(self, norms: ArrayLike, scale: ArrayLike | None = None,
            extra: ArrayLike | None = None) -> BoolArray:
        """Decide on a batch of samples in time order, continuing from the current state.

        Args:
            norms: ``||tau_n||`` [N·m], shape (T,), finite and >= 0.
            scale: threshold factors >= 1, shape (T,) or a scalar; None for 1.
            extra: (T,) bool: another channel's samples above its limit, or None.

        Returns:
            The decision after each sample, shape (T,) bool; identical to calling
            :meth:`update` on each sample.

        Raises:
            DimensionMismatch: ``norms`` is not 1-D or ``scale`` does not match it.
            InvalidValue: a norm is negative or not finite, or a scale is below 1 or NaN.
        """
        values = np.asarray(norms, dtype=float)
        if values.ndim != 1:
            raise DimensionMismatch('norms', '(T,)', values.shape)
        factor = np.ones_like(values) if scale is None else np.asarray(scale, dtype=float)
        factor = np.broadcast_to(factor, values.shape) if factor.ndim == 0 else factor
        if factor.shape != values.shape:
            raise DimensionMismatch('scale', f'({values.shape[0]},)', factor.shape)
        bad = ~(np.isfinite(values) & (values >= 0.0))
        if np.any(bad):
            index = int(np.argmax(bad))
            raise InvalidValue(f'norms[{index}]', values[index], 'a finite number >= 0 [N·m]')
        low = ~(factor >= 1.0)
        if np.any(low):
            index = int(np.argmax(low))
            raise InvalidValue(f'scale[{index}]', factor[index], 'a number >= 1')
        total = values.shape[0]
        if total == 0:
            return np.zeros(0, dtype=bool)
        above = values > self._threshold * factor
        if extra is not None:
            above = above | np.asarray(extra, dtype=bool)
        times = np.arange(total)
        # Index of the last sample at or before t that was not above (-1: none yet).
        last_below = np.maximum.accumulate(np.where(above, -1, times))
        count = np.where(last_below < 0, times + 1 + self._count, times - last_below)
        active = count >= self._debounce
        if self._latch:
            active = np.logical_or.accumulate(active) | self._latched
            self._latched = bool(active[-1])
        self._count = int(count[-1])
        self._collision = bool(active[-1])
        self._samples += total
        return active
