# SPDX-License-Identifier: BSD-3-Clause
r"""Which link was hit, and how hard, from the contact's joint torque.

A force :math:`f` at a point :math:`p` of link ``k`` gives the joint torque
:math:`\tau_c = J_p^T f`, and the point Jacobian :math:`J_p` (3 × n) has zero columns for
every joint distal to ``k`` (they do not move the point): the joints after the hit link carry
no contact torque. :class:`ContactIsolator` fits, at each candidate point ``c`` of every link
(from the model alone, any URDF: the midpoints between the joint's origin and the link's
centre of mass, the centre of mass, and the midpoint to the next joint's origin or the TCP),

.. math:: \min_f \left\| W (\tau_c - J_c^T f) \right\|, \qquad W = L^{-1},\ \Sigma = L L^T,

and names the most distal link, up to the last joint whose contact torque is significant
(:data:`SIGNIFICANT` standard deviations), with a candidate that explains the torque
(squared whitened residual within the :math:`\chi^2_{n-3}` quantile at
:data:`ISOLATION_LEVEL`), at its best-fitting candidate; when no candidate explains it, the
best fit overall. The bound matters: a point on the axes of the distal joints (the wrist
centre of a spherical wrist) loads none of them and would explain any proximal contact.
The caller's :math:`\tau_c` is the compensated torque less the one of the last sample before the
detection, so that a press in progress and the compensation's error in that posture are not
taken for the contact.

Identifiable and not. A force slides along its line of action without changing the torque,
so the point is known only up to that line; on the hit link many points reproduce the torque
with other forces, so the magnitude depends on the candidate; and in some postures a contact
loads only joints that a more distal link's contact could load as well (a force normal to the
arm's plane on the elbow, with the arm stretched in that plane, loads joint 1 alone), where
the link is not identifiable from the joint torques at all and the most distal candidate is
named. ``bench/contact.py`` measures how often the right link is named.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
import pinocchio as pin
from scipy.stats import chi2

from ..arrays import FloatArray
from ..exceptions import DimensionMismatch
from .model import RobotModel, skew

__all__ = ['ISOLATION_LEVEL', 'Contact', 'ContactIsolator', 'difference_covariance',
           'fit_point_forces', 'link_frames', 'residual_bound', 'segment_end']

#: The probability that noise alone makes the right candidate fail to explain the torque.
ISOLATION_LEVEL = 1e-3
#: A joint's contact torque is significant beyond this many standard deviations (the
#: two-sided normal quantile of ISOLATION_LEVEL).
SIGNIFICANT = 3.29


@dataclass(frozen=True)
class Contact:
    """The isolated contact of one sample.

    Attributes:
        link: the URDF link hit.
        joint: the model index of the joint that moves it (0-based).
        point: the fitted point, in the base frame [m], (3,).
        point_local: the same point in the link's frame [m], (3,).
        force: the contact force, base-aligned axes [N], (3,).
        residual: the point-force fit's whitened residual norm [-].
        rotation: the link frame's orientation in the base frame, (3, 3).
    """

    link: str
    joint: int
    point: FloatArray
    point_local: FloatArray
    force: FloatArray
    residual: float
    rotation: FloatArray

    @property
    def magnitude(self) -> float:
        """``|force|`` [N]."""
        return float(np.linalg.norm(self.force))


def difference_covariance(tau_ext: ArrayLike, quiet: ArrayLike, lag: int) -> FloatArray | None:
    """Return the covariance of ``tau_ext(t) - tau_ext(t - lag)`` over quiet samples, or None.

    The isolation's contact torque is such a difference (the torque at a detection less the
    one before it), so its noise is this covariance: twice the white noise's, plus what the
    compensation error changes by over ``lag`` samples of motion.

    Args:
        tau_ext: (T, n) compensated torques.
        quiet: (T,) samples free of contact (both ends of a difference must be).
        lag: the difference's span [samples], >= 1.

    Returns:
        (n, n), or None with fewer than 10 n quiet differences or a singular result.
    """
    tau = np.asarray(tau_ext, dtype=float)
    ok = np.asarray(quiet, dtype=bool)
    lag = max(int(lag), 1)
    if tau.ndim != 2 or tau.shape[0] <= lag:
        return None
    both = ok[lag:] & ok[:-lag]
    diff = (tau[lag:] - tau[:-lag])[both]
    if diff.shape[0] < 10 * tau.shape[1]:
        return None
    cov = diff.T @ diff / diff.shape[0]
    if np.linalg.eigvalsh(cov)[0] <= 1e-12 * max(float(np.trace(cov)), 1e-300):
        return None
    return np.asarray(cov)


def link_frames(model: pin.Model) -> dict[int, int]:
    """Return the first BODY frame of every joint (joint id -> frame id): its link."""
    out: dict[int, int] = {}
    for fid, frame in enumerate(model.frames):
        if frame.type == pin.FrameType.BODY and frame.parentJoint not in out:
            out[int(frame.parentJoint)] = fid
    return out


def segment_end(model: RobotModel, joint: int) -> FloatArray:
    """Return where joint ``joint``'s link ends, in that joint's frame [m], (3,).

    The next joint's origin, or for the last link the TCP.
    """
    pm = model.model
    children = [c for c in range(1, pm.njoints) if pm.parents[c] == joint]
    if children:
        return np.asarray(pm.jointPlacements[children[0]].translation, dtype=float)
    tip = pm.frames[model.frame_id(model.tip_frame)]
    return np.asarray(tip.placement.act(model.tcp_offset), dtype=float)


def residual_bound(n: int) -> float:
    """Return the squared whitened residual within which a point force explains a torque.

    The chi-square quantile at :data:`ISOLATION_LEVEL` with ``n - 3`` degrees of freedom (at
    least one): ``n`` joint torques, three force components fitted.
    """
    return float(chi2.isf(ISOLATION_LEVEL, max(n - 3, 1)))


def fit_point_forces(jac: FloatArray, tau: FloatArray,
                     covariance: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Fit a force at each of K points to ``tau`` by whitened least squares.

    Args:
        jac: the points' linear Jacobians (K, 3, n).
        tau: the contact torque [N·m], (n,).
        covariance: its noise covariance [N²·m²], (n, n).

    Returns:
        The forces [N], (K, 3), and the whitened residual norms, (K,).
    """
    weight = np.linalg.inv(np.linalg.cholesky(covariance))
    wd = weight @ np.swapaxes(jac, -1, -2)  # (K, n, 3)
    wt = weight @ tau
    force = (np.linalg.pinv(wd) @ wt[:, None])[..., 0]
    residual = np.linalg.norm(wt - (wd @ force[..., None])[..., 0], axis=-1)
    return force, residual


class ContactIsolator:
    """The point-force fit of the module docstring on one model.

    Args:
        model: the arm (its TCP ends the last link's candidates).
    """

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        pm = model.model
        self._data = pm.createData()
        bodies = link_frames(pm)
        joints: list[int] = []
        points: list[FloatArray] = []
        for j in range(1, pm.njoints):
            origin = np.zeros(3)
            com = np.asarray(pm.inertias[j].lever, dtype=float)
            end = segment_end(model, j)
            for point in (0.5 * (origin + com), com, 0.5 * (com + end)):
                if not any(np.allclose(point, p) for k, p in zip(joints, points, strict=True)
                           if k == j):
                    joints.append(j)
                    points.append(point)
        self._joints = np.asarray(joints)
        self._points = np.asarray(points)
        self._names = {j: pm.frames[bodies[j]].name if j in bodies else pm.names[j]
                       for j in set(joints)}
        self._body_placement = {j: pm.frames[bodies[j]].placement if j in bodies
                                else pin.SE3.Identity() for j in set(joints)}
        self._bound = residual_bound(model.n)

    @property
    def candidates(self) -> int:
        """The number of candidate points."""
        return int(self._points.shape[0])

    def _point_jacobians(self, q: FloatArray, rows: NDArray[np.intp]) -> tuple[FloatArray,
                                                                              FloatArray]:
        """Return candidates' linear Jacobians (K, 3, n) and base positions (K, 3)."""
        pm, data = self.model.model, self._data
        pin.computeJointJacobians(pm, data, q)
        jac = np.empty((rows.size, 3, self.model.n))
        where = np.empty((rows.size, 3))
        for i, k in enumerate(rows):
            j = int(self._joints[k])
            placement = data.oMi[j]
            joint_jac = pin.getJointJacobian(pm, data, j, pin.LOCAL_WORLD_ALIGNED)
            arm = placement.rotation @ self._points[k]
            jac[i] = joint_jac[:3] - skew(arm) @ joint_jac[3:]
            where[i] = placement.translation + arm
        return jac, where

    def isolate(self, q: ArrayLike, tau_contact: ArrayLike, covariance: ArrayLike) -> Contact:
        """Return the :class:`Contact` that explains ``tau_contact`` at ``q``.

        Args:
            q: joint positions [rad], (n,), model order.
            tau_contact: the contact's joint torque [N·m], (n,): the compensated torque less
                the one from before the contact.
            covariance: the noise covariance of that torque [N²·m²], (n, n).

        Raises:
            DimensionMismatch: wrong shapes.
        """
        n = self.model.n
        qa = np.asarray(q, dtype=float).reshape(-1)
        tau = np.asarray(tau_contact, dtype=float).reshape(-1)
        sigma = np.asarray(covariance, dtype=float)
        if qa.shape != (n,) or tau.shape != (n,) or sigma.shape != (n, n):
            raise DimensionMismatch('isolate', f'q ({n},), tau ({n},), covariance ({n}, {n})',
                                    (qa.shape, tau.shape, sigma.shape))
        jac, where = self._point_jacobians(qa, np.arange(self.candidates))
        force, residual = fit_point_forces(jac, tau, sigma)
        # A link can be hit only up to the last joint with a significant contact torque: a
        # more distal candidate on its joints' axes (a wrist centre) would explain anything.
        significant = np.flatnonzero(np.abs(tau) > SIGNIFICANT * np.sqrt(np.diag(sigma)))
        last = int(significant[-1]) + 1 if significant.size else 1
        explained = (residual ** 2 <= self._bound) & (self._joints <= last)
        if np.any(explained):  # the most distal link that explains the torque
            distal = int(self._joints[explained].max())
            mine = np.flatnonzero(explained & (self._joints == distal))
            best = int(mine[np.argmin(residual[mine])])
        else:
            best = int(np.argmin(residual))
        j = int(self._joints[best])
        body = self._body_placement[j]
        local = np.asarray(body.actInv(self._points[best]), dtype=float)
        rotation = np.asarray(self._data.oMi[j].rotation @ body.rotation, dtype=float)
        return Contact(link=self._names[j], joint=j - 1, point=where[best].copy(),
                       point_local=local, force=force[best].copy(),
                       residual=float(residual[best]), rotation=rotation)
