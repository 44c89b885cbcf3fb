# SPDX-License-Identifier: BSD-3-Clause
"""What a live consumer of the mock and the detector receives, joined per sample by stamp.

:class:`LiveRecorder` is fed the messages as they arrive (any order across topics) and joins
them on ``header.stamp``: the mock's ``joint_states`` and its stamped ground truth
(``~/ground_truth/collision_wrench``, ``~/ground_truth/manipulation_wrench``), and the
detector's stamped outputs (``~/collision_stamped``, ``~/null_space_torque``,
``~/external_torque``, see :class:`~nullspace_collision.nodes.processing.DetectorOutputs`).
The mock's ``~/command_number`` (std_msgs/Int32) has no header; a sample takes the first
command number received at or after its joint state, the rule
:func:`~nullspace_collision.analysis.align_unstamped` applies to a bag's log times. The
detector's fail-safe messages for no sample are counted apart (:meth:`LiveRecorder.
fail_safe_between`), never joined.

:func:`live_inputs` turns the joined samples into the :class:`~nullspace_collision.analysis.
Recording` and the :class:`~nullspace_collision.core.detector.BatchResult` that
:func:`~nullspace_collision.analysis.analyze` takes, so that ``demo`` reports its live run
with the same analysis as ``analyze`` a bag. No rclpy here: the callbacks pass plain values.
"""

from __future__ import annotations

import bisect
import collections
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .analysis import FORCE_EPSILON, GroundTruth, Recording
from .core.detector import BatchResult

__all__ = ['LiveRecorder', 'LiveSample', 'live_inputs']

#: A sample still missing a part when a sample this much newer [ns] is in is counted as lost.
PRUNE_AFTER_NS = 2_000_000_000
#: The parts a sample needs besides its joint state.
PARTS = ('decision', 'tau_n', 'tau_ext', 'collision_wrench', 'manipulation_wrench')


@dataclass(frozen=True)
class LiveSample:
    """One sample as received, every part joined by ``header.stamp``.

    Attributes:
        stamp_ns: ``header.stamp`` [ns].
        received_ns: when its joint state was received [ns] (the receive clock).
        q, dq, effort: the joint state in the recorder's joint order (``dq`` NaN if absent).
        decision: the detector's decision (``~/collision_stamped``).
        fail_safe: the decision is the fail-safe's (the input was stale), not a detection.
        tau_n, tau_ext: the detector's torques [N·m], the recorder's joint order.
        collision_wrench, manipulation_wrench: the mock's ground truth [N, N·m], (6,).
        command: the command number running.
    """

    stamp_ns: int
    received_ns: int
    q: tuple[float, ...]
    dq: tuple[float, ...]
    effort: tuple[float, ...]
    decision: bool
    fail_safe: bool
    tau_n: tuple[float, ...]
    tau_ext: tuple[float, ...]
    collision_wrench: tuple[float, ...]
    manipulation_wrench: tuple[float, ...]
    command: int


class LiveRecorder:
    """Joins the messages of one sample by stamp, whatever order they arrive in.

    Args:
        joint_names: the joint order of the samples (the model's); messages are matched by
            name.
    """

    def __init__(self, joint_names: Sequence[str]) -> None:
        self.joint_names = tuple(joint_names)
        self._arrival: collections.deque[int] = collections.deque()
        self._joints: dict[int, tuple[int, tuple[float, ...], tuple[float, ...],
                                      tuple[float, ...]]] = {}
        self._parts: dict[str, dict[int, Any]] = {name: {} for name in PARTS}
        self._command_times: list[int] = []
        self._commands: list[int] = []
        self._decision_order: list[int] = []
        self._fail_safe_after: list[int] = []
        self._newest = 0
        #: stamps of the samples dropped because a part never came (either side).
        self.unmatched: list[int] = []

    # -- what arrives ----------------------------------------------------------------------
    def _pick(self, names: Sequence[str], values: Sequence[float]) -> tuple[float, ...]:
        if len(values) != len(names):
            return tuple(np.nan for _ in self.joint_names)
        lookup = dict(zip(names, values, strict=True))
        return tuple(float(lookup.get(n, np.nan)) for n in self.joint_names)

    def add_joint_state(self, stamp_ns: int, received_ns: int, names: Sequence[str],
                        position: Sequence[float], velocity: Sequence[float],
                        effort: Sequence[float]) -> None:
        """Take a ``joint_states`` message (values matched by name)."""
        if stamp_ns in self._joints:
            return  # a repeated stamp: the first one is the sample
        self._joints[stamp_ns] = (received_ns, self._pick(names, position),
                                  self._pick(names, velocity), self._pick(names, effort))
        self._arrival.append(stamp_ns)
        self._newest = max(self._newest, stamp_ns)

    def add_decision(self, stamp_ns: int, collision: bool, fail_safe: bool) -> None:
        """Take a decision on a sample from ``~/collision_stamped``."""
        self._parts['decision'][stamp_ns] = (bool(collision), bool(fail_safe))
        self._decision_order.append(stamp_ns)

    def add_fail_safe(self) -> None:
        """Take a fail-safe message for no sample (stale or invalid input)."""
        self._fail_safe_after.append(len(self._decision_order))

    def add_torque(self, kind: str, stamp_ns: int, names: Sequence[str],
                   values: Sequence[float]) -> None:
        """Take ``~/null_space_torque`` (``kind='tau_n'``) or ``~/external_torque``."""
        self._parts[kind][stamp_ns] = self._pick(names, values)

    def add_wrench(self, kind: str, stamp_ns: int, wrench: Sequence[float]) -> None:
        """Take a ground-truth wrench (``kind``: ``collision_wrench``, ``manipulation_wrench``)."""
        self._parts[kind][stamp_ns] = tuple(float(v) for v in wrench)

    def add_command(self, received_ns: int, command: int) -> None:
        """Take a ``~/command_number`` message with its receive time."""
        k = bisect.bisect_right(self._command_times, received_ns)
        self._command_times.insert(k, received_ns)
        self._commands.insert(k, int(command))

    # -- what is complete ------------------------------------------------------------------
    def _command_for(self, received_ns: int, final: bool) -> int | None:
        k = bisect.bisect_left(self._command_times, received_ns)
        if k < len(self._commands):
            return self._commands[k]
        if final and self._commands:
            return self._commands[-1]
        return None

    def complete(self, final: bool = False) -> Iterator[LiveSample]:
        """Yield the samples whose parts are all in, in the order their joint states came.

        A sample still missing a part once one :data:`PRUNE_AFTER_NS` newer is in, or at the
        end (``final``), is dropped and its stamp kept in :attr:`unmatched`.
        """
        while self._arrival:
            stamp = self._arrival[0]
            received, q, dq, effort = self._joints[stamp]
            parts = [self._parts[name].get(stamp) for name in PARTS]
            command = self._command_for(received, final)
            if any(p is None for p in parts) or command is None:
                if not (final or self._newest - stamp > PRUNE_AFTER_NS):
                    return
                self._drop(stamp)
                continue
            self._drop(stamp, lost=False)
            (decision, fail_safe), tau_n, tau_ext, cw, mw = parts
            yield LiveSample(stamp, received, q, dq, effort, decision, fail_safe, tau_n,
                             tau_ext, cw, mw, command)
        self._prune(final)

    @property
    def lost(self) -> int:
        """Samples dropped because a part never came (either side)."""
        return len(self.unmatched)

    def _drop(self, stamp: int, lost: bool = True) -> None:
        self._arrival.popleft()
        del self._joints[stamp]
        for table in self._parts.values():
            table.pop(stamp, None)
        if lost:
            self.unmatched.append(stamp)

    def _prune(self, final: bool) -> None:
        """Forget detector or truth parts whose joint state never came (counted as lost)."""
        horizon = self._newest - PRUNE_AFTER_NS
        orphans: set[int] = set()
        for table in self._parts.values():
            old = [k for k in table if final or k < horizon] if len(table) > 64 or final else []
            for k in old:
                del table[k]
            orphans.update(old)
        self.unmatched.extend(sorted(orphans))

    def fail_safe_between(self, first_ns: int, last_ns: int) -> int:
        """Return the fail-safe messages for no sample between two samples' decisions.

        Counted in the order ``~/collision_stamped`` delivered them (one writer, one order):
        after the decision on ``first_ns`` and before the one on ``last_ns``.
        """
        try:
            start = self._decision_order.index(first_ns)
            end = self._decision_order.index(last_ns)
        except ValueError:
            return 0
        return sum(1 for k in self._fail_safe_after if start < k <= end)


def live_inputs(samples: Sequence[LiveSample], *, source: str, topic: str,
                joint_names: Sequence[str], threshold: float,
                truth_topics: dict[str, str]) -> tuple[Recording, BatchResult]:
    """Return the samples as the recording and the detector result ``analyze`` takes.

    The decisions the detector's fail-safe took are left out of ``collision`` (they are not
    detections; count them from ``LiveSample.fail_safe``). The live outputs carry neither the
    projector gain nor the effective threshold: ``gain`` is NaN (left out of the suggested
    threshold's ``max_gain``), ``threshold`` the configured one, ``degraded`` false.

    Args:
        samples: the joined samples, at least one, in time order.
        source: what the recording is (its ``path``).
        topic: the JointState topic.
        joint_names: the joint order of the samples.
        threshold: the detector's configured threshold [N·m].
        truth_topics: ground-truth key to the topic it came from.
    """
    def column(name: str, dtype: Any = np.float64) -> np.ndarray:
        return np.array([getattr(s, name) for s in samples], dtype=dtype)

    count = len(samples)
    dq = column('dq')
    collision_wrench = column('collision_wrench')
    truth = GroundTruth(
        topics=dict(truth_topics),
        collision=np.linalg.norm(collision_wrench[:, :3], axis=1) > FORCE_EPSILON,
        collision_wrench=collision_wrench, manipulation_wrench=column('manipulation_wrench'),
        command=column('command', np.int64))
    recording = Recording(
        path=source, topic=topic, joint_names=tuple(joint_names),
        stamp_ns=column('stamp_ns', np.int64), log_time_ns=column('received_ns', np.int64),
        q=column('q'), dq=dq, effort=column('effort'),
        velocity_source='messages' if np.all(np.isfinite(dq)) else 'none', truth=truth)
    tau_n = column('tau_n')
    norm = np.linalg.norm(tau_n, axis=1)
    result = BatchResult(
        tau_ext=column('tau_ext'), tau_n=tau_n, norm=norm,
        gain=np.full(count, np.nan), degraded=np.zeros(count, dtype=bool),
        threshold=np.full(count, float(threshold)),
        collision=column('decision', bool) & ~column('fail_safe', bool),
        statistic=norm,  # the node publishes ||tau_n||; a whitened statistic is not sent
        task_force=np.zeros((count, 0)),  # ~/task_force is not joined: no tool force
        channels=np.zeros(count, dtype=np.int64))
    return recording, result
