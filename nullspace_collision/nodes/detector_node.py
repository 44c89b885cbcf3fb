# SPDX-License-Identifier: BSD-3-Clause
"""The ``detector`` node: live collision detection on ``joint_states``.

Subscribes ``joint_states`` (sensor_msgs/JointState, best effort so that reliable and
best-effort publishers both match; joints matched by name, extra joints ignored) and, for
every valid message, publishes with the message's ``header.stamp``:

- ``~/collision`` (std_msgs/Bool): the decision (debounce and latch applied);
- ``~/null_space_torque_norm`` (std_msgs/Float64): ``||tau_n||`` [N·m];
- ``~/null_space_torque``, ``~/external_torque`` (sensor_msgs/JointState, in ``effort``)
  [N·m];
- ``~/collision_stamped`` (diagnostic_msgs/DiagnosticArray, one status): the decision with
  the input's ``header``, level OK, ERROR (collision) or STALE (fail-safe), for consumers that
  pair decisions with samples (published while it has a subscriber; see
  :class:`~nullspace_collision.nodes.processing.DetectorOutputs`);
- ``~/task_force`` (geometry_msgs/WrenchStamped), only while subscribed: the tool force
  along the task directions that the projection removed, the wrench ``V x_hat`` at the TCP in
  the task directions' axes (``frame_id`` the base link, or ``tip_frame`` for
  ``task_frame: tool``), with the input's stamp;
- ``~/contact`` (geometry_msgs/WrenchStamped) and ``~/contact_point``
  (geometry_msgs/PointStamped), on every sample a channel fires: the link hit
  (``frame_id``), the contact force and the fitted point (see
  :class:`~nullspace_collision.nodes.processing.ContactOutputs`);
- ``~/test_statistic`` (std_msgs/Float64), only with ``statistic: whitened``: the whitened
  statistic the threshold applies to (dimensionless);

and ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) at 1 Hz and on every change of state.
Service ``~/reset`` (std_srvs/Trigger) clears the decision state.

Diagnostic levels:

- ERROR: the last message was invalid (a configured joint missing or listed twice, field
  lengths that differ from ``name``'s, an empty position or effort, a NaN or infinite value,
  a value beyond :class:`~nullspace_collision.nodes.conversions.InputBounds`), or the input
  is stale (no new valid sample for longer than ``stale_timeout``; a message that repeats
  the previous stamp is not new).
- WARN: a degraded posture near a singularity (threshold raised, see
  :mod:`nullspace_collision.core.detector`), input rate below ``min_rate``, messages lost
  (gaps in the publisher's sequence numbers: a burst faster than the node, or a lossy link),
  stamps that go back, repeat or are zero, or samples of several publishers interleaved on
  ``joint_states``. A warning about the input stays up for :data:`WARN_HOLD` after its last
  occurrence.
- OK otherwise (the message says whether a collision is flagged).

``fail_safe`` (default true): while the input is stale or invalid the node cannot tell that
there is no collision, so it publishes ``~/collision`` true (for each invalid message, at the
watchdog rate while stale, and as the decision of a repeated sample while stale); the numeric
topics are only published for valid input. On ``~/collision_stamped`` a fail-safe message for
no sample carries the node's clock and says so in its status message. The first new valid
message returns the output to the detector's decision.

Velocity: with ``friction_compensation`` and a message without velocities, the velocity is
estimated from the positions and stamps (:class:`~nullspace_collision.core.compensation.
VelocityEstimator`, a causal backward difference low-passed with a 10 ms time constant);
without friction compensation the velocity is not used. The estimate restarts from zero
after a stamp that does not increase.

The node receives its core objects (:class:`~nullspace_collision.config.DetectorConfig` and
:class:`~nullspace_collision.core.detector.DetectionPipeline`) through its constructor;
:func:`main` builds them from the ROS parameters with the one loader of
:mod:`nullspace_collision.config`. No callback lets an exception out: a failure on a message
is reported as invalid input and the node keeps watching.

The node is a shell: the work is in plain classes below it, :class:`~nullspace_collision.
nodes.processing.SampleProcessor` (checking, batching, the pipeline, the outputs),
:class:`~nullspace_collision.nodes.input_health.InputHealth` (counts, sequence gaps,
stamps, rate, staleness) and :class:`~nullspace_collision.nodes.detector_status.
DetectorDiagnostics` (the diagnostic tasks); parameters are declared from the one
declaration (:mod:`~nullspace_collision.nodes.parameters`) and the process starts through
:mod:`~nullspace_collision.nodes.startup`.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
import functools
import sys
import time
from typing import Any, TypeVar

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ..config import DetectorConfig, build_pipeline
from ..core.detector import DetectionPipeline, StepResult
from ..exceptions import NullspaceCollisionError
from .conversions import PLAUSIBILITY_FACTOR, POSITION_MARGIN, InputBounds, JointStateReader
from .detector_status import DetectorDiagnostics
from .input_health import WARN_HOLD, InputEvents, InputHealth
from .parameters import declare_detector_parameters, live_changes, read_detector_config
from .processing import (
    OUTPUT_DEPTH,
    ContactOutputs,
    DetectorOutputs,
    SampleProcessor,
    output_publisher,
)
from .startup import init_ros, node_main, params_file_problem

__all__ = [
    'INPUT_QOS',
    'MAX_BATCH',
    'NODE_NAME',
    'OUTPUT_DEPTH',
    'WARN_HOLD',
    'DetectorNode',
    'InputEvents',
    'declare_detector_parameters',
    'init_ros',
    'input_bounds',
    'main',
    'params_file_problem',
    'read_detector_config',
]

NODE_NAME = 'detector'

#: Input QoS: best effort matches reliable and best-effort publishers. The queue holds 1 s at
#: 1 kHz: a stall of the publisher or of this process is caught up in batches (a backlog is
#: taken at about 25 000 messages/s, so it adds tens of ms of delay at most), not lost.
INPUT_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.BEST_EFFORT)
#: Most queued messages processed in one executor callback (about 8 ms of work): timers and
#: services still get their turn.
MAX_BATCH = 200
#: Shortest interval between two diagnostics published on a change of state [s].
MIN_CHANGE_INTERVAL = 0.05

_F = TypeVar('_F', bound=Callable[..., Any])


def input_bounds(pipeline: DetectionPipeline, factor: float = PLAUSIBILITY_FACTOR,
                 margin: float = POSITION_MARGIN) -> InputBounds:
    """Return the plausible input values for ``pipeline``'s arm (model joint order).

    The URDF's position, velocity and effort limits with the rule of
    :class:`~nullspace_collision.nodes.conversions.InputBounds` (``plausibility_factor`` and
    ``position_margin``: a URDF may be narrower than what the arm really does); motor
    currents are bounded through the estimator's torque constants.
    """
    model, estimator = pipeline.model, pipeline.estimator
    return InputBounds.from_limits(model.lower, model.upper, model.velocity_limit,
                                   model.effort_limit, effort_unit=estimator.effort_unit,
                                   torque_constants=estimator.torque_constants,
                                   factor=factor, margin=margin)


def _guarded(what: str) -> Callable[[_F], _F]:
    """Decorate a callback so that an unexpected exception is logged, never raised.

    An exception out of a callback would end ``rclpy.spin`` and the node with it: a monitor
    that stops is worse than one that reports its own fault.
    """

    def wrap(method: _F) -> _F:
        @functools.wraps(method)
        def guarded(self: DetectorNode, *args: Any) -> Any:
            try:
                return method(self, *args)
            except Exception as err:  # the node must keep running
                self._internal_error(what, err)
                return None

        return guarded  # type: ignore[return-value]

    return wrap


class DetectorNode(Node):
    """The ``detector`` node (see the module docstring for its topics and behaviour).

    Args:
        config: the validated configuration (declared as the node's parameters).
        pipeline: the detection engine built from ``config``.
        node_name: the node's name.
        **kwargs: passed to :class:`rclpy.node.Node` (``context``, ``namespace``...).
    """

    def __init__(self, config: DetectorConfig, pipeline: DetectionPipeline, *,
                 node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        declare_detector_parameters(self, config)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._bounds = input_bounds(pipeline, config.plausibility_factor,
                                    config.position_margin)
        self._health = InputHealth(time.monotonic())
        self._outputs = DetectorOutputs(self, pipeline.joint_names,
                                        whitened=pipeline.projector.whitening is not None)
        self._set_task_frame(pipeline)
        self._contacts = ContactOutputs(self)
        self._processor = SampleProcessor(
            config, pipeline, JointStateReader(pipeline.joint_names, self._bounds),
            self._health, self._outputs, self.get_logger(), self._internal_error,
            self._contacts)
        self._diagnostics = DetectorDiagnostics(self._processor, self._bounds,
                                                lambda: self._outputs.fail_safe_sent)
        self._pub_diag = output_publisher(self, DiagnosticArray, '/diagnostics')
        self.subscription = self.create_subscription(
            JointState, 'joint_states', self.on_joint_state, INPUT_QOS, raw=True,
            event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_message_lost))
        self._reset_srv = self.create_service(Trigger, '~/reset', self._on_reset)
        self._state: tuple[Any, ...] = ()
        self._pending_change = False
        self._last_change_publish = 0.0
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(1.0, self._on_diagnostics_timer, clock=steady)
        self._watchdog = self.create_timer(self._watchdog_period(), self._on_watchdog,
                                           clock=steady)
        self._log_start(config)

    def _set_task_frame(self, pipeline: DetectionPipeline) -> None:
        """Tell ``~/task_force`` its frame (the task directions' axes) and wrench map."""
        frames = pipeline.model.model.frames
        base = frames[1].name if len(frames) > 1 else frames[0].name
        self._outputs.task_frame = pipeline.model.tip_frame if pipeline.task_frame == 'tool' \
            else base
        self._outputs.task_wrench = pipeline.projector.task_wrench

    def _log_start(self, config: DetectorConfig) -> None:
        self.get_logger().info(
            f'watching joint_states for {", ".join(self.pipeline.joint_names)}: threshold '
            f'{config.threshold:g} N·m, task directions {list(config.task_directions)} '
            f'({config.task_frame}), effort {config.effort_unit}, gravity '
            f'{config.gravity_compensation}, friction '
            f'{"on" if config.friction_compensation else "off"}')
        unused = config.unused_parameters()
        if unused:
            self.get_logger().warning(f'set but not used: {", ".join(unused)} (see the '
                                      f'parameter descriptions)')

    # -- accessors -------------------------------------------------------------------------
    @property
    def config(self) -> DetectorConfig:
        """The configuration in use (live changes applied)."""
        return self._processor.config

    @property
    def pipeline(self) -> DetectionPipeline:
        """The detection engine."""
        return self._processor.pipeline

    @property
    def bounds(self) -> InputBounds:
        """The plausible input values; beyond them a message is invalid."""
        return self._bounds

    @property
    def health(self) -> InputHealth:
        """What is known about the input stream."""
        return self._health

    @property
    def last_result(self) -> StepResult | None:
        """The pipeline's result for the last valid sample, or None."""
        return self._processor.last_result

    @property
    def counts(self) -> dict[str, int]:
        """Message counts: ``received``, ``processed``, ``invalid``, ``lost`` and anomalies."""
        health, events = self._health, self._health.events
        return {'received': health.received, 'processed': health.valid,
                'invalid': health.invalid, 'internal errors': health.internal_errors,
                'fail-safe': self._outputs.fail_safe_sent, 'lost': events.total('lost'),
                'unstamped': events.total('unstamped'),
                'repeated stamps': events.total('repeated'),
                'stamps back': events.total('backwards'),
                'estimated velocity': self._processor.estimated_velocity}

    def _watchdog_period(self) -> float:
        return min(max(self.config.stale_timeout / 4.0, 0.005), 0.25)

    # -- input -----------------------------------------------------------------------------
    @_guarded('a joint_states message')
    def on_joint_state(self, msg: bytes | JointState, info: Any) -> None:
        """Take ``msg`` and what else is queued, check, process and publish (the callback).

        The subscription is raw: ``msg`` is the serialized JointState, decoded by
        :class:`~nullspace_collision.nodes.conversions.RawJointStateReader` (a JointState
        object is taken too, as the tests pass them).

        Never raises: a bad message is counted, diagnosed and (with ``fail_safe``) answered
        with a collision; an unexpected exception is logged and reported the same way.

        Args:
            msg: the message the executor took.
            info: its rmw message info (``publication_sequence_number``...), or None.
        """
        self._processor.take([(msg, info), *self._take_backlog()], time.monotonic())
        self._check_state()

    def _take_backlog(self) -> list[tuple[bytes | JointState, Any]]:
        """Take up to ``MAX_BATCH - 1`` more messages already queued on the subscription.

        One executor round trip (the costly part of a Python executor at 1 kHz) and one
        vectorised pipeline call for a backlog, instead of one each per message. rclpy
        (Jazzy) has no public call to take a message outside the executor; its own
        ``SingleThreadedExecutor`` and ``rclpy.wait_for_message`` call
        ``subscription.handle.take_message`` as this does. Measured on the 2-core VM (1000
        JointStates queued on a reliable subscription, ``SingleThreadedExecutor``, three
        runs each): one executor callback per message cost 171-174 µs per message at a
        load average of 1.9 (350-410 µs beside a test run), one callback that takes the rest
        this way 20-64 µs (19-38 µs).
        """
        taken: list[tuple[bytes | JointState, Any]] = []
        handle = self.subscription.handle
        while len(taken) < MAX_BATCH - 1:
            with handle:
                item = handle.take_message(JointState, True)
            if item is None:
                break
            taken.append((item[0], item[1] if len(item) > 1 else None))
        return taken

    def _on_message_lost(self, info: Any) -> None:
        self._health.lost_dds = int(info.total_count)

    def _internal_error(self, what: str, err: Exception) -> None:
        """Log an unexpected exception and report it as invalid input; never raise."""
        self._health.internal_errors += 1
        try:
            self.get_logger().error(f'internal error on {what}: {err!r}',
                                    throttle_duration_sec=1.0)
            self._processor.reject(f'internal error on {what}: {type(err).__name__}: {err}',
                                   'internal')
        except Exception:  # reporting must not fail the callback either
            pass

    # -- diagnostics -----------------------------------------------------------------------
    def diagnostic_status(self, now: float | None = None) -> DiagnosticStatus:
        """Return the node's DiagnosticStatus (level, reason, key/values)."""
        now = time.monotonic() if now is None else now
        return self._diagnostics.status(
            f'{self.get_fully_qualified_name()}: collision detection', now)

    def publish_diagnostics(self, now: float | None = None) -> None:
        """Publish ``/diagnostics`` now and remember the state it reported."""
        now = time.monotonic() if now is None else now
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostic_status(now)]
        self._pub_diag.publish(msg)
        self._state = self._diagnostics.state_key(now)
        self._pending_change = False

    def _check_state(self) -> None:
        now = time.monotonic()
        if self._diagnostics.state_key(now) == self._state:
            return
        if now - self._last_change_publish >= MIN_CHANGE_INTERVAL:
            self.publish_diagnostics(now)
            self._last_change_publish = now
        else:
            self._pending_change = True

    @_guarded('the diagnostics timer')
    def _on_diagnostics_timer(self) -> None:
        now = time.monotonic()
        self._health.measure_rate(now)
        self._health.publishers = self.subscription.get_publisher_count()
        self.publish_diagnostics(now)

    @_guarded('the watchdog')
    def _on_watchdog(self) -> None:
        now = time.monotonic()
        if self.config.fail_safe and self._health.is_stale(now, self.config.stale_timeout):
            self._outputs.fail_safe()
        if self._pending_change or self._diagnostics.state_key(now) != self._state:
            self.publish_diagnostics(now)
            self._last_change_publish = now

    # -- service and parameters --------------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        try:
            was = self.pipeline.detector.state
            self._processor.reset()
            response.success = True
            response.message = (f'detector state cleared (was: collision '
                                f'{str(was.collision).lower()}, latched '
                                f'{str(was.latched).lower()})')
            stale = self._health.is_stale(time.monotonic(), self.config.stale_timeout)
            if stale or self._health.error is not None:
                response.message += '; input still stale or invalid'
            self.get_logger().info(f'reset: {response.message}')
            self._check_state()
        except Exception as err:  # answer the caller whatever happens
            self._internal_error('the reset service', err)
            response.success = False
            response.message = f'reset failed: {type(err).__name__}: {err}'
        return response

    def _on_set_parameters(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        try:
            return self._apply_parameters(parameters)
        except Exception as err:  # refuse, keep the old values, keep running
            self._internal_error('a parameter change', err)
            return SetParametersResult(successful=False,
                                       reason=f'internal error: {type(err).__name__}: {err}')

    def _apply_parameters(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        changes = live_changes(parameters)
        if isinstance(changes, str):
            return SetParametersResult(successful=False, reason=changes)
        if not changes:
            return SetParametersResult(successful=True)
        pipeline, old = self.pipeline, self.config
        try:
            config = old.with_changes(changes)
            if 'task_directions' in changes:
                pipeline.set_directions(config.directions)  # the old ones stay on failure
            if 'max_task_force' in changes or 'max_task_force_rate' in changes \
                    or 'task_directions' in changes:
                pipeline.task_force.set_limits(config.max_task_force,
                                               config.max_task_force_rate)
        except NullspaceCollisionError as err:
            return SetParametersResult(successful=False, reason=f'{err}; kept the old value')
        detector = pipeline.detector
        detector.threshold = config.threshold
        detector.debounce_samples = config.debounce_samples
        detector.latch = config.latch
        pipeline.gain_limit = config.gain_limit
        if 'task_directions' in changes:
            self._set_task_frame(pipeline)
        self._processor.config = config
        if config.stale_timeout != old.stale_timeout:
            if pipeline.observer is not None:
                pipeline.observer.max_gap = config.stale_timeout
            self._watchdog.timer_period_ns = int(self._watchdog_period() * 1e9)
            self._watchdog.reset()
        self.get_logger().info(f'parameters changed: {changes}')
        return SetParametersResult(successful=True)


def main(args: list[str] | None = None) -> int:
    """Run the ``detector`` node; return the process exit code (2: bad configuration)."""
    def build() -> tuple[DetectorNode, list[str]]:
        config, unknown = read_detector_config()
        return DetectorNode(config, build_pipeline(config)), unknown

    return node_main(NODE_NAME, args, build)


if __name__ == '__main__':
    sys.exit(main())
