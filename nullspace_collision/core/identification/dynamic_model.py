# SPDX-License-Identifier: BSD-3-Clause
r"""The dynamic model linear in its parameters: rigid bodies, rotor inertias and friction.

.. math::

    K_\tau i = M(q)\ddot q + C(q, \dot q)\dot q + g(q) + I_a \ddot q + \tau_f(\dot q)
             = Y(q, \dot q, \ddot q)\,\pi + F(\dot q)\,\phi

with :math:`Y` pinocchio's ``computeJointTorqueRegressor`` (10 parameters per body) followed
by one armature column per joint (:math:`\ddot q_i` on row i), and :math:`F` the friction
columns per joint: the paper's sigmoid :math:`|K_{\tau i}|(\sigma(\alpha_i\dot q_i) - 1/2)`
(parameter :math:`S_i` [A], :math:`\alpha_i` fixed) and the viscous :math:`\dot q_i`
(:math:`b_i` [N·m·s/rad]). :class:`DynamicBasis` reduces :math:`Y` to its base parameters by
the same numeric reduction as the gravity basis, preferring the armature columns (so joint 1's
rotor inertia absorbs link 1's ``I_zz``, which keeps its URDF value, and every armature can be
reported). :func:`equivalent_model` turns base parameters into a pinocchio model whose
``rnea``, ``crba``, Coriolis matrix and gravity are the identified ones exactly.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike
import pinocchio as pin

from ...arrays import FloatArray
from ...exceptions import ConfigError, DimensionMismatch
from ..basis import ParameterBasis
from ..model import RobotModel

__all__ = [
    'DYNAMIC_REGRESSOR',
    'DynamicBasis',
    'dynamic_regressor',
    'equivalent_model',
    'friction_regressor',
]

#: Name of the regressor convention of :class:`DynamicBasis` (the ``dynamics.regressor`` key).
DYNAMIC_REGRESSOR = 'pinocchio-dynamic-v1'

#: Speed [rad/s] and acceleration [rad/s²] scales of the samples the basis is found from.
_BASIS_SPEED = 1.0
_BASIS_ACCELERATION = 2.0


def _batch(model: RobotModel, q: ArrayLike, dq: ArrayLike,
           ddq: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    n = model.n
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (q, dq, ddq)))
    for name, arr in zip(('q', 'dq', 'ddq'), arrays, strict=True):
        if arr.ndim < 1 or arr.shape[-1] != n:
            raise DimensionMismatch(name, f'(..., {n})', arr.shape)
    return arrays[0], arrays[1], arrays[2]


def dynamic_regressor(model: RobotModel, q: ArrayLike, dq: ArrayLike,
                      ddq: ArrayLike) -> FloatArray:
    r"""Return :math:`Y(q, \dot q, \ddot q)` with the armature columns, shape (..., n, 11 n).

    Columns ``0 .. 10n-1`` are pinocchio's (per body ``[m, mc_x, mc_y, mc_z, I_xx, I_xy,
    I_yy, I_xz, I_yz, I_zz]``, inertia about the joint frame origin), columns ``10n + i`` the
    armature of joint i [kg·m²]: :math:`\ddot q_i` on row i.

    Args:
        model: the robot model (kinematics only).
        q: positions [rad], (..., n).
        dq: velocities [rad/s], (..., n).
        ddq: accelerations [rad/s²], (..., n).
    """
    qs, dqs, ddqs = _batch(model, q, dq, ddq)
    n = model.n
    flat = [a.reshape(-1, n) for a in (qs, dqs, ddqs)]
    out = np.zeros((flat[0].shape[0], n, 11 * n))
    pm, data = model.model, model.data
    diag = np.arange(n)
    for k in range(out.shape[0]):
        out[k, :, :10 * n] = pin.computeJointTorqueRegressor(pm, data, flat[0][k], flat[1][k],
                                                             flat[2][k])
        out[k, diag, 10 * n + diag] = flat[2][k]
    return out.reshape(*qs.shape[:-1], n, 11 * n)


def friction_regressor(dq: ArrayLike, torque_constants: ArrayLike,
                       alpha: ArrayLike) -> FloatArray:
    r"""Return the friction columns :math:`F(\dot q)`, shape (..., n, 2 n).

    Column i is :math:`|K_{\tau i}|(\sigma(\alpha_i\dot q_i) - 1/2)` on row i (parameter
    :math:`S_i` [A]); column n + i is :math:`\dot q_i` on row i (:math:`b_i` [N·m·s/rad]).

    Args:
        dq: velocities [rad/s], (..., n).
        torque_constants: ``K_tau`` [N·m/A], (n,).
        alpha: ``alpha_i`` [s/rad], (n,).
    """
    v = np.asarray(dq, dtype=float)
    n = v.shape[-1]
    k = np.abs(np.asarray(torque_constants, dtype=float).reshape(n))
    a = np.asarray(alpha, dtype=float).reshape(n)
    out = np.zeros((*v.shape, 2 * n))
    diag = np.arange(n)
    out[..., diag, diag] = k * 0.5 * np.tanh(0.5 * a * v)
    out[..., diag, n + diag] = v
    return out


class DynamicBasis(ParameterBasis):
    r"""The identifiable combinations of the inertial parameters and rotor inertias.

    The regressor is :func:`dynamic_regressor` (:data:`DYNAMIC_REGRESSOR`: 10 parameters per
    body, then one armature per joint), reduced over seeded random ``(q, dq, ddq)``. Base
    columns are preferred in the order armatures, first moments, rotational inertias, masses:
    the masses merge into the other parameters of a revolute chain and keep their URDF values
    (no division by a zero mass in :func:`equivalent_model`).
    """

    REGRESSOR: ClassVar[str] = DYNAMIC_REGRESSOR
    COLUMNS_PER_JOINT: ClassVar[int] = 11
    LABEL: ClassVar[str] = 'dynamics'
    SAMPLES: ClassVar[int] = 128
    #: URDFs round their angles (``1.5708`` for pi/2): columns that differ by such a
    #: rounding only (1e-6 relative on the xArm 6) cannot be told apart by any motion, so
    #: they count as dependent; the fit absorbs the rounding (:meth:`regressor_and_offset`).
    RTOL: ClassVar[float] = 1e-4
    TOLERANCE: ClassVar[float] = 1e-3

    @classmethod
    def _samples(cls, model: RobotModel, count: int, seed: int) -> tuple[FloatArray, ...]:
        low = np.maximum(model.lower, -np.pi)
        high = np.minimum(model.upper, np.pi)
        rng = np.random.default_rng(seed)
        q = rng.uniform(low, high, size=(count, model.n))
        dq = rng.uniform(-_BASIS_SPEED, _BASIS_SPEED, size=(count, model.n))
        ddq = rng.uniform(-_BASIS_ACCELERATION, _BASIS_ACCELERATION, size=(count, model.n))
        return q, dq, ddq

    @classmethod
    def _stack(cls, model: RobotModel, samples: tuple[FloatArray, ...]) -> FloatArray:
        return dynamic_regressor(model, *samples).reshape(-1, 11 * model.n)

    @classmethod
    def _priority(cls, n: int) -> list[list[int]]:
        return [
            [10 * n + j for j in range(n)],
            [10 * j + k for j in range(n) for k in (1, 2, 3)],
            [10 * j + k for j in range(n) for k in range(4, 10)],
            [10 * j for j in range(n)],
        ]

    @classmethod
    def nominal_parameters(cls, model: RobotModel) -> FloatArray:
        """Return the URDF's 10 parameters per body, then its armatures [kg·m²]."""
        return np.concatenate([model.dynamic_parameters(),
                               np.asarray(model.model.armature, dtype=float)])

    @classmethod
    def column_names(cls, model: RobotModel) -> tuple[str, ...]:
        """Return the name of every column (``link3.I_zz``, ``joint1.armature``)."""
        return (*super().column_names(model),
                *(f'{name}.armature' for name in model.joint_names))

    def regressor(self, model: RobotModel, q: ArrayLike, dq: ArrayLike,
                  ddq: ArrayLike) -> FloatArray:
        """Return the base regressor ``Y_b(q, dq, ddq)``, shape (..., n, r)."""
        return dynamic_regressor(model, q, dq, ddq)[..., self.base_columns]

    def regressor_and_offset(self, model: RobotModel, q: ArrayLike, dq: ArrayLike,
                             ddq: ArrayLike) -> tuple[FloatArray, FloatArray]:
        r"""Return ``Y_b`` (..., n, r) and the equivalent model's offset (..., n) [N·m].

        The inverse dynamics of :func:`equivalent_model` is exactly
        :math:`Y_b\theta_b + o` with :math:`o = Y\pi^0 - Y_b\theta_b^0`
        (:math:`\theta_b^0` the URDF's base parameters): zero where the dependent columns
        are exact combinations, and the URDF's angle rounding where they are not.
        """
        full = dynamic_regressor(model, q, dq, ddq)
        nominal = self.nominal_parameters(model)
        y_b = full[..., self.base_columns]
        return y_b, full @ nominal - y_b @ self.base_parameters(nominal)


def _inertia(values: FloatArray, body: str) -> pin.Inertia:
    """Return the pinocchio inertia of 10 dynamic parameters (a zero mass needs no moment)."""
    if abs(values[0]) > 1e-12:
        return pin.Inertia.FromDynamicParameters(values)
    if np.any(values[1:4] != 0.0):
        msg = (f'dynamics.parameters: {body} gets mass {values[0]:.3g} kg with first moments '
               f'{values[1:4].tolist()} kg·m, which no rigid body has')
        raise ConfigError(msg)
    i = values[4:]
    rot = np.array([[i[0], i[1], i[3]], [i[1], i[2], i[4]], [i[3], i[4], i[5]]])
    return pin.Inertia(0.0, np.zeros(3), rot)


def equivalent_model(model: RobotModel, basis: DynamicBasis,
                     parameters: ArrayLike) -> RobotModel:
    r"""Return the *equivalent* model: the URDF with the identified base parameters.

    Its parameters are :meth:`ParameterBasis.equivalent_parameters`: the URDF's, with the
    base entries replaced by :math:`\theta_b - \beta\pi^0_d`, so that its inverse dynamics
    is :math:`Y_b\theta_b` for every ``(q, dq, ddq)`` and its ``gravity``, ``mass_matrix``
    and ``coriolis`` are the identified ones (the armatures go to ``model.armature``, which
    pinocchio's ``rnea`` and ``crba`` add). The rotational inertias need not be physically
    consistent (pinocchio does not ask).

    Args:
        model: the robot model (kinematics; its inertias anchor the dependent parameters).
        basis: the base-parameter structure, checked against ``model``.
        parameters: ``theta_b``, (r,).

    Returns:
        A new :class:`RobotModel` (same joints, tip frame and TCP offset).

    Raises:
        ConfigError: the basis does not fit the model, or a body would get a zero mass with
            a non-zero first moment.
        DimensionMismatch, InvalidValue: ``parameters`` is not r finite numbers.
    """
    basis.validate(model)
    pi = basis.equivalent_parameters(basis.nominal_parameters(model), parameters)
    n = model.n
    names = basis.column_names(model)
    pm = pin.Model(model.model)
    for j in range(1, n + 1):
        body = names[10 * (j - 1)].split('.')[0]
        pm.inertias[j] = _inertia(np.array(pi[10 * (j - 1):10 * j]), body)
    pm.armature = np.array(pi[10 * n:], dtype=float)
    return RobotModel(pm, model.tip_frame, tuple(model.tcp_offset),
                      source=f'{model.source} (identified dynamics)')
