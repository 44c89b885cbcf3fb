# SPDX-License-Identifier: BSD-3-Clause
r"""The second channel: the tool force itself, against the job's envelope and its rise rate.

The projection removes the torques :math:`X \hat x` of a tool force along the task
directions ``V``; :math:`\hat x` is that force's estimate (see
:meth:`~nullspace_collision.core.nullspace.NullSpaceProjector.task_force`). A contact whose
torque lies in :math:`\mathrm{span}(X)` (the paper's §5 blind spot: a force along ``v`` on the
tool's line of action) leaves no trace in :math:`\tau_n` but all of it in :math:`\hat x`.
Where a job's tool force has a known envelope, the second channel flags a collision when

* the component along a direction leaves the envelope, :math:`|c_k| > F_k` (``max_task_force``),
* or its magnitude rises faster than a tool press can,
  :math:`(|c_k(t)| - |c_k(t - w)|) / w > \dot F_k` (``max_task_force_rate``, over the
  window ``w`` = ``task_force_rate_window``),

with :math:`c_k = \hat x_k \|v_k\|` the force along the unit direction [N, or N·m for a
moment]. A limit of ``inf`` switches that test off. A batch continues from the state the
last one left (the window's history), so a batch gives what its samples give one at a time.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import BoolArray, FloatArray
from ..exceptions import DimensionMismatch, InvalidValue

__all__ = [
    'CHANNEL_NAMES',
    'NULL_SPACE',
    'TASK_FORCE',
    'TASK_FORCE_RATE',
    'TaskForceChannel',
    'TaskForceTest',
    'channel_text',
]

#: Which test fired, as bits of a sample's ``channels``.
NULL_SPACE = 1
TASK_FORCE = 2
TASK_FORCE_RATE = 4
#: The channels' names, by bit.
CHANNEL_NAMES = {NULL_SPACE: 'null space', TASK_FORCE: 'task force',
                 TASK_FORCE_RATE: 'task force rate'}


def channel_text(channels: int) -> str:
    """Return the names of the channels set in ``channels``, comma-separated ('' for none)."""
    return ', '.join(name for bit, name in CHANNEL_NAMES.items() if channels & bit)


def _limits(name: str, values: ArrayLike, m: int) -> FloatArray:
    """Return ``values`` as m positive limits (one value for all; empty: inf, off)."""
    limits = np.asarray(values, dtype=float).reshape(-1)
    if limits.size == 0:
        return np.full(m, np.inf)
    if limits.size == 1:
        limits = np.full(m, float(limits[0]))
    if limits.size != m:
        raise DimensionMismatch(name, f'1 or {m} values (one per task direction)', limits.size)
    bad = ~(limits > 0.0)
    if np.any(bad):
        raise InvalidValue(name, float(limits[np.argmax(bad)]), 'numbers > 0 (inf: no limit)')
    return limits


@dataclass(frozen=True)
class TaskForceTest:
    r"""One batch's second-channel tests, per sample (T samples, m directions).

    Attributes:
        force: the force along each unit task direction, :math:`c = \\hat x \\|v\\|`, (T, m).
        rate: the rise rate of :math:`|c|` over the window [per s], (T, m) (0 before the
            window has two samples).
        over_force: some :math:`|c_k|` exceeds its envelope, (T,).
        over_rate: some rate exceeds its limit, (T,).
    """

    force: FloatArray
    rate: FloatArray
    over_force: BoolArray
    over_rate: BoolArray



class TaskForceChannel:
    r"""The envelope and rate tests on the tool force estimate (module docstring).

    Args:
        direction_norms: :math:`\\|v_k\\|` of the m task directions (ones for the full space).
        max_force: the envelope per direction (1 or m values; empty: none).
        max_rate: the largest rise rate per direction [per s] (1 or m values; empty: none).
        window: the rate's window [s], > 0.

    Raises:
        DimensionMismatch, InvalidValue: limits of the wrong count or not > 0.
    """

    def __init__(self, direction_norms: ArrayLike, max_force: ArrayLike = (),
                 max_rate: ArrayLike = (), window: float = 0.05) -> None:
        self.norms = np.asarray(direction_norms, dtype=float).reshape(-1)
        self.m = self.norms.size
        if not (np.isfinite(window) and window > 0.0):
            raise InvalidValue('task_force_rate_window', window, 'a number > 0 [s]')
        self.window = float(window)
        self.window_ns = int(round(self.window * 1e9))
        self.max_force = _limits('max_task_force', max_force, self.m)
        self.max_rate = _limits('max_task_force_rate', max_rate, self.m)
        #: (stamp [ns], |c| (m,)) of the samples within the window, oldest first.
        self._history: deque[tuple[int, FloatArray]] = deque()
        self._rate_on = bool(np.isfinite(self.max_rate).any())
        self._enabled = self._rate_on or bool(np.isfinite(self.max_force).any())

    @property
    def enabled(self) -> bool:
        """Whether any limit is set (else the channel never fires; kept, read every step)."""
        return self._enabled

    def set_limits(self, max_force: ArrayLike, max_rate: ArrayLike) -> None:
        """Replace both limits (validated first: a bad value keeps the old ones)."""
        force = _limits('max_task_force', max_force, self.m)
        rate = _limits('max_task_force_rate', max_rate, self.m)
        self.max_force, self.max_rate = force, rate
        self._rate_on = bool(np.isfinite(rate).any())
        self._enabled = self._rate_on or bool(np.isfinite(force).any())

    def reset(self) -> None:
        """Forget the rate's history."""
        self._history.clear()

    def step(self, stamp_ns: int | None, task_force: ArrayLike) -> tuple[bool, bool]:
        """Test one sample (as :meth:`run` on it would); return (over_force, over_rate).

        The live path: a few Python operations instead of :meth:`run`'s array work: 18 µs
        against 270 µs per sample (20,000 calls with both limits set, 2-core VM at a load
        average of 3-5).
        """
        magnitude = np.abs(np.asarray(task_force, dtype=float).reshape(-1) * self.norms)
        over_force = bool((magnitude > self.max_force).any())
        if stamp_ns is None or not self._rate_on:
            return over_force, False
        stamp = int(stamp_ns)
        history = self._history
        if history and stamp <= history[-1][0]:
            history.clear()  # stamps went back: start again
        cut = stamp - self.window_ns
        while history and history[0][0] < cut:
            history.popleft()
        over_rate = False
        if history:
            first, old = history[0]
            over_rate = bool((((magnitude - old) / ((stamp - first) * 1e-9))
                              > self.max_rate).any())
        history.append((stamp, magnitude))
        return over_force, over_rate

    def run(self, stamps_ns: ArrayLike | None, task_force: ArrayLike) -> TaskForceTest:
        r"""Test T samples in time order, continuing from the last call's history.

        Args:
            stamps_ns: the samples' stamps [ns], (T,); None: no rate test (rate 0).
            task_force: :math:`\\hat x`, (T, m).
        """
        x = np.asarray(task_force, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.m:
            raise DimensionMismatch('task_force', f'(T, {self.m})', x.shape)
        force = x * self.norms
        magnitude = np.abs(force)
        rate = np.zeros_like(force)
        if stamps_ns is not None and self._rate_on:
            rate = self._rates(np.asarray(stamps_ns, dtype=np.int64).reshape(-1), magnitude)
        return TaskForceTest(force=force, rate=rate,
                             over_force=np.any(magnitude > self.max_force, axis=1),
                             over_rate=np.any(rate > self.max_rate, axis=1))

    def _rates(self, stamps: NDArray[np.int64], magnitude: FloatArray) -> FloatArray:
        """Return the rise rates over the window; keep the window's history.

        A stamp that does not increase (a replayed or restarted source) starts the history
        again, as it does for the momentum observer.
        """
        rate = np.zeros_like(magnitude)
        history = self._history
        breaks = np.flatnonzero(np.diff(stamps) <= 0) + 1
        if history and stamps.size and stamps[0] <= history[-1][0]:
            history.clear()
        for start, end in zip(np.r_[0, breaks], np.r_[breaks, stamps.size], strict=True):
            if start > 0:
                history.clear()
            rate[start:end] = self._segment(stamps[start:end], magnitude[start:end])
        return rate

    def _segment(self, stamps: NDArray[np.int64], magnitude: FloatArray) -> FloatArray:
        """Return the rates of increasing ``stamps`` that continue the history."""
        past = self._history
        all_stamps = np.concatenate([np.array([h[0] for h in past], dtype=np.int64), stamps])
        all_mag = np.concatenate([np.array([h[1] for h in past]).reshape(-1, self.m),
                                  magnitude])
        now = np.arange(len(past), all_stamps.size)
        first = np.searchsorted(all_stamps, all_stamps[now] - self.window_ns, side='left')
        span = (all_stamps[now] - all_stamps[first]) * 1e-9
        with np.errstate(divide='ignore', invalid='ignore'):
            rate = np.where((span > 0.0)[:, None],
                            (all_mag[now] - all_mag[first]) / span[:, None], 0.0)
        keep = np.flatnonzero(all_stamps > all_stamps[-1] - self.window_ns)
        past.clear()
        past.extend((int(all_stamps[k]), all_mag[k]) for k in keep)
        return np.asarray(rate)
