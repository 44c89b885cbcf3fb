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

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar, Literal, Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
import pinocchio as pin

from ..arrays import FloatArray
from ..exceptions import ConfigError, DimensionMismatch, InvalidValue
from .kinematics import Kinematics, unsupported_joints
from .model import VECTORISED_MIN_BATCH_GRAVITY, RobotModel

__all__ = [
    'DYNAMIC_PARAMETER_NAMES',
    'FrictionParameters',
    'GravityBasis',
    'GravityModel',
    'IdentifiedGravity',
    'ParameterBasis',
    'TorqueEstimator',
    'VelocityEstimator',
    'sigmoid_friction',
]

IntArray = NDArray[np.intp]
EffortUnit = Literal['current', 'torque']
GravityChoice = Literal['urdf', 'identified', 'none']

#: pinocchio's order of the 10 dynamic parameters of one body (``Inertia.toDynamicParameters``):
#: mass [kg], first moments [kg·m], rotational inertia about the joint frame origin [kg·m²].
DYNAMIC_PARAMETER_NAMES: tuple[str, ...] = (
    'm', 'mc_x', 'mc_y', 'mc_z', 'I_xx', 'I_xy', 'I_yy', 'I_xz', 'I_yz', 'I_zz')

#: A column of the stacked regressor whose residual, relative to its own norm, is below this
#: is a combination of the columns already chosen (the gap is ~1e-14 against ~1 on the xArm 6).
BASIS_RTOL = 1e-8

#: A column whose norm is below this times the largest column norm is rounding noise (such as
#: ``link2.mc_z``, at 1e-17 relative: it lies on joint 2's axis).
ZERO_COLUMN_RTOL = 1e-10

#: Postures (and the seed) that :class:`GravityBasis` samples to find the structure; fixed so
#: the basis of a given URDF is reproducible.
BASIS_POSTURES = 64
BASIS_SEED = 20260420


def _vector(name: str, value: ArrayLike, n: int, *, nonzero: bool = False) -> FloatArray:
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise DimensionMismatch(name, f'({n},)', arr.shape)
    if not np.all(np.isfinite(arr)):
        raise InvalidValue(name, arr.tolist(), 'finite numbers')
    if nonzero and np.any(arr == 0.0):
        raise InvalidValue(name, arr.tolist(), 'non-zero numbers')
    arr.setflags(write=False)
    return arr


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


def _basis_postures(model: RobotModel, count: int = BASIS_POSTURES,
                    seed: int = BASIS_SEED) -> FloatArray:
    """Return ``count`` seeded random postures inside the joint limits (clipped to ±pi)."""
    low = np.maximum(model.lower, -np.pi)
    high = np.minimum(model.upper, np.pi)
    rng = np.random.default_rng(seed)
    return np.asarray(rng.uniform(low, high, size=(count, model.n)), dtype=float)


def _select_columns(stack: FloatArray, order: Sequence[Sequence[int]],
                    rtol: float) -> list[int]:
    """Return independent columns of ``stack``: pivoted Gram-Schmidt within priority groups.

    In each group, the column with the largest residual (relative to its own norm) after
    projection on the columns already chosen is taken next, until every residual of the group
    is below ``rtol``; ties within 1e-6 go to the lower index, so the choice is reproducible.
    """
    norms = np.linalg.norm(stack, axis=0)
    floor = ZERO_COLUMN_RTOL * max(float(norms.max(initial=0.0)), 1e-300)
    basis = np.zeros((stack.shape[0], 0))
    chosen: list[int] = []
    for group in order:
        left = [c for c in group if norms[c] > floor]
        while left:
            cols = stack[:, left]
            resid = cols - basis @ (basis.T @ cols)
            resid = resid - basis @ (basis.T @ resid)  # re-orthogonalise once
            rel = np.linalg.norm(resid, axis=0) / norms[left]
            best = float(rel.max())
            if best < rtol:
                break
            pick = next(k for k, value in enumerate(rel) if value >= best - 1e-6)
            unit = resid[:, pick] / np.linalg.norm(resid[:, pick])
            basis = np.column_stack([basis, unit])
            chosen.append(left.pop(pick))
    return chosen


@dataclass(frozen=True)
class ParameterBasis:
    r"""The identifiable combinations of the parameters of a regressor linear in them.

    With :math:`Y` a regressor whose columns are indexed by the stacked parameters
    :math:`\pi` (:attr:`REGRESSOR` names the convention), the columns split into *base*
    columns :math:`b` (linearly independent over all samples), *dependent* columns :math:`d`
    with :math:`Y_d = Y_b \beta` for every sample, and columns that are always zero. Then

    .. math:: Y\pi = Y_b\,\theta_b, \qquad \theta_b = \pi_b + \beta\,\pi_d .

    The structure is found numerically from a seeded sample stack (:meth:`from_model`); a
    subclass says which regressor, which samples and which columns to prefer.

    Attributes:
        joints: number of joints n.
        base_columns: indices ``b`` into the parameters, (r,).
        dependent_columns: indices ``d`` (columns that matter but are not base), (k,).
        combination: ``beta`` (r, k).
    """

    joints: int
    base_columns: IntArray
    dependent_columns: IntArray
    combination: FloatArray

    #: Name of the regressor convention (the ``regressor`` key of a parameters file).
    REGRESSOR: ClassVar[str] = ''
    #: Number of parameters per joint (the regressor has this times n columns).
    COLUMNS_PER_JOINT: ClassVar[int] = 10
    #: The file section these parameters live in, for messages.
    LABEL: ClassVar[str] = 'basis'
    #: Samples stacked by :meth:`from_model`.
    SAMPLES: ClassVar[int] = BASIS_POSTURES
    #: Default relative residual below which a column is dependent (:meth:`from_model`).
    RTOL: ClassVar[float] = BASIS_RTOL
    #: Default relative residual :meth:`validate` allows.
    TOLERANCE: ClassVar[float] = 1e-7

    def __post_init__(self) -> None:
        for array in (self.base_columns, self.dependent_columns, self.combination):
            array.setflags(write=False)

    # -- what a subclass defines ---------------------------------------------------------------
    @classmethod
    def _samples(cls, model: RobotModel, count: int, seed: int) -> tuple[FloatArray, ...]:
        """Return the seeded arguments of :meth:`_stack` (postures, velocities, ...)."""
        raise NotImplementedError

    @classmethod
    def _stack(cls, model: RobotModel, samples: tuple[FloatArray, ...]) -> FloatArray:
        """Return the regressors of ``samples`` stacked: (rows, columns per joint * n)."""
        raise NotImplementedError

    @classmethod
    def _priority(cls, n: int) -> list[list[int]]:
        """Return the column groups in the order they are preferred as base columns."""
        raise NotImplementedError

    @classmethod
    def nominal_parameters(cls, model: RobotModel) -> FloatArray:
        """Return the model's own parameters ``pi`` in the regressor's column order."""
        raise NotImplementedError

    @classmethod
    def column_names(cls, model: RobotModel) -> tuple[str, ...]:
        """Return the name of every column (``link3.mc_x``)."""
        bodies = _body_names(model)
        return tuple(f'{bodies[c // 10]}.{DYNAMIC_PARAMETER_NAMES[c % 10]}'
                     for c in range(10 * model.n))

    # -- shared ---------------------------------------------------------------------------------
    @classmethod
    def create(cls: type[_Basis], joints: int, base_columns: ArrayLike,
               dependent_columns: ArrayLike, combination: ArrayLike) -> _Basis:
        """Return a validated basis from stored values (a file, say).

        Args:
            joints: number of joints n.
            base_columns: base column indices, (r,), distinct, in range of the regressor.
            dependent_columns: dependent column indices, (k,), distinct from the base ones.
            combination: ``beta``, (r, k).

        Returns:
            The basis.

        Raises:
            DimensionMismatch: ``combination`` is not (r, k).
            InvalidValue: an index is out of range, repeated or not an integer.
        """
        total = cls.COLUMNS_PER_JOINT * joints
        cols = []
        for name, values in (('base_columns', base_columns),
                             ('dependent_columns', dependent_columns)):
            arr = np.array(values, dtype=float).reshape(-1)
            if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
                raise InvalidValue(name, arr.tolist(), 'integer column indices')
            idx = arr.astype(np.intp)
            if np.any(idx < 0) or np.any(idx >= total):
                raise InvalidValue(name, idx.tolist(), f'indices in [0, {total})')
            cols.append(idx)
        base, dep = cols
        if base.size == 0:
            raise InvalidValue('base_columns', '[]', 'at least one base column')
        every = np.concatenate([base, dep])
        if np.unique(every).size != every.size:
            raise InvalidValue('base_columns/dependent_columns', every.tolist(),
                               'distinct indices')
        beta = np.array(combination, dtype=float)
        if dep.size == 0 and beta.size == 0:
            beta = np.zeros((base.size, 0))
        if beta.shape != (base.size, dep.size):
            raise DimensionMismatch('combination', f'({base.size}, {dep.size})', beta.shape)
        if not np.all(np.isfinite(beta)):
            raise InvalidValue('combination', 'a non-finite value', 'finite numbers')
        return cls(int(joints), base, dep, beta)

    @classmethod
    def from_model(cls: type[_Basis], model: RobotModel, *, postures: int | None = None,
                   seed: int = BASIS_SEED, rtol: float | None = None) -> _Basis:
        """Return the base parameters of ``model``'s kinematics (its inertias play no part).

        Columns are chosen by a column-pivoted Gram-Schmidt over the regressors of
        ``postures`` seeded random samples, group by group in :meth:`_priority` order, so
        the preferred parameters become base parameters and the others keep their URDF
        values in the equivalent model.

        Args:
            model: the robot model.
            postures: number of random samples stacked (default :attr:`SAMPLES`).
            seed: seed of the samples.
            rtol: relative residual below which a column is dependent (default :attr:`RTOL`).

        Returns:
            The basis, with ``beta`` from a least-squares fit of the dependent columns.
        """
        count = cls.SAMPLES if postures is None else postures
        stack = cls._stack(model, cls._samples(model, count, seed))
        n = model.n
        base = _select_columns(stack, cls._priority(n), cls.RTOL if rtol is None else rtol)
        norms = np.linalg.norm(stack, axis=0)
        floor = ZERO_COLUMN_RTOL * float(norms.max(initial=0.0))
        dep = [c for c in range(cls.COLUMNS_PER_JOINT * n)
               if c not in base and norms[c] > floor]
        base_arr = np.sort(np.asarray(base, dtype=np.intp))
        dep_arr = np.asarray(dep, dtype=np.intp)
        if dep_arr.size:
            beta, *_ = np.linalg.lstsq(stack[:, base_arr], stack[:, dep_arr], rcond=None)
            beta[np.abs(beta) < 1e-12] = 0.0
        else:
            beta = np.zeros((base_arr.size, 0))
        return cls(n, base_arr, dep_arr, np.asarray(beta, dtype=float))

    @property
    def size(self) -> int:
        """Return the number r of base parameters."""
        return int(self.base_columns.size)

    def validate(self, model: RobotModel, *, tolerance: float | None = None) -> None:
        """Check that this basis describes ``model``'s regressor exactly.

        Args:
            model: the robot model the parameters will be used with.
            tolerance: relative residual allowed (default :attr:`TOLERANCE`).

        Raises:
            ConfigError: the basis is for another number of joints, its base columns are
                dependent, or some column of the model's regressor is not reproduced.
        """
        label = self.LABEL
        tolerance = self.TOLERANCE if tolerance is None else tolerance
        if model.n != self.joints:
            msg = (f'{label}.base_columns: the basis is for {self.joints} joints, the model '
                   f'{model.source} has {model.n}')
            raise ConfigError(msg)
        stack = self._stack(model, self._samples(model, max(32, self.SAMPLES // 2),
                                                 BASIS_SEED + 1))
        scale = max(float(np.abs(stack).max()), 1e-300)
        y_b = stack[:, self.base_columns]
        singular = np.linalg.svd(y_b, compute_uv=False)
        if singular[-1] < 1e-9 * singular[0]:
            msg = (f'{label}.base_columns: {self.base_columns.tolist()} are not independent '
                   f'for the model {model.source}: the file was identified for different '
                   f'kinematics')
            raise ConfigError(msg)
        predicted = y_b @ self.combination
        error = np.abs(predicted - stack[:, self.dependent_columns]).max(initial=0.0)
        other = np.setdiff1d(np.arange(self.COLUMNS_PER_JOINT * self.joints),
                             np.concatenate([self.base_columns, self.dependent_columns]))
        stray = np.abs(stack[:, other]).max(initial=0.0)
        if error > tolerance * scale or stray > tolerance * scale:
            msg = (f'{label}.combination: the basis does not reproduce the {label} regressor '
                   f'of {model.source} (residual {max(error, stray) / scale:.2e} relative, '
                   f'expected < {tolerance:g}): the file was identified for different '
                   f'kinematics')
            raise ConfigError(msg)

    def base_parameters(self, pi: ArrayLike) -> FloatArray:
        r"""Return :math:`\theta_b = \pi_b + \beta \pi_d` for full parameters ``pi`` (..., p)."""
        p = np.asarray(pi, dtype=float)
        total = self.COLUMNS_PER_JOINT * self.joints
        if p.ndim < 1 or p.shape[-1] != total:
            raise DimensionMismatch('pi', f'(..., {total})', p.shape)
        out = p[..., self.base_columns] + p[..., self.dependent_columns] @ self.combination.T
        return np.asarray(out, dtype=float)

    def equivalent_parameters(self, nominal: ArrayLike, theta: ArrayLike) -> FloatArray:
        r"""Return full parameters that reproduce ``theta``: the *equivalent* parameters.

        .. math:: \pi^{eq} = \pi^0, \quad \pi^{eq}_b = \theta_b - \beta\,\pi^0_d

        so that :math:`Y\pi^{eq} = Y_b\theta_b` for every sample while the dependent (and
        the never-seen) parameters keep their nominal values.

        Args:
            nominal: ``pi^0`` (p,), the model's own parameters (:meth:`nominal_parameters`).
            theta: ``theta_b`` (r,).

        Returns:
            ``pi^eq`` (p,), read-only.
        """
        total = self.COLUMNS_PER_JOINT * self.joints
        pi0 = _vector('nominal_parameters', nominal, total)
        th = _vector(f'{self.LABEL}_parameters', theta, self.size)
        out = pi0.copy()
        out[self.base_columns] = th - self.combination @ pi0[self.dependent_columns]
        out.setflags(write=False)
        return out

    def names(self, model: RobotModel) -> tuple[str, ...]:
        """Return a readable name of each base parameter (``link5.mc_y + 0.0775*link6.m``)."""
        columns = self.column_names(model)
        out = []
        for row, c in enumerate(self.base_columns):
            terms = [columns[int(c)]]
            for k, d in enumerate(self.dependent_columns):
                coef = self.combination[row, k]
                if abs(coef) > 1e-9:
                    sign = '-' if coef < 0 else '+'
                    terms.append(f'{sign} {abs(coef):.4g}*{columns[int(d)]}')
            out.append(' '.join(terms))
        return tuple(out)


_Basis = TypeVar('_Basis', bound=ParameterBasis)


@dataclass(frozen=True)
class GravityBasis(ParameterBasis):
    r"""The identifiable combinations of the gravity parameters of a kinematic chain.

    :math:`Y(q) \in \mathbb{R}^{n \times 10n}` is the static regressor (pinocchio's
    ``computeJointTorqueRegressor`` at zero velocity and acceleration) with
    :math:`g(q) = Y(q)\pi = Y_b(q)\theta_b`. Columns that never affect gravity are the
    rotational inertias, and parameters whose torque is always zero (everything of link 1
    when joint 1 is vertical). First moments are preferred as base columns, then masses, so
    the masses keep their URDF values in :class:`IdentifiedGravity`.
    """

    REGRESSOR: ClassVar[str] = 'pinocchio-static-v1'
    COLUMNS_PER_JOINT: ClassVar[int] = 10
    LABEL: ClassVar[str] = 'gravity'
    SAMPLES: ClassVar[int] = BASIS_POSTURES

    @classmethod
    def _samples(cls, model: RobotModel, count: int, seed: int) -> tuple[FloatArray, ...]:
        return (_basis_postures(model, count, seed),)

    @classmethod
    def _stack(cls, model: RobotModel, samples: tuple[FloatArray, ...]) -> FloatArray:
        return model.gravity_regressor(samples[0]).reshape(-1, 10 * model.n)

    @classmethod
    def _priority(cls, n: int) -> list[list[int]]:
        return [
            [10 * j + k for j in range(n) for k in (1, 2, 3)],
            [10 * j for j in range(n)],
            [10 * j + k for j in range(n) for k in range(4, 10)],
        ]

    @classmethod
    def nominal_parameters(cls, model: RobotModel) -> FloatArray:
        """Return the URDF's dynamic parameters, 10 per body."""
        return model.dynamic_parameters()

    def regressor(self, model: RobotModel, q: ArrayLike) -> FloatArray:
        """Return the base regressor ``Y_b(q)`` [N·m per parameter unit], shape (..., n, r)."""
        return model.gravity_regressor(q)[..., self.base_columns]


def _body_names(model: RobotModel) -> list[str]:
    """Return the name of the body (link) moved by each joint, in joint order."""
    names = [f'body{j}' for j in range(1, model.n + 1)]
    for frame in model.model.frames:
        j = int(frame.parentJoint)
        if frame.type == pin.FrameType.BODY and 1 <= j <= model.n and names[j - 1] == f'body{j}':
            names[j - 1] = frame.name
    return names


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
