# SPDX-License-Identifier: BSD-3-Clause
"""The ``detector`` node: live collision detection on ``joint_states``.

Subscribes ``joint_states`` (sensor_msgs/JointState, best effort so that reliable and
best-effort publishers both match; joints matched by name, extra joints ignored) and, for
every valid message, publishes with the message's ``header.stamp``:

- ``~/collision`` (std_msgs/Bool): the decision (debounce and latch applied);
- ``~/null_space_torque_norm`` (std_msgs/Float64): ``||tau_n||`` [N·m];
- ``~/null_space_torque``, ``~/external_torque`` (sensor_msgs/JointState, in ``effort``)
  [N·m];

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
topics are only published for valid input. The first new valid message returns the output to
the detector's decision.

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
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Sequence
import functools
import math
from pathlib import Path
import re
import sys
import time
from typing import Any, TypeVar

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger
import yaml

from ..config import (
    LIVE_PARAMETERS,
    PARAMETERS,
    SPECS,
    DetectorConfig,
    HeldStderr,
    build_pipeline,
    unknown_parameters,
)
from ..core.compensation import VelocityEstimator
from ..core.detector import DetectionPipeline, StepResult
from ..core.nullspace import NullSpaceProjector
from ..exceptions import NullspaceCollisionError
from .conversions import InputBounds, JointSample, JointStateReader, JointStateWriter
from .overrides import parameter_overrides

__all__ = [
    'NODE_NAME',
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
#: Output queues (reliable): a backlog taken at once is published as a burst of up to
#: :data:`MAX_BATCH` messages per topic; a shallower writer history would overwrite outputs
#: before a subscriber acknowledged them.
OUTPUT_DEPTH = 1000
#: Most queued messages processed in one executor callback (about 8 ms of work): timers and
#: services still get their turn.
MAX_BATCH = 200

#: Processing times kept for the running p50/p99.
LATENCY_WINDOW = 2048
#: Shortest interval between two diagnostics published on a change of state [s].
MIN_CHANGE_INTERVAL = 0.05
#: A warning about the input (lost messages, odd stamps) stays up this long after the last
#: occurrence [s].
WARN_HOLD = 1.0
#: Time constant of the velocity estimate used when messages carry no velocity [s].
VELOCITY_TIME_CONSTANT = 0.01

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

_F = TypeVar('_F', bound=Callable[..., Any])


def _descriptor(name: str) -> ParameterDescriptor:
    spec = SPECS[name]
    # Dynamic typing for every parameter: a value of the wrong type reaches the loader, whose
    # refusal names the parameter and the value (rclpy's own type check names neither).
    descriptor = ParameterDescriptor(description=spec.ros_description(),
                                     additional_constraints=spec.expected(),
                                     read_only=not spec.live, dynamic_typing=True)
    low, high = spec.number.low, spec.number.high
    if spec.kind == 'float' and low is not None and high is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(low), to_value=float(high), step=0.0)]
    if spec.kind == 'int' and low is not None and high is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(low),
                                                 to_value=int(high), step=1)]
    return descriptor


def _ros_value(name: str, value: Any) -> Any:
    kind = SPECS[name].kind
    if kind == 'floats':
        return [float(v) for v in value] or None  # an empty list is "not set"
    if kind == 'strs':
        return [str(v) for v in value]
    if kind == 'float':
        return float(value)
    return value


def declare_detector_parameters(node: Node, config: DetectorConfig) -> None:
    """Declare every detector parameter on ``node`` with ``config``'s values and descriptors.

    Overrides are ignored: ``config`` was already built from them (see :func:`main`).
    """
    values = config.to_parameters()
    for spec in PARAMETERS:
        node.declare_parameter(spec.name, _ros_value(spec.name, values[spec.name]),
                               _descriptor(spec.name), ignore_override=True)


def read_detector_config(
    context: Context | None = None, node_name: str = NODE_NAME, namespace: str | None = None
) -> tuple[DetectorConfig, list[str]]:
    """Return the configuration the ROS arguments of ``context`` give, and unknown names.

    A short-lived node of the same name (so that ``__node`` remapping and per-node sections
    of a params file apply) collects the parameter overrides; the loader validates them.

    Raises:
        ConfigError, InvalidValue: a bad parameter (names it and the value).
    """
    values = parameter_overrides(node_name, namespace, context)
    config = DetectorConfig.from_mapping(values, source='ROS parameters', strict=False)
    return config, unknown_parameters(values)


def input_bounds(pipeline: DetectionPipeline) -> InputBounds:
    """Return the plausible input values for ``pipeline``'s arm (model joint order).

    The URDF's position, velocity and effort limits with the rule of
    :class:`~nullspace_collision.nodes.conversions.InputBounds`; motor currents are bounded
    through the estimator's torque constants.
    """
    model, estimator = pipeline.model, pipeline.estimator
    return InputBounds.from_limits(model.lower, model.upper, model.velocity_limit,
                                   model.effort_limit, effort_unit=estimator.effort_unit,
                                   torque_constants=estimator.torque_constants)


class LatencyStats:
    """A running window of processing times, summarised as p50/p99 [µs]."""

    def __init__(self, window: int = LATENCY_WINDOW) -> None:
        self._values = np.zeros(window)
        self._count = 0

    def add(self, seconds: float) -> None:
        """Record one processing time [s]."""
        self._values[self._count % self._values.shape[0]] = seconds
        self._count += 1

    def percentiles(self) -> tuple[float, float]:
        """Return (p50, p99) [µs] of the window (NaN before the first sample)."""
        filled = min(self._count, self._values.shape[0])
        if filled == 0:
            return math.nan, math.nan
        p50, p99 = np.percentile(self._values[:filled], [50.0, 99.0]) * 1e6
        return float(p50), float(p99)


class InputEvents:
    """Anomalies of the input stream by kind: totals, and the last one's time and text.

    A kind is *active* (a warning is shown) for ``hold`` seconds after its last occurrence.

    Args:
        hold: how long a kind stays active after its last occurrence [s].
    """

    def __init__(self, hold: float = WARN_HOLD) -> None:
        self.hold = hold
        self.counts: dict[str, int] = {}
        self._last: dict[str, tuple[float, str]] = {}

    def note(self, kind: str, now: float, text: str, count: int = 1) -> None:
        """Record ``count`` occurrences of ``kind`` at ``now`` [s], described by ``text``."""
        self.counts[kind] = self.counts.get(kind, 0) + count
        self._last[kind] = (now, text)

    def active(self, now: float) -> list[tuple[str, str]]:
        """Return (kind, text) of the kinds seen within ``hold`` of ``now``, sorted by kind."""
        return sorted((kind, text) for kind, (when, text) in self._last.items()
                      if now - when <= self.hold)

    def total(self, kind: str) -> int:
        """Return how often ``kind`` occurred."""
        return self.counts.get(kind, 0)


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
        self._config = config
        self._pipeline = pipeline
        declare_detector_parameters(self, config)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        names = pipeline.joint_names
        self._bounds = input_bounds(pipeline)
        self._reader = JointStateReader(names, self._bounds)
        self._zeros = np.zeros(pipeline.n)
        self._zeros.setflags(write=False)
        self._velocity_estimator = VelocityEstimator(pipeline.n, VELOCITY_TIME_CONSTANT)
        self._tau_n = JointStateWriter(names)
        self._tau_ext = JointStateWriter(names)
        self._bool = Bool()
        self._float = Float64()

        self._pub_collision = self.create_publisher(Bool, '~/collision', OUTPUT_DEPTH)
        self._pub_norm = self.create_publisher(Float64, '~/null_space_torque_norm',
                                               OUTPUT_DEPTH)
        self._pub_tau_n = self.create_publisher(JointState, '~/null_space_torque', OUTPUT_DEPTH)
        self._pub_tau_ext = self.create_publisher(JointState, '~/external_torque', OUTPUT_DEPTH)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', OUTPUT_DEPTH)
        self._lost = 0
        self._largest_batch = 0
        self.subscription = self.create_subscription(
            JointState, 'joint_states', self.on_joint_state, INPUT_QOS,
            event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_message_lost))
        self._reset_srv = self.create_service(Trigger, '~/reset', self._on_reset)

        now = time.monotonic()
        self._started = now
        self._last_fresh: float | None = None
        self._last_repeat: float | None = None
        self._last_stamp: int | None = None
        self._last_sequence: int | None = None
        self._sequence_resets: list[float] = []
        self._input_publishers = 0
        self._input_error: str | None = None
        self._input_error_field = ''
        self._last_result: StepResult | None = None
        self._received = 0
        self._valid = 0
        self._invalid = 0
        self._internal_errors = 0
        self._fail_safe_sent = 0
        self._estimated_velocity = 0
        self._velocity_source = 'n/a'
        self._events = InputEvents()
        self._latency = LatencyStats()
        self._rate: float | None = None
        self._rate_mark = (now, 0)
        self._state: tuple[Any, ...] = ()
        self._pending_change = False
        self._last_change_publish = 0.0

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = self.create_timer(1.0, self._on_diagnostics_timer, clock=steady)
        self._watchdog = self.create_timer(self._watchdog_period(), self._on_watchdog,
                                           clock=steady)
        self.get_logger().info(
            f'watching joint_states for {", ".join(names)}: threshold {config.threshold:g} '
            f'N·m, task directions {list(config.task_directions)} ({config.task_frame}), '
            f'effort {config.effort_unit}, gravity {config.gravity_compensation}, friction '
            f'{"on" if config.friction_compensation else "off"}')
        unused = config.unused_parameters()
        if unused:
            self.get_logger().warning(f'set but not used: {", ".join(unused)} (see the '
                                      f'parameter descriptions)')

    # -- accessors -------------------------------------------------------------------------
    @property
    def config(self) -> DetectorConfig:
        """The configuration in use (live changes applied)."""
        return self._config

    @property
    def pipeline(self) -> DetectionPipeline:
        """The detection engine."""
        return self._pipeline

    @property
    def bounds(self) -> InputBounds:
        """The plausible input values; beyond them a message is invalid."""
        return self._bounds

    @property
    def counts(self) -> dict[str, int]:
        """Message counts: ``received``, ``processed``, ``invalid``, ``lost`` and anomalies."""
        return {'received': self._received, 'processed': self._valid,
                'invalid': self._invalid, 'internal errors': self._internal_errors,
                'fail-safe': self._fail_safe_sent, 'lost': self._events.total('lost'),
                'unstamped': self._events.total('unstamped'),
                'repeated stamps': self._events.total('repeated'),
                'stamps back': self._events.total('backwards'),
                'estimated velocity': self._estimated_velocity}

    def _watchdog_period(self) -> float:
        return min(max(self._config.stale_timeout / 4.0, 0.005), 0.25)

    # -- input -----------------------------------------------------------------------------
    @_guarded('a joint_states message')
    def on_joint_state(self, msg: JointState, info: Any) -> None:
        """Take ``msg`` and what else is queued, check, process and publish (the callback).

        Never raises: a bad message is counted, diagnosed and (with ``fail_safe``) answered
        with a collision; an unexpected exception is logged and reported the same way.

        Args:
            msg: the message the executor took.
            info: its rmw message info (``publication_sequence_number``...), or None.
        """
        # Take what else is queued now: one executor round trip (the costly part of a Python
        # executor at 1 kHz) and one vectorised pipeline call for a backlog, instead of one
        # each per message. Bounded so that timers and services still get their turn.
        batch: list[tuple[JointState, Any]] = [(msg, info)]
        handle = self.subscription.handle
        while len(batch) < MAX_BATCH:
            with handle:
                taken = handle.take_message(JointState, False)
            if taken is None:
                break
            batch.append((taken[0], taken[1] if len(taken) > 1 else None))
        self._largest_batch = max(self._largest_batch, len(batch))
        start = time.perf_counter()
        now = time.monotonic()
        run: list[tuple[JointState, JointSample, np.ndarray]] = []
        for item, item_info in batch:
            self._received += 1
            self._track_sequence(item_info, now)
            try:
                sample = self._reader.read(item)
                self._check_stamp(sample.stamp_ns, now)
                dq = self._sample_velocity(sample)
            except NullspaceCollisionError as err:
                start = self._flush(run, start)
                run = []
                self._reject(str(err), getattr(err, 'field', ''))
                continue
            run.append((item, sample, dq))
        self._flush(run, start)
        self._check_state()

    def _on_message_lost(self, info: Any) -> None:
        self._lost = int(info.total_count)

    def _track_sequence(self, info: Any, now: float) -> None:
        """Count gaps in the publisher's sequence numbers: messages that never reached us.

        Numbers that go back mean a new (restarted) publisher, or several publishers whose
        samples interleave (twice or more within :data:`WARN_HOLD`: a warning). Right after a
        jump back a jump forward is another publisher's numbering, not a loss.
        """
        seq = info.get('publication_sequence_number') if isinstance(info, dict) else None
        if not isinstance(seq, int) or seq <= 0:
            return  # not reported by this RMW
        last, self._last_sequence = self._last_sequence, seq
        if last is None:
            return
        recent = [t for t in self._sequence_resets if now - t <= WARN_HOLD]
        if seq <= last:
            recent.append(now)
            self._sequence_resets = recent
            if len(recent) >= 2:
                self._events.note('interleaved', now, f'joint_states of several publishers '
                                  f'interleave (sequence numbers went back {len(recent)} times '
                                  f'within {WARN_HOLD:g} s; {self._input_publishers} '
                                  f'publishers): samples of different sources are mixed')
            return
        self._sequence_resets = recent
        gap = seq - last - 1
        if gap > 0 and not recent:
            total = self._events.total('lost') + gap
            self._events.note('lost', now, f'{total} joint_states messages lost (gaps in the '
                              f'sequence numbers, last gap {gap}): input faster than the node '
                              f'takes it, or a lossy link', gap)

    def _check_stamp(self, stamp: int, now: float) -> bool:
        """Note odd stamps; return whether the sample is new (refreshes the watchdog)."""
        last = self._last_stamp
        self._last_stamp = stamp
        fresh = True
        if stamp == 0:
            self._events.note('unstamped', now, 'joint_states unstamped (header.stamp 0): '
                              'repeats and reordering cannot be told')
        elif last is not None and stamp == last:
            fresh = False
            self._last_repeat = now
            count = self._events.total('repeated') + 1
            self._events.note('repeated', now, f'joint_states repeat stamp {stamp} ns '
                              f'({count} repeats; a repeat is not a new sample)')
        elif last is not None and last != 0 and stamp < last:
            self._velocity_estimator.reset()
            count = self._events.total('backwards') + 1
            self._events.note('backwards', now, f'joint_states stamp went back by '
                              f'{(last - stamp) * 1e-9:.6g} s ({count} times; processed, '
                              f'velocity estimate restarted)')
        if fresh:
            self._last_fresh = now
        return fresh

    def _sample_velocity(self, sample: JointSample) -> np.ndarray:
        """Return the sample's velocity [rad/s]: the message's, estimated, or unused zeros."""
        if sample.dq is not None:
            self._velocity_source = 'joint_states'
            return sample.dq
        if not self._config.friction_compensation:
            self._velocity_source = 'not used (no friction compensation)'
            return self._zeros
        if self._velocity_source != 'estimated from positions':
            self.get_logger().info('joint_states carry no velocity: estimating it from the '
                                   'positions for the friction compensation',
                                   throttle_duration_sec=10.0)
        self._velocity_source = 'estimated from positions'
        self._estimated_velocity += 1
        estimator = self._velocity_estimator
        try:
            return estimator.update(sample.stamp_ns, sample.q)
        except NullspaceCollisionError:  # a stamp that does not increase: start again
            estimator.reset()
            return estimator.update(sample.stamp_ns, sample.q)

    def _flush(self, run: list[tuple[JointState, JointSample, np.ndarray]],
               start: float) -> float:
        """Process and publish a run of valid samples in order; return the time it ended."""
        if not run:
            return start
        fail_safe = self._config.fail_safe and self._is_stale(time.monotonic())
        if len(run) == 1:
            msg, sample, dq = run[0]
            try:
                # read() was asked for efforts (require_effort), so they are there.
                result = self._pipeline.step(sample.q, dq, sample.effort)
            except Exception as err:  # a bad value must not stop the monitoring
                self._failed(err)
                return time.perf_counter()
            self._publish(msg, result.collision or fail_safe, result.norm, result.tau_n,
                          result.tau_ext)
            self._last_result = result
        else:
            try:
                batch = self._pipeline.process(
                    np.array([s.q for _, s, _ in run]), np.array([dq for _, _, dq in run]),
                    np.array([s.effort for _, s, _ in run]))
            except Exception:  # isolate the bad sample: one at a time
                end = start
                for item in run:
                    end = self._flush([item], end)
                return end
            for k, (msg, _, _) in enumerate(run):
                self._publish(msg, bool(batch.collision[k]) or fail_safe, float(batch.norm[k]),
                              batch.tau_n[k], batch.tau_ext[k])
            last = len(run) - 1
            self._last_result = StepResult(
                tau_ext=batch.tau_ext[last], tau_n=batch.tau_n[last],
                norm=float(batch.norm[last]), gain=float(batch.gain[last]),
                degraded=bool(batch.degraded[last]), threshold=float(batch.threshold[last]),
                collision=bool(batch.collision[last]))
        if fail_safe:
            self._fail_safe_sent += len(run)
        self._input_error = None
        self._input_error_field = ''
        self._valid += len(run)
        end = time.perf_counter()
        per_message = (end - start) / len(run)
        for _ in run:
            self._latency.add(per_message)
        return end

    def _publish(self, msg: JointState, collision: bool, norm: float, tau_n: np.ndarray,
                 tau_ext: np.ndarray) -> None:
        stamp = msg.header.stamp
        frame = msg.header.frame_id
        self._bool.data = bool(collision)
        self._pub_collision.publish(self._bool)
        self._float.data = float(norm)
        self._pub_norm.publish(self._float)
        self._pub_tau_n.publish(self._tau_n.fill(stamp, tau_n, frame))
        self._pub_tau_ext.publish(self._tau_ext.fill(stamp, tau_ext, frame))

    def _failed(self, err: Exception) -> None:
        if isinstance(err, NullspaceCollisionError):
            self._reject(str(err), getattr(err, 'field', ''))
            return
        self._internal_error('a joint_states message', err)

    def _internal_error(self, what: str, err: Exception) -> None:
        """Log an unexpected exception and report it as invalid input; never raise."""
        self._internal_errors += 1
        try:
            self.get_logger().error(f'internal error on {what}: {err!r}',
                                    throttle_duration_sec=1.0)
            self._reject(f'internal error on {what}: {type(err).__name__}: {err}', 'internal')
        except Exception:  # reporting must not fail the callback either
            pass

    def _reject(self, reason: str, field: str = '') -> None:
        self._invalid += 1
        self._input_error = reason
        self._input_error_field = field
        if self._config.fail_safe:
            self._send_fail_safe()

    def _send_fail_safe(self) -> None:
        self._bool.data = True
        self._pub_collision.publish(self._bool)
        self._fail_safe_sent += 1

    # -- health ----------------------------------------------------------------------------
    def _age(self, now: float) -> float:
        since = self._started if self._last_fresh is None else self._last_fresh
        return now - since

    def _is_stale(self, now: float) -> bool:
        return self._age(now) > self._config.stale_timeout

    def _rate_low(self) -> bool:
        limit = self._config.min_rate
        return limit > 0.0 and self._rate is not None and self._rate < limit

    def _state_key(self, now: float) -> tuple[Any, ...]:
        result = self._last_result
        return (self._input_error is not None, self._input_error_field, self._is_stale(now),
                bool(result is not None and result.degraded), self._rate_low(),
                bool(result is not None and result.collision),
                tuple(kind for kind, _ in self._events.active(now)))

    def _health(self, now: float) -> tuple[bytes, str]:
        """Return the diagnostic level and message for the current state."""
        cfg = self._config
        if self._input_error is not None:
            return ERROR, f'invalid input: {self._input_error}'
        if self._is_stale(now):
            if self._last_fresh is None:
                return ERROR, (f'stale input: no valid joint_states received in '
                               f'{self._age(now):.2f} s (stale_timeout {cfg.stale_timeout:g} s)')
            frozen = ''
            if self._last_repeat is not None and self._last_repeat > self._last_fresh:
                frozen = (f'; messages still arrive but repeat stamp {self._last_stamp} ns '
                          f'(a frozen driver?)')
            return ERROR, (f'stale input: last new joint_states {self._age(now):.3f} s ago '
                           f'(stale_timeout {cfg.stale_timeout:g} s){frozen}')
        result = self._last_result
        warnings = []
        if result is not None and result.degraded:
            warnings.append(f'degraded: near a singularity, projector gain {result.gain:.3g} > '
                            f'gain_limit {cfg.gain_limit:g}: threshold raised to '
                            f'{result.threshold:.3g} N·m (x{result.threshold / cfg.threshold:.3g})'
                            f', only collisions above it are reported')
        if self._rate_low() and self._rate is not None:
            warnings.append(f'input rate low: {self._rate:.1f} Hz < min_rate {cfg.min_rate:g} Hz')
        warnings += [text for _, text in self._events.active(now)]
        if warnings:
            return WARN, '; '.join(warnings)
        if result is not None and result.collision:
            return OK, f'collision (||tau_n|| {result.norm:.3f} N·m)'
        return OK, 'no collision'

    def _check_state(self) -> None:
        now = time.monotonic()
        key = self._state_key(now)
        if key == self._state:
            return
        if now - self._last_change_publish >= MIN_CHANGE_INTERVAL:
            self.publish_diagnostics(now)
            self._last_change_publish = now
        else:
            self._pending_change = True

    def _measure_rate(self, now: float) -> None:
        mark_time, mark_count = self._rate_mark
        if now - mark_time > 0.0:
            self._rate = (self._valid - mark_count) / (now - mark_time)
        self._rate_mark = (now, self._valid)

    def diagnostic_status(self, now: float | None = None) -> DiagnosticStatus:
        """Return the node's DiagnosticStatus (level, reason, key/values)."""
        now = time.monotonic() if now is None else now
        level, message = self._health(now)
        cfg = self._config
        result = self._last_result
        p50, p99 = self._latency.percentiles()
        state = self._pipeline.detector.state
        events = self._events

        def fmt(value: float | None, digits: int = 4) -> str:
            return 'n/a' if value is None or math.isnan(value) else f'{value:.{digits}g}'

        values = {
            'collision': str(bool(result is not None and result.collision)).lower(),
            'latched': str(state.latched).lower(),
            'input rate [Hz]': fmt(self._rate),
            'input age [s]': fmt(self._age(now)),
            'messages received': str(self._received),
            'messages processed': str(self._valid),
            'messages invalid': str(self._invalid),
            'messages lost (DDS)': str(self._lost),
            'messages lost (sequence gaps)': str(events.total('lost')),
            'stamps zero': str(events.total('unstamped')),
            'stamps repeated': str(events.total('repeated')),
            'stamps backwards': str(events.total('backwards')),
            'joint_states publishers': str(self._input_publishers),
            'velocity': self._velocity_source,
            'internal errors': str(self._internal_errors),
            'largest backlog taken at once': str(self._largest_batch),
            'last norm [N·m]': fmt(None if result is None else result.norm),
            'threshold [N·m]': f'{cfg.threshold:g}',
            'effective threshold [N·m]': fmt(None if result is None else result.threshold),
            'gain': fmt(None if result is None else result.gain),
            'gain_limit': f'{cfg.gain_limit:g}',
            'degraded': str(bool(result is not None and result.degraded)).lower(),
            'processing p50 [us]': fmt(p50),
            'processing p99 [us]': fmt(p99),
            'stale_timeout [s]': f'{cfg.stale_timeout:g}',
            'fail_safe': str(cfg.fail_safe).lower(),
            'fail-safe collisions sent': str(self._fail_safe_sent),
            'debounce_samples': str(cfg.debounce_samples),
            'latch': str(cfg.latch).lower(),
            'task_directions': str(list(cfg.task_directions)),
            'task_frame': cfg.task_frame,
            'effort_unit': cfg.effort_unit,
            'plausible |effort| max': ', '.join(f'{v:.4g}' for v in self._bounds.effort_max),
            'last error': self._input_error or '',
        }
        return DiagnosticStatus(
            level=level, name=f'{self.get_fully_qualified_name()}: collision detection',
            message=message, hardware_id=self._pipeline.model.model.name,
            values=[KeyValue(key=k, value=v) for k, v in values.items()])

    def publish_diagnostics(self, now: float | None = None) -> None:
        """Publish ``/diagnostics`` now and remember the state it reported."""
        now = time.monotonic() if now is None else now
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostic_status(now)]
        self._pub_diag.publish(msg)
        self._state = self._state_key(now)
        self._pending_change = False

    @_guarded('the diagnostics timer')
    def _on_diagnostics_timer(self) -> None:
        now = time.monotonic()
        self._measure_rate(now)
        self._input_publishers = self.subscription.get_publisher_count()
        self.publish_diagnostics(now)

    @_guarded('the watchdog')
    def _on_watchdog(self) -> None:
        now = time.monotonic()
        stale = self._is_stale(now)
        if stale and self._config.fail_safe:
            self._send_fail_safe()
        if self._pending_change or self._state_key(now) != self._state:
            self.publish_diagnostics(now)
            self._last_change_publish = now

    # -- service and parameters --------------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        try:
            was = self._pipeline.detector.state
            self._pipeline.reset()
            self._velocity_estimator.reset()
            self._last_result = None
            response.success = True
            response.message = (f'detector state cleared (was: collision '
                                f'{str(was.collision).lower()}, latched '
                                f'{str(was.latched).lower()})')
            if self._is_stale(time.monotonic()) or self._input_error is not None:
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
        changes: dict[str, Any] = {}
        for parameter in parameters:
            if parameter.name not in SPECS:
                continue
            if parameter.name not in LIVE_PARAMETERS:
                return SetParametersResult(
                    successful=False,
                    reason=f'{parameter.name} is read-only: restart the node to change it')
            value = parameter.value
            changes[parameter.name] = [] if value is None else value
        if not changes:
            return SetParametersResult(successful=True)
        try:
            config = self._config.with_changes(changes)
            projector = None
            if 'task_directions' in changes:
                projector = NullSpaceProjector(6, self._pipeline.n, config.directions)
        except NullspaceCollisionError as err:
            return SetParametersResult(successful=False, reason=f'{err}; kept the old value')
        detector = self._pipeline.detector
        detector.threshold = config.threshold
        detector.debounce_samples = config.debounce_samples
        detector.latch = config.latch
        self._pipeline.gain_limit = config.gain_limit
        if projector is not None:
            self._pipeline.projector = projector
        stale_changed = config.stale_timeout != self._config.stale_timeout
        self._config = config
        if stale_changed:
            self._watchdog.timer_period_ns = int(self._watchdog_period() * 1e9)
            self._watchdog.reset()
        self.get_logger().info(f'parameters changed: {changes}')
        return SetParametersResult(successful=True)


def _params_files(argv: Sequence[str]) -> list[str]:
    """Return the files given with ``--params-file`` in ``argv``."""
    return [argv[k + 1] for k, arg in enumerate(argv[:-1]) if arg == '--params-file']


def params_file_problem(path: str) -> str | None:
    """Return why ``path`` is not a usable ROS parameters file, or None if it looks fine.

    Checks what rcl would refuse with an unreadable message: a missing or unreadable file,
    invalid YAML, and a file without ``<node>: ros__parameters:`` sections.
    """
    try:
        text = Path(path).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        reason = getattr(err, 'strerror', None) or str(err)
        return f'--params-file: {path!r} cannot be read ({reason})'
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        problem = getattr(err, 'problem', None) or type(err).__name__
        return f'--params-file: {path!r} is not valid YAML{where} ({problem})'

    def has_section(node: Any) -> bool:
        if not isinstance(node, dict):
            return False
        return 'ros__parameters' in node or any(has_section(v) for v in node.values())

    if not isinstance(data, dict) or not has_section(data):
        return (f'--params-file: {path!r} is not a ROS parameters file, expected '
                f'"/**:" or "{NODE_NAME}:" sections with "ros__parameters:" mappings')
    return None


def _rcl_error(err: BaseException, captured: str) -> str:
    """Return rcl's reason for a failed init in one line, without its source locations."""
    if type(err).__name__ == 'UnknownROSArgsError':
        try:
            unknown = ' '.join(map(str, ast.literal_eval(str(err))))
        except (ValueError, SyntaxError, TypeError):
            unknown = str(err)
        return f'unknown ROS arguments: {unknown} (after --ros-args only ROS arguments go)'
    text = str(err).strip() or captured.strip() or type(err).__name__
    first = text.splitlines()[0]
    return re.sub(r',? at /\S+:\d+', '', first)


def init_ros(args: list[str] | None = None) -> str | None:
    """Initialise rclpy with ``args``; return one line saying why it failed, or None.

    Parameter files are checked first (:func:`params_file_problem`); rcl's own log lines of
    a failed init are held back so that the reason is printed once, on one line.
    """
    argv = sys.argv if args is None else args
    for path in _params_files(argv):
        problem = params_file_problem(path)
        if problem is not None:
            return problem
    held = HeldStderr()
    try:
        with held:
            rclpy.init(args=args)
    except (RuntimeError, ValueError) as err:  # rclpy's RCLError: malformed --ros-args
        return _rcl_error(err, held.text)
    return None


def main(args: list[str] | None = None) -> int:
    """Run the ``detector`` node; return the process exit code (2: bad configuration)."""
    problem = init_ros(args)
    if problem is not None:
        print(f'{NODE_NAME}: error: {problem}', file=sys.stderr)
        return 2
    node = None
    try:
        config, unknown = read_detector_config()
        pipeline = build_pipeline(config)
        node = DetectorNode(config, pipeline)
    except NullspaceCollisionError as err:
        print(f'{NODE_NAME}: error: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    if unknown:
        node.get_logger().warning(f'ignoring unknown parameters: {", ".join(unknown)}')
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
