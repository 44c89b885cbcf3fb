# SPDX-License-Identifier: BSD-3-Clause
r"""Vectorised kinematics and gravity of a pinocchio model: numpy over the time axis.

pinocchio evaluates one configuration per call (about 1 to 5 µs each from Python), so a
recording of a million samples costs seconds in a Python loop. :class:`Kinematics` reads the
model's joint placements, joint axes and body inertias once and evaluates a whole batch with a
few numpy operations per joint:

.. math::

    {}^0\!M_j = {}^0\!M_{\lambda(j)}\; M_{j,\mathrm{place}}\; M_j(q_j), \qquad
    J_{P,j} = \begin{bmatrix} \omega_j \times (p_P - p_j) \\ \omega_j \end{bmatrix}, \qquad
    g_j(q) = \omega_j \cdot \Bigl(\mathbf{g}_0 \times \bigl(\textstyle\sum_{k \succeq j}
             m_k c_k - M_j\, p_j\bigr)\Bigr)

for a revolute joint ``j`` with world axis :math:`\omega_j` and origin :math:`p_j`
(:math:`\lambda(j)` its parent, :math:`k \succeq j` the bodies it carries, :math:`M_j` their
mass, :math:`c_k` their centres of mass, :math:`\mathbf{g}_0` the model's gravity vector);
a prismatic joint gives :math:`[a_j; 0]` and :math:`-M_j\, \mathbf{g}_0 \cdot a_j`. The
gravity torque is the gradient of the potential :math:`-\sum_k m_k \mathbf{g}_0 \cdot c_k`,
pinocchio's ``computeGeneralizedGravity``. Jacobians have rows ``[vx vy vz wx wy wz]`` in
axes aligned with the base frame (pinocchio ``LOCAL_WORLD_ALIGNED``).

Supported joints: revolute (``RX``, ``RY``, ``RZ``, unaligned) and prismatic (``PX``, ``PY``,
``PZ``, unaligned), in any tree. Every method takes one configuration (nq,) or a batch
(..., nq); long batches are processed in chunks of :data:`CHUNK` samples (cache-sized).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
import pinocchio as pin

from ..arrays import FloatArray
from ..exceptions import ConfigError, DimensionMismatch, InvalidValue

__all__ = ['CHUNK', 'SUPPORTED_JOINTS', 'Kinematics', 'unsupported_joints']


#: Samples evaluated at once: small enough that a chunk's arrays stay in the CPU caches.
CHUNK = 4096

#: pinocchio joint models this module evaluates, and their kind and local axis.
SUPPORTED_JOINTS: dict[str, tuple[str, tuple[float, float, float] | None]] = {
    'JointModelRX': ('revolute', (1.0, 0.0, 0.0)),
    'JointModelRY': ('revolute', (0.0, 1.0, 0.0)),
    'JointModelRZ': ('revolute', (0.0, 0.0, 1.0)),
    'JointModelRevoluteUnaligned': ('revolute', None),
    'JointModelPX': ('prismatic', (1.0, 0.0, 0.0)),
    'JointModelPY': ('prismatic', (0.0, 1.0, 0.0)),
    'JointModelPZ': ('prismatic', (0.0, 0.0, 1.0)),
    'JointModelPrismaticUnaligned': ('prismatic', None),
}

#: Column of the joint axis in the joint frame for the aligned revolute joints.
_AXIS_COLUMN = {'JointModelRX': 0, 'JointModelRY': 1, 'JointModelRZ': 2}

#: Columns of the rotation that a revolute joint about column a mixes (-1: unaligned, whose
#: axis is the third column of its frame C).
_ROTATED = {0: (1, 2), 1: (2, 0), 2: (0, 1), -1: (0, 1)}


def unsupported_joints(model: pin.Model) -> list[str]:
    """Return ``name (type)`` of each joint of a pinocchio model this module cannot evaluate.

    Args:
        model: a ``pinocchio.Model``.

    Returns:
        An empty list when every joint is supported.
    """
    out = []
    for j in range(1, int(model.njoints)):
        kind = model.joints[j].shortname()
        if kind not in SUPPORTED_JOINTS:
            out.append(f'{model.names[j]} ({kind})')
    return out


def _rotation(placement: pin.SE3) -> FloatArray:
    return np.array(placement.rotation, dtype=np.float64, order='C')


def _translation(placement: pin.SE3) -> FloatArray:
    return np.array(placement.translation, dtype=float)


def _c(array: FloatArray) -> FloatArray:
    return np.ascontiguousarray(array, dtype=np.float64)


def _frame_about(axis: FloatArray) -> FloatArray:
    """Return a rotation ``C`` whose third column is the unit ``axis`` (so R(a, q) = C Rz C^T)."""
    a = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    return np.column_stack([e1, e2, a])


@dataclass(frozen=True)
class _Joint:
    """What the recursion needs of one joint (ids as pinocchio's)."""

    index: int
    parent: int
    q_index: int
    v_index: int
    kind: str  # 'revolute' or 'prismatic'
    aligned: int  # 0/1/2: the axis is that joint-frame column; -1: unaligned
    axis: FloatArray  # unit axis in the joint frame
    frame: FloatArray  # C with C[:, 2] = axis (unaligned revolute joints)
    frame_t: FloatArray  # C^T
    rotation: FloatArray  # placement in the parent joint frame
    rotation_t: FloatArray  # its transpose
    translation: FloatArray
    mass: float
    lever: FloatArray  # centre of mass in the joint frame [m]


class Kinematics:
    """Forward kinematics, point Jacobians and gravity of a pinocchio model, over batches.

    Args:
        model: a ``pinocchio.Model`` whose joints are all 1-DoF revolute or prismatic (see
            :data:`SUPPORTED_JOINTS`); its joint placements, axes, body inertias, frames and
            ``gravity`` are copied, so later edits of the model change nothing here.

    Attributes:
        nq: configuration size (= nv, one coordinate per joint).
        gravity_vector: the model's gravity [m/s²], base frame, (3,).

    Raises:
        ConfigError: a joint type is not supported (named with its type).
    """

    def __init__(self, model: pin.Model) -> None:
        odd = unsupported_joints(model)
        if odd:
            msg = (f'kinematics: unsupported joints {", ".join(odd)}; expected only revolute '
                   f'and prismatic joints ({", ".join(sorted(SUPPORTED_JOINTS))})')
            raise ConfigError(msg)
        m = model
        self.nq = int(m.nq)
        self.nv = int(m.nv)
        joints = []
        for j in range(1, int(m.njoints)):
            jm = m.joints[j]
            short = jm.shortname()
            kind, local = SUPPORTED_JOINTS[short]
            if local is None:
                axis = np.array(jm.extract().axis, dtype=float)
                axis = axis / np.linalg.norm(axis)
            else:
                axis = np.array(local)
            inertia = m.inertias[j]
            placement = m.jointPlacements[j]
            frame = _frame_about(axis)
            rotation = _rotation(placement)
            joints.append(_Joint(
                index=j, parent=int(m.parents[j]),
                q_index=int(jm.idx_q), v_index=int(jm.idx_v), kind=kind,
                aligned=_AXIS_COLUMN.get(short, -1), axis=axis, frame=_c(frame),
                frame_t=_c(frame.T), rotation=rotation, rotation_t=_c(rotation.T),
                translation=_translation(placement), mass=float(inertia.mass),
                lever=np.array(inertia.lever, dtype=float)))
        self._joints = tuple(joints)
        self.njoints = len(joints) + 1
        # Mass carried by each joint (its body and every descendant), for gravity.
        carried = np.zeros(self.njoints)
        for joint in reversed(self._joints):
            carried[joint.index] += joint.mass
            carried[joint.parent] += carried[joint.index]
        self._carried = carried
        self._frames = tuple(
            (int(f.parentJoint), _rotation(f.placement), _translation(f.placement))
            for f in m.frames)
        self.frame_names = tuple(str(f.name) for f in m.frames)
        self.gravity_vector = np.array(m.gravity.linear, dtype=float)
        self.gravity_vector.setflags(write=False)
        # Support (the joint and its ancestors) of each joint, root first.
        support: list[tuple[int, ...]] = [()]
        for joint in self._joints:
            support.append((*support[joint.parent], joint.index))
        self._support = tuple(support)

    # -- helpers ---------------------------------------------------------------------------
    def _configurations(self, q: ArrayLike) -> FloatArray:
        arr = np.asarray(q, dtype=float)
        if arr.ndim < 1 or arr.shape[-1] != self.nq:
            raise DimensionMismatch('q', f'(..., {self.nq})', arr.shape)
        if not np.all(np.isfinite(arr)):
            raise InvalidValue('q', 'a non-finite value', 'finite joint values')
        return arr

    def _frame(self, frame_id: int) -> tuple[int, FloatArray, FloatArray]:
        if isinstance(frame_id, bool) or not 0 <= int(frame_id) < len(self._frames):
            raise InvalidValue('frame_id', frame_id, f'a frame index in [0, {len(self._frames)})')
        return self._frames[int(frame_id)]

    def _chunked(self, q: FloatArray, tail: tuple[int, ...],
                 evaluate: Callable[[FloatArray], FloatArray]) -> FloatArray:
        """Apply ``evaluate`` to chunks of ``q`` (..., nq); return (..., *tail).

        ``evaluate`` takes a chunk with the samples last, (nq, N), and returns (*tail, N).
        """
        flat = q.reshape(-1, self.nq)
        count = flat.shape[0]
        out = np.empty((count, *tail))
        axes = (len(tail), *range(len(tail)))
        for start in range(0, count, CHUNK):
            chunk = np.ascontiguousarray(flat[start:start + CHUNK].T)
            out[start:start + CHUNK] = evaluate(chunk).transpose(axes)
        return out.reshape(*q.shape[:-1], *tail)

    def _placements(self, qt: FloatArray, upto: int | None = None
                    ) -> tuple[list[FloatArray | None], list[FloatArray | None]]:
        """Return world rotations (3, 3, N) and origins (3, N) of the joints (index 0: None).

        Arrays are laid out with the samples last (``rot[j][:, c]`` is column ``c`` of every
        sample's rotation, contiguous), so that each step is a contiguous numpy operation or
        one BLAS product: in this layout ``R @ M`` is ``M.T @ R`` and ``R @ v`` is ``v @ R``.
        Only the joints on the path to joint ``upto`` are evaluated when it is given.

        Args:
            qt: configurations with the samples last, (nq, N).
            upto: a joint index, or None for every joint.
        """
        count = qt.shape[1]
        rot: list[FloatArray | None] = [None] * self.njoints
        pos: list[FloatArray | None] = [None] * self.njoints
        wanted = set(self._support[upto]) if upto is not None else None
        for joint in self._joints:
            if wanted is not None and joint.index not in wanted:
                continue
            parent_r, parent_p = rot[joint.parent], pos[joint.parent]
            if parent_r is None or parent_p is None:
                base = np.repeat(joint.rotation[:, :, None], count, axis=2)
                origin = np.repeat(joint.translation[:, None], count, axis=1)
            else:
                base = np.matmul(joint.rotation_t, parent_r)
                origin = parent_p + np.matmul(joint.translation, parent_r)
            value = qt[joint.q_index]
            if joint.kind == 'prismatic':
                rot[joint.index] = base
                pos[joint.index] = origin + np.matmul(joint.axis, base) * value
                continue
            if joint.aligned < 0:  # R(a, q) = C Rz(q) C^T
                base = np.matmul(joint.frame_t, base)
            i, k = _ROTATED[joint.aligned]
            c, s = np.cos(value), np.sin(value)
            col_i, col_k = base[:, i], base[:, k]
            new_i = c * col_i + s * col_k
            new_k = c * col_k - s * col_i
            base[:, i] = new_i
            base[:, k] = new_k
            if joint.aligned < 0:
                base = np.matmul(joint.frame, base)
            rot[joint.index] = base
            pos[joint.index] = origin
        return rot, pos

    @staticmethod
    def _axis_world(joint: _Joint, rot: FloatArray) -> FloatArray:
        """Return the joint's axis in base axes, (3, N)."""
        if joint.aligned >= 0:
            return rot[:, joint.aligned]
        return np.matmul(joint.axis, rot)

    def _frame_placement(self, qt: FloatArray, frame_id: int, offset: FloatArray
                         ) -> tuple[FloatArray, FloatArray, list[FloatArray | None],
                                    list[FloatArray | None]]:
        """Return the frame's rotation (3, 3, N), the point (3, N) and the joint placements."""
        parent, rotation, translation = self._frame(frame_id)
        count = qt.shape[1]
        rot, pos = self._placements(qt, parent)
        parent_r, parent_p = rot[parent], pos[parent]
        local = translation + rotation @ offset
        if parent_r is None or parent_p is None:
            frame_r = np.repeat(rotation[:, :, None], count, axis=2)
            point = np.repeat(local[:, None], count, axis=1)
        else:
            frame_r = np.matmul(np.ascontiguousarray(rotation.T), parent_r)
            point = parent_p + np.matmul(local, parent_r)
        return frame_r, point, rot, pos

    # -- public ----------------------------------------------------------------------------
    def frame_pose(self, q: ArrayLike, frame_id: int,
                   offset: ArrayLike = (0.0, 0.0, 0.0)) -> FloatArray:
        """Return the homogeneous pose (..., 4, 4) in the base frame of a point on a frame.

        Args:
            q: configurations [rad or m], (..., nq).
            frame_id: pinocchio's index of the frame.
            offset: the point in the frame's axes [m], (3,).

        Returns:
            The frame's rotation with the point's position as translation.

        Raises:
            DimensionMismatch: ``q`` does not end in nq.
            InvalidValue: non-finite ``q`` or an unknown ``frame_id``.
        """
        qs = self._configurations(q)
        off = np.asarray(offset, dtype=float).reshape(3)
        self._frame(frame_id)

        def evaluate(qt: FloatArray) -> FloatArray:
            frame_r, point, _, _ = self._frame_placement(qt, frame_id, off)
            out = np.zeros((4, 4, qt.shape[1]))
            out[:3, :3] = frame_r
            out[:3, 3] = point
            out[3, 3] = 1.0
            return out

        return self._chunked(qs, (4, 4), evaluate)

    def point_jacobian(self, q: ArrayLike, frame_id: int,
                       offset: ArrayLike = (0.0, 0.0, 0.0)) -> FloatArray:
        """Return the 6×nv Jacobian of a point fixed to a frame, rows ``[v; w]``, base axes.

        Args:
            q: configurations, (..., nq).
            frame_id: pinocchio's index of the frame.
            offset: the point in the frame's axes [m], (3,).

        Returns:
            Shape (..., 6, nv); columns of joints that do not move the frame are zero.

        Raises:
            DimensionMismatch: ``q`` does not end in nq.
            InvalidValue: non-finite ``q`` or an unknown ``frame_id``.
        """
        qs = self._configurations(q)
        off = np.asarray(offset, dtype=float).reshape(3)
        parent = self._frame(frame_id)[0]
        support = [self._joints[j - 1] for j in self._support[parent]]

        def evaluate(qt: FloatArray) -> FloatArray:
            _, point, rot, pos = self._frame_placement(qt, frame_id, off)
            jac = np.zeros((6, self.nv, qt.shape[1]))
            for joint in support:
                r, p = rot[joint.index], pos[joint.index]
                assert r is not None and p is not None
                axis = self._axis_world(joint, r)
                col = joint.v_index
                if joint.kind == 'prismatic':
                    jac[:3, col] = axis
                    continue
                d = point - p
                jac[0, col] = axis[1] * d[2] - axis[2] * d[1]
                jac[1, col] = axis[2] * d[0] - axis[0] * d[2]
                jac[2, col] = axis[0] * d[1] - axis[1] * d[0]
                jac[3:, col] = axis
            return jac

        return self._chunked(qs, (6, self.nv), evaluate)

    def gravity(self, q: ArrayLike) -> FloatArray:
        r"""Return the gravity torque :math:`g(q) = \partial V / \partial q` [N·m], (..., nv).

        The torque the joints must exert to hold the arm still (pinocchio's
        ``computeGeneralizedGravity``), from the model's body masses and centres of mass.

        Raises:
            DimensionMismatch: ``q`` does not end in nq.
            InvalidValue: non-finite ``q``.
        """
        qs = self._configurations(q)
        g0 = [float(v) for v in self.gravity_vector]

        def evaluate(qt: FloatArray) -> FloatArray:
            rot, pos = self._placements(qt)
            moment: list[FloatArray | None] = [None] * self.njoints
            for joint in reversed(self._joints):
                r, p = rot[joint.index], pos[joint.index]
                assert r is not None and p is not None
                # Never in place: a child's array may be shared with its parent's entry.
                own = (p + np.matmul(joint.lever, r)) * joint.mass
                below = moment[joint.index]
                total = own if below is None else below + own
                moment[joint.index] = total
                if joint.parent > 0:
                    up = moment[joint.parent]
                    moment[joint.parent] = total if up is None else up + total
            out = np.empty((self.nv, qt.shape[1]))
            for joint in self._joints:
                r, p = rot[joint.index], pos[joint.index]
                first = moment[joint.index]
                assert r is not None and p is not None and first is not None
                w = self._axis_world(joint, r)
                mass = float(self._carried[joint.index])
                if joint.kind == 'prismatic':
                    out[joint.v_index] = -mass * (g0[0] * w[0] + g0[1] * w[1] + g0[2] * w[2])
                    continue
                # w . (g x arm) = g . (arm x w), arm = first moment about the joint origin
                arm = first - mass * p
                value = np.zeros(qt.shape[1])
                if g0[0]:
                    value += g0[0] * (arm[1] * w[2] - arm[2] * w[1])
                if g0[1]:
                    value += g0[1] * (arm[2] * w[0] - arm[0] * w[2])
                if g0[2]:
                    value += g0[2] * (arm[0] * w[1] - arm[1] * w[0])
                out[joint.v_index] = value
            return out

        return self._chunked(qs, (self.nv,), evaluate)
