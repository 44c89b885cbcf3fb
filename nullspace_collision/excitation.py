# SPDX-License-Identifier: BSD-3-Clause
r"""Excitation trajectories for dynamic identification: an optimised finite Fourier series.

Each joint follows a finite Fourier series (Swevers, Ganseman, Tukel, De Schutter and
Van Brussel, "Optimal robot excitation and identification", IEEE Trans. Robot. Autom. 13(5),
1997):

.. math::

    q_i(t) = q_{0,i} + \sum_{l=1}^{L} \frac{a_{il}}{\omega l}\sin(\omega l t)
             - \frac{b_{il}}{\omega l}\cos(\omega l t), \qquad \omega = 2\pi / T

so the trajectory is periodic with period :math:`T`. Two linear constraints per joint,
:math:`\sum_l a_{il} = 0` and :math:`\sum_l l\, b_{il} = 0`, make it start (and end) at rest,
:math:`\dot q(0) = \ddot q(0) = 0`, and the constant :math:`q_{0,i} = q_{s,i} + \sum_l
b_{il}/(\omega l)` puts it at the start posture :math:`q_s`. The remaining :math:`2(L-1)`
coefficients per joint are chosen to minimise the condition number of the stacked base
regressor along the trajectory,

.. math::

    W = \begin{bmatrix} Y(q, \dot q, \ddot q) & \mathrm{diag}(\ddot q) &
        \mathrm{diag}(\sigma(\alpha \dot q) - \tfrac12) & \mathrm{diag}(\dot q)\end{bmatrix}

(pinocchio's ``computeJointTorqueRegressor``, armature, sigmoid and viscous friction),
reduced to its independent columns and scaled to unit-norm columns, subject to the joint
position limits (less a margin), the velocity limits of the URDF and a given acceleration
limit (both times a speed factor), a workspace box for the TCP and the wrist and a minimum
height of the TCP, the wrist and the joint origins above the base plane. The optimiser is
SLSQP (scipy) from a seeded random start; the limits are linear in the coefficients, only the
workspace is not.

The result is written in the trajectory file format ``nullspace_collision-trajectory-v1``
(:mod:`nullspace_collision.trajectory_file`): a CSV with ``# key: value`` comments,
a header ``t,q.<joint>...,dq.<joint>...,ddq.<joint>...`` and one row per sample of one period.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize

from .arrays import FloatArray, IntArray
from .core.identification.dynamic_model import DynamicBasis, friction_regressor
from .core.identification.dynamic_model import dynamic_regressor as inertial_regressor
from .core.model import RobotModel
from .exceptions import ConfigError, DimensionMismatch, InvalidValue
from .trajectory_file import FORMAT as TRAJECTORY_FORMAT
from .trajectory_file import Trajectory, write_trajectory
from .trajectory_file import load_trajectory as read_trajectory
from .values import check_number

__all__ = [
    'DEFAULT_FRICTION_ALPHA',
    'DEFAULT_MAX_ACCELERATION',
    'DEFAULT_POSITION_MARGIN',
    'DEFAULT_SPEED_FACTOR',
    'TRAJECTORY_FORMAT',  # re-exported from trajectory_file
    'Excitation',
    'ExcitationSettings',
    'FourierSeries',
    'Margins',
    'Trajectory',  # re-exported from trajectory_file
    'base_columns',
    'condition_number',
    'design_excitation',
    'dynamic_regressor',
    'read_trajectory',  # re-exported from trajectory_file (load_trajectory)
    'write_trajectory',  # re-exported from trajectory_file
]


#: Steepness of the friction sigmoid in the regressor [s/rad] (the plateau is reached at a few
#: hundredths of a rad/s; the identified value does not change the design much).
DEFAULT_FRICTION_ALPHA = 100.0

#: Joint acceleration limit before the speed factor [rad/s^2].
DEFAULT_MAX_ACCELERATION = 10.0

#: Fraction of the velocity and acceleration limits the trajectory may use [-].
DEFAULT_SPEED_FACTOR = 0.5

#: Distance kept from each joint position limit [rad].
DEFAULT_POSITION_MARGIN = 0.1


#: Room the optimiser leaves inside the velocity and acceleration limits [-] and inside the
#: position limits and the workspace [rad or m] (see ``_Limits.tightened``).
TIGHTEN_FRACTION = 0.02
TIGHTEN_DISTANCE = 0.005


# -- the series ------------------------------------------------------------------------------
def _orthogonal_complement(direction: FloatArray) -> FloatArray:
    """Return an orthonormal basis (L, L-1) of the vectors orthogonal to ``direction`` (L,).

    Columns 2..L of the Householder reflection that maps ``e_1`` to the unit ``direction``:
    exact and the same on every machine (an SVD basis may differ in signs).
    """
    unit = direction / np.linalg.norm(direction)
    v = unit.copy()
    v[0] -= 1.0
    reflection = np.eye(unit.size) - 2.0 * np.outer(v, v) / float(v @ v)
    return np.asarray(reflection[:, 1:], dtype=float)


@dataclass(frozen=True)
class FourierSeries:
    r"""A finite Fourier series per joint (see the module docstring for the formula).

    Attributes:
        period: ``T`` [s].
        offset: ``q_0`` [rad], (n,).
        a: sine coefficients ``a_il`` [rad/s], (n, L).
        b: cosine coefficients ``b_il`` [rad/s], (n, L).
    """

    period: float
    offset: FloatArray
    a: FloatArray
    b: FloatArray

    def __post_init__(self) -> None:
        for array in (self.offset, self.a, self.b):
            array.setflags(write=False)

    @property
    def harmonics(self) -> int:
        """Return the number of harmonics L."""
        return int(self.a.shape[1])

    def _frequencies(self) -> FloatArray:
        return 2.0 * np.pi / self.period * np.arange(1, self.harmonics + 1, dtype=float)

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return ``q`` [rad], ``dq`` [rad/s] and ``ddq`` [rad/s^2] at times ``t`` [s], (T, n)."""
        times = np.asarray(t, dtype=float).reshape(-1)
        w = self._frequencies()
        s, c = np.sin(np.outer(times, w)), np.cos(np.outer(times, w))
        q = self.offset + s @ (self.a / w).T - c @ (self.b / w).T
        dq = c @ self.a.T + s @ self.b.T
        ddq = -(s * w) @ self.a.T + (c * w) @ self.b.T
        return q, dq, ddq

    def slowed(self, factor: float) -> FourierSeries:
        """Return the same path ``factor`` times slower: speeds / k, accelerations / k^2."""
        return FourierSeries(self.period * factor, self.offset.copy(), self.a / factor,
                             self.b / factor)


class _Parametrisation:
    """The free coefficients ``z`` (n, 2(L-1)) of series that start at rest at ``start``.

    ``a_i = N_a z_i[:L-1]`` and ``b_i = N_b z_i[L-1:]`` with ``N_a``, ``N_b`` orthonormal
    bases of the vectors orthogonal to ``(1, ..., 1)`` and ``(1, ..., L)``; then ``q``, ``dq``
    and ``ddq`` at fixed times are linear in ``z``: ``q = q_s + P_q z_i`` and so on.
    """

    def __init__(self, start: FloatArray, period: float, harmonics: int) -> None:
        self.start = start
        self.period = period
        self.harmonics = harmonics
        orders = np.arange(1, harmonics + 1, dtype=float)
        self.null_a = _orthogonal_complement(np.ones(harmonics))
        self.null_b = _orthogonal_complement(orders)
        self.w = 2.0 * np.pi / period * orders
        self.free = 2 * (harmonics - 1)

    def matrices(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return ``P_q``, ``P_dq``, ``P_ddq`` (T, 2(L-1)) at times ``t``."""
        s, c = np.sin(np.outer(t, self.w)), np.cos(np.outer(t, self.w))
        p_q = np.hstack([(s / self.w) @ self.null_a, ((1.0 - c) / self.w) @ self.null_b])
        p_dq = np.hstack([c @ self.null_a, s @ self.null_b])
        p_ddq = np.hstack([-(s * self.w) @ self.null_a, (c * self.w) @ self.null_b])
        return p_q, p_dq, p_ddq

    def series(self, x: FloatArray) -> FourierSeries:
        """Return the series of the free coefficients ``x`` (n * 2(L-1),)."""
        z = x.reshape(self.start.size, self.free)
        half = self.harmonics - 1
        a = z[:, :half] @ self.null_a.T
        b = z[:, half:] @ self.null_b.T
        offset = self.start + (b / self.w).sum(axis=1)
        return FourierSeries(self.period, offset, a, b)


# -- the regressor ---------------------------------------------------------------------------
def dynamic_regressor(model: RobotModel, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike,
                      friction_alpha: float = DEFAULT_FRICTION_ALPHA) -> FloatArray:
    r"""Return the regressor ``identify --dynamics`` fits, shape (..., n, 13 n).

    .. math::

        \tau = Y(q, \dot q, \ddot q)\,\pi + \mathrm{diag}(\ddot q)\,I_a
               + \mathrm{diag}(\sigma(\alpha\dot q) - \tfrac12)\,f_s
               + \mathrm{diag}(\dot q)\,f_v

    The identification's own columns, so that the design and the fit see one regressor:
    :func:`~nullspace_collision.core.identification.dynamic_model.dynamic_regressor`
    (pinocchio's 10 dynamic parameters per body, then the armature [kg·m²] of each joint)
    and :func:`~nullspace_collision.core.identification.dynamic_model.friction_regressor`
    with unit torque constants (the sigmoid amplitude [N·m] and the viscous friction
    [N·m·s/rad] of each joint).

    Args:
        model: the robot model.
        q: joint positions [rad], (..., n).
        dq: joint velocities [rad/s], (..., n).
        ddq: joint accelerations [rad/s^2], (..., n).
        friction_alpha: sigmoid steepness ``alpha`` [s/rad].
    """
    qs, dqs, ddqs = (np.asarray(v, dtype=float) for v in (q, dq, ddq))
    if not qs.shape == dqs.shape == ddqs.shape or qs.shape[-1:] != (model.n,):
        raise DimensionMismatch('q/dq/ddq', f'three arrays (..., {model.n})',
                                (qs.shape, dqs.shape, ddqs.shape))
    n = model.n
    friction = friction_regressor(dqs, np.ones(n), np.full(n, float(friction_alpha)))
    return np.concatenate([inertial_regressor(model, qs, dqs, ddqs), friction], axis=-1)


def base_columns(model: RobotModel) -> IntArray:
    """Return the independent columns of :func:`dynamic_regressor` (sorted indices).

    The base columns of the identification's
    :class:`~nullspace_collision.core.identification.dynamic_model.DynamicBasis` (so the
    condition number optimised here is the one of the fit), and every friction column.
    """
    n = model.n
    basis = DynamicBasis.from_model(model)
    return np.sort(np.concatenate([basis.base_columns, np.arange(11 * n, 13 * n)]))


def condition_number(stack: FloatArray) -> float:
    """Return the condition number of ``stack`` (rows, r) with its columns scaled to unit norm.

    Infinite if a column is zero or the columns are dependent.
    """
    norms = np.linalg.norm(stack, axis=0)
    if stack.shape[0] < stack.shape[1] or np.any(norms == 0.0):
        return math.inf
    singular = np.linalg.svd(stack / norms, compute_uv=False)
    return float(singular[0] / singular[-1]) if singular[-1] > 0.0 else math.inf


# -- settings and limits ---------------------------------------------------------------------
@dataclass(frozen=True)
class ExcitationSettings:
    """What the trajectory must satisfy and how it is searched for.

    Attributes:
        start: start (and end) posture [rad], (n,), in the model's joint order.
        period: ``T`` of the optimised series [s].
        harmonics: ``L`` (at least 2: the rest constraints take two coefficients a joint).
        max_acceleration: joint acceleration limit before the speed factor [rad/s^2], a
            number or (n,).
        speed_factor: fraction of the velocity and acceleration limits used, in (0, 1].
        position_margin: distance kept from the joint position limits [rad].
        box: ``(xmin, xmax, ymin, ymax, zmin, zmax)`` the TCP and the wrist stay in, in the
            base frame [m], or None.
        min_height: smallest height above the base plane of the TCP, the wrist and the
            origins of the third and later joints [m], or None.
        wrist_frame: the wrist's frame (default: the frame of the second-to-last joint).
        friction_alpha: sigmoid steepness in the regressor [s/rad].
        seed: seed of the random start.
        max_iterations: SLSQP iterations.
        slow_down: the optimised path is played this many times slower (period x k, speeds
            / k, accelerations / k^2).
    """

    start: tuple[float, ...]
    period: float = 10.0
    harmonics: int = 5
    max_acceleration: float | tuple[float, ...] = DEFAULT_MAX_ACCELERATION
    speed_factor: float = DEFAULT_SPEED_FACTOR
    position_margin: float = DEFAULT_POSITION_MARGIN
    box: tuple[float, ...] | None = None
    min_height: float | None = None
    wrist_frame: str | None = None
    friction_alpha: float = DEFAULT_FRICTION_ALPHA
    seed: int = 0
    max_iterations: int = 60
    slow_down: float = 1.0

    def __post_init__(self) -> None:
        check_number('period', self.period, low=0.0, low_open=True, unit='s')
        check_number('harmonics', self.harmonics, low=2, high=20, integer=True)
        check_number('speed_factor', self.speed_factor, low=0.0, low_open=True, high=1.0)
        check_number('position_margin', self.position_margin, low=0.0, unit='rad')
        check_number('friction_alpha', self.friction_alpha, low=0.0, unit='s/rad')
        check_number('seed', self.seed, low=0, integer=True)
        check_number('max_iterations', self.max_iterations, low=0, integer=True)
        check_number('slow_down', self.slow_down, low=1.0)
        for value in np.ravel(self.max_acceleration):
            check_number('max_acceleration', value, low=0.0, low_open=True, unit='rad/s^2')
        for value in self.start:
            check_number('start', value, unit='rad')
        if self.min_height is not None:
            check_number('min_height', self.min_height, unit='m')
        if self.box is not None:
            box = tuple(self.box)
            if len(box) != 6 or any(not math.isfinite(float(v)) for v in box) or any(
                    box[2 * k] >= box[2 * k + 1] for k in range(3)):
                raise InvalidValue('box', list(box), 'xmin,xmax,ymin,ymax,zmin,zmax with each '
                                                     'min < max [m]')


@dataclass(frozen=True)
class _Limits:
    """The limits in the model's order, and the points the workspace constraints apply to."""

    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    box: FloatArray | None  # (2, 3): min, max
    min_height: float | None
    points: tuple[tuple[str, FloatArray], ...]  # (frame, offset); the first two: TCP, wrist

    @classmethod
    def create(cls, model: RobotModel, settings: ExcitationSettings) -> _Limits:
        n = model.n
        lower = model.lower + settings.position_margin
        upper = model.upper - settings.position_margin
        if np.any(lower >= upper):
            bad = int(np.argmax(lower >= upper))
            raise InvalidValue('position_margin', settings.position_margin,
                               f'less than half the range of {model.joint_names[bad]}')
        urdf_velocity = np.asarray(model.velocity_limit, dtype=float)
        if np.any(~np.isfinite(urdf_velocity) | (urdf_velocity <= 0.0)):
            raise ConfigError(f'{model.source}: joint velocity limits {urdf_velocity.tolist()} '
                              f'[rad/s], expected positive finite <limit velocity=...> values')
        accel = np.broadcast_to(np.asarray(settings.max_acceleration, dtype=float), (n,)) \
            if np.size(settings.max_acceleration) in (1, n) else None
        if accel is None:
            raise DimensionMismatch('max_acceleration', f'one value or ({n},)',
                                    np.shape(settings.max_acceleration))
        wrist = settings.wrist_frame or model.joint_names[-2]
        model.frame_id(wrist)  # an unknown frame lists the valid ones
        zero = np.zeros(3)
        points = [(model.tip_frame, np.asarray(model.tcp_offset)), (wrist, zero)]
        points += [(name, zero) for name in model.joint_names[2:] if name != wrist]
        box = None if settings.box is None else np.asarray(settings.box, float).reshape(3, 2).T
        return cls(lower, upper, settings.speed_factor * urdf_velocity,
                   settings.speed_factor * accel.copy(), box, settings.min_height,
                   tuple(points))

    def tightened(self, model: RobotModel, start: FloatArray) -> _Limits:
        """Return these limits with a little room (what the optimiser aims inside).

        Velocities and accelerations by :data:`TIGHTEN_FRACTION`; positions and workspace by
        :data:`TIGHTEN_DISTANCE`, or by half the start's own room if that is less (the start
        is on every trajectory, so it must stay feasible). The optimiser sees the limits only
        on a grid; the room keeps the samples between its points inside the true limits, so
        the final scaling into them rarely has anything to do.
        """
        room = min(TIGHTEN_DISTANCE, 0.5 * float(np.min(np.minimum(start - self.lower,
                                                                   self.upper - start))))
        ws_room = 0.0
        if self.workspace:
            ws_room = min(TIGHTEN_DISTANCE,
                          0.5 * float(self.workspace_slack(model, start[None]).min()))
        box = None if self.box is None else self.box + np.array([[ws_room], [-ws_room]])
        height = None if self.min_height is None else self.min_height + ws_room
        keep = 1.0 - TIGHTEN_FRACTION
        return _Limits(self.lower + room, self.upper - room, keep * self.velocity,
                       keep * self.acceleration, box, height, self.points)

    @property
    def workspace(self) -> bool:
        """Return whether there is any workspace constraint."""
        return self.box is not None or self.min_height is not None

    def workspace_slack(self, model: RobotModel, q: FloatArray) -> FloatArray:
        """Return the workspace constraints at ``q`` (T, n) as values >= 0 when met [m]."""
        parts = [np.zeros((q.shape[0], 0))]
        for k, (frame, offset) in enumerate(self.points):
            p = model.frame_pose(q, frame, offset)[:, :3, 3]
            if self.box is not None and k < 2:
                parts += [p - self.box[0], self.box[1] - p]
            if self.min_height is not None:
                parts.append(p[:, 2:] - self.min_height)
        return np.hstack(parts)

    def workspace_jacobian(self, model: RobotModel, q: FloatArray,
                           p_q: FloatArray) -> FloatArray:
        """Return d(workspace_slack)/dx, (T * constraints, n * free), row order as the slack."""
        parts = []
        for k, (frame, offset) in enumerate(self.points):
            jac = model.point_jacobian(q, frame, offset)[:, :3, :]  # (T, 3, n)
            if self.box is not None and k < 2:
                parts += [jac, -jac]
            if self.min_height is not None:
                parts.append(jac[:, 2:, :])
        stacked = np.concatenate(parts, axis=1)  # (T, c, n)
        full = np.einsum('tci,tj->tcij', stacked, p_q)
        return full.reshape(q.shape[0] * stacked.shape[1], -1)


# -- the result ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Margins:
    """How far a sampled trajectory stays from its limits (negative: a limit is exceeded).

    Attributes:
        position: least distance to the joint position limits less the margin [rad], (n,).
        velocity: allowed minus peak joint speed [rad/s], (n,).
        acceleration: allowed minus peak joint acceleration [rad/s^2], (n,).
        workspace: least distance of the TCP and wrist to the box faces and of the checked
            points to the minimum height [m] (inf without workspace constraints).
        peak_velocity: peak joint speed [rad/s], (n,).
        peak_acceleration: peak joint acceleration [rad/s^2], (n,).
    """

    position: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    workspace: float
    peak_velocity: FloatArray
    peak_acceleration: FloatArray

    @property
    def least(self) -> float:
        """Return the smallest of all margins (>= 0: every limit holds)."""
        return float(min(self.position.min(), self.velocity.min(), self.acceleration.min(),
                         self.workspace))


@dataclass(frozen=True)
class Excitation:
    """An optimised excitation trajectory and what it achieves.

    Attributes:
        trajectory: the samples at the requested rate (row 0 exactly the start, at rest).
        series: the optimised series (after the slow-down).
        naive: the random start of the optimisation, scaled into the limits (the comparison).
        condition_number: of the scaled base regressor over ``trajectory``.
        naive_condition_number: the same over the naive series at the same rate.
        margins: of ``trajectory`` to the limits.
        columns: the independent regressor columns used (see :func:`base_columns`).
        iterations: SLSQP iterations used.
    """

    trajectory: Trajectory
    series: FourierSeries
    naive: FourierSeries
    condition_number: float
    naive_condition_number: float
    margins: Margins
    columns: IntArray
    iterations: int


def _samples(period: float, rate_hz: float) -> FloatArray:
    count = round(period * rate_hz)
    if count < 2 or abs(period * rate_hz - count) > 1e-6:
        raise InvalidValue('rate', rate_hz, f'a rate [Hz] that puts a whole number of samples '
                                            f'(at least 2) in the period of {period:g} s')
    return np.arange(count) / rate_hz


def _margins(model: RobotModel, limits: _Limits, q: FloatArray, dq: FloatArray,
             ddq: FloatArray) -> Margins:
    position = np.minimum(q.min(axis=0) - limits.lower, limits.upper - q.max(axis=0))
    peak_v, peak_a = np.abs(dq).max(axis=0), np.abs(ddq).max(axis=0)
    workspace = math.inf
    if limits.workspace:
        workspace = float(limits.workspace_slack(model, q).min())
    return Margins(position, limits.velocity - peak_v, limits.acceleration - peak_a, workspace,
                   peak_v, peak_a)


def _feasible_scale(model: RobotModel, limits: _Limits, start: FloatArray,
                    delta: tuple[FloatArray, FloatArray, FloatArray]) -> float:
    """Return the largest ``s`` in [0, 1] for which ``start + s * delta`` meets every limit.

    ``delta`` is (q - start, dq, ddq) on a time grid; the joint limits give ``s`` in closed
    form, the workspace by bisection (its constraints are not linear in ``s``).
    """
    dq_, dv, da = delta
    with np.errstate(divide='ignore'):
        bounds = [1.0,
                  *np.where(dq_ > 0, (limits.upper - start) / dq_, np.inf).ravel(),
                  *np.where(dq_ < 0, (limits.lower - start) / dq_, np.inf).ravel(),
                  *(limits.velocity / np.abs(dv)).ravel(),
                  *(limits.acceleration / np.abs(da)).ravel()]
    scale = float(min(bounds))
    if not limits.workspace:
        return scale

    def ok(s: float) -> bool:
        return bool(limits.workspace_slack(model, start + s * dq_).min() >= 0.0)

    if ok(scale):
        return scale
    low, high = 0.0, scale
    for _ in range(40):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if ok(mid) else (low, mid)
    return low


class _Problem:
    """The optimisation: objective, constraints and their Jacobians in the free coefficients."""

    def __init__(self, model: RobotModel, settings: ExcitationSettings, limits: _Limits,
                 start: FloatArray, columns: IntArray) -> None:
        self.model, self.settings, self.limits = model, settings, limits
        self.start, self.columns = start, columns
        self.param = _Parametrisation(start, settings.period, settings.harmonics)
        points = max(48, 12 * settings.harmonics)
        self.check = self.param.matrices(np.arange(points) * settings.period / points)
        objective_points = max(48, 12 * settings.harmonics)
        self.design = self.param.matrices(
            np.arange(objective_points) * settings.period / objective_points)
        self.linear = self._linear_constraints()
        self._cache: tuple[bytes, FloatArray] | None = None

    def states(self, x: FloatArray, mats: Sequence[FloatArray]) -> list[FloatArray]:
        """Return (q - start, dq, ddq) on the grid of ``mats``, each (T, n)."""
        z = x.reshape(self.start.size, self.param.free)
        return [m @ z.T for m in mats]

    def cost(self, x: FloatArray) -> float:
        """Return log(condition number) of the base regressor on the objective grid."""
        dq_, dv, da = self.states(x, self.design)
        w = dynamic_regressor(self.model, self.start + dq_, dv, da,
                              self.settings.friction_alpha)
        blocks = w[:, :, self.columns]  # (T, n, r)
        # The Gram matrix as a sum of small per-sample products: one large product would go
        # to a multi-threaded BLAS, which is many times slower on a loaded machine.
        gram = (blocks.transpose(0, 2, 1) @ blocks).sum(axis=0)
        norms = np.sqrt(np.diag(gram))
        if np.any(norms == 0.0):
            return 1e3
        # Its eigenvalues are the squared singular values of the column-scaled stack
        # (conditions up to 1e6 lose nothing that matters here).
        eigen = np.linalg.eigvalsh(gram / np.outer(norms, norms))
        return 0.5 * math.log(eigen[-1] / eigen[0]) if eigen[0] > 0.0 else 1e3

    def _linear_constraints(self) -> tuple[FloatArray, FloatArray]:
        """Return ``(A, c)`` with the joint limits on the check grid as ``A x + c >= 0``."""
        lim, n = self.limits, self.start.size
        mats = np.concatenate(self.check)  # (3T, free)
        high = np.concatenate([np.broadcast_to(lim.upper - self.start, self.check[0].shape[:1]
                                               + (n,)),
                               np.broadcast_to(lim.velocity, (self.check[1].shape[0], n)),
                               np.broadcast_to(lim.acceleration, (self.check[2].shape[0], n))])
        low = np.concatenate([np.broadcast_to(lim.lower - self.start, (self.check[0].shape[0],
                                                                        n)),
                              -np.broadcast_to(lim.velocity, (self.check[1].shape[0], n)),
                              -np.broadcast_to(lim.acceleration, (self.check[2].shape[0], n))])
        a = np.einsum('kj,ip->kipj', mats, np.eye(n)).reshape(mats.shape[0] * n, -1)
        return np.vstack([a, -a]), np.concatenate([-low.ravel(), high.ravel()])

    def _workspace(self, x: FloatArray) -> FloatArray:
        key = x.tobytes()
        if self._cache is None or self._cache[0] != key:
            q = self.start + self.states(x, self.check[:1])[0]
            self._cache = (key, q)
        return self._cache[1]

    def constraints(self) -> list[dict[str, object]]:
        """Return the constraints in scipy's SLSQP form."""
        a, c = self.linear
        out: list[dict[str, object]] = [
            {'type': 'ineq', 'fun': lambda x: a @ x + c, 'jac': lambda x: a}]
        if self.limits.workspace:
            out.append({
                'type': 'ineq',
                'fun': lambda x: self.limits.workspace_slack(self.model,
                                                             self._workspace(x)).ravel(),
                'jac': lambda x: self.limits.workspace_jacobian(self.model, self._workspace(x),
                                                                self.check[0]),
            })
        return out

    def scaled(self, x: FloatArray, grid: FloatArray, limits: _Limits) -> FloatArray:
        """Return ``x`` scaled into ``limits`` on the check grid and on ``grid`` [s]."""
        both = [np.vstack(pair) for pair in zip(self.check, self.param.matrices(grid),
                                                strict=True)]
        q, dq, ddq = self.states(x, both)
        return x * _feasible_scale(self.model, limits, self.start, (q, dq, ddq))


def _check_start(model: RobotModel, limits: _Limits, settings: ExcitationSettings) -> FloatArray:
    start = np.asarray(settings.start, dtype=float)
    if start.shape != (model.n,):
        raise DimensionMismatch('start', f'({model.n},) joint positions [rad]', start.shape)
    if np.any(start < limits.lower) or np.any(start > limits.upper):
        raise InvalidValue('start', start.tolist(), f'a posture at least '
                           f'{settings.position_margin:g} rad inside the joint limits')
    if limits.workspace and limits.workspace_slack(model, start[None]).min() < 0.0:
        raise InvalidValue('start', start.tolist(), 'a posture with the TCP and the wrist '
                           'inside the box and above the minimum height')
    return start


def design_excitation(model: RobotModel, settings: ExcitationSettings,
                      rate_hz: float = 100.0,
                      on_iteration: Callable[[int, float], None] | None = None) -> Excitation:
    """Optimise an excitation trajectory and sample it at ``rate_hz``.

    Args:
        model: the robot model (joint limits, velocity limits, kinematics, regressor).
        settings: the start, limits, workspace and search settings.
        rate_hz: sample rate of the result [Hz] (a whole number of samples a period).
        on_iteration: called after each optimiser iteration with its number and the
            condition number on the search grid (progress).

    Returns:
        The trajectory, its series, condition numbers and margins.

    Raises:
        InvalidValue: the start is outside the limits or the workspace, or the rate does not
            divide the period.
        DimensionMismatch: ``start`` or ``max_acceleration`` has the wrong length.
    """
    check_number('rate', rate_hz, low=0.0, low_open=True, unit='Hz')
    limits = _Limits.create(model, settings)
    start = _check_start(model, limits, settings)
    grid = _samples(settings.period * settings.slow_down, rate_hz) / settings.slow_down
    columns = base_columns(model)
    problem = _Problem(model, settings, limits.tightened(model, start), start, columns)
    rng = np.random.default_rng(int(settings.seed))
    # The search sees only its own grid, so it does not depend on the rate or the slow-down;
    # the samples of the file are brought into the limits afterwards.
    x0 = problem.scaled(rng.standard_normal(model.n * problem.param.free), np.zeros(0),
                        problem.limits)
    count = iter(range(1, int(settings.max_iterations) + 1))

    def report(x: FloatArray) -> None:
        if on_iteration is not None:
            on_iteration(next(count, int(settings.max_iterations)), math.exp(problem.cost(x)))

    result = minimize(problem.cost, x0, method='SLSQP', constraints=problem.constraints(),
                      options={'maxiter': int(settings.max_iterations), 'ftol': 1e-6},
                      callback=report)
    best = problem.scaled(np.asarray(result.x, dtype=float), grid, limits)
    x0 = problem.scaled(x0, grid, limits)
    if problem.cost(best) > problem.cost(x0):
        best = x0
    series = problem.param.series(best).slowed(settings.slow_down)
    naive = problem.param.series(x0).slowed(settings.slow_down)
    trajectory, cond = _sampled(model, series, rate_hz, columns, settings)
    _, naive_cond = _sampled(model, naive, rate_hz, columns, settings)
    q, dq, ddq = trajectory.q, trajectory.dq, trajectory.ddq
    return Excitation(trajectory, series, naive, cond, naive_cond,
                      _margins(model, limits, q, dq, ddq), columns, int(result.nit))


def _sampled(model: RobotModel, series: FourierSeries, rate_hz: float, columns: IntArray,
             settings: ExcitationSettings) -> tuple[Trajectory, float]:
    """Return the samples of ``series`` (row 0 set exactly to the start, at rest) and cond."""
    t = _samples(series.period, rate_hz)
    q, dq, ddq = series.evaluate(t)
    q[0], dq[0], ddq[0] = settings.start, 0.0, 0.0  # the series gives them to 1e-16
    w = dynamic_regressor(model, q, dq, ddq, settings.friction_alpha)
    cond = condition_number(w.reshape(-1, w.shape[-1])[:, columns])
    for array in (t, q, dq, ddq):
        array.setflags(write=False)
    return Trajectory(model.joint_names, float(rate_hz), series.period, t, q, dq, ddq, {}), cond
