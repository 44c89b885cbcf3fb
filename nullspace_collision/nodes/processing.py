# SPDX-License-Identifier: BSD-3-Clause
"""The detector's work on ``joint_states``: check, batch, run the pipeline, publish.

:class:`SampleProcessor` takes the messages one executor callback collected, reads and checks
each (:class:`~nullspace_collision.nodes.conversions.JointStateReader`), runs the valid ones
through the :class:`~nullspace_collision.core.detector.DetectionPipeline` in runs (one
vectorised call for a backlog) and publishes every result with its input's stamp on
:class:`DetectorOutputs`. What it sees goes to the shared
:class:`~nullspace_collision.nodes.input_health.InputHealth`.

``~/collision`` (std_msgs/Bool) carries no stamp, so a consumer that must pair each decision
with its input sample (the demo, an offline comparison) subscribes ``~/collision_stamped``
instead: the same decision with the input's ``header`` (see :class:`DetectorOutputs`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, WrenchStamped
import numpy as np
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from rclpy.publisher import Publisher
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64

from ..config import DetectorConfig
from ..core.compensation import VelocityEstimator
from ..core.detector import DetectionPipeline, StepResult
from ..core.isolation import Contact
from ..core.task_force import channel_text
from ..exceptions import NullspaceCollisionError
from .conversions import JointSample, JointStateReader, JointStateWriter, RawJointStateReader
from .input_health import InputHealth

__all__ = [
    'FAIL_SAFE_NO_SAMPLE',
    'FAIL_SAFE_SAMPLE',
    'OUTPUT_DEPTH',
    'ContactOutputs',
    'DetectorOutputs',
    'LatencyStats',
    'SampleProcessor',
]

#: Output queues (reliable): a backlog taken at once is published as a burst of up to
#: ``MAX_BATCH`` messages per topic; a shallower writer history would overwrite outputs
#: before a subscriber acknowledged them.
OUTPUT_DEPTH = 1000
#: No QoS event handlers on the outputs (see :func:`output_publisher`).
QUIET_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)
#: Processing times kept for the running p50/p99.
LATENCY_WINDOW = 2048
#: Time constant of the velocity estimate used when messages carry no velocity [s].
VELOCITY_TIME_CONSTANT = 0.01
#: ``~/collision_stamped`` status messages: the decision on a sample, and the two fail-safe
#: cases (a sample taken while the input was stale; no sample at all: the watchdog while the
#: input is stale, or an invalid message).
NO_COLLISION = 'no collision'
COLLISION = 'collision'
FAIL_SAFE_SAMPLE = 'collision (fail-safe: the input was stale)'
FAIL_SAFE_NO_SAMPLE = 'collision (fail-safe: no valid sample)'

#: (the input's header, its sample, its velocity) of valid messages in order.
Run = list[tuple[Any, JointSample, np.ndarray]]


def output_publisher(node: Node, msg_type: Any, topic: str) -> Publisher:
    """Create an output publisher (reliable, ``OUTPUT_DEPTH``) without QoS event handlers.

    rclpy gives every publisher two default handlers (incompatible QoS and type), each a
    waitable that the single-threaded executor visits on every spin: 18 of the detector's 23
    waitables (nine publishers; 20 with ``~/test_statistic``), for every 1 kHz message. A
    subscriber whose QoS does not match is still told so by its own middleware; the input's
    handlers stay.
    """
    return node.create_publisher(msg_type, topic, OUTPUT_DEPTH, event_callbacks=QUIET_EVENTS)


class LatencyStats:
    """A running window of processing times, summarised as p50/p99 [µs]."""

    def __init__(self, window: int = LATENCY_WINDOW) -> None:
        self._values = np.zeros(window)
        self._count = 0

    def add(self, seconds: float, count: int = 1) -> None:
        """Record ``count`` processing times of ``seconds`` each [s]."""
        for _ in range(count):
            self._values[self._count % self._values.shape[0]] = seconds
            self._count += 1

    def percentiles(self) -> tuple[float, float]:
        """Return (p50, p99) [µs] of the window (NaN before the first sample)."""
        filled = min(self._count, self._values.shape[0])
        if filled == 0:
            return math.nan, math.nan
        p50, p99 = np.percentile(self._values[:filled], [50.0, 99.0]) * 1e6
        return float(p50), float(p99)


class DetectorOutputs:
    """The detector's output topics, each result published with its input's stamp.

    ``~/collision`` (Bool) and ``~/null_space_torque_norm`` (Float64) for every sample;
    ``~/null_space_torque`` and ``~/external_torque`` (JointState, values in ``effort``) and
    ``~/task_force`` only while they have a subscriber (looked up once per batch, as for
    ``~/collision_stamped`` below); all reliable; and
    ``~/collision_stamped``, the decision with the input's ``header``, for consumers that must
    pair decisions with input samples; with the whitened statistic also ``~/test_statistic``
    (Float64, the Mahalanobis norm the threshold applies to, in the order of
    ``~/null_space_torque_norm``; not published otherwise, where it would equal that norm).

    ``~/collision_stamped`` is a diagnostic_msgs/DiagnosticArray with one DiagnosticStatus:
    common_interfaces has no stamped Bool, and of its stamped messages this is the one whose
    fields mean what they would carry here: ``header`` the input's stamp and frame, ``level``
    OK (no collision), ERROR (collision detected) or STALE (collision published by the
    fail-safe because the input is stale or invalid), ``message`` one of
    :data:`NO_COLLISION`, :data:`COLLISION`, :data:`FAIL_SAFE_SAMPLE` and
    :data:`FAIL_SAFE_NO_SAMPLE`, ``name`` the node's. A fail-safe message published between
    samples (:meth:`fail_safe`) has no input: it carries the node's clock and
    :data:`FAIL_SAFE_NO_SAMPLE`, so that a consumer counts it apart from the decisions. The
    fixed-size alternatives (a Vector3Stamped, a Header with the decision in ``frame_id``)
    would have to give their fields another meaning, and rclpy publishes any of them at about
    the same cost (19-27 µs per message for Bool, Header, Vector3Stamped and this one, a
    subscriber matched; 2-core VM). To keep the node's work per message where it was when
    nobody listens, the topic is only published while it has a subscriber (checked once per
    batch, :meth:`refresh`, about 1.3 µs). Measured on the node's callback, one message per
    call, 3000 calls, three runs each at a load average of 2: p50 347-355 µs before this
    topic, 343-364 µs with it and no subscriber, 394-401 µs with a subscriber in the same
    process.

    Args:
        node: the node that owns the publishers.
        joint_names: the joints of the torque messages.
        whitened: the pipeline thresholds the whitened statistic (publish ``~/test_statistic``).
    """

    def __init__(self, node: Node, joint_names: Sequence[str], whitened: bool = False) -> None:
        self.collision = output_publisher(node, Bool, '~/collision')
        self.norm = output_publisher(node, Float64, '~/null_space_torque_norm')
        self.tau_n = output_publisher(node, JointState, '~/null_space_torque')
        self.tau_ext = output_publisher(node, JointState, '~/external_torque')
        self.stamped = output_publisher(node, DiagnosticArray, '~/collision_stamped')
        self.statistic = output_publisher(node, Float64, '~/test_statistic') \
            if whitened else None
        self.task_force = output_publisher(node, WrenchStamped, '~/task_force')
        self._wrench = WrenchStamped()
        self._task_force_wanted = False
        #: the frame of ``~/task_force`` (the task directions' axes) and the map x_hat -> wrench.
        self.task_frame = ''
        self.task_wrench: Callable[[np.ndarray], np.ndarray] | None = None
        self._statistic = Float64()
        self._tau_n = JointStateWriter(joint_names)
        self._tau_ext = JointStateWriter(joint_names)
        self._bool = Bool()
        self._float = Float64()
        self._status = DiagnosticStatus(name=f'{node.get_fully_qualified_name()}: collision')
        self._stamped = DiagnosticArray(status=[self._status])
        self._clock = node.get_clock()
        self._stamped_wanted = False
        self._tau_n_wanted = self._tau_ext_wanted = False
        #: collisions published because the input was stale or invalid.
        self.fail_safe_sent = 0

    def refresh(self) -> None:
        """Look whether ``~/collision_stamped`` has a subscriber (once per batch)."""
        self._stamped_wanted = self.stamped.get_subscription_count() > 0
        self._task_force_wanted = self.task_force.get_subscription_count() > 0
        self._tau_n_wanted = self.tau_n.get_subscription_count() > 0
        self._tau_ext_wanted = self.tau_ext.get_subscription_count() > 0

    def publish(self, header: Any, collision: bool, norm: float, tau_n: np.ndarray,
                tau_ext: np.ndarray, fail_safe: bool = False, statistic: float = 0.0,
                task_force: np.ndarray | None = None, channels: int = 0) -> None:
        """Publish one result, stamped and framed as the input.

        Args:
            header: the input's header (``stamp``, ``frame_id``).
            collision: the detector's decision.
            norm: ``||tau_n||`` [N·m].
            tau_n: the null-space torque [N·m].
            tau_ext: the external torque [N·m].
            fail_safe: the input was stale when it came: publish a collision whatever
                the decision.
            statistic: what the threshold applied to (published with the whitened one).
            task_force: the tool force estimate x_hat (``~/task_force``, while subscribed).
            channels: the channels above their limits (named in ``~/collision_stamped``).
        """
        stamp = header.stamp
        frame = header.frame_id
        self._bool.data = bool(collision) or fail_safe
        self.collision.publish(self._bool)
        self._float.data = float(norm)
        self.norm.publish(self._float)
        if self.statistic is not None:
            self._statistic.data = float(statistic)
            self.statistic.publish(self._statistic)
        if self._tau_n_wanted:
            self.tau_n.publish(self._tau_n.fill(stamp, tau_n, frame))
        if self._tau_ext_wanted:
            self.tau_ext.publish(self._tau_ext.fill(stamp, tau_ext, frame))
        if self._task_force_wanted and task_force is not None and self.task_wrench is not None:
            wrench = self.task_wrench(task_force)
            out = self._wrench
            out.header.stamp, out.header.frame_id = stamp, self.task_frame
            force, moment = out.wrench.force, out.wrench.torque
            force.x, force.y, force.z = float(wrench[0]), float(wrench[1]), float(wrench[2])
            moment.x, moment.y, moment.z = float(wrench[3]), float(wrench[4]), float(wrench[5])
            self.task_force.publish(out)
        if self._stamped_wanted:
            if fail_safe:
                self._status.level, self._status.message = DiagnosticStatus.STALE, \
                    FAIL_SAFE_SAMPLE
            elif collision:
                named = channel_text(channels)
                self._status.level = DiagnosticStatus.ERROR
                self._status.message = f'{COLLISION} ({named})' if named else COLLISION
            else:
                self._status.level, self._status.message = DiagnosticStatus.OK, NO_COLLISION
            header = self._stamped.header
            header.stamp, header.frame_id = stamp, frame
            self.stamped.publish(self._stamped)

    def fail_safe(self) -> None:
        """Publish ``~/collision`` true: the input cannot vouch for the arm."""
        self._bool.data = True
        self.collision.publish(self._bool)
        self.fail_safe_sent += 1
        self.refresh()
        if self._stamped_wanted:
            self._status.level = DiagnosticStatus.STALE
            self._status.message = FAIL_SAFE_NO_SAMPLE
            header = self._stamped.header
            header.stamp, header.frame_id = self._clock.now().to_msg(), ''
            self.stamped.publish(self._stamped)


class ContactOutputs:
    """``~/contact`` and ``~/contact_point``: the isolated contact of a detection.

    ``~/contact`` (geometry_msgs/WrenchStamped): ``header.frame_id`` the link hit, the wrench
    of the contact force about that link's origin in its axes (force ``f``, torque
    ``p x f``); ``~/contact_point`` (geometry_msgs/PointStamped): the fitted point ``p`` in
    the same frame. Both carry the input's stamp and are published for every sample on which
    a channel is above its limit (not for a latched decision alone).
    """

    def __init__(self, node: Node) -> None:
        self.contact = output_publisher(node, WrenchStamped, '~/contact')
        self.point = output_publisher(node, PointStamped, '~/contact_point')
        self._wrench = WrenchStamped()
        self._point = PointStamped()
        #: the last contact isolated, or None.
        self.last: Contact | None = None
        #: contacts published.
        self.sent = 0

    def publish(self, header: Any, contact: Contact) -> None:
        """Publish ``contact`` with the input's stamp (``header.stamp``)."""
        force = contact.rotation.T @ contact.force
        moment = np.cross(contact.point_local, force)
        out = self._wrench
        out.header.stamp, out.header.frame_id = header.stamp, contact.link
        f, m = out.wrench.force, out.wrench.torque
        f.x, f.y, f.z = (float(v) for v in force)
        m.x, m.y, m.z = (float(v) for v in moment)
        self.contact.publish(out)
        point = self._point
        point.header = out.header
        point.point.x, point.point.y, point.point.z = (float(v) for v in contact.point_local)
        self.point.publish(point)
        self.last = contact
        self.sent += 1


class SampleProcessor:
    """Checks, processes and publishes the ``joint_states`` one callback collected.

    Never raises on bad input: a refused message is counted in ``health`` and, with
    ``fail_safe``, answered with a collision; an unexpected exception goes to
    ``internal_error`` (which logs it and calls :meth:`reject`).

    Args:
        config: the configuration in use (replace :attr:`config` on a live change).
        pipeline: the detection engine.
        reader: checks and converts a message to a sample in model joint order.
        health: the input's health, updated with what arrives.
        outputs: where the results go.
        logger: the node's logger (``info(text, throttle_duration_sec=...)``).
        internal_error: called with (what, exception) on an unexpected exception.
    """

    def __init__(self, config: DetectorConfig, pipeline: DetectionPipeline,
                 reader: JointStateReader, health: InputHealth, outputs: DetectorOutputs,
                 logger: Any, internal_error: Callable[[str, Exception], None],
                 contacts: ContactOutputs | None = None) -> None:
        self.config = config
        self.pipeline = pipeline
        self.health = health
        self.outputs = outputs
        self.contacts = contacts
        #: ``tau_ext`` of the last sample on which no channel fired (the isolation's base).
        self.tau_before: np.ndarray | None = None
        #: the last valid sample's positions (model order), or None.
        self.last_q: np.ndarray | None = None
        self.latency = LatencyStats()
        self.velocity_estimator = VelocityEstimator(pipeline.n, VELOCITY_TIME_CONSTANT)
        #: where the last sample's velocity came from, for the diagnostics.
        self.velocity_source = 'n/a'
        #: samples whose velocity was estimated from positions.
        self.estimated_velocity = 0
        #: the most messages taken in one callback.
        self.largest_batch = 0
        #: the pipeline's result for the last valid sample, or None.
        self.last_result: StepResult | None = None
        self._raw = RawJointStateReader(reader)
        self._logger = logger
        self._internal_error = internal_error
        self._zeros = np.zeros(pipeline.n)
        self._zeros.setflags(write=False)

    def reset(self) -> None:
        """Forget the decision state, the velocity estimate and the last result."""
        self.pipeline.reset()
        self.velocity_estimator.reset()
        self.last_result = None
        self.tau_before = None

    def take(self, batch: Sequence[tuple[bytes | JointState, Any]], now: float) -> None:
        """Check, process and publish ``batch`` (message, rmw info) in order; never raises.

        A message is serialized bytes (the node's raw subscription) or a JointState.

        Valid messages are processed in runs between invalid ones, so the outputs keep the
        order of the inputs.
        """
        self.largest_batch = max(self.largest_batch, len(batch))
        start = time.perf_counter()
        self.outputs.refresh()
        run: Run = []
        for item, item_info in batch:
            self.health.received += 1
            self.health.track_sequence(item_info, now)
            try:
                header, sample = self._raw.read(item)
                if self.health.note_stamp(sample.stamp_ns, now):
                    self.velocity_estimator.reset()
                dq = self._sample_velocity(sample)
            except NullspaceCollisionError as err:
                start = self._flush(run, start)
                run = []
                self.reject(str(err), getattr(err, 'field', ''))
                continue
            run.append((header, sample, dq))
        self._flush(run, start)

    def reject(self, reason: str, field: str = '') -> None:
        """Count a refused message and, with ``fail_safe``, publish a collision.

        A momentum observer starts again from zero: the refused sample leaves a hole in the
        integral of the momentum balance.
        """
        self.health.reject(reason, field)
        if self.pipeline.observer is not None:
            self.pipeline.observer.reset()
        if self.config.fail_safe:
            self.outputs.fail_safe()

    def _sample_velocity(self, sample: JointSample) -> np.ndarray:
        """Return the sample's velocity [rad/s]: the message's, estimated, or unused zeros."""
        if sample.dq is not None:
            self.velocity_source = 'joint_states'
            return sample.dq
        if not self.config.friction_compensation and self.pipeline.observer is None:
            self.velocity_source = 'not used (no friction compensation, static dynamics)'
            return self._zeros
        if self.velocity_source != 'estimated from positions':
            self._logger.info('joint_states carry no velocity: estimating it from the '
                              'positions for the friction compensation and the observer',
                              throttle_duration_sec=10.0)
        self.velocity_source = 'estimated from positions'
        self.estimated_velocity += 1
        estimator = self.velocity_estimator
        try:
            return estimator.update(sample.stamp_ns, sample.q)
        except NullspaceCollisionError:  # a stamp that does not increase: start again
            estimator.reset()
            return estimator.update(sample.stamp_ns, sample.q)

    def _flush(self, run: Run, start: float) -> float:
        """Process and publish a run of valid samples in order; return the time it ended."""
        if not run:
            return start
        fail_safe = self.config.fail_safe and self.health.is_stale(
            time.monotonic(), self.config.stale_timeout)
        if len(run) == 1:
            if not self._step(run[0], fail_safe):
                return time.perf_counter()
        elif not self._process(run, fail_safe):  # isolate the bad sample: one at a time
            end = start
            for item in run:
                end = self._flush([item], end)
            return end
        if fail_safe:
            self.outputs.fail_safe_sent += len(run)
        self.health.accept(len(run))
        end = time.perf_counter()
        self.latency.add((end - start) / len(run), len(run))
        return end

    def _step(self, item: tuple[Any, JointSample, np.ndarray], fail_safe: bool) -> bool:
        header, sample, dq = item
        try:
            # read() was asked for efforts (require_effort), so they are there.
            result = self.pipeline.step(sample.q, dq, sample.effort, sample.stamp_ns)
        except Exception as err:  # a bad value must not stop the monitoring
            if isinstance(err, NullspaceCollisionError):
                self.reject(str(err), getattr(err, 'field', ''))
            else:
                self._internal_error('a joint_states message', err)
            return False
        self.outputs.publish(header, result.collision, result.norm, result.tau_n,
                             result.tau_ext,
                             fail_safe, result.statistic, result.task_force, result.channels)
        self._after_decision(header, sample.q, result)
        self.last_result = result
        self.last_q = sample.q
        return True

    def _after_decision(self, header: Any, q: np.ndarray, result: StepResult) -> None:
        """Isolate and publish the contact of a sample on which a channel fired."""
        if not result.channels:
            self.tau_before = result.tau_ext
            return
        if self.contacts is None:
            return
        try:
            contact = self.pipeline.isolate(q, result.tau_ext, self.tau_before)
        except Exception as err:  # the decision is out; a failed isolation must not stop it
            self._internal_error('the contact isolation', err)
            return
        self.contacts.publish(header, contact)

    def _process(self, run: Run, fail_safe: bool) -> bool:
        try:
            batch = self.pipeline.process(
                np.array([s.q for _, s, _ in run]), np.array([dq for _, _, dq in run]),
                np.array([s.effort for _, s, _ in run]),
                np.array([s.stamp_ns for _, s, _ in run], dtype=np.int64))
        except Exception:  # the caller retries one sample at a time
            return False
        for k, (header, sample, _) in enumerate(run):
            self.outputs.publish(header, bool(batch.collision[k]), float(batch.norm[k]),
                                 batch.tau_n[k], batch.tau_ext[k], fail_safe,
                                 float(batch.statistic[k]), batch.task_force[k],
                                 int(batch.channels[k]))
            if batch.channels[k] or k == len(run) - 1:
                self._after_decision(header, sample.q, batch.step(k))
            else:
                self.tau_before = batch.tau_ext[k]
        self.last_q = run[-1][1].q
        self.last_result = batch.step(len(run) - 1)
        return True
