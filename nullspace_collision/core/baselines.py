# SPDX-License-Identifier: BSD-3-Clause
r"""The methods users have today, on the same inputs and compensation as the null-space detector.

* **Direct residual** (current / torque monitoring): flag when :math:`|\tau_{ext,i}| >
  \sigma_i` on any joint.
* **Generalized momentum observer** (De Luca and Mattone, 2003): with
  :math:`p = M(q)\dot q`,

  .. math::

      r(t) = K\left(\int_0^t \left(\tau_{s} + C^T(q, \dot q)\dot q - r\right) ds
             - \left(p(t) - p(0)\right)\right),

  where :math:`\tau_s = K_\tau i - g(q) - \tau_f(\dot q)` is the statically compensated torque
  (what :class:`~nullspace_collision.core.compensation.TorqueEstimator` returns). Then
  :math:`\dot r = K(\tau_c - r)`: ``r`` follows the torque that counteracts the external
  forces through a first-order lag of time constant :math:`1/K`, with the same sign convention as
  ``tau_ext``. The observer's sign is flipped with respect to De Luca's (who estimates the
  external torque acting *on* the arm) so that all three methods speak of the same torque.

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
from .model import RobotModel

__all__ = [
    'MomentumObserver',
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


class MomentumObserver:
    """The generalized momentum observer, one sample at a time or over a whole run.

    Args:
        model: the robot model (its inertia matrix and Coriolis matrix; gravity and friction
            are already removed from the input torque).
        gain: observer gain ``K`` [1/s], a scalar or one per joint. Higher follows faster and
            lets more noise through.
    """

    def __init__(self, model: RobotModel, gain: float | ArrayLike) -> None:
        k = np.broadcast_to(np.asarray(gain, dtype=float), (model.n,)).copy()
        if not np.all(np.isfinite(k)) or np.any(k <= 0.0):
            raise InvalidValue('gain', k.tolist(), 'positive observer gains [1/s]')
        k.setflags(write=False)
        self.model = model
        self.gain = k
        self.reset()

    def reset(self) -> None:
        """Forget the past: the next sample starts a new integration."""
        self._p_prev: FloatArray | None = None
        self._stamp_prev: float | None = None
        self.residual = np.zeros(self.model.n)

    def step(self, stamp: float, q: ArrayLike, dq: ArrayLike, tau_s: ArrayLike) -> FloatArray:
        r"""Advance by one sample and return the residual ``r`` [N·m] (n,).

        Discretised exactly as the integral above with a rectangle rule:
        :math:`r_k = (1 - K \Delta t) r_{k-1} + K(\Delta t\,(\tau_{s,k} + C_k^T \dot q_k)
        - (p_k - p_{k-1}))`.

        Args:
            stamp: sample time [s]; must increase.
            q: joint positions [rad] (n,).
            dq: joint velocities [rad/s] (n,).
            tau_s: statically compensated torque ``K_tau i - g - tau_f`` [N·m] (n,).
        """
        qv, dqv = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        tau = np.asarray(tau_s, dtype=float)
        if tau.shape != (self.model.n,):
            raise DimensionMismatch('tau_s', f'({self.model.n},)', tau.shape)
        p = self.model.mass_matrix(qv) @ dqv
        if self._p_prev is None or self._stamp_prev is None:
            self._p_prev, self._stamp_prev = p, float(stamp)
            return self.residual.copy()
        dt = float(stamp) - self._stamp_prev
        if not dt > 0.0:
            raise InvalidValue('stamp', stamp, f'a time after {self._stamp_prev} [s]')
        coriolis_t = np.swapaxes(self.model.coriolis(qv, dqv), -1, -2)
        drive = dt * (tau + coriolis_t @ dqv) - (p - self._p_prev)
        self.residual = (1.0 - self.gain * dt) * self.residual + self.gain * drive
        self._p_prev, self._stamp_prev = p, float(stamp)
        return self.residual.copy()

    def run(self, stamps: ArrayLike, q: ArrayLike, dq: ArrayLike, tau_s: ArrayLike) -> FloatArray:
        """Return the residuals over a whole run, shape (N, n), from a fresh start.

        The model terms (M, C) are computed for the batch at once; the recursion is the same
        as :meth:`step`, so both give identical numbers.
        """
        t = np.asarray(stamps, dtype=float)
        qs, dqs = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        tau = np.asarray(tau_s, dtype=float)
        n = self.model.n
        if qs.ndim != 2 or qs.shape[1] != n or dqs.shape != qs.shape or tau.shape != qs.shape:
            raise DimensionMismatch('q, dq, tau_s', f'(N, {n}) each',
                                    (qs.shape, dqs.shape, tau.shape))
        if t.shape != (qs.shape[0],):
            raise DimensionMismatch('stamps', f'({qs.shape[0]},)', t.shape)
        if np.any(np.diff(t) <= 0.0):
            bad = int(np.argmax(np.diff(t) <= 0.0)) + 1
            raise InvalidValue('stamps', f'{t[bad]} at index {bad}', 'increasing times [s]')
        self.reset()
        out = np.zeros_like(qs)
        if qs.shape[0] == 0:
            return out
        momentum = np.einsum('kij,kj->ki', self.model.mass_matrix(qs), dqs)
        coriolis_t = np.swapaxes(self.model.coriolis(qs, dqs), -1, -2)
        drive = np.zeros_like(qs)
        dt = np.diff(t)
        drive[1:] = (dt[:, None] * (tau[1:] + np.einsum('kij,kj->ki', coriolis_t[1:], dqs[1:]))
                     - np.diff(momentum, axis=0))
        r = np.zeros(n)
        for k in range(1, qs.shape[0]):
            r = (1.0 - self.gain * dt[k - 1]) * r + self.gain * drive[k]
            out[k] = r
        self.residual = r.copy()
        self._p_prev, self._stamp_prev = momentum[-1], float(t[-1])
        return out
