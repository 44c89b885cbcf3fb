# SPDX-License-Identifier: BSD-3-Clause
r"""Base parameters: the identifiable combinations of the parameters of a linear regressor.

A regressor linear in a parameter vector, :math:`\tau = Y\pi` (pinocchio's 10 dynamic
parameters per body, plus per-joint columns such as the armature), has *base* columns
(linearly independent over all motions), *dependent* columns (combinations of the base ones)
and columns that never act. :class:`ParameterBasis` finds them numerically, by a pivoted
Gram-Schmidt over a seeded random sample, in a priority order each regressor states, and
maps a full parameter vector to its base parameters and back to an *equivalent* full vector
(the URDF's, with the base entries replaced) that a pinocchio model can evaluate fast.
:class:`GravityBasis` is the static regressor's (gravity identification);
:class:`~nullspace_collision.core.identification.dynamic_model.DynamicBasis` the full
dynamic one with armature (``identify --dynamics``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
import pinocchio as pin

from ..arrays import FloatArray
from ..exceptions import ConfigError, DimensionMismatch, InvalidValue
from .model import RobotModel

__all__ = [
    'BASIS_POSTURES',
    'BASIS_RTOL',
    'BASIS_SEED',
    'DYNAMIC_PARAMETER_NAMES',
    'ZERO_COLUMN_RTOL',
    'GravityBasis',
    'ParameterBasis',
]

IntArray = NDArray[np.intp]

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
