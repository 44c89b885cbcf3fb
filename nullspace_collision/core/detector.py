# SPDX-License-Identifier: BSD-3-Clause
r"""The detection pipeline: efforts to a collision decision, one sample or a whole batch.

.. math::

    \tau_{ext} = K_\tau i - g(q) - \tau_f(\dot q), \qquad
    \tau_n = \left(E - J^T V G^{-1} V^T (J^+)^T\right) \tau_{ext}, \qquad
    \text{collision} \iff \|\tau_n\| > \sigma_{eff}

(Okabe and Honda 2026, eqs. (14) and (16)). :class:`DetectionPipeline` is the one engine the
live ``detector`` node and the offline analysis share: :meth:`DetectionPipeline.step` takes
one sample, :meth:`DetectionPipeline.process` a batch with a leading time axis, and both give
the same numbers.

Dynamics. The torque above is quasi-static, as in the paper: at speed the inertial torque
:math:`M\ddot q + C\dot q` stays in it. With a
:class:`~nullspace_collision.core.dynamics.MomentumObserver` (``dynamics:
momentum_observer``) the pipeline projects the observer's residual ``r`` instead, which
holds the external torque only (through a first-order lag); ``tau_ext`` of the results is
then ``r``. The observer needs each sample's stamp.

Conditioning guard. The projector's noise gain :math:`g = \|P\|_2` bounds how much a torque
error (imperfect gravity or friction compensation) can grow in :math:`\tau_n`; near a
singularity of :math:`J` an oblique projector's gain grows without bound, and so would the
false alarms. Where :math:`g` exceeds ``gain_limit`` the sample is *degraded* and the
threshold is raised in proportion to the gain,

.. math:: \sigma_{eff} = \sigma \max(1, g / g_{limit}),

so that an error which stayed below :math:`\sigma` at the gains seen during calibration stays
below :math:`\sigma_{eff}`; a hard collision is still reported, a mild one may not be (the
``degraded`` flag says that sensitivity is reduced). ``gain_limit`` should be about the
largest gain seen in the collision-free run the threshold was calibrated on.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import BoolArray, FloatArray
from ..exceptions import DimensionMismatch, InvalidValue
from .compensation import TorqueEstimator
from .decision import (
    DEBOUNCE_RANGE,
    GAIN_LIMIT_RANGE,
    MAX_DEBOUNCE,
    THRESHOLD_RANGE,
    CollisionDetector,
    DetectorState,
)
from .dynamics import MomentumObserver, ObserverState
from .isolation import Contact, ContactIsolator
from .model import RobotModel
from .nullspace import NullSpaceProjector
from .task_force import NULL_SPACE, TASK_FORCE, TASK_FORCE_RATE, TaskForceChannel

__all__ = [
    'DEBOUNCE_RANGE',
    'DEFAULT_GAIN_LIMIT',
    'GAIN_LIMIT_RANGE',
    'MAX_DEBOUNCE',
    'PAPER_SAFETY_FACTOR',
    'THRESHOLD_RANGE',
    'BatchResult',
    'CollisionDetector',
    'DetectionPipeline',
    'DetectorState',
    'NullSpaceTorques',
    'StepResult',
    'Dynamics',
    'TaskFrame',
]

TaskFrame = Literal['base', 'tool']
Dynamics = Literal['static', 'momentum_observer']

#: Projector gain above which a sample is degraded (typical xArm 6 working postures, tool
#: pointing down, have gains of 1.3 to 3 for one or two task directions).
DEFAULT_GAIN_LIMIT = 5.0

#: The paper's safety factor: ``sigma = 1.2 max ||tau_n||`` over a collision-free run
#: (Okabe and Honda 2026, §4) [-].
PAPER_SAFETY_FACTOR = 1.2



@dataclass(frozen=True)
class NullSpaceTorques:
    r"""The torques of one sample or a batch, before any decision.

    Attributes:
        tau_ext: external joint torque [N·m], shape (..., n), in model joint order (with a
            momentum observer: its residual ``r``).
        tau_n: null-space torque [N·m], shape (..., n).
        norm: ``||tau_n||`` [N·m], shape (...).
        gain: projector noise gain ``||P||_2`` [-], shape (...).
        statistic: what the threshold applies to, shape (...): ``norm``, or for the whitened
            projection the Mahalanobis norm ``||L^-1 tau_n||`` [-].
        task_force: the tool force along the task directions the projection removed,
            :math:`\hat x`, shape (..., m) (:meth:`NullSpaceProjector.task_force`).
    """

    tau_ext: FloatArray
    tau_n: FloatArray
    norm: FloatArray
    gain: FloatArray
    statistic: FloatArray
    task_force: FloatArray


@dataclass(frozen=True)
class StepResult:
    r"""What :meth:`DetectionPipeline.step` found for one sample.

    Attributes:
        tau_ext: external joint torque [N·m], (n,), model joint order.
        tau_n: null-space torque [N·m], (n,).
        norm: ``||tau_n||`` [N·m].
        gain: projector noise gain ``||P||_2`` [-].
        degraded: ``gain > gain_limit``: near a singularity, threshold raised.
        threshold: the effective threshold ``sigma max(1, gain / gain_limit)`` [N·m].
        collision: the decision after this sample (debounce and latch applied).
        statistic: what the threshold applies to (``norm`` unless whitened).
        task_force: the tool force estimate :math:`\hat x`, (m,).
        channels: the channels above their limits on this sample, bits of
            :mod:`~nullspace_collision.core.task_force` (``NULL_SPACE``, ``TASK_FORCE``,
            ``TASK_FORCE_RATE``; 0: none).
    """

    tau_ext: FloatArray
    tau_n: FloatArray
    norm: float
    gain: float
    degraded: bool
    threshold: float
    collision: bool
    statistic: float
    task_force: FloatArray
    channels: int


@dataclass(frozen=True)
class BatchResult:
    """What :meth:`DetectionPipeline.process` found for T samples (leading time axis).

    Attributes:
        tau_ext: external joint torque [N·m], (T, n).
        tau_n: null-space torque [N·m], (T, n).
        norm: ``||tau_n||`` [N·m], (T,).
        gain: projector noise gain [-], (T,).
        degraded: (T,) bool.
        threshold: effective threshold [N·m], (T,).
        collision: decision after each sample, (T,) bool.
        statistic: what the threshold applies to, (T,) (``norm`` unless whitened).
        task_force: the tool force estimate, (T, m).
        channels: the channels above their limits per sample, (T,) int (see
            :class:`StepResult`).
    """

    tau_ext: FloatArray
    tau_n: FloatArray
    norm: FloatArray
    gain: FloatArray
    degraded: BoolArray
    threshold: FloatArray
    collision: BoolArray
    statistic: FloatArray
    task_force: FloatArray
    channels: NDArray[np.int64]

    def step(self, k: int) -> StepResult:
        """Return sample ``k`` as a :class:`StepResult`."""
        return StepResult(tau_ext=self.tau_ext[k], tau_n=self.tau_n[k],
                          norm=float(self.norm[k]), gain=float(self.gain[k]),
                          degraded=bool(self.degraded[k]), threshold=float(self.threshold[k]),
                          collision=bool(self.collision[k]),
                          statistic=float(self.statistic[k]), task_force=self.task_force[k],
                          channels=int(self.channels[k]))

    def __len__(self) -> int:
        return int(self.norm.shape[0])


class DetectionPipeline:
    r"""Efforts to a decision: :class:`TorqueEstimator`, projection, :class:`CollisionDetector`.

    The model, the estimator and the projector (with its validated task space) are built
    once; a step is a gravity evaluation, a Jacobian, a pseudo-inverse and a few products.

    With ``task_frame='tool'`` the task directions ``V`` are fixed to the TCP: per sample
    they are rotated into base-aligned axes, :math:`V_{base} = \mathrm{blockdiag}(R, R) V`
    with ``R`` the TCP rotation. The pipeline does it by expressing the Jacobian in tool
    axes instead, :math:`J_{tool} = \mathrm{blockdiag}(R, R)^T J`, which gives the same
    projector (:math:`G = V^T V` does not change under a rotation) without re-validating V.

    Args:
        model: the robot model (TCP Jacobian, joint order).
        estimator: turns efforts into ``tau_ext`` (must be built on ``model``'s joints).
        projector: the null-space projection for the task directions (6 rows, n joints).
        detector: the decision.
        task_frame: ``'base'`` (directions in base-aligned axes) or ``'tool'`` (TCP axes).
        gain_limit: projector gain above which a sample is degraded and the threshold scaled.
        observer: a momentum observer on the joints of ``model`` (its residual replaces
            ``tau_ext``), or None for the paper's quasi-static torque.
        task_force: the second channel's limits on the tool force estimate, or None for
            none (:mod:`~nullspace_collision.core.task_force`).

    Raises:
        DimensionMismatch: the estimator or projector does not match the model.
        InvalidValue: unknown ``task_frame`` or a bad ``gain_limit``.
    """

    def __init__(
        self,
        model: RobotModel,
        estimator: TorqueEstimator,
        projector: NullSpaceProjector,
        detector: CollisionDetector,
        *,
        task_frame: TaskFrame = 'base',
        gain_limit: float = DEFAULT_GAIN_LIMIT,
        observer: MomentumObserver | None = None,
        task_force: TaskForceChannel | None = None,
    ) -> None:
        if estimator.model.n != model.n or estimator.model.joint_names != model.joint_names:
            raise DimensionMismatch('estimator', f'joints {model.joint_names}',
                                    estimator.model.joint_names)
        if task_frame not in ('base', 'tool'):
            raise InvalidValue('task_frame', repr(task_frame), "'base' or 'tool'")
        self.model = model
        self.estimator = estimator
        self.detector = detector
        self.task_frame: TaskFrame = task_frame
        self._projector = self._check_projector(projector)
        self._gain_limit = GAIN_LIMIT_RANGE.check('gain_limit', gain_limit)
        self.n = model.n
        self._one_shape = (model.n,)
        if observer is not None and observer.model.joint_names != model.joint_names:
            raise DimensionMismatch('observer', f'joints {model.joint_names}',
                                    observer.model.joint_names)
        self.observer = observer
        self.task_force = self._check_channel(task_force)
        self._isolator: ContactIsolator | None = None
        #: the torque noise covariance (n, n) the isolation weighs joints by, or None.
        self.contact_noise: FloatArray | None = None

    def _check_channel(self, channel: TaskForceChannel | None) -> TaskForceChannel:
        norms = self._direction_norms()
        if channel is None:
            return TaskForceChannel(norms)
        if channel.m != norms.size:
            raise DimensionMismatch('max_task_force', f'{norms.size} task directions',
                                    channel.m)
        return channel

    def _direction_norms(self) -> FloatArray:
        v = self._projector.directions
        return np.ones(6) if v is None else np.linalg.norm(v, axis=0)

    def _check_projector(self, projector: NullSpaceProjector) -> NullSpaceProjector:
        if (projector.task_dim, projector.joints) != (6, self.model.n):
            raise DimensionMismatch('projector', f'(6, {self.model.n})',
                                    (projector.task_dim, projector.joints))
        return projector

    # -- configuration that may change live ----------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint order of every vector in and out: the model's."""
        return self.model.joint_names

    @property
    def projector(self) -> NullSpaceProjector:
        """The projection in use (task directions in :attr:`task_frame` axes)."""
        return self._projector

    @projector.setter
    def projector(self, projector: NullSpaceProjector) -> None:
        self._projector = self._check_projector(projector)

    def set_directions(self, directions: ArrayLike | None) -> None:
        """Replace the task directions ``V`` (6, m), validated once here (not per step).

        Raises:
            DimensionMismatch, InvalidValue, NoStaticRedundancy: bad directions; the old
                ones stay in use.
        """
        old = self._projector
        projector = NullSpaceProjector(6, self.model.n, directions,
                                       projection=old.projection,
                                       noise_covariance=old.noise_covariance)
        old_channel = self.task_force
        self.projector = projector
        norms = self._direction_norms()
        same = norms.size == old_channel.m  # else the limits no longer fit: none
        self.task_force = TaskForceChannel(norms, old_channel.max_force if same else (),
                                           old_channel.max_rate if same else (),
                                           old_channel.window)

    @property
    def gain_limit(self) -> float:
        """Projector gain above which a sample is degraded [-]."""
        return self._gain_limit

    @gain_limit.setter
    def gain_limit(self, value: float) -> None:
        self._gain_limit = GAIN_LIMIT_RANGE.check('gain_limit', value)

    @property
    def dynamics(self) -> Dynamics:
        """``'momentum_observer'`` when the observer's residual is projected, else ``'static'``."""
        return 'static' if self.observer is None else 'momentum_observer'

    def reset(self) -> None:
        """Reset the decision (debounce count and latched collision) and the observer."""
        self.detector.reset()
        self.task_force.reset()
        if self.observer is not None:
            self.observer.reset()

    # -- maths -----------------------------------------------------------------------------
    def _inputs(
        self, q: ArrayLike, dq: ArrayLike, effort: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        qa, dqa, ea = (np.asarray(v, dtype=float) for v in (q, dq, effort))
        if qa.shape == dqa.shape == ea.shape == self._one_shape and math.isfinite(
                float(qa.sum() + dqa.sum() + ea.sum())):
            return qa, dqa, ea  # the live step's case in one test (a sum is NaN or inf
            # if an element is; an overflowing sum of finite values takes the path below)
        arrays = []
        shape = None
        for name, value in (('q', q), ('dq', dq), ('effort', effort)):
            arr = np.asarray(value, dtype=float)
            if arr.ndim < 1 or arr.shape[-1] != self.n or (shape and arr.shape != shape):
                expected = f'{shape}' if shape else f'(..., {self.n})'
                raise DimensionMismatch(name, expected, arr.shape)
            if not np.isfinite(arr).all():
                raise InvalidValue(name, 'a non-finite value', 'finite numbers')
            shape = arr.shape
            arrays.append(arr)
        return arrays[0], arrays[1], arrays[2]

    def task_jacobian(self, q: ArrayLike) -> FloatArray:
        r"""Return the TCP Jacobian (..., 6, n) in the axes of the task directions.

        Base-aligned axes for ``task_frame='base'``; TCP axes
        (:math:`\mathrm{blockdiag}(R, R)^T J`) for ``'tool'``.
        """
        jac = self.model.jacobian(q)
        if self.task_frame == 'base':
            return jac
        rot_t = np.swapaxes(self.model.tcp_pose(q)[..., :3, :3], -1, -2)
        return np.concatenate([rot_t @ jac[..., :3, :], rot_t @ jac[..., 3:, :]], axis=-2)

    def torques(self, q: ArrayLike, dq: ArrayLike, effort: ArrayLike,
                stamps_ns: ArrayLike | None = None) -> NullSpaceTorques:
        """Return ``tau_ext``, ``tau_n``, its norm and the gain; no decision, no state change.

        Args:
            q: joint positions [rad], (..., n), model joint order; with an observer (T, n)
                in time order, continuing from the observer's state.
            dq: joint velocities [rad/s], (..., n).
            effort: motor currents [A] or joint torques [N·m] (the estimator's
                ``effort_unit``), (..., n).
            stamps_ns: the samples' stamps [ns], (T,); needed with an observer only.

        Returns:
            :class:`NullSpaceTorques` with the leading shape of the inputs.

        Raises:
            DimensionMismatch: shapes differ or do not end in n.
            InvalidValue: a non-finite input, or no stamps with an observer.
        """
        return self._torques(q, dq, effort, stamps_ns)[0]

    def _torques(self, q: ArrayLike, dq: ArrayLike, effort: ArrayLike,
                 stamps_ns: ArrayLike | None) -> tuple[NullSpaceTorques, ObserverState | None]:
        """Return :meth:`torques` and the observer's state after the last sample (or None)."""
        qa, dqa, ea = self._inputs(q, dq, effort)
        one = qa.ndim == 1
        tau_ext = self.estimator.estimate(qa, dqa, ea)
        state = None
        if self.observer is not None:
            if stamps_ns is None:
                raise InvalidValue('stamp', 'missing',
                                   "each sample's stamp [ns] with dynamics 'momentum_observer'")
            if one:
                state = self.observer.advance(int(np.asarray(stamps_ns).reshape(-1)[0]), qa,
                                              dqa, tau_ext, self.observer.state)
                tau_ext = state.residual.copy()
            elif qa.ndim == 2:
                tau_ext, state = self.observer.run(stamps_ns, qa, dqa, tau_ext,
                                                   state=self.observer.state)
            else:
                raise DimensionMismatch('q', f'(T, {self.n}) or ({self.n},)', qa.shape)
        quick = None
        if one and self.task_frame == 'base' and self._projector.splits_one:
            # the live step: checked once, no P formed
            quick = self._projector.split_one(self.model.tcp_jacobian_one(qa), tau_ext)
        gain: float | FloatArray
        if quick is not None:
            tau_n, task_force, gain = quick
        else:
            split = self._projector.decompose(self.task_jacobian(qa))
            gain = split.gain
            if one:  # matrix-vector products: 5 µs less per live step than the batch's
                tau_n, task_force = split.projector @ tau_ext, split.estimator @ tau_ext
            else:
                tau_n = (split.projector @ tau_ext[..., None])[..., 0]
                task_force = (split.estimator @ tau_ext[..., None])[..., 0]
        norm = np.asarray(math.sqrt(float(tau_n @ tau_n)) if one else
                          np.linalg.norm(tau_n, axis=-1))
        statistic = norm if self._projector.whitening is None else \
            self._projector.statistic(tau_n)
        return NullSpaceTorques(tau_ext=tau_ext, tau_n=tau_n, norm=norm,
                                gain=np.asarray(gain), statistic=statistic,
                                task_force=task_force), state

    def _channels(self, t: NullSpaceTorques, scale: FloatArray,
                  stamps_ns: ArrayLike | None) -> tuple[NDArray[np.int64], BoolArray | None]:
        """Return each sample's channels above their limits (T,) and the second channel's."""
        statistic = np.atleast_1d(t.statistic)
        channels = np.where(statistic > self.detector.threshold * np.atleast_1d(scale),
                            NULL_SPACE, 0).astype(np.int64)
        if not self.task_force.enabled:
            return channels, None
        stamps = None if stamps_ns is None else np.atleast_1d(np.asarray(stamps_ns))
        test = self.task_force.run(stamps, np.atleast_2d(t.task_force))
        channels |= np.where(test.over_force, TASK_FORCE, 0)
        channels |= np.where(test.over_rate, TASK_FORCE_RATE, 0)
        return channels, test.over_force | test.over_rate

    def step(self, q: ArrayLike, dq: ArrayLike, effort: ArrayLike,
             stamp_ns: int | None = None) -> StepResult:
        """Process one sample and update the decision (and the observer).

        Args:
            q: joint positions [rad], (n,), model joint order.
            dq: joint velocities [rad/s], (n,).
            effort: motor currents [A] or joint torques [N·m], (n,).
            stamp_ns: the sample's stamp [ns]; needed with an observer only.

        Returns:
            :class:`StepResult`; the same numbers as :meth:`process` on that sample.

        Raises:
            DimensionMismatch: an input is not (n,).
            InvalidValue: a non-finite input (the decision state is left unchanged).
        """
        if np.ndim(q) != 1:
            raise DimensionMismatch('q', f'({self.n},)', np.shape(q))
        t, state = self._torques(q, dq, effort, stamp_ns)
        gain = float(t.gain)
        scale = max(1.0, gain / self._gain_limit)
        statistic = float(t.statistic)
        channels = NULL_SPACE if statistic > self.detector.threshold * scale else 0
        extra = False
        if self.task_force.enabled:
            over_force, over_rate = self.task_force.step(stamp_ns, t.task_force)
            channels |= (TASK_FORCE if over_force else 0) | (TASK_FORCE_RATE if over_rate else 0)
            extra = over_force or over_rate
        collision = self.detector.update(statistic, scale, extra)
        if self.observer is not None and state is not None:
            self.observer.state = state
        return StepResult(tau_ext=t.tau_ext, tau_n=t.tau_n, norm=float(t.norm), gain=gain,
                          degraded=gain > self._gain_limit,
                          threshold=self.detector.threshold * scale, collision=collision,
                          statistic=statistic, task_force=t.task_force,
                          channels=channels)

    def process(self, q: ArrayLike, dq: ArrayLike, effort: ArrayLike,
                stamps_ns: ArrayLike | None = None) -> BatchResult:
        """Process T samples in time order and update the decision, as T calls of :meth:`step`.

        Args:
            q: joint positions [rad], (T, n) (a single (n,) sample counts as T = 1).
            dq: joint velocities [rad/s], (T, n).
            effort: motor currents [A] or joint torques [N·m], (T, n).
            stamps_ns: the samples' stamps [ns], (T,); needed with an observer only.

        Returns:
            :class:`BatchResult` with a leading time axis T.

        Raises:
            DimensionMismatch: inputs are not (T, n) of one shape.
            InvalidValue: a non-finite input (the decision state is left unchanged).
        """
        qa = np.asarray(q, dtype=float)
        if qa.ndim == 1:
            qa, dq, effort = qa[None], np.asarray(dq, dtype=float)[None], \
                np.asarray(effort, dtype=float)[None]
            if stamps_ns is not None:
                stamps_ns = np.atleast_1d(np.asarray(stamps_ns))
        if qa.ndim != 2:
            raise DimensionMismatch('q', f'(T, {self.n})', qa.shape)
        t, state = self._torques(qa, dq, effort, stamps_ns)
        scale = np.maximum(1.0, t.gain / self._gain_limit)
        channels, extra = self._channels(t, scale, stamps_ns)
        collision = self.detector.run(t.statistic, scale, extra)
        if self.observer is not None and state is not None:
            self.observer.state = state
        return BatchResult(tau_ext=t.tau_ext, tau_n=t.tau_n, norm=t.norm, gain=t.gain,
                           degraded=t.gain > self._gain_limit,
                           threshold=self.detector.threshold * scale, collision=collision,
                           statistic=t.statistic, task_force=t.task_force, channels=channels)

    # -- after a detection ---------------------------------------------------------------
    def contact_covariance(self) -> FloatArray:
        """Return the torque noise covariance the isolation weighs joints by [N²·m²].

        :attr:`contact_noise` if set, else the whitened statistic's ``noise_covariance``;
        without either, independent joints with the standard deviation ``threshold /
        sqrt(n)`` (a torque of the threshold's norm spread evenly over the joints: far more
        than the noise, so contacts are put on proximal links more often).
        """
        sigma = self.contact_noise if self.contact_noise is not None else \
            self._projector.noise_covariance
        if sigma is not None:
            return sigma
        return np.eye(self.n) * (self.detector.threshold ** 2 / self.n)

    def isolate(self, q: ArrayLike, tau_ext: ArrayLike, tau_before: ArrayLike | None = None,
                covariance: ArrayLike | None = None) -> Contact:
        """Return the link hit, the force and the point (:mod:`~.isolation`) for one sample.

        Args:
            q: joint positions [rad], (n,), model order.
            tau_ext: the sample's ``tau_ext`` [N·m], (n,) (the step's, or the batch's).
            tau_before: ``tau_ext`` of the last sample before the detection, (n,): what is
                not the contact's (a tool press's torque, the compensation's error in that
                posture) is subtracted; None: nothing.
            covariance: the noise covariance of that torque [N²·m²], (n, n); None:
                :meth:`contact_covariance`.
        """
        if self._isolator is None:
            self._isolator = ContactIsolator(self.model)
        tau = np.asarray(tau_ext, dtype=float).reshape(-1)
        if tau_before is not None:
            tau = tau - np.asarray(tau_before, dtype=float).reshape(-1)
        sigma = self.contact_covariance() if covariance is None else covariance
        return self._isolator.isolate(q, tau, sigma)
