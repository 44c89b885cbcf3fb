# SPDX-License-Identifier: BSD-3-Clause
"""The ``detector`` node's diagnostics: one named task per thing watched.

Levels (the highest reported wins; texts at the same level are joined in task order):

- ERROR: the last message was invalid (:meth:`DetectorDiagnostics.input_validity`), or,
  the last message being valid, the input is stale (:meth:`~DetectorDiagnostics.freshness`);
- WARN: a degraded posture near a singularity (:meth:`~DetectorDiagnostics.conditioning`),
  an input rate below ``min_rate`` (:meth:`~DetectorDiagnostics.input_rate`), anomalies of
  the stream (:meth:`~DetectorDiagnostics.input_stream`: lost messages, odd stamps,
  interleaved publishers);
- OK otherwise, saying whether a collision is flagged (:meth:`~DetectorDiagnostics.decision`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np

from ..config import DetectorConfig
from ..core.detector import DetectionPipeline
from ..core.task_force import channel_text
from .conversions import InputBounds
from .diagnostics import ERROR, OK, WARN, DiagnosticTask, TaskStatus, fmt, run_tasks, yes_no
from .input_health import InputHealth
from .processing import SampleProcessor

__all__ = ['DetectorDiagnostics']


class DetectorDiagnostics:
    """The detector's diagnostic tasks over its input health and its processing.

    Args:
        processor: the node's sample processor (its configuration, results and health).
        bounds: the plausible input values.
        outputs_fail_safe: returns how many fail-safe collisions were published.
    """

    def __init__(self, processor: SampleProcessor, bounds: InputBounds,
                 outputs_fail_safe: Callable[[], int]) -> None:
        self._processor = processor
        self._bounds = bounds
        self._fail_safe_sent = outputs_fail_safe
        self._now = 0.0

    @property
    def _config(self) -> DetectorConfig:
        return self._processor.config

    @property
    def _health(self) -> InputHealth:
        return self._processor.health

    @property
    def _pipeline(self) -> DetectionPipeline:
        return self._processor.pipeline

    def tasks(self) -> list[DiagnosticTask]:
        """Return the tasks in the order they report."""
        return [self.decision, self.input_validity, self.freshness, self.conditioning,
                self.task_force, self.input_rate, self.input_stream, self.processing]

    def status(self, name: str, now: float) -> DiagnosticStatus:
        """Return the DiagnosticStatus of all tasks at ``now`` [s, monotonic]."""
        self._now = now
        return run_tasks(name, self._pipeline.model.model.name, self.tasks())

    def state_key(self, now: float) -> tuple[Any, ...]:
        """Return what a change of which publishes the diagnostics at once."""
        health, result, cfg = self._health, self._processor.last_result, self._config
        return (health.error is not None, health.error_field,
                health.is_stale(now, cfg.stale_timeout),
                bool(result is not None and result.degraded), health.rate_low(cfg.min_rate),
                bool(result is not None and result.collision),
                tuple(kind for kind, _ in health.events.active(now)))

    # -- the tasks -------------------------------------------------------------------------
    def decision(self, stat: TaskStatus) -> None:
        """The detector's decision: OK, with or without a collision flagged."""
        result = self._processor.last_result
        collision = bool(result is not None and result.collision)
        stat.add('collision', yes_no(collision))
        stat.add('latched', yes_no(self._pipeline.detector.state.latched))
        if result is not None and result.collision:
            named = channel_text(result.channels)
            stat.summary(OK, f'collision (||tau_n|| {result.norm:.3f} N·m'
                         + (f'; {named})' if named else ')'))
        else:
            stat.summary(OK, 'no collision')

    def input_validity(self, stat: TaskStatus) -> None:
        """ERROR while the last message was invalid; the message counts."""
        health = self._health
        if health.error is not None:
            stat.summary(ERROR, f'invalid input: {health.error}')
        stat.add('messages received', str(health.received))
        stat.add('messages processed', str(health.valid))
        stat.add('messages invalid', str(health.invalid))
        stat.add('internal errors', str(health.internal_errors))
        stat.add('last error', health.error or '')

    def freshness(self, stat: TaskStatus) -> None:
        """ERROR while no new valid sample arrived within ``stale_timeout``.

        Not reported while the last message is invalid: that is the more specific reason.
        """
        health, cfg = self._health, self._config
        stale = health.stale_text(self._now, cfg.stale_timeout)
        if stale is not None and health.error is None:
            stat.summary(ERROR, stale)
        stat.add('input age [s]', fmt(health.age(self._now)))
        stat.add('stale_timeout [s]', f'{cfg.stale_timeout:g}')
        stat.add('fail_safe', yes_no(cfg.fail_safe))
        stat.add('fail-safe collisions sent', str(self._fail_safe_sent()))

    def conditioning(self, stat: TaskStatus) -> None:
        """WARN on a degraded posture (near a singularity: the threshold is raised)."""
        result, cfg = self._processor.last_result, self._config
        if result is not None and result.degraded:
            stat.summary(WARN, f'degraded: near a singularity, projector gain '
                         f'{result.gain:.3g} > gain_limit {cfg.gain_limit:g}: threshold raised '
                         f'to {result.threshold:.3g} N·m (x{result.threshold / cfg.threshold:.3g})'
                         f', only collisions above it are reported')
        stat.add('last norm [N·m]', fmt(None if result is None else result.norm))
        stat.add('threshold [N·m]', f'{cfg.threshold:g}')
        stat.add('effective threshold [N·m]', fmt(None if result is None else result.threshold))
        stat.add('gain', fmt(None if result is None else result.gain))
        stat.add('gain_limit', f'{cfg.gain_limit:g}')
        stat.add('degraded', yes_no(result is not None and result.degraded))
        stat.add('debounce_samples', str(cfg.debounce_samples))
        stat.add('latch', yes_no(cfg.latch))
        stat.add('task_directions', str(list(cfg.task_directions)))
        stat.add('task_frame', cfg.task_frame)
        stat.add('dynamics', cfg.dynamics)
        observer = self._processor.pipeline.observer
        if observer is not None:
            stat.add('observer_gain [1/s]', f'{cfg.observer_gain:g}')
            stat.add('observer restarts', str(observer.state.restarts))
            stat.add('observer model', observer.model.source)
            stat.add('current delay [ms]', f'{observer.delay * 1e3:.2f}')

    def task_force(self, stat: TaskStatus) -> None:
        """The tool force estimate, its uncertainty, the second channel and the last contact."""
        processor, cfg = self._processor, self._config
        result, pipeline = processor.last_result, self._pipeline
        force = std = channels = ''
        if result is not None:
            force = ', '.join(f'{v:.3f}' for v in result.task_force)
            channels = channel_text(result.channels) or 'none'
            if processor.last_q is not None:
                projector = pipeline.projector
                split = projector.decompose(pipeline.task_jacobian(processor.last_q))
                cov = projector.task_force_covariance(split.estimator)
                std = 'unknown (needs noise_covariance)' if cov is None else \
                    ', '.join(f'{v:.3f}' for v in np.sqrt(np.diag(cov)))
        stat.add('task force', force)
        stat.add('task force std', std)
        stat.add('last channels', channels)
        stat.add('max_task_force', str(list(cfg.max_task_force)))
        stat.add('max_task_force_rate [N/s]', str(list(cfg.max_task_force_rate)))
        contacts = processor.contacts
        last = None if contacts is None else contacts.last
        stat.add('contacts published', str(0 if contacts is None else contacts.sent))
        stat.add('last contact', '' if last is None else f'{last.link}, {last.magnitude:.1f} N')

    def input_rate(self, stat: TaskStatus) -> None:
        """WARN while the input rate is below ``min_rate``."""
        health, cfg = self._health, self._config
        if health.rate_low(cfg.min_rate) and health.rate is not None:
            stat.summary(WARN, f'input rate low: {health.rate:.1f} Hz < min_rate '
                         f'{cfg.min_rate:g} Hz')
        stat.add('input rate [Hz]', fmt(health.rate))

    def input_stream(self, stat: TaskStatus) -> None:
        """WARN while an anomaly of the stream is recent (lost messages, odd stamps...)."""
        health = self._health
        for text in health.warnings(self._now):
            stat.summary(WARN, text)
        events = health.events
        stat.add('messages lost (DDS)', str(health.lost_dds))
        stat.add('messages lost (sequence gaps)', str(events.total('lost')))
        stat.add('stamps zero', str(events.total('unstamped')))
        stat.add('stamps repeated', str(events.total('repeated')))
        stat.add('stamps backwards', str(events.total('backwards')))
        stat.add('joint_states publishers', str(health.publishers))
        stat.add('velocity', self._processor.velocity_source)
        stat.add('effort_unit', self._config.effort_unit)
        stat.add('plausible |effort| max', ', '.join(f'{v:.4g}' for v in
                                                      self._bounds.effort_max))

    def processing(self, stat: TaskStatus) -> None:
        """The processing time per message and the largest backlog taken at once."""
        p50, p99 = self._processor.latency.percentiles()
        stat.add('largest backlog taken at once', str(self._processor.largest_batch))
        stat.add('processing p50 [us]', fmt(p50))
        stat.add('processing p99 [us]', fmt(p99))
