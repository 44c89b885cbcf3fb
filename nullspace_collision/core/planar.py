# SPDX-License-Identifier: BSD-3-Clause
r"""The paper's planar 2-DOF study (Okabe and Honda 2026, §3 and Table 1).

A planar two-link arm (links :math:`l_1, l_2`, joints about :math:`z`, links along :math:`x`)
holds its tool centre point (TCP) at :math:`r` under joint position control, so every external
force is counteracted statically:

.. math::

    \tau = \sum_k J_{c_k}^T f_k ,

with :math:`J_{c_k}` the 2×2 Jacobian of the point where :math:`f_k` acts. The task space is
``o = 2`` (:math:`f_x, f_y`), the limited task space :math:`V = v = [1, 1]^T` (``m = 1``) and
``n = 2``: one degree of static redundancy. A collision whose torque lies in
:math:`\mathrm{span}(J^T V)` gives :math:`\tau_n = 0` (the §5 blind spot);
:func:`blind_spot_force` solves for that force.

Kinematics are analytic and batched: ``q`` is (..., 2) [rad], points and forces (..., 2) [m],
[N], Jacobians (..., 2, 2) with rows :math:`[v_x, v_y]`, in the base frame.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ..arrays import FloatArray
from ..exceptions import DimensionMismatch, InvalidValue
from .nullspace import null_space_torque

__all__ = [
    'BlindSpot',
    'BranchStudy',
    'CaseResult',
    'Elbow',
    'ForceApplication',
    'LoadCase',
    'PAPER_CASES',
    'PAPER_COLLISION_DISTANCE',
    'PAPER_DIRECTIONS',
    'PAPER_LINKS',
    'PAPER_TARGET',
    'PAPER_THRESHOLD',
    'PaperStudy',
    'PlanarArm',
    'blind_spot_force',
    'joint_torque',
    'paper_study',
]


#: Inverse-kinematics branch: ``'down'`` has ``q2 >= 0``, ``'up'`` has ``q2 <= 0``. For a target
#: on the +x axis (the paper's), the elbow is then below or above the x axis.
Elbow = Literal['up', 'down']

_ELBOW_SIGN: dict[str, float] = {'down': 1.0, 'up': -1.0}

#: Link lengths ``(l1, l2)`` of the paper's arm [m].
PAPER_LINKS = (0.2, 0.15)
#: TCP position held by the joint position controllers [m].
PAPER_TARGET = (0.3, 0.0)
#: Limited task space ``V = v = [1, 1]^T`` (o = 2, m = 1), as a column.
PAPER_DIRECTIONS = ((1.0,), (1.0,))
#: Collision detection threshold ``sigma`` [N·m].
PAPER_THRESHOLD = 1e-5
#: Distance of the c2 and c3 collision point from joint 2, on link 2 [m].
PAPER_COLLISION_DISTANCE = 0.075


def _finite_array(name: str, value: ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InvalidValue(name, np.ravel(arr).tolist(), 'finite numbers')
    return arr


def _planar(name: str, value: ArrayLike) -> FloatArray:
    arr = _finite_array(name, value)
    if arr.ndim < 1 or arr.shape[-1] != 2:
        raise DimensionMismatch(name, '(..., 2)', arr.shape)
    return arr


@dataclass(frozen=True)
class PlanarArm:
    """A planar two-link arm with revolute joints about z; link ``k`` lies along its x axis.

    Joint 1 is at the origin of the base frame; ``q1`` is the angle of link 1 from the base x
    axis and ``q2`` that of link 2 from link 1 [rad].

    Attributes:
        l1: length of link 1, joint 1 to joint 2 [m].
        l2: length of link 2, joint 2 to the TCP [m].

    Raises:
        InvalidValue: a length is not a positive finite number.
    """

    l1: float = PAPER_LINKS[0]
    l2: float = PAPER_LINKS[1]

    def __post_init__(self) -> None:
        for name in ('l1', 'l2'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InvalidValue(name, value, 'a positive link length [m]')

    def length(self, link: int) -> float:
        """Return the length of ``link`` (1 or 2) [m].

        Raises:
            InvalidValue: ``link`` is neither 1 nor 2.
        """
        if link == 1:
            return float(self.l1)
        if link == 2:
            return float(self.l2)
        raise InvalidValue('link', link, '1 or 2')

    def _check_point(self, link: int, distance: float) -> float:
        length = self.length(link)
        d = float(distance)
        if not (math.isfinite(d) and 0.0 <= d <= length):
            expected = f'a point on link {link}: 0 <= d <= {length} [m]'
            raise InvalidValue('distance', distance, expected)
        return d

    def inverse_kinematics(self, target: ArrayLike, elbow: Elbow) -> FloatArray:
        r"""Return the joint positions that put the TCP at ``target``, on one elbow branch.

        .. math::

            \cos q_2 = \frac{x^2 + y^2 - l_1^2 - l_2^2}{2 l_1 l_2}, \qquad
            q_1 = \operatorname{atan2}(y, x) - \operatorname{atan2}(l_2 \sin q_2,
            l_1 + l_2 \cos q_2)

        Args:
            target: TCP position in the base frame [m], shape (..., 2).
            elbow: ``'down'`` (``q2 >= 0``) or ``'up'`` (``q2 <= 0``).

        Returns:
            ``q`` [rad], shape (..., 2), with ``q1`` in ``(-pi, pi]``.

        Raises:
            DimensionMismatch: ``target`` is not (..., 2).
            InvalidValue: ``elbow`` is unknown, or a target is out of reach
                (``|l1 - l2| <= ||r|| <= l1 + l2``) or not finite.
        """
        if elbow not in _ELBOW_SIGN:
            raise InvalidValue('elbow', repr(elbow), "'up' or 'down'")
        r = _planar('target', target)
        x, y = r[..., 0], r[..., 1]
        l1, l2 = self.l1, self.l2
        cos_q2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        out_of_reach = np.abs(cos_q2) > 1.0 + 1e-12
        if np.any(out_of_reach):
            bad = r[out_of_reach][0]
            raise InvalidValue(
                'target', np.round(bad, 6).tolist(),
                f'a point at {abs(l1 - l2):g} <= ||r|| <= {l1 + l2:g} m from joint 1',
            )
        q2 = _ELBOW_SIGN[elbow] * np.arccos(np.clip(cos_q2, -1.0, 1.0))
        q1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        q1 = np.arctan2(np.sin(q1), np.cos(q1))  # wrap into (-pi, pi]
        return np.stack([q1, q2], axis=-1)

    def point_position(self, q: ArrayLike, link: int, distance: float) -> FloatArray:
        """Return the base-frame position of the point ``distance`` along ``link`` [m].

        Args:
            q: joint positions [rad], shape (..., 2).
            link: 1 or 2.
            distance: from the link's proximal joint, ``0 <= d <= l_link`` [m].

        Returns:
            Position, shape (..., 2).

        Raises:
            DimensionMismatch: ``q`` is not (..., 2).
            InvalidValue: bad ``link`` or ``distance``, or non-finite ``q``.
        """
        qs = _planar('q', q)
        d = self._check_point(link, distance)
        q1, q12 = qs[..., 0], qs[..., 0] + qs[..., 1]
        if link == 1:
            return np.stack([d * np.cos(q1), d * np.sin(q1)], axis=-1)
        return np.stack([self.l1 * np.cos(q1) + d * np.cos(q12),
                         self.l1 * np.sin(q1) + d * np.sin(q12)], axis=-1)

    def tcp_position(self, q: ArrayLike) -> FloatArray:
        """Return the TCP position (end of link 2) in the base frame [m], shape (..., 2)."""
        return self.point_position(q, 2, self.l2)

    def point_jacobian(self, q: ArrayLike, link: int, distance: float) -> FloatArray:
        r"""Return the Jacobian of the point ``distance`` along ``link``, shape (..., 2, 2).

        .. math::

            J_{l_2, d} = \begin{bmatrix} -l_1 s_1 - d s_{12} & -d s_{12} \\
                                          l_1 c_1 + d c_{12} & d c_{12} \end{bmatrix}, \qquad
            J_{l_1, d} = \begin{bmatrix} -d s_1 & 0 \\ d c_1 & 0 \end{bmatrix}

        Args:
            q: joint positions [rad], shape (..., 2).
            link: 1 or 2.
            distance: from the link's proximal joint [m].

        Returns:
            ``J_c`` with rows ``[vx, vy]`` [m/rad]: the torque counteracting a force ``f`` [N]
            at the point is ``J_c^T f`` [N·m].

        Raises:
            DimensionMismatch: ``q`` is not (..., 2).
            InvalidValue: bad ``link`` or ``distance``, or non-finite ``q``.
        """
        qs = _planar('q', q)
        d = self._check_point(link, distance)
        q1, q12 = qs[..., 0], qs[..., 0] + qs[..., 1]
        jac = np.zeros((*qs.shape[:-1], 2, 2))
        if link == 1:
            jac[..., 0, 0] = -d * np.sin(q1)
            jac[..., 1, 0] = d * np.cos(q1)
            return jac
        jac[..., 0, 1] = -d * np.sin(q12)
        jac[..., 1, 1] = d * np.cos(q12)
        jac[..., 0, 0] = -self.l1 * np.sin(q1) + jac[..., 0, 1]
        jac[..., 1, 0] = self.l1 * np.cos(q1) + jac[..., 1, 1]
        return jac

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """Return the TCP Jacobian ``J`` (..., 2, 2), rows ``[vx, vy]`` [m/rad]."""
        return self.point_jacobian(q, 2, self.l2)


@dataclass(frozen=True)
class ForceApplication:
    """A force applied at a point of the arm.

    Attributes:
        force: ``[fx, fy]`` in the base frame [N], read-only.
        link: link the point is on (1 or 2).
        distance: from the link's proximal joint [m]; ``l2`` on link 2 is the TCP.
    """

    force: FloatArray
    link: int
    distance: float

    @classmethod
    def at(cls, force: ArrayLike, link: int, distance: float) -> ForceApplication:
        """Return an application with ``force`` copied, checked and made read-only.

        Raises:
            DimensionMismatch: ``force`` is not (2,).
            InvalidValue: ``force`` is not finite.
        """
        f = np.array(_finite_array('force', force), dtype=float)
        if f.shape != (2,):
            raise DimensionMismatch('force', '(2,)', f.shape)
        f.setflags(write=False)
        return cls(force=f, link=int(link), distance=float(distance))


@dataclass(frozen=True)
class LoadCase:
    """One row of Table 1: a name and the forces applied together.

    Attributes:
        name: the paper's label (``rf``, ``c1``...).
        applications: the forces and where they act.
        collision: whether the case contains a collision (a force other than the tool's).
    """

    name: str
    applications: tuple[ForceApplication, ...]
    collision: bool


def _paper_cases() -> tuple[LoadCase, ...]:
    tcp = PAPER_LINKS[1]
    mid = PAPER_COLLISION_DISTANCE
    rf = ForceApplication.at([1.0, 1.0], 2, tcp)
    c1 = ForceApplication.at([0.0, -1.0], 2, tcp)
    c2 = ForceApplication.at([1.0, 1.0], 2, mid)
    c3 = ForceApplication.at([1.0, 0.705], 2, mid)
    return (
        LoadCase('rf', (rf,), collision=False),
        LoadCase('c1', (c1,), collision=True),
        LoadCase('c2', (c2,), collision=True),
        LoadCase('c3', (c3,), collision=True),
        LoadCase('rf + c1', (rf, c1), collision=True),
    )


#: The paper's load cases, in Table 1's order: manipulation force ``rf = [1, 1]`` N at the TCP,
#: collisions ``c1 = [0, -1]`` N at the TCP, ``c2 = [1, 1]`` N and ``c3 = [1, 0.705]`` N at
#: 0.075 m from joint 2 on link 2, and ``rf + c1``.
PAPER_CASES: tuple[LoadCase, ...] = _paper_cases()


def joint_torque(
    arm: PlanarArm, q: ArrayLike, applications: tuple[ForceApplication, ...]
) -> FloatArray:
    r"""Return the joint torque that counteracts the applied forces statically [N·m].

    .. math:: \tau = \sum_k J_{c_k}(q)^T f_k

    Args:
        arm: the arm.
        q: joint positions [rad], shape (..., 2).
        applications: forces and their points.

    Returns:
        ``tau`` [N·m], shape (..., 2).

    Raises:
        DimensionMismatch, InvalidValue: bad ``q`` or point.
    """
    qs = _planar('q', q)
    tau = np.zeros(qs.shape)
    for app in applications:
        jac = arm.point_jacobian(qs, app.link, app.distance)
        tau = tau + (np.swapaxes(jac, -1, -2) @ app.force[:, None])[..., 0]
    return tau


def blind_spot_force(
    arm: PlanarArm,
    q: ArrayLike,
    link: int,
    distance: float,
    directions: ArrayLike = PAPER_DIRECTIONS,
    fx: float = 1.0,
) -> FloatArray:
    r"""Return the force at a point whose torque a tool force along ``V`` explains exactly.

    Solves :math:`J_c^T [f_x, f_y]^T = J^T V x` for :math:`(f_y, x)` with :math:`f_x` fixed
    (n = 2 equations, 1 + m = 2 unknowns):

    .. math::

        \begin{bmatrix} J_c^T e_y & -J^T v \end{bmatrix}
        \begin{bmatrix} f_y \\ x \end{bmatrix} = -f_x J_c^T e_x

    Its null-space torque is zero: the collision cannot be detected (paper §5).

    Args:
        arm: the arm.
        q: joint positions [rad], shape (..., 2).
        link: link of the collision point (1 or 2).
        distance: from the link's proximal joint [m].
        directions: limited task space ``V`` (2, 1), one direction ``v`` (m = 1).
        fx: the x component to fix [N].

    Returns:
        ``[fx, fy]`` [N], shape (..., 2).

    Raises:
        DimensionMismatch: ``directions`` is not one planar direction.
        InvalidValue: ``fx`` is not finite, or no such force exists at some ``q`` (the system
            is singular: the torque of ``e_y`` at the point is itself along ``J^T v``, or a
            Jacobian is singular).
    """
    v = _finite_array('directions', directions)
    if v.ndim == 1:
        v = v[:, None]
    if v.shape != (2, 1):
        raise DimensionMismatch('directions', '(2, 1): one planar direction', v.shape)
    if not math.isfinite(fx):
        raise InvalidValue('fx', fx, 'a finite force component [N]')
    qs = _planar('q', q)
    jac_c_t = np.swapaxes(arm.point_jacobian(qs, link, distance), -1, -2)
    task_torque = np.swapaxes(arm.jacobian(qs), -1, -2) @ v  # (..., 2, 1)
    system = np.concatenate([jac_c_t[..., :, 1:2], -task_torque], axis=-1)
    scale = np.linalg.norm(system, ord=2, axis=(-2, -1))
    rcond = np.abs(np.linalg.det(system)) / np.maximum(scale * scale, 1e-300)
    if np.any(rcond < 1e-12):
        raise InvalidValue('q', np.round(qs.reshape(-1, 2)[int(np.argmin(rcond))], 6).tolist(),
                           'a configuration where the blind-spot force with fixed fx exists')
    rhs = -fx * jac_c_t[..., :, 0:1]
    fy = np.linalg.solve(system, rhs)[..., 0, 0]
    return np.stack([np.full_like(fy, fx), fy], axis=-1)


@dataclass(frozen=True)
class CaseResult:
    """The outcome of one load case on one branch.

    Attributes:
        case: the load case.
        tau: counteracting joint torque [N·m], (2,).
        tau_n: null-space torque [N·m], (2,).
        tau_n_norm: ``||tau_n||`` [N·m].
        detected: ``||tau_n|| > sigma``.
    """

    case: LoadCase
    tau: FloatArray
    tau_n: FloatArray
    tau_n_norm: float
    detected: bool


@dataclass(frozen=True)
class BlindSpot:
    """The undetectable force direction at the c2/c3 point (``fx`` fixed to 1 N).

    Attributes:
        application: the force and its point.
        tau: counteracting joint torque [N·m], (2,).
        tau_n_norm: ``||tau_n||`` [N·m] (machine zero).
        detected: ``||tau_n|| > sigma``.
        angle_to_c3: angle between this force and c3 [rad].
    """

    application: ForceApplication
    tau: FloatArray
    tau_n_norm: float
    detected: bool
    angle_to_c3: float


@dataclass(frozen=True)
class BranchStudy:
    """Table 1 on one inverse-kinematics branch.

    Attributes:
        elbow: the branch.
        q: joint positions holding the TCP at the target [rad], (2,).
        results: one per load case, in :data:`PAPER_CASES` order.
        blind_spot: the undetectable force at the c3 point.
    """

    elbow: Elbow
    q: FloatArray
    results: tuple[CaseResult, ...]
    blind_spot: BlindSpot

    def result(self, name: str) -> CaseResult:
        """Return the result of the case called ``name``.

        Raises:
            InvalidValue: no case has that name.
        """
        for res in self.results:
            if res.case.name == name:
                return res
        raise InvalidValue('case', repr(name), ', '.join(r.case.name for r in self.results))


@dataclass(frozen=True)
class PaperStudy:
    """The whole §3 study: both branches and which one shows the paper's c3 observation.

    Attributes:
        arm: the arm.
        target: TCP position [m], (2,).
        directions: ``V`` (2, 1).
        threshold: ``sigma`` [N·m].
        branches: the ``'down'`` and ``'up'`` branches, in that order.
        c3_branch: the branch whose blind spot is closest in direction to c3: there c3 is the
            nearly undetectable collision the paper reports.
    """

    arm: PlanarArm
    target: FloatArray
    directions: FloatArray
    threshold: float
    branches: tuple[BranchStudy, ...]
    c3_branch: Elbow

    def branch(self, elbow: Elbow) -> BranchStudy:
        """Return the study on branch ``elbow``.

        Raises:
            InvalidValue: ``elbow`` is not a studied branch.
        """
        for study in self.branches:
            if study.elbow == elbow:
                return study
        raise InvalidValue('elbow', repr(elbow), "'up' or 'down'")


def _angle(a: FloatArray, b: FloatArray) -> float:
    """Return the angle between two planar vectors [rad], accurate for small angles."""
    cross = float(a[0] * b[1] - a[1] * b[0])
    return float(math.atan2(abs(cross), float(a @ b)))


def paper_study(
    arm: PlanarArm | None = None,
    target: ArrayLike = PAPER_TARGET,
    directions: ArrayLike = PAPER_DIRECTIONS,
    threshold: float = PAPER_THRESHOLD,
    cases: tuple[LoadCase, ...] = PAPER_CASES,
) -> PaperStudy:
    r"""Compute Table 1 on both elbow branches, with the exact blind spot at the c3 point.

    For each case :math:`\tau = \sum_k J_{c_k}^T f_k` and
    :math:`\tau_n = (E - J^T V G^{-1} V^T (J^+)^T)\tau` (:func:`.null_space_torque`).

    Args:
        arm: the arm; the paper's (``l1 = 0.2``, ``l2 = 0.15`` m) when None.
        target: TCP position [m], (2,).
        directions: ``V`` (2, 1).
        threshold: ``sigma`` [N·m].
        cases: the load cases; one must be called ``c3`` (its point is the blind spot's).

    Returns:
        The :class:`PaperStudy`.

    Raises:
        DimensionMismatch, InvalidValue: bad inputs, an unreachable target, or no ``c3`` case.
    """
    arm = PlanarArm() if arm is None else arm
    r = np.array(_planar('target', target), dtype=float)
    if r.shape != (2,):
        raise DimensionMismatch('target', '(2,)', r.shape)
    v = np.array(_finite_array('directions', directions), dtype=float).reshape(2, -1)
    if not (math.isfinite(threshold) and threshold >= 0.0):
        raise InvalidValue('threshold', threshold, 'a non-negative number [N·m]')
    c3 = [case for case in cases if case.name == 'c3']
    if len(c3) != 1 or len(c3[0].applications) != 1:
        raise InvalidValue('cases', [c.name for c in cases], "exactly one single-force 'c3' case")
    c3_app = c3[0].applications[0]
    r.setflags(write=False)
    v.setflags(write=False)
    elbows: tuple[Elbow, ...] = ('down', 'up')
    branches = []
    for elbow in elbows:
        q = arm.inverse_kinematics(r, elbow)
        jac = arm.jacobian(q)
        results = []
        for case in cases:
            tau = joint_torque(arm, q, case.applications)
            tau_n = null_space_torque(jac, tau, v)
            norm = float(np.linalg.norm(tau_n))
            tau.setflags(write=False)
            tau_n.setflags(write=False)
            results.append(CaseResult(case, tau, tau_n, norm, norm > threshold))
        force = blind_spot_force(arm, q, c3_app.link, c3_app.distance, v, fx=1.0)
        app = ForceApplication.at(force, c3_app.link, c3_app.distance)
        tau = joint_torque(arm, q, (app,))
        norm = float(np.linalg.norm(null_space_torque(jac, tau, v)))
        tau.setflags(write=False)
        spot = BlindSpot(app, tau, norm, norm > threshold, _angle(app.force, c3_app.force))
        q.setflags(write=False)
        branches.append(BranchStudy(elbow, q, tuple(results), spot))
    closest = min(branches, key=lambda b: b.blind_spot.angle_to_c3)
    return PaperStudy(arm, r, v, float(threshold), tuple(branches), closest.elbow)
