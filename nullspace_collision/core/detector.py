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
from numpy.typing import ArrayLike

from ..arrays import BoolArray, FloatArray
from ..exceptions import DimensionMismatch, InvalidValue
from ..values import NumberRange
from .compensation import TorqueEstimator
from .dynamics import MomentumObserver, ObserverState
from .model import RobotModel
from .nullspace import NullSpaceProjector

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

#: Largest ``debounce_samples`` accepted (10 s at 1 kHz).
MAX_DEBOUNCE = 10_000

#: The domains of the detector's settings, declared here once: the configuration's parameters
#: (:data:`nullspace_collision.config.PARAMETERS`) take theirs from these.
#: ``threshold`` sigma: positive and finite, with no upper cap (a calibration near a
#: singularity or of another statistic may need any value) [N·m, or - for a whitened one].
THRESHOLD_RANGE = NumberRange(low=0.0, low_open=True, unit='N·m')
#: ``debounce_samples``: consecutive samples above the threshold before a flag.
DEBOUNCE_RANGE = NumberRange(low=1, high=MAX_DEBOUNCE, integer=True)
#: ``gain_limit`` [-]: a projector's gain is at least 1.
GAIN_LIMIT_RANGE = NumberRange(low=1.0, high=1.0e6)


def _check_threshold(value: float) -> float:
    return THRESHOLD_RANGE.check('threshold', value)


def _check_debounce(value: int) -> int:
    return int(DEBOUNCE_RANGE.check('debounce_samples', value))


def _check_latch(value: bool) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidValue('latch', repr(value), 'true or false')
    return bool(value)


def _check_gain_limit(value: float) -> float:
    return GAIN_LIMIT_RANGE.check('gain_limit', value)


@dataclass(frozen=True)
class DetectorState:
    """A snapshot of :class:`CollisionDetector`'s state.

    Attributes:
        count: consecutive samples above the threshold, up to and including the last one.
        latched: whether a latched collision is being held (only with ``latch``).
        collision: the last decision.
        samples: samples seen since construction or the last :meth:`CollisionDetector.reset`.
    """

    count: int
    latched: bool
    collision: bool
    samples: int


class CollisionDetector:
    r"""The decision: ``||tau_n|| > sigma`` for ``debounce_samples`` samples in a row.

    With ``latch`` the decision stays true, once reached, until :meth:`reset`. The same
    decision is available per sample (:meth:`update`) and for a batch (:meth:`run`); a batch
    continues from the current state, so ``run(a); run(b)`` equals ``run(a + b)`` equals
    ``update`` over every sample.

    Args:
        threshold: ``sigma`` [N·m], > 0 (the paper sets :data:`PAPER_SAFETY_FACTOR`
            ``max ||tau_n||`` of a collision-free run).
        debounce_samples: ``k >= 1``; a collision is flagged once ``k`` consecutive samples
            are above the threshold (1: on the first one).
        latch: hold a flagged collision until :meth:`reset`.

    Raises:
        InvalidValue: a parameter out of its domain.
    """

    def __init__(self, threshold: float, debounce_samples: int = 1, latch: bool = False) -> None:
        self._threshold = _check_threshold(threshold)
        self._debounce = _check_debounce(debounce_samples)
        self._latch = _check_latch(latch)
        self._count = 0
        self._latched = False
        self._collision = False
        self._samples = 0

    # -- parameters (change live, validated) ---------------------------------------------
    @property
    def threshold(self) -> float:
        """The threshold ``sigma`` [N·m]."""
        return self._threshold

    @threshold.setter
    def threshold(self, value: float) -> None:
        self._threshold = _check_threshold(value)

    @property
    def debounce_samples(self) -> int:
        """Consecutive samples above the threshold needed to flag a collision."""
        return self._debounce

    @debounce_samples.setter
    def debounce_samples(self, value: int) -> None:
        self._debounce = _check_debounce(value)

    @property
    def latch(self) -> bool:
        """Whether a flagged collision is held until :meth:`reset`.

        Turning the latch off releases a held collision (the next sample decides alone).
        """
        return self._latch

    @latch.setter
    def latch(self, value: bool) -> None:
        self._latch = _check_latch(value)
        if not self._latch:
            self._latched = False

    # -- state -----------------------------------------------------------------------------
    @property
    def state(self) -> DetectorState:
        """The current state (a snapshot)."""
        return DetectorState(self._count, self._latched, self._collision, self._samples)

    @property
    def collision(self) -> bool:
        """The last decision."""
        return self._collision

    def reset(self) -> None:
        """Forget the history: no count, no latched collision, no collision."""
        self._count = 0
        self._latched = False
        self._collision = False
        self._samples = 0

    # -- decisions -------------------------------------------------------------------------
    def update(self, norm: float, scale: float = 1.0) -> bool:
        """Decide on one sample.

        Args:
            norm: ``||tau_n||`` [N·m], finite and >= 0.
            scale: factor >= 1 on the threshold for this sample (the conditioning guard's
                ``max(1, gain / gain_limit)``); may be ``inf``.

        Returns:
            Whether a collision is flagged after this sample.

        Raises:
            InvalidValue: ``norm`` is negative or not finite, or ``scale`` is below 1 or NaN.
        """
        if not (math.isfinite(norm) and norm >= 0.0):
            raise InvalidValue('norm', norm, 'a finite number >= 0 [N·m]')
        if not scale >= 1.0:
            raise InvalidValue('scale', scale, 'a number >= 1')
        above = norm > self._threshold * scale
        self._count = self._count + 1 if above else 0
        active = self._count >= self._debounce
        if self._latch:
            self._latched = self._latched or active
            active = self._latched
        self._collision = active
        self._samples += 1
        return active

    def run(self, norms: ArrayLike, scale: ArrayLike | None = None) -> BoolArray:
        """Decide on a batch of samples in time order, continuing from the current state.

        Args:
            norms: ``||tau_n||`` [N·m], shape (T,), finite and >= 0.
            scale: threshold factors >= 1, shape (T,) or a scalar; None for 1.

        Returns:
            The decision after each sample, shape (T,) bool; identical to calling
            :meth:`update` on each sample.

        Raises:
            DimensionMismatch: ``norms`` is not 1-D or ``scale`` does not match it.
            InvalidValue: a norm is negative or not finite, or a scale is below 1 or NaN.
        """
        values = np.asarray(norms, dtype=float)
        if values.ndim != 1:
            raise DimensionMismatch('norms', '(T,)', values.shape)
        factor = np.ones_like(values) if scale is None else np.asarray(scale, dtype=float)
        factor = np.broadcast_to(factor, values.shape) if factor.ndim == 0 else factor
        if factor.shape != values.shape:
            raise DimensionMismatch('scale', f'({values.shape[0]},)', factor.shape)
        bad = ~(np.isfinite(values) & (values >= 0.0))
        if np.any(bad):
            index = int(np.argmax(bad))
            raise InvalidValue(f'norms[{index}]', values[index], 'a finite number >= 0 [N·m]')
        low = ~(factor >= 1.0)
        if np.any(low):
            index = int(np.argmax(low))
            raise InvalidValue(f'scale[{index}]', factor[index], 'a number >= 1')
        total = values.shape[0]
        if total == 0:
            return np.zeros(0, dtype=bool)
        above = values > self._threshold * factor
        times = np.arange(total)
        # Index of the last sample at or before t that was not above (-1: none yet).
        last_below = np.maximum.accumulate(np.where(above, -1, times))
        count = np.where(last_below < 0, times + 1 + self._count, times - last_below)
        active = count >= self._debounce
        if self._latch:
            active = np.logical_or.accumulate(active) | self._latched
            self._latched = bool(active[-1])
        self._count = int(count[-1])
        self._collision = bool(active[-1])
        self._samples += total
        return active


@dataclass(frozen=True)
class NullSpaceTorques:
    """The torques of one sample or a batch, before any decision.

    Attributes:
        tau_ext: external joint torque [N·m], shape (..., n), in model joint order (with a
            momentum observer: its residual ``r``).
        tau_n: null-space torque [N·m], shape (..., n).
        norm: ``||tau_n||`` [N·m], shape (...).
        gain: projector noise gain ``||P||_2`` [-], shape (...).
        statistic: what the threshold applies to, shape (...): ``norm``, or for the whitened
            projection the Mahalanobis norm ``||L^-1 tau_n||`` [-].
    """

    tau_ext: FloatArray
    tau_n: FloatArray
    norm: FloatArray
    gain: FloatArray
    statistic: FloatArray


@dataclass(frozen=True)
class StepResult:
    """What :meth:`DetectionPipeline.step` found for one sample.

    Attributes:
        tau_ext: external joint torque [N·m], (n,), model joint order.
        tau_n: null-space torque [N·m], (n,).
        norm: ``||tau_n||`` [N·m].
        gain: projector noise gain ``||P||_2`` [-].
        degraded: ``gain > gain_limit``: near a singularity, threshold raised.
        threshold: the effective threshold ``sigma max(1, gain / gain_limit)`` [N·m].
        collision: the decision after this sample (debounce and latch applied).
        statistic: what the threshold applies to (``norm`` unless whitened).
    """

    tau_ext: FloatArray
    tau_n: FloatArray
    norm: float
    gain: float
    degraded: bool
    threshold: float
    collision: bool
    statistic: float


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
    """

    tau_ext: FloatArray
    tau_n: FloatArray
    norm: FloatArray
    gain: FloatArray
    degraded: BoolArray
    threshold: FloatArray
    collision: BoolArray
    statistic: FloatArray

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
        self._gain_limit = _check_gain_limit(gain_limit)
        self.n = model.n
        if observer is not None and observer.model.joint_names != model.joint_names:
            raise DimensionMismatch('observer', f'joints {model.joint_names}',
                                    observer.model.joint_names)
        self.observer = observer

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
        self.projector = NullSpaceProjector(6, self.model.n, directions,
                                            projection=old.projection,
                                            noise_covariance=old.noise_covariance)

    @property
    def gain_limit(self) -> float:
        """Projector gain above which a sample is degraded [-]."""
        return self._gain_limit

    @gain_limit.setter
    def gain_limit(self, value: float) -> None:
        self._gain_limit = _check_gain_limit(value)

    @property
    def dynamics(self) -> Dynamics:
        """``'momentum_observer'`` when the observer's residual is projected, else ``'static'``."""
        return 'static' if self.observer is None else 'momentum_observer'

    def reset(self) -> None:
        """Reset the decision (debounce count and latched collision) and the observer."""
        self.detector.reset()
        if self.observer is not None:
            self.observer.reset()

    # -- maths -----------------------------------------------------------------------------
    def _inputs(
        self, q: ArrayLike, dq: ArrayLike, effort: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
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
        tau_ext = self.estimator.estimate(qa, dqa, ea)
        state = None
        if self.observer is not None:
            if stamps_ns is None:
                raise InvalidValue('stamp', 'missing',
                                   "each sample's stamp [ns] with dynamics 'momentum_observer'")
            if qa.ndim == 1:
                state = self.observer.advance(int(np.asarray(stamps_ns).reshape(-1)[0]), qa,
                                              dqa, tau_ext, self.observer.state)
                tau_ext = state.residual.copy()
            elif qa.ndim == 2:
                tau_ext, state = self.observer.run(stamps_ns, qa, dqa, tau_ext,
                                                   state=self.observer.state)
            else:
                raise DimensionMismatch('q', f'(T, {self.n}) or ({self.n},)', qa.shape)
        proj, gain = self._projector.projector_with_gain(self.task_jacobian(qa))
        tau_n = (proj @ tau_ext[..., None])[..., 0]
        norm = np.asarray(np.linalg.norm(tau_n, axis=-1))
        statistic = norm if self._projector.whitening is None else \
            self._projector.statistic(tau_n)
        return NullSpaceTorques(tau_ext=tau_ext, tau_n=tau_n, norm=norm,
                                gain=np.asarray(gain), statistic=statistic), state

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
        collision = self.detector.update(statistic, scale)
        if self.observer is not None and state is not None:
            self.observer.state = state
        return StepResult(tau_ext=t.tau_ext, tau_n=t.tau_n, norm=float(t.norm), gain=gain,
                          degraded=gain > self._gain_limit,
                          threshold=self.detector.threshold * scale, collision=collision,
                          statistic=statistic)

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
        collision = self.detector.run(t.statistic, scale)
        if self.observer is not None and state is not None:
            self.observer.state = state
        return BatchResult(tau_ext=t.tau_ext, tau_n=t.tau_n, norm=t.norm, gain=t.gain,
                           degraded=t.gain > self._gain_limit,
                           threshold=self.detector.threshold * scale, collision=collision,
                           statistic=t.statistic)
