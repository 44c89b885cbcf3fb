# SPDX-License-Identifier: BSD-3-Clause
r"""Torque estimation: motor currents to the joint torque that counteracts external forces.

.. math::

    \tau_{ext} = K_\tau i - g(q) - \tau_f(\dot q), \qquad
    \tau_{f,i} = K_{\tau i} S_i \left(\frac{1}{1 + e^{-\alpha_i \dot q_i}} - \frac12\right)
                 + b_i \dot q_i

(Okabe and Honda 2026, §4; ``b_i`` is an optional viscous term). With ``effort_unit =
'torque'`` the effort already is :math:`K_\tau i`.

Gravity is either the URDF's (pinocchio), or *identified*: the static regressor
:math:`g(q) = Y(q)\,\pi` (pinocchio's 10 dynamic parameters per body) reduced to its
identifiable base parameters :math:`g(q) = Y_b(q)\,\theta_b` by :class:`GravityBasis`, and
evaluated fast by :class:`IdentifiedGravity` through an *equivalent* pinocchio model whose
inertias reproduce :math:`\theta_b` exactly (one O(n) gravity recursion per sample, no 10n
regressor). When the reported velocity is missing, :class:`VelocityEstimator` gives a causal
one from positions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
import pinocchio as pin

from ..arrays import FloatArray
from ..exceptions import DimensionMismatch, InvalidValue
from .basis import GravityBasis, ParameterBasis, _vector
from .kinematics import Kinematics, unsupported_joints
from .model import VECTORISED_MIN_BATCH_GRAVITY, RobotModel

__all__ = [
    'FrictionParameters',
    'GravityBasis',  # re-exported from .basis
    'GravityModel',
    'IdentifiedGravity',
    'ParameterBasis',  # re-exported from .basis
    'TorqueEstimator',
    'VelocityEstimator',
    'sigmoid_friction',
]

IntArray = NDArray[np.intp]
EffortUnit = Literal['current', 'torque']
GravityChoice = Literal['urdf', 'identified', 'none']


def sigmoid_friction(
    dq: ArrayLike, torque_constants: ArrayLike, s: ArrayLike, alpha: ArrayLike,
    viscous: ArrayLike | float = 0.0,
) -> FloatArray:
    r"""Return the paper's sigmoid friction torque [N·m], plus an optional viscous part.

    .. math:: \tau_{f,i} = |K_{\tau i}| S_i (\sigma(\alpha_i \dot q_i) - 1/2) + b_i \dot q_i

    With unit torque constants the result is the friction *current* [A] (viscous in A·s/rad).

    Args:
        dq: joint velocity [rad/s], shape (..., n).
        torque_constants: ``K_tau`` [N·m/A], (n,).
        s: ``S_i`` [A] (current amplitude of the friction plateau), (n,).
        alpha: ``alpha_i`` [s/rad] (steepness), (n,).
        viscous: ``b_i`` [N·m·s/rad], (n,) or a scalar.

    Returns:
        The friction torque [N·m], shape (..., n).
    """
    v = np.asarray(dq, dtype=float)
    sig = 0.5 * np.tanh(0.5 * np.asarray(alpha) * v)  # = 1/(1+exp(-a v)) - 1/2, overflow-free
    # |K_tau|: a signed torque constant (current and torque of opposite signs on some arms'
    # joints) changes how a current reads as a torque, not which way friction opposes motion.
    return np.abs(np.asarray(torque_constants)) * np.asarray(s) * sig + np.asarray(viscous) * v


@dataclass(frozen=True)
class FrictionParameters:
    """Sigmoid friction per joint (paper §4) and an optional viscous term.

    Attributes:
        s: plateau ``S_i`` [A] (the friction current swings between ``-S_i/2`` and ``S_i/2``).
        alpha: steepness ``alpha_i`` [s/rad].
        viscous: ``b_i`` [N·m·s/rad].
    """

    s: FloatArray
    alpha: FloatArray
    viscous: FloatArray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def create(cls, n: int, s: ArrayLike, alpha: ArrayLike,
               viscous: ArrayLike | None = None) -> FrictionParameters:
        """Return validated, read-only parameters for ``n`` joints.

        Args:
            n: number of joints.
            s: ``S_i`` [A], (n,), non-negative.
            alpha: ``alpha_i`` [s/rad], (n,), non-negative.
            viscous: ``b_i`` [N·m·s/rad], (n,), or None for zero.

        Returns:
            The parameters.

        Raises:
            DimensionMismatch: an array does not have n entries.
            InvalidValue: a value is not finite, or ``s``/``alpha`` is negative.
        """
        visc = np.zeros(n) if viscous is None else viscous
        s_arr = _vector('friction_s', s, n)
        alpha_arr = _vector('friction_alpha', alpha, n)
        for name, arr in (('friction_s', s_arr), ('friction_alpha', alpha_arr)):
            if np.any(arr < 0.0):
                raise InvalidValue(name, arr.tolist(), 'non-negative numbers')
        return cls(s_arr, alpha_arr, _vector('friction_viscous', visc, n))


class GravityModel(Protocol):
    """Anything that returns a gravity torque g(q) [N·m] for one sample or a batch."""

    def gravity(self, q: ArrayLike) -> FloatArray:
        """Return g(q), shape (..., n)."""
        ...


class IdentifiedGravity:
    r"""Gravity from identified base parameters: :math:`g(q) = Y_b(q)\,\theta_b` [N·m].

    Evaluated through an *equivalent* pinocchio model: the URDF's full parameters
    :math:`\pi^0` with the base entries replaced by :math:`\theta_b - \beta\pi^0_d`, so that
    :math:`Y\pi^{eq} = Y_b\theta_b` exactly for every posture. One sample then costs a single
    O(n) gravity recursion (about 1 µs in pinocchio) instead of a 10n regressor and a
    projection. Masses stay the URDF's (the basis prefers first moments), so no division by a
    zero mass can occur; if one would, the regressor path is used instead.

    Args:
        model: the robot model (kinematics; its inertias anchor the dependent parameters).
        basis: the base-parameter structure, checked against ``model``.
        parameters: ``theta_b``, (r,), in the units of the base columns (kg·m for first
            moments, kg for masses).

    Raises:
        ConfigError: the basis does not fit the model.
        DimensionMismatch, InvalidValue: ``parameters`` is not r finite numbers.
    """

    def __init__(self, model: RobotModel, basis: GravityBasis, parameters: ArrayLike) -> None:
        basis.validate(model)
        self.model = model
        self.basis = basis
        self.parameters = _vector('gravity_parameters', parameters, basis.size)
        pi_eq = basis.equivalent_parameters(basis.nominal_parameters(model), self.parameters)
        self.equivalent_parameters = pi_eq
        self._fast = pin.Model(model.model)
        self._fast_ok = True
        for j in range(1, model.n + 1):
            mass = float(pi_eq[10 * (j - 1)])
            moment = pi_eq[10 * (j - 1) + 1:10 * (j - 1) + 4]
            if abs(mass) < 1e-9:
                if np.any(np.abs(moment) > 0.0):
                    self._fast_ok = False
                    break
                lever = np.zeros(3)
            else:
                lever = moment / mass
            rot = model.model.inertias[j].inertia
            self._fast.inertias[j] = pin.Inertia(mass, lever, rot)
        self._fast_data = self._fast.createData()

    @classmethod
    def from_model(cls, model: RobotModel, basis: GravityBasis | None = None) -> IdentifiedGravity:
        """Return the identified model whose parameters are the URDF's own (a starting point)."""
        b = GravityBasis.from_model(model) if basis is None else basis
        return cls(model, b, b.base_parameters(model.dynamic_parameters()))

    def regressor(self, q: ArrayLike) -> FloatArray:
        """Return ``Y_b(q)``, shape (..., n, r)."""
        return self.basis.regressor(self.model, q)

    def gravity(self, q: ArrayLike) -> FloatArray:
        """Return ``g(q) = Y_b(q) theta_b`` [N·m] for one sample (n,) or a batch (..., n).

        Raises:
            DimensionMismatch: ``q`` does not end in n.
            InvalidValue: ``q`` is not finite.
        """
        n = self.model.n
        qs = np.asarray(q, dtype=float)
        if qs.ndim < 1 or qs.shape[-1] != n:
            raise DimensionMismatch('q', f'(..., {n})', qs.shape)
        if not np.all(np.isfinite(qs)):
            raise InvalidValue('q', 'a non-finite value', 'finite joint values')
        if not self._fast_ok:
            return np.asarray(self.regressor(qs) @ self.parameters, dtype=float)
        model, data = self._fast, self._fast_data
        if qs.ndim == 1:
            return np.array(pin.computeGeneralizedGravity(model, data, qs))
        flat = qs.reshape(-1, n)
        if flat.shape[0] >= VECTORISED_MIN_BATCH_GRAVITY and not unsupported_joints(model):
            # Long batches: the same equivalent model, vectorised over the time axis.
            kinematics: Kinematics | None = getattr(self, '_kinematics', None)
            if kinematics is None:
                kinematics = self._kinematics = Kinematics(model)
            return kinematics.gravity(qs)
        out = np.empty_like(flat)
        for k, qk in enumerate(flat):
            out[k] = pin.computeGeneralizedGravity(model, data, qk)
        return out.reshape(qs.shape)


class VelocityEstimator:
    r"""Causal joint velocity from positions: a backward difference, then a first-order low-pass.

    .. math::

        v_k = \frac{q_k - q_{k-1}}{\Delta t_k}, \qquad
        \hat{\dot q}_k = \hat{\dot q}_{k-1} + \frac{\Delta t_k}{T_f + \Delta t_k}
                         \left(v_k - \hat{\dot q}_{k-1}\right)

    (a backward-Euler discretisation of :math:`T_f \dot y + y = v`, exact for any, even
    irregular, sample spacing). The delay is about :math:`T_f + \Delta t / 2`; the noise of a
    position quantised by ``e`` drops from ``e / dt`` to about ``e / sqrt(2 T_f dt)``. The first
    sample (and the first after :meth:`reset`) gives zero. :meth:`update` (one sample) and
    :meth:`filter` (a batch, continuing the same state) give identical results.

    Args:
        joints: number of joints n.
        time_constant: ``T_f`` [s] (0 is the raw backward difference).

    Raises:
        InvalidValue: ``time_constant`` is negative or not finite, or ``joints < 1``.
    """

    def __init__(self, joints: int, time_constant: float = 0.01) -> None:
        if joints < 1:
            raise InvalidValue('joints', joints, 'at least one joint')
        if not np.isfinite(time_constant) or time_constant < 0.0:
            raise InvalidValue('time_constant', time_constant, 'a finite value >= 0 [s]')
        self.joints = int(joints)
        self.time_constant = float(time_constant)
        self._stamp: int | None = None
        self._q = np.zeros(self.joints)
        self._v = np.zeros(self.joints)

    def reset(self) -> None:
        """Forget the history: the next sample gives zero velocity."""
        self._stamp = None
        self._v = np.zeros(self.joints)

    def _step(self, stamp: int, q: FloatArray) -> FloatArray:
        if self._stamp is None:
            self._v = np.zeros(self.joints)
        else:
            dt_ns = stamp - self._stamp
            if dt_ns <= 0:
                raise InvalidValue('stamp_ns', stamp,
                                   f'a time after the previous sample ({self._stamp} ns)')
            dt = dt_ns * 1e-9
            raw = (q - self._q) / dt
            self._v = self._v + (dt / (self.time_constant + dt)) * (raw - self._v)
        self._stamp = stamp
        self._q = q
        return self._v

    def _check_q(self, q: ArrayLike, ndim: int) -> FloatArray:
        arr = np.array(q, dtype=float)
        if arr.ndim != ndim or arr.shape[-1] != self.joints:
            shape = f'({self.joints},)' if ndim == 1 else f'(T, {self.joints})'
            raise DimensionMismatch('q', shape, arr.shape)
        if not np.all(np.isfinite(arr)):
            raise InvalidValue('q', 'a non-finite value', 'finite joint positions [rad]')
        return arr

    def update(self, stamp_ns: int, q: ArrayLike) -> FloatArray:
        """Return the velocity estimate [rad/s] (n,) after the sample ``q`` [rad] at ``stamp_ns``.

        Args:
            stamp_ns: the sample's time stamp [ns].
            q: joint positions [rad], (n,).

        Returns:
            A copy of the estimate, (n,).

        Raises:
            InvalidValue: the stamp is not after the previous one, or ``q`` is not finite.
        """
        return self._step(int(stamp_ns), self._check_q(q, 1)).copy()

    def filter(self, stamp_ns: ArrayLike, q: ArrayLike) -> FloatArray:
        """Return the estimates [rad/s] (T, n) for a batch, continuing the current state.

        Args:
            stamp_ns: time stamps [ns], (T,).
            q: joint positions [rad], (T, n).

        Returns:
            The velocity estimate after each sample, (T, n).

        Raises:
            DimensionMismatch: the shapes do not agree.
            InvalidValue: stamps are not increasing, or ``q`` is not finite.
        """
        stamps = np.asarray(stamp_ns).reshape(-1)
        qs = self._check_q(q, 2)
        if stamps.shape[0] != qs.shape[0]:
            raise DimensionMismatch('stamp_ns', f'({qs.shape[0]},)', stamps.shape)
        out = np.empty_like(qs)
        for k in range(qs.shape[0]):
            out[k] = self._step(int(stamps[k]), qs[k])
        return out


class TorqueEstimator:
    """Turns reported efforts into the external joint torque ``tau_ext`` [N·m].

    Args:
        model: the robot model (joint order, and gravity when ``gravity='urdf'``).
        effort_unit: ``'current'`` (A, multiplied by ``torque_constants``) or ``'torque'``.
        torque_constants: ``K_tau`` [N·m/A] per joint; needed for currents and for friction.
        gravity: ``'urdf'`` (the model), ``'identified'`` (``gravity_model``) or ``'none'``.
        gravity_model: the identified gravity model when ``gravity='identified'`` (an
            :class:`IdentifiedGravity`, or anything with ``gravity(q)``).
        friction: sigmoid friction parameters, or None for no friction compensation.

    Raises:
        InvalidValue: an unknown choice, or a parameter the choice needs is missing.
        DimensionMismatch: ``torque_constants`` does not have n entries.
    """

    def __init__(
        self,
        model: RobotModel,
        *,
        effort_unit: EffortUnit = 'current',
        torque_constants: ArrayLike | None = None,
        gravity: GravityChoice = 'urdf',
        gravity_model: GravityModel | None = None,
        friction: FrictionParameters | None = None,
    ) -> None:
        n = model.n
        self.model = model
        if effort_unit not in ('current', 'torque'):
            raise InvalidValue('effort_unit', effort_unit, "'current' or 'torque'")
        self.effort_unit = effort_unit
        if torque_constants is None:
            if effort_unit == 'current' or friction is not None:
                raise InvalidValue('torque_constants', 'missing',
                                   f'{n} torque constants [N·m/A]')
            torque_constants = np.ones(n)
        # Signed: on some arms current and joint torque have opposite signs on some joints.
        self.torque_constants = _vector('torque_constants', torque_constants, n, nonzero=True)
        if gravity not in ('urdf', 'identified', 'none'):
            raise InvalidValue('gravity_compensation', gravity, "'urdf', 'identified' or 'none'")
        if gravity == 'identified' and gravity_model is None:
            raise InvalidValue('gravity_parameters', 'missing',
                               "identified parameters with gravity_compensation 'identified'")
        self.gravity_choice = gravity
        self._gravity: GravityModel | None = {
            'urdf': model, 'identified': gravity_model, 'none': None}[gravity]
        self.friction = friction

    def motor_torque(self, effort: ArrayLike) -> FloatArray:
        """Return the joint driving torque ``K_tau i`` [N·m] (or the effort as torque)."""
        e = np.asarray(effort, dtype=float)
        if e.ndim < 1 or e.shape[-1] != self.model.n:
            raise DimensionMismatch('effort', f'(..., {self.model.n})', e.shape)
        if self.effort_unit == 'torque':
            return e.copy()
        return e * self.torque_constants

    def friction_torque(self, dq: ArrayLike) -> FloatArray:
        """Return the modelled friction torque [N·m] (zero without friction parameters)."""
        v = np.asarray(dq, dtype=float)
        if v.ndim < 1 or v.shape[-1] != self.model.n:
            raise DimensionMismatch('dq', f'(..., {self.model.n})', v.shape)
        if self.friction is None:
            return np.zeros_like(v)
        f = self.friction
        return sigmoid_friction(v, self.torque_constants, f.s, f.alpha, f.viscous)

    def gravity_torque(self, q: ArrayLike) -> FloatArray:
        """Return the compensated gravity torque [N·m] (zero with ``'none'``)."""
        if self._gravity is None:
            return np.zeros(np.shape(q))
        return self._gravity.gravity(q)

    def estimate(self, q: ArrayLike, dq: ArrayLike, effort: ArrayLike) -> FloatArray:
        """Return ``tau_ext = K_tau i - g(q) - tau_f(dq)`` [N·m], shape (..., n).

        Args:
            q: joint positions [rad], (..., n).
            dq: joint velocities [rad/s], (..., n).
            effort: motor currents [A] (or torques [N·m]), (..., n).

        Returns:
            The external joint torque, leading axes broadcast.
        """
        return self.motor_torque(effort) - self.gravity_torque(q) - self.friction_torque(dq)
