# SPDX-License-Identifier: BSD-3-Clause
r"""Dynamics in the residual: the generalized momentum observer (De Luca and Mattone, 2003).

The paper's detector is quasi-static: it removes gravity and friction from the motor torque,
so at speed the inertial torque :math:`M\ddot q + C\dot q` looks like a collision. The
momentum observer removes it without an acceleration estimate. With :math:`p = M(q)\dot q`,

.. math::

    r(t) = K\left(\int_0^t \left(\tau_{s} + C^T(q, \dot q)\dot q - r\right) ds
           - \left(p(t) - p(0)\right)\right),

where :math:`\tau_s = K_\tau i - g(q) - \tau_f(\dot q)` is the statically compensated torque
(what :class:`~nullspace_collision.core.compensation.TorqueEstimator` returns). Then
:math:`\dot r = K(\tau_c - r)`: ``r`` follows the torque that counteracts the external forces
through a first-order lag of time constant :math:`1/K`, with the sign of ``tau_ext``. (De
Luca's observer estimates the torque acting *on* the arm; the sign is flipped here so that
every method speaks of the same torque.) The detector projects ``r`` instead of ``tau_ext``
(``dynamics: momentum_observer``); the per-joint baseline of the benchmarks thresholds it
directly.

Discretisation: between samples ``k-1`` and ``k`` (:math:`\Delta t` apart) the drive
:math:`d_k = \tfrac{\Delta t}{2}(w_k + w_{k-1}) - (p_k - p_{k-1})`, with
:math:`w = \tau_s + C^T\dot q`, is the integral of :math:`\tau_c` over the interval (the
trapezoid rule: the inertial torque changes fast at speed, and the rectangle rule's error,
half a sample of its change, would remain in ``r``), and the lag is integrated exactly,

.. math:: r_k = a\,r_{k-1} + \frac{1 - a}{\Delta t} d_k, \qquad a = e^{-K \Delta t},

which is stable for every gain and sample rate (the rectangle rule
:math:`1 - K\Delta t` is not once :math:`K\Delta t > 2`) and tends to it when
:math:`K\Delta t \ll 1`.

The observer's state (the residual, the last momentum and stamp) restarts from zero when the
stamps do not increase (a restart, a replayed bag) or leap by more than ``max_gap`` (the
input stopped): integrating across a gap would turn the motion in it into a residual. After
a restart ``r`` is zero and follows any standing contact again within a few :math:`1/K`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike
import pinocchio as pin

from ..arrays import FloatArray
from ..exceptions import DimensionMismatch, InvalidValue
from ..values import is_number
from .model import RobotModel

__all__ = ['DEFAULT_OBSERVER_GAIN', 'MomentumObserver', 'ObserverState']

#: Default observer gain [1/s]: a 20 ms time constant, two samples at 100 Hz.
DEFAULT_OBSERVER_GAIN = 50.0


@dataclass(frozen=True)
class ObserverState:
    """Where the observer stands after a sample (immutable, so a batch can start from it).

    Attributes:
        residual: ``r`` [N·m] (n,).
        momentum: ``p = M q̇`` of the last sample [kg·m²/s] (n,), None before the first.
        power: ``w = tau_s + C^T q̇`` of the last sample [N·m] (n,), None before the first.
        stamp_ns: the last sample's stamp [ns], None before the first.
        restarts: how many times the observer started again (the first sample included).
        position, velocity: the last sample's ``q`` [rad] and ``q̇`` [rad/s] as reported
            (for the alignment with a delayed current), None before the first.
    """

    residual: FloatArray
    momentum: FloatArray | None = None
    power: FloatArray | None = None
    stamp_ns: int | None = None
    restarts: int = 0
    position: FloatArray | None = None
    velocity: FloatArray | None = None


class MomentumObserver:
    """The generalized momentum observer, one sample at a time or over a whole run.

    Args:
        model: the robot model whose inertia and Coriolis matrices the observer uses (the
            identified one, with its armature, for the detector; gravity and friction are
            removed from its input torque beforehand).
        gain: observer gain ``K`` [1/s], a scalar or one per joint. Higher follows faster and
            lets more noise through.
        max_gap: a stamp step longer than this restarts the observer [s] (default: never).
        delay: how much later than the positions the efforts are measured [s] (the drive's
            current filter; ``identify --dynamics`` estimates it). The momentum balance then
            takes the motion at ``t - delay``, interpolated between the sample and the one
            before: the inertial torque the current carries is the one of that moment.

    Raises:
        InvalidValue: a gain that is not positive and finite, a bad ``max_gap`` or
            ``delay``.
    """

    def __init__(self, model: RobotModel, gain: float | ArrayLike = DEFAULT_OBSERVER_GAIN,
                 *, max_gap: float = math.inf, delay: float = 0.0) -> None:
        self.model = model
        self.gain = gain
        self.max_gap = max_gap
        if not (is_number(delay) and 0.0 <= delay <= 1.0):
            raise InvalidValue('current_delay', delay, 'a delay in [0, 1] s')
        self.delay = float(delay)
        self._delay_ns = round(self.delay * 1e9)
        self.state = ObserverState(np.zeros(model.n))

    @property
    def max_gap(self) -> float:
        """A stamp step longer than this restarts the observer [s]."""
        return self._max_gap

    @max_gap.setter
    def max_gap(self, value: float) -> None:
        if not (is_number(value) and value > 0.0):
            raise InvalidValue('max_gap', value, 'a positive time [s]')
        self._max_gap = float(value)
        self.max_gap_ns = math.inf if math.isinf(value) else round(value * 1e9)

    @property
    def gain(self) -> FloatArray:
        """Observer gain per joint [1/s] (read-only array; assign a new value to change it)."""
        return self._gain

    @gain.setter
    def gain(self, value: float | ArrayLike) -> None:
        k = np.array(np.broadcast_to(np.asarray(value, dtype=float), (self.model.n,)))
        if not np.all(np.isfinite(k)) or np.any(k <= 0.0):
            raise InvalidValue('observer_gain', k.tolist(), 'positive observer gains [1/s]')
        k.setflags(write=False)
        self._gain = k
        self._decay_ns, self._decay = -1, np.ones(self.model.n)

    @property
    def residual(self) -> FloatArray:
        """The last residual ``r`` [N·m] (n,)."""
        return self.state.residual.copy()

    def reset(self) -> None:
        """Forget the past: the next sample starts a new integration from ``r = 0``.

        The count of restarts is kept (it counts every start, the diagnostics show it).
        """
        self.state = ObserverState(np.zeros(self.model.n), restarts=self.state.restarts)

    def _check(self, stamps_ns: ArrayLike, q: ArrayLike, dq: ArrayLike,
               tau_s: ArrayLike) -> tuple[np.ndarray, FloatArray, FloatArray, FloatArray]:
        n = self.model.n
        qs, dqs = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        tau = np.asarray(tau_s, dtype=float)
        if qs.ndim != 2 or qs.shape[1] != n or dqs.shape != qs.shape or tau.shape != qs.shape:
            raise DimensionMismatch('q, dq, tau_s', f'(T, {n}) each',
                                    (qs.shape, dqs.shape, tau.shape))
        stamps = np.asarray(stamps_ns)
        if stamps.shape != (qs.shape[0],) or not np.issubdtype(stamps.dtype, np.integer):
            raise DimensionMismatch('stamps_ns', f'({qs.shape[0]},) integer nanoseconds',
                                    f'{stamps.shape} {stamps.dtype}')
        return stamps.astype(np.int64), qs, dqs, tau

    def run(self, stamps_ns: ArrayLike, q: ArrayLike, dq: ArrayLike, tau_s: ArrayLike, *,
            state: ObserverState | None = None) -> tuple[FloatArray, ObserverState]:
        """Return the residuals of T samples (T, n) and the state after the last.

        The observer's own :attr:`state` is not changed: pass ``state=observer.state`` to
        continue from it and assign the returned state to commit (what :meth:`step` does).

        Args:
            stamps_ns: sample stamps [ns], (T,) integers.
            q: joint positions [rad], (T, n).
            dq: joint velocities [rad/s], (T, n).
            tau_s: statically compensated torque ``K_tau i - g - tau_f`` [N·m], (T, n).
            state: where to start (default: a fresh start).

        Raises:
            DimensionMismatch: the shapes do not agree, or the stamps are not integers.
        """
        stamps, qs, dqs, tau = self._check(stamps_ns, q, dq, tau_s)
        state = ObserverState(np.zeros(self.model.n)) if state is None else state
        out = np.empty_like(qs)
        if qs.shape[0] == 0:
            return out, state
        qa, dqa = self._aligned(stamps, qs, dqs, state)
        momentum = np.einsum('kij,kj->ki', self.model.mass_matrix(qa), dqa)
        coriolis_t = np.swapaxes(self.model.coriolis(qa, dqa), -1, -2)
        power = tau + np.einsum('kij,kj->ki', coriolis_t, dqa)
        for k in range(qs.shape[0]):
            state = self._advance(state, int(stamps[k]), momentum[k], power[k], qs[k], dqs[k])
            out[k] = state.residual
        return out, state


    def _aligned(self, stamps: np.ndarray, q: FloatArray, dq: FloatArray,
                 state: ObserverState) -> tuple[FloatArray, FloatArray]:
        """Return the motion at ``t - delay`` (T, n) each: between each sample and the last."""
        if self._delay_ns == 0:
            return q, dq
        last_q, last_dq, last_stamp = state.position, state.velocity, state.stamp_ns
        if last_q is None or last_dq is None or last_stamp is None:  # nothing before
            last_q, last_dq, last_stamp = q[0], dq[0], int(stamps[0])
        prev_q = np.vstack([last_q[None], q[:-1]])
        prev_dq = np.vstack([last_dq[None], dq[:-1]])
        prev_stamp = np.concatenate([[last_stamp], stamps[:-1]])
        frac = np.array([self._delay_fraction(int(step)) for step in stamps - prev_stamp])
        return q - frac[:, None] * (q - prev_q), dq - frac[:, None] * (dq - prev_dq)

    def _delay_fraction(self, step_ns: int) -> float:
        """Return how far back towards the previous sample the delayed motion lies [-].

        ``delay / step`` (at most 1: the previous sample) when the sample continues the
        integration, 0 after a gap or a restart (nothing to interpolate with).
        """
        if not 0 < step_ns <= self.max_gap_ns:
            return 0.0
        return min(self._delay_ns / step_ns, 1.0)

    def advance(self, stamp_ns: int, q: ArrayLike, dq: ArrayLike, tau_s: ArrayLike,
                state: ObserverState) -> ObserverState:
        """Return the state after one more sample (what :meth:`run` does for each, cheaper).

        Args: as :meth:`step`, and ``state`` the state before the sample.
        """
        qv, dqv = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        tau = np.asarray(tau_s, dtype=float)
        for name, value in (('q', qv), ('dq', dqv), ('tau_s', tau)):
            if value.shape != (self.model.n,):
                raise DimensionMismatch(name, f'({self.model.n},)', value.shape)
        # pinocchio directly (the RobotModel methods check and loop for batches; their M is
        # this one made symmetric, which pinocchio's binding already returns): 60 µs less a
        # step, measured with bench/compute.py.
        model, data = self.model.model, self.model.data
        qa, dqa = qv, dqv
        last_q, last_dq, last = state.position, state.velocity, state.stamp_ns
        if self._delay_ns and last_q is not None and last_dq is not None and last is not None:
            frac = self._delay_fraction(int(stamp_ns) - last)  # _aligned, for one sample
            qa, dqa = qv - frac * (qv - last_q), dqv - frac * (dqv - last_dq)
        momentum = pin.crba(model, data, qa) @ dqa
        power = tau + pin.computeCoriolisMatrix(model, data, qa, dqa).T @ dqa
        return self._advance(state, int(stamp_ns), momentum, power, qv, dqv)

    def _advance(self, state: ObserverState, stamp: int, momentum: FloatArray,
                 power: FloatArray, q: FloatArray, dq: FloatArray) -> ObserverState:
        """The recursion, once: the one place both :meth:`run` and :meth:`advance` use."""
        last, p_prev, w_prev = state.stamp_ns, state.momentum, state.power
        step_ns = None if last is None or p_prev is None or w_prev is None else stamp - last
        if step_ns is None or not 0 < step_ns <= self.max_gap_ns or p_prev is None or \
                w_prev is None:
            return ObserverState(np.zeros(self.model.n), momentum, power, stamp,
                                 state.restarts + 1, q, dq)
        dt = step_ns * 1e-9
        if step_ns != self._decay_ns:  # the same period sample after sample: computed once
            self._decay_ns, self._decay = step_ns, np.exp(-self._gain * dt)
        decay = self._decay
        drive = 0.5 * dt * (power + w_prev) - (momentum - p_prev)
        r = decay * state.residual + (1.0 - decay) / dt * drive
        return ObserverState(r, momentum, power, stamp, state.restarts, q, dq)

    def step(self, stamp_ns: int, q: ArrayLike, dq: ArrayLike, tau_s: ArrayLike) -> FloatArray:
        """Advance by one sample and return the residual ``r`` [N·m] (n,).

        Args:
            stamp_ns: sample stamp [ns].
            q: joint positions [rad] (n,).
            dq: joint velocities [rad/s] (n,).
            tau_s: statically compensated torque ``K_tau i - g - tau_f`` [N·m] (n,).
        """
        self.state = self.advance(stamp_ns, q, dq, tau_s, self.state)
        return self.state.residual.copy()
