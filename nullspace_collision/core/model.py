# SPDX-License-Identifier: BSD-3-Clause
"""The robot model: pinocchio wrapped in small typed functions that say shapes and frames.

Every method takes one configuration ``q`` (n,) or a batch (..., n). Jacobians are the
6×n geometric Jacobians with rows ``[vx vy vz wx wy wz]`` of a point, expressed in axes
aligned with the base frame (pinocchio ``LOCAL_WORLD_ALIGNED``).

Batches of at least :data:`VECTORISED_MIN_BATCH` samples (:data:`VECTORISED_MIN_BATCH_GRAVITY`
for gravity) of :meth:`RobotModel.point_jacobian`, :meth:`~RobotModel.jacobian`,
:meth:`~RobotModel.frame_pose` and :meth:`~RobotModel.gravity` are evaluated by
:class:`~nullspace_collision.core.kinematics.Kinematics`, numpy over the time axis (0.3 µs a
sample instead of 1 to 4 µs); single samples and short batches call pinocchio, which is faster
there. Both agree to rounding (1e-15 m, 1e-13 N·m on the xArm 6).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
import pinocchio as pin

from ..arrays import FloatArray
from ..exceptions import ConfigError, DimensionMismatch, InvalidValue, UnknownName
from .kinematics import Kinematics, unsupported_joints

__all__ = ['VECTORISED_MIN_BATCH', 'VECTORISED_MIN_BATCH_GRAVITY', 'RobotModel', 'skew']


#: Standard gravity [m/s^2] along -z of the base frame.
GRAVITY = 9.80665

#: Batches of at least this many samples go through the vectorised kinematics (Jacobians and
#: poses); below it a pinocchio call per sample is faster (measured crossover: about 25).
VECTORISED_MIN_BATCH = 32

#: The same for gravity, whose pinocchio recursion is cheaper (crossover about 100 samples).
VECTORISED_MIN_BATCH_GRAVITY = 128


def skew(vector: ArrayLike) -> FloatArray:
    """Return the cross-product matrix of ``vector`` (..., 3) as (..., 3, 3)."""
    v = np.asarray(vector, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _chain_joints(model: pin.Model, frame_id: int) -> list[int]:
    """Return the ids of the joints from the root to the frame's parent joint."""
    joint = model.frames[frame_id].parentJoint
    chain = []
    while joint > 0:
        chain.append(joint)
        joint = model.parents[joint]
    return sorted(chain)


def _with_tcp_frame(model: pin.Model, tip_id: int, offset: FloatArray) -> tuple[pin.Model, int]:
    """Return a copy of ``model`` with the TCP (``offset`` in frame ``tip_id``) as a frame."""
    copy = pin.Model(model)
    tip = copy.frames[tip_id]
    placement = tip.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=float))
    frame = pin.Frame('nullspace_collision_tcp', tip.parentJoint, tip_id, placement,
                      pin.FrameType.OP_FRAME)
    return copy, int(copy.addFrame(frame))


class RobotModel:
    """A serial arm loaded from a URDF, reduced to the joints that move the tip frame.

    Joints that are not on the path from the base to ``tip_frame`` (a gripper's fingers,
    say) are locked at zero. ``joint_names`` is the order of every ``q``, ``dq`` and torque
    vector this class takes or returns: the URDF's order along the chain.

    The pinocchio model is read once: change it (its inertias, say) through a new
    ``RobotModel``, not in place.

    Attributes:
        joint_names: names of the n joints, in model order.
        tip_frame: the frame the TCP is attached to.
        tcp_offset: TCP position in ``tip_frame`` [m].
        lower, upper: joint position limits [rad].
        effort_limit: joint effort limits from the URDF [N·m].
    """

    def __init__(
        self,
        model: pin.Model,
        tip_frame: str = 'link_eef',
        tcp_offset: Sequence[float] = (0.0, 0.0, 0.0),
        source: str = '<model>',
    ) -> None:
        self.source = source
        full = model
        frames = [f.name for f in full.frames]
        if not full.existFrame(tip_frame):
            raise UnknownName('frame', tip_frame, frames)
        chain = _chain_joints(full, full.getFrameId(tip_frame))
        if not chain:
            raise ConfigError(f'tip_frame: {tip_frame!r} is not moved by any joint of {source}')
        locked = [j for j in range(1, full.njoints) if j not in chain]
        if locked:
            full = pin.buildReducedModel(full, locked, pin.neutral(full))
        if full.nq != full.nv:
            odd = [full.names[j] for j in range(1, full.njoints)
                   if full.joints[j].nq != full.joints[j].nv]
            msg = (f'{source}: unsupported joints {", ".join(map(repr, odd))}: expected only '
                   f'revolute and prismatic joints (continuous, planar and floating joints '
                   f'have nq != nv)')
            raise ConfigError(msg)
        self.model = full
        self.data = full.createData()
        # Vectorised batches (None if a joint type is not supported: pinocchio loops then).
        self._kinematics = None if unsupported_joints(full) else Kinematics(full)
        self.n = full.nv
        self.joint_names: tuple[str, ...] = tuple(full.names[1:])
        self.frame_names: tuple[str, ...] = tuple(f.name for f in full.frames)
        self.tip_frame = tip_frame
        self._tip_id = full.getFrameId(tip_frame)
        offset = np.array(tcp_offset, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise InvalidValue('tcp_offset', list(np.ravel(offset)), 'three finite numbers [m]')
        offset.setflags(write=False)
        self.tcp_offset = offset
        self._tcp_model, self._tcp_id = _with_tcp_frame(full, self._tip_id, offset)
        self._tcp_data = self._tcp_model.createData()
        self.lower = np.array(full.lowerPositionLimit, dtype=float)
        self.upper = np.array(full.upperPositionLimit, dtype=float)
        self.effort_limit = np.array(full.effortLimit, dtype=float)
        self.velocity_limit = np.array(full.velocityLimit, dtype=float)
        for array in (self.lower, self.upper, self.effort_limit, self.velocity_limit):
            array.setflags(write=False)

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        tip_frame: str = 'link_eef',
        tcp_offset: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> RobotModel:
        """Load a URDF (no meshes needed) and keep the chain that moves ``tip_frame``.

        Args:
            path: URDF file.
            tip_frame: frame carrying the TCP (``link_eef`` is the xArm 6 flange).
            tcp_offset: TCP position in ``tip_frame`` [m].

        Raises:
            ConfigError: the file is missing or not a URDF pinocchio can read.
            UnknownName: ``tip_frame`` is not a frame of the model (lists the valid ones).
        """
        urdf = Path(path)
        if not urdf.is_file():
            reason = 'is not a file' if urdf.exists() else 'does not exist'
            raise ConfigError(f'robot_description_file: {str(urdf)!r} {reason}')
        try:
            model = pin.buildModelFromUrdf(str(urdf))
        except (RuntimeError, ValueError) as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            msg = f'robot_description_file: {str(urdf)!r} is not a valid URDF ({first})'
            raise ConfigError(msg) from err
        model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
        return cls(model, tip_frame, tcp_offset, source=str(urdf))

    # -- helpers -------------------------------------------------------------------------
    def _q(self, q: ArrayLike, name: str = 'q') -> FloatArray:
        arr = np.asarray(q, dtype=float)
        if arr.ndim < 1 or arr.shape[-1] != self.n:
            raise DimensionMismatch(name, f'(..., {self.n})', arr.shape)
        if not np.all(np.isfinite(arr)):
            raise InvalidValue(name, 'a non-finite value', 'finite joint values')
        return arr

    @staticmethod
    def _offset(offset: ArrayLike) -> FloatArray:
        off = np.asarray(offset, dtype=float)
        if off.shape != (3,):
            raise DimensionMismatch('offset', '(3,)', off.shape)
        if not np.all(np.isfinite(off)):
            raise InvalidValue('offset', off.tolist(), 'three finite numbers [m]')
        return off

    def frame_id(self, frame: str) -> int:
        """Return pinocchio's id of ``frame``; unknown names list the valid ones."""
        if not self.model.existFrame(frame):
            raise UnknownName('frame', frame, self.frame_names)
        return int(self.model.getFrameId(frame))

    def joint_index(self, names: Sequence[str]) -> NDArray[np.intp]:
        """Return the model index of each joint name; unknown names list the valid ones."""
        lookup = {name: i for i, name in enumerate(self.joint_names)}
        out = []
        for name in names:
            if name not in lookup:
                raise UnknownName('joint', name, self.joint_names)
            out.append(lookup[name])
        return np.asarray(out, dtype=np.intp)

    # -- kinematics ----------------------------------------------------------------------
    def _frame_jacobian(self, q: FloatArray, frame_id: int, offset: FloatArray) -> FloatArray:
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        jac = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
        if np.any(offset):
            arm = data.oMf[frame_id].rotation @ offset
            jac = jac.copy()
            jac[:3] -= skew(arm) @ jac[3:]
        return np.asarray(jac)

    def point_jacobian(
        self, q: ArrayLike, frame: str, offset: ArrayLike = (0.0, 0.0, 0.0)
    ) -> FloatArray:
        """Return the 6×n Jacobian of a point fixed to ``frame`` at ``offset`` (frame axes) [m].

        Rows ``[v; w]``, base-aligned axes. Shape (..., 6, n).
        """
        qs = self._q(q)
        fid = self.frame_id(frame)
        off = self._offset(offset)
        flat = qs.reshape(-1, self.n)
        if self._kinematics is not None and flat.shape[0] >= VECTORISED_MIN_BATCH:
            return self._kinematics.point_jacobian(qs, fid, off)
        out = np.empty((flat.shape[0], 6, self.n))
        for k, qk in enumerate(flat):
            out[k] = self._frame_jacobian(qk, fid, off)
        return out.reshape(*qs.shape[:-1], 6, self.n)

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """Return the TCP Jacobian (..., 6, n): rows ``[v; w]``, base-aligned axes.

        One sample (the live step's path) is one ``pinocchio.computeFrameJacobian`` call at
        the TCP, a frame of a private copy of the model: 1.4 µs per call against 30 µs for
        the joint Jacobians, the frame placements and the offset's correction
        (:meth:`point_jacobian`'s way; best of 3 x 20,000 calls, 2-core VM), equal to it to
        rounding.
        """
        qs = np.asarray(q, dtype=float)
        if qs.ndim == 1:
            return self.tcp_jacobian_one(self._q(qs))
        return self.point_jacobian(qs, self.tip_frame, self.tcp_offset)

    def tcp_jacobian_one(self, q: FloatArray) -> FloatArray:
        """Return :meth:`jacobian` of one checked sample (finite, (n,)): no checks."""
        return np.asarray(pin.computeFrameJacobian(self._tcp_model, self._tcp_data, q,
                                                   self._tcp_id, pin.LOCAL_WORLD_ALIGNED))

    def frame_pose(
        self, q: ArrayLike, frame: str, offset: ArrayLike = (0.0, 0.0, 0.0)
    ) -> FloatArray:
        """Return the homogeneous pose (..., 4, 4) in the base frame of a point on ``frame``.

        The rotation is the frame's; the translation is that of the point at ``offset``.
        """
        qs = self._q(q)
        fid = self.frame_id(frame)
        off = self._offset(offset)
        flat = qs.reshape(-1, self.n)
        if self._kinematics is not None and flat.shape[0] >= VECTORISED_MIN_BATCH:
            return self._kinematics.frame_pose(qs, fid, off)
        out = np.empty((flat.shape[0], 4, 4))
        for k, qk in enumerate(flat):
            pin.framesForwardKinematics(self.model, self.data, qk)
            pose = self.data.oMf[fid]
            out[k] = pose.homogeneous
            out[k, :3, 3] = pose.translation + pose.rotation @ off
        return out.reshape(*qs.shape[:-1], 4, 4)

    def tcp_pose(self, q: ArrayLike) -> FloatArray:
        """Return the TCP pose (..., 4, 4) in the base frame."""
        return self.frame_pose(q, self.tip_frame, self.tcp_offset)

    # -- dynamics ------------------------------------------------------------------------
    def gravity(self, q: ArrayLike) -> FloatArray:
        """Return the gravity torque g(q) [N·m], shape (..., n)."""
        qs = self._q(q)
        flat = qs.reshape(-1, self.n)
        if self._kinematics is not None and flat.shape[0] >= VECTORISED_MIN_BATCH_GRAVITY:
            return self._kinematics.gravity(qs)
        out = np.empty_like(flat)
        for k, qk in enumerate(flat):
            out[k] = pin.computeGeneralizedGravity(self.model, self.data, qk)
        return out.reshape(qs.shape)

    def inverse_dynamics(self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> FloatArray:
        """Return ``M(q) ddq + C(q, dq) dq + g(q)`` [N·m] (pinocchio RNEA), shape (..., n)."""
        qs, dqs, ddqs = np.broadcast_arrays(self._q(q), self._q(dq, 'dq'), self._q(ddq, 'ddq'))
        flat = [a.reshape(-1, self.n) for a in (qs, dqs, ddqs)]
        out = np.empty_like(flat[0])
        for k in range(out.shape[0]):
            out[k] = pin.rnea(self.model, self.data, flat[0][k], flat[1][k], flat[2][k])
        return out.reshape(qs.shape)

    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """Return the joint-space inertia matrix M(q) [kg·m²], shape (..., n, n)."""
        qs = self._q(q)
        flat = qs.reshape(-1, self.n)
        out = np.empty((flat.shape[0], self.n, self.n))
        for k, qk in enumerate(flat):
            m = pin.crba(self.model, self.data, qk)
            out[k] = np.triu(m) + np.triu(m, 1).T
        return out.reshape(*qs.shape[:-1], self.n, self.n)

    def coriolis(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """Return the Coriolis matrix C(q, dq) with ``dM/dt = C + C^T``, shape (..., n, n)."""
        qs, dqs = np.broadcast_arrays(self._q(q), self._q(dq, 'dq'))
        fq, fdq = qs.reshape(-1, self.n), dqs.reshape(-1, self.n)
        out = np.empty((fq.shape[0], self.n, self.n))
        for k in range(fq.shape[0]):
            out[k] = pin.computeCoriolisMatrix(self.model, self.data, fq[k], fdq[k])
        return out.reshape(*qs.shape[:-1], self.n, self.n)

    def gravity_regressor(self, q: ArrayLike) -> FloatArray:
        """Return the static regressor ``Y(q)`` with ``g(q) = Y(q) pi``, shape (..., n, 10 n).

        ``pi`` stacks pinocchio's 10 dynamic parameters per body
        ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]``.
        """
        qs = self._q(q)
        flat = qs.reshape(-1, self.n)
        zero = np.zeros(self.n)
        out = np.empty((flat.shape[0], self.n, 10 * self.n))
        for k, qk in enumerate(flat):
            out[k] = pin.computeJointTorqueRegressor(self.model, self.data, qk, zero, zero)
        return out.reshape(*qs.shape[:-1], self.n, 10 * self.n)

    def dynamic_parameters(self) -> FloatArray:
        """Return the model's stacked dynamic parameters ``pi`` (10 n,) (see the regressor)."""
        return np.concatenate([self.model.inertias[j].toDynamicParameters()
                               for j in range(1, self.model.njoints)])

    def inverse_kinematics(
        self,
        target: ArrayLike,
        q0: ArrayLike,
        *,
        tolerance: float = 1e-10,
        max_iterations: int = 200,
        damping: float = 1e-6,
    ) -> FloatArray:
        """Return ``q`` whose TCP pose is ``target`` (4×4, base frame), from the guess ``q0``.

        Damped least squares on the pose error in base-aligned axes.

        Raises:
            InvalidValue: no solution within the joint limits from this guess.
        """
        goal = pin.SE3(np.asarray(target, dtype=float))
        q = self._q(q0).astype(float).copy()
        fid = self._tip_id
        offset = pin.SE3(np.eye(3), self.tcp_offset)
        err = np.full(6, np.inf)
        for _ in range(max_iterations):
            pin.framesForwardKinematics(self.model, self.data, q)
            current = self.data.oMf[fid] * offset
            err = np.concatenate([
                goal.translation - current.translation,
                pin.log3(goal.rotation @ current.rotation.T),
            ])
            if np.linalg.norm(err) < tolerance:
                break
            jac = self._frame_jacobian(q, fid, self.tcp_offset)
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(6), err)
            q = q + step
        outside = np.any(q < self.lower - 1e-9) or np.any(q > self.upper + 1e-9)
        if np.linalg.norm(err) > 1e-6 or outside:
            raise InvalidValue('target', np.round(goal.translation, 4).tolist(),
                               'a TCP pose reachable within the joint limits')
        return q
