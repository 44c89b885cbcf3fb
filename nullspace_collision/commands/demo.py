# SPDX-License-Identifier: BSD-3-Clause
"""``nullspace-collision demo``: the mock xArm 6 and the detector, live, over DDS.

::

    nullspace-collision demo [--duration S] [--scenario NAME] [--rate HZ] [--seed N]
                             [--params FILE] [--threshold auto|N·m] [--json]

Starts two separate processes on a ROS domain of the demo's own (a free ``ROS_DOMAIN_ID`` in
1..100, held with a file lock, see :class:`~nullspace_collision.supervisor.DomainLease`)
with DDS on loopback
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``):

- ``mock_xarm`` in namespace ``/xarm`` (``/xarm/joint_states``, like xarm_ros2's driver),
  playing the scenario (default ``paper_u_cycle``, the paper's U cycle);
- ``detector``, remapped ``joint_states:=/xarm/joint_states``, with the shipped detector
  parameters for the mock, ``config/xarm6_mock_detector.yaml`` (the mock's identified
  compensation and a threshold calibrated on a collision-free simulated run; see
  :func:`~nullspace_collision.detector_setup.detector_setup`).

The demo itself subscribes to the detector's outputs and the mock's ground truth, prints one
line per change of state (time, command No., ``||tau_n||``, threshold, COLLISION/ok, ground
truth) and at the end a summary: collisions applied and detected, false alarms, the detection
delay of each collision (ms and samples), the flags raised in manipulation phases, and the
detector's own processing time from its diagnostics. ``--json`` prints the summary as one
JSON object on stdout (the live lines then go to stderr).

The detector's decision (``~/collision``, std_msgs/Bool) and the mock's command number carry
no stamp; each is paired with the stamped message its publisher sent right after it
(``~/null_space_torque``, the ground-truth wrenches) by DDS source timestamp, so that the
detector's fail-safe messages for stale input (its watchdog, published between samples) are
counted apart (``fail_safe_alarms``) instead of being taken for decisions.

It stops after ``--duration`` (default: one full cycle of the scenario) or on Ctrl-C /
SIGTERM, and always stops its children: SIGINT, then SIGTERM, then SIGKILL, each with a
bounded wait (on Linux they also get SIGTERM if the demo itself dies). Exit code 0, 130 when
interrupted (the summary of what was seen is still printed), 2 on an error (one line).
"""

from __future__ import annotations

import argparse
import bisect
import collections
from collections.abc import Iterator, Sequence
import contextlib
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import signal
import sys
import tempfile
import time
from typing import Any, TextIO

import numpy as np

from ..core.runs import true_runs
from ..detector_setup import detector_setup, write_ros_params
from ..exceptions import ConfigError, InvalidValue
from ..supervisor import Child, DomainLease, console_command, ros_environment

__all__ = [
    'DemoRow',
    'command',
    'format_summary',
    'register',
    'run_demo',
    'summarize',
]

#: Namespace of the mock (like xarm_ros2's ``hw_ns``).
MOCK_NAMESPACE = '/xarm'
JOINT_STATES = f'{MOCK_NAMESPACE}/joint_states'
TRUTH = f'{MOCK_NAMESPACE}/mock_xarm'
DETECTOR = '/detector'
#: Bounded waits [s].
STARTUP_TIMEOUT = 60.0
STALL_GRACE = 10.0
#: Longest wait for the unstamped value that goes with a stamped message [s].
RESOLVE_DELAY = 0.5
#: A sample whose other half (detector or ground truth) is this much older than the newest
#: is counted as lost [s].
PRUNE_AFTER = 2.0


# -- rows and the summary -------------------------------------------------------------------------
@dataclass(frozen=True)
class DemoRow:
    """One sample as the demo saw it: detector output joined with the ground truth by stamp.

    Attributes:
        stamp_ns: ``header.stamp`` of the sample [ns].
        command: command number running.
        norm: ``||tau_n||`` the detector computed [N·m].
        collision: the detector's decision.
        truth_collision: a collision force acts (ground truth).
        collision_force: its magnitude [N].
        manipulation_force: the tool's force magnitude [N].
    """

    stamp_ns: int
    command: int
    norm: float
    collision: bool
    truth_collision: bool
    collision_force: float
    manipulation_force: float


def summarize(rows: Sequence[DemoRow], *, rate_hz: float, threshold: float,
              debounce_samples: int = 1, latch: bool = False,
              expected: int | None = None) -> dict[str, Any]:
    """Return the demo's results from its rows (plain JSON-ready values).

    A collision phase is a run of ground-truth collision samples. It is *detected* when the
    detector flags a sample from its onset to ``debounce_samples`` samples after its end;
    the delay is from the onset to the first flagged sample. A *false alarm* is a run of
    flagged samples that touches no collision phase (with that same margin).

    A flag on a sample whose ``||tau_n||`` is not above the threshold cannot be a detection
    (the effective threshold is never below it, debounce only delays flags), unless
    ``latch`` holds an earlier one: it is the detector's fail-safe (input stale just before),
    counted as ``fail_safe_samples`` and left out of detections and false alarms.

    Args:
        rows: the samples, in any order (sorted by stamp here).
        rate_hz: the sample rate [Hz].
        threshold: the detector's threshold [N·m].
        debounce_samples: the detector's debounce.
        latch: the detector's latch.
        expected: samples the run should have had (to report losses), or None.

    Returns:
        ``samples``, ``samples_expected``, ``collisions_applied``, ``collisions_detected``,
        ``false_alarms``, ``false_alarm_samples``, ``false_alarm_events``,
        ``fail_safe_samples``, ``collisions``
        and ``manipulations`` (one entry per phase or event), ``max_norm_collision_free``
        [N·m] and ``threshold`` [N·m]; times in seconds from the first sample.
    """
    rows = sorted(rows, key=lambda r: r.stamp_ns)
    period = 1.0 / rate_hz
    if not rows:
        return {'samples': 0, 'samples_expected': expected, 'threshold': threshold,
                'collisions_applied': 0, 'collisions_detected': 0, 'false_alarms': 0,
                'false_alarm_samples': 0, 'false_alarm_events': [], 'fail_safe_samples': 0,
                'collisions': [], 'manipulations': [],
                'max_norm_collision_free': None}
    stamp = np.array([r.stamp_ns for r in rows], dtype=np.int64)
    t = (stamp - stamp[0]) * 1e-9
    norm = np.array([r.norm for r in rows])
    flag = np.array([r.collision for r in rows], dtype=bool)
    fail_safe = flag & (np.array([r.norm for r in rows]) <= threshold) & (not latch)
    flag &= ~fail_safe
    truth = np.array([r.truth_collision for r in rows], dtype=bool)
    force = np.array([r.collision_force for r in rows])
    manip = np.array([r.manipulation_force for r in rows])
    command = np.array([r.command for r in rows], dtype=np.int64)
    margin_ns = round(debounce_samples * period * 1e9)
    covered = np.zeros(len(rows), dtype=bool)
    collisions = []
    for a, b in true_runs(truth):
        end_ns = stamp[b - 1] + margin_ns
        window = (stamp >= stamp[a]) & (stamp <= end_ns)
        covered |= window
        hits = np.flatnonzero(window & flag)
        entry: dict[str, Any] = {
            'onset_s': round(float(t[a]), 3), 'end_s': round(float(t[b - 1]), 3),
            'command': int(command[a]), 'samples': int(b - a),
            'peak_force_n': round(float(force[a:b].max()), 2),
            'peak_norm': round(float(norm[window].max()), 4),
            'detected': bool(hits.size), 'delay_ms': None, 'delay_samples': None,
        }
        if hits.size:
            delay = (stamp[hits[0]] - stamp[a]) * 1e-9
            entry['delay_ms'] = round(delay * 1e3, 1)
            entry['delay_samples'] = int(round(delay / period))
        collisions.append(entry)
    alarms = [(a, b) for a, b in true_runs(flag) if not covered[a:b].any()]
    false_alarms = [{
        'onset_s': round(float(t[a]), 3), 'command': int(command[a]), 'samples': int(b - a),
        'peak_norm': round(float(norm[a:b].max()), 4),
        'manipulation': bool(np.any(manip[a:b] > 0.0)),
    } for a, b in alarms]
    manipulations = []
    for a, b in true_runs((manip > 0.0) & ~truth):
        manipulations.append({
            'onset_s': round(float(t[a]), 3), 'end_s': round(float(t[b - 1]), 3),
            'command': int(command[a]), 'samples': int(b - a),
            'peak_force_n': round(float(manip[a:b].max()), 2),
            'peak_norm': round(float(norm[a:b].max()), 4),
            'flagged_samples': int(np.count_nonzero(flag[a:b])),
        })
    free = ~covered
    return {
        'samples': len(rows),
        'samples_expected': expected,
        'threshold': threshold,
        'collisions_applied': len(collisions),
        'collisions_detected': sum(1 for c in collisions if c['detected']),
        'false_alarms': len(alarms),
        'false_alarm_samples': int(sum(b - a for a, b in alarms)),
        'false_alarm_events': false_alarms,
        'fail_safe_samples': int(np.count_nonzero(fail_safe)),
        'collisions': collisions,
        'manipulations': manipulations,
        'max_norm_collision_free': (round(float(norm[free].max()), 4) if free.any()
                                    else None),
    }


def format_summary(summary: dict[str, Any]) -> str:
    """Return the summary as text for a terminal."""
    lines = ['', f"summary: {summary['scenario']}, {summary['duration_s']:g} s at "
             f"{summary['rate_hz']:g} Hz, ROS domain {summary['domain_id']}"]
    expected = summary.get('samples_expected')
    lost = '' if expected is None else f' of {expected} sent'
    lines.append(f"  samples      {summary['samples']}{lost}")
    lines.append(f"  threshold    {summary['threshold']:.3f} N·m ({summary['threshold_note']})")
    lines.append(f"  collisions   {summary['collisions_detected']} detected / "
                 f"{summary['collisions_applied']} applied")
    for c in summary['collisions']:
        when = (f"delay {c['delay_ms']:.0f} ms ({c['delay_samples']} samples)" if c['detected']
                else 'MISSED')
        lines.append(f"    No.{c['command']} at {c['onset_s']:.2f}-{c['end_s']:.2f} s, peak "
                     f"{c['peak_force_n']:.1f} N, max ||tau_n|| {c['peak_norm']:.2f} N·m: "
                     f"{when}")
    manipulations = summary['manipulations']
    flagged = sum(m['flagged_samples'] for m in manipulations)
    lines.append(f"  manipulation {len(manipulations)} phase(s), {flagged} sample(s) flagged")
    for m in manipulations:
        lines.append(f"    No.{m['command']} at {m['onset_s']:.2f}-{m['end_s']:.2f} s, peak "
                     f"{m['peak_force_n']:.1f} N, max ||tau_n|| {m['peak_norm']:.2f} N·m: "
                     f"{m['flagged_samples']} flagged")
    lines.append(f"  false alarms {summary['false_alarms']} ({summary['false_alarm_samples']} "
                 f"samples)")
    for f in summary['false_alarm_events']:
        lines.append(f"    at {f['onset_s']:.2f} s (No.{f['command']}), {f['samples']} "
                     f"sample(s), max ||tau_n|| {f['peak_norm']:.2f} N·m")
    if summary.get('fail_safe_alarms') or summary.get('fail_safe_samples'):
        lines.append(f"  fail-safe    {summary.get('fail_safe_samples', 0)} sample(s) flagged "
                     f"and {summary.get('fail_safe_alarms', 0)} message(s) between samples "
                     f"for stale input (the detector's watchdog, not detections)")
    if summary['max_norm_collision_free'] is not None:
        lines.append(f"  max ||tau_n|| outside collisions {summary['max_norm_collision_free']:.3f}"
                     f" N·m (threshold {summary['threshold']:.3f} N·m)")
    p50, p99 = summary.get('processing_p50_us'), summary.get('processing_p99_us')
    if p50 is not None:
        lines.append(f'  detector processing per message: p50 {p50:.0f} us, p99 {p99:.0f} us '
                     f'(its diagnostics)')
    if summary.get('interrupted'):
        lines.append('  (interrupted before the end)')
    return '\n'.join(lines)


# -- the live monitor -----------------------------------------------------------------------------
def _force(wrench: Any) -> float:
    f = wrench.wrench.force
    return math.sqrt(f.x * f.x + f.y * f.y + f.z * f.z)


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class _Ordered:
    """Values of one unstamped topic in publication order (by source timestamp).

    The value in force for a stamped message of the same publisher is the last one published
    before it: the mock publishes the command number just before the wrenches of a sample,
    the detector its decision just before the stamped torque.
    """

    def __init__(self) -> None:
        self.times: list[int] = []
        self.values: list[Any] = []
        self._offset = 0
        self.skipped: list[Any] = []

    def add(self, source_ns: int, value: Any) -> None:
        if self.times and source_ns < self.times[-1]:
            k = bisect.bisect_right(self.times, source_ns)
            self.times.insert(k, source_ns)
            self.values.insert(k, value)
        else:
            self.times.append(source_ns)
            self.values.append(value)

    def newer_than(self, source_ns: int) -> bool:
        """Tell whether a value published after ``source_ns`` has arrived."""
        return bool(self.times) and self.times[-1] > source_ns

    def take(self, source_ns: int, default: Any) -> Any:
        """Return the last value published before ``source_ns``; forget the older ones.

        Values passed over (published before it, never in force for a stamped message) are
        kept in :attr:`skipped`.
        """
        k = bisect.bisect_left(self.times, source_ns, lo=self._offset) - 1
        if k < self._offset:
            return default
        self.skipped.extend(self.values[self._offset:k])
        self._offset = k  # the value may hold for the next message too
        if self._offset > 4096:
            del self.times[:self._offset], self.values[:self._offset]
            self._offset = 0
            k = 0
        return self.values[k]


class _Monitor:
    """The demo's own node: joins detector outputs and ground truth by stamp.

    Every callback only stores; :meth:`resolve` pairs the unstamped values (decision,
    command number) with the stamped messages by source timestamp and joins the detector's
    samples with the ground truth by ``header.stamp``.
    """

    def __init__(self, context: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Int32

        self.node = Node('demo_monitor', context=context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        sub = self.node.create_subscription
        self.decision_sub = sub(Bool, f'{DETECTOR}/collision', self._on_decision, deep)
        self.tau_n_sub = sub(JointState, f'{DETECTOR}/null_space_torque', self._on_tau_n, deep)
        sub(Int32, f'{TRUTH}/command_number', self._on_command, deep)
        sub(WrenchStamped, f'{TRUTH}/ground_truth/manipulation_wrench', self._on_manipulation,
            deep)
        sub(WrenchStamped, f'{TRUTH}/ground_truth/collision_wrench', self._on_collision, deep)
        # Only counted (the mock waits for this subscriber too), so raw: nothing to decode.
        sub(JointState, JOINT_STATES, self._on_joint_state, 10, raw=True)
        sub(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.decisions = _Ordered()
        self.commands = _Ordered()
        self.tau_n: collections.deque[tuple[int, int, float, float]] = collections.deque()
        self.collision: collections.deque[tuple[int, int, float, float]] = collections.deque()
        self.manipulation: dict[int, float] = {}
        self.detections: dict[int, tuple[float, bool]] = {}
        self.truth: dict[int, tuple[int, float, float]] = {}
        self.first_sample: float | None = None
        self.diagnostics: dict[str, str] = {}
        self.lost = 0
        self._streaming = False

    def spin(self, duration: float) -> None:
        """Run callbacks for ``duration`` [s]."""
        end = time.monotonic() + duration
        while (left := end - time.monotonic()) > 0.0:
            self.executor.spin_once(timeout_sec=left)

    def detector_matched(self) -> bool:
        """Tell whether the detector's outputs reach the demo."""
        return (self.decision_sub.get_publisher_count() > 0
                and self.tau_n_sub.get_publisher_count() > 0)

    def _on_decision(self, msg: Any, info: Any) -> None:
        self.decisions.add(info['source_timestamp'], bool(msg.data))

    def _on_tau_n(self, msg: Any, info: Any) -> None:
        norm = math.sqrt(sum(v * v for v in msg.effort))
        self.tau_n.append((info['source_timestamp'], _stamp_ns(msg.header), norm,
                           time.monotonic()))

    def _on_command(self, msg: Any, info: Any) -> None:
        self.commands.add(info['source_timestamp'], int(msg.data))

    def _on_manipulation(self, msg: Any) -> None:
        self.manipulation[_stamp_ns(msg.header)] = _force(msg)

    def _on_collision(self, msg: Any, info: Any) -> None:
        self.collision.append((info['source_timestamp'], _stamp_ns(msg.header), _force(msg),
                               time.monotonic()))

    def _on_joint_state(self, data: bytes) -> None:
        if self.first_sample is None:
            self.first_sample = time.monotonic()

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name.startswith(f'{DETECTOR}:'):
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    @property
    def fail_safe_alarms(self) -> int:
        """Collision messages of the detector for no sample (stale input...) once streaming."""
        return sum(1 for v in self.decisions.skipped if v)

    def resolve(self, final: bool = False) -> Iterator[DemoRow]:
        """Yield the samples complete on both sides, in arrival order.

        A stamped message is resolved once a later unstamped value has arrived (so the one in
        force is known), after :data:`RESOLVE_DELAY`, or at the end (``final``).
        """
        now = time.monotonic()
        while self.tau_n:
            source, stamp, norm, arrived = self.tau_n[0]
            if not (final or self.decisions.newer_than(source)
                    or now - arrived > RESOLVE_DELAY):
                break
            self.tau_n.popleft()
            decision = bool(self.decisions.take(source, False))
            if not self._streaming:  # fail-safe messages before the stream are expected
                self._streaming = True
                self.decisions.skipped.clear()
            if stamp in self.truth:
                yield self._row(stamp, (norm, decision), self.truth.pop(stamp))
            else:
                self.detections[stamp] = (norm, decision)
        while self.collision:
            source, stamp, force, arrived = self.collision[0]
            waited = now - arrived > RESOLVE_DELAY
            if not (final or waited or (self.commands.newer_than(source)
                                        and stamp in self.manipulation)):
                break
            self.collision.popleft()
            truth = (int(self.commands.take(source, 0)), force,
                     self.manipulation.pop(stamp, 0.0))
            if stamp in self.detections:
                yield self._row(stamp, self.detections.pop(stamp), truth)
            else:
                self.truth[stamp] = truth
        self._prune(now, final)

    def _row(self, stamp: int, detection: tuple[float, bool],
             truth: tuple[int, float, float]) -> DemoRow:
        norm, decision = detection
        command, force, manip = truth
        return DemoRow(stamp, command, norm, decision, force > 0.0, force, manip)

    def _prune(self, now: float, final: bool) -> None:
        """Forget halves whose other half never came (counted as lost)."""
        newest = max(max(self.detections, default=0), max(self.truth, default=0))
        horizon = newest - round(PRUNE_AFTER * 1e9)
        for table in (self.detections, self.truth):
            if len(table) > 64 or final:
                old = [k for k in table if final or k < horizon]
                for k in old:
                    del table[k]
                self.lost += len(old)
        if len(self.manipulation) > 1024:
            for k in [k for k in self.manipulation if k < horizon]:
                del self.manipulation[k]

    def close(self) -> None:
        """Stop the executor and destroy the node."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def _state_line(row: DemoRow, t: float, threshold: float) -> str:
    verdict = 'ok'
    if row.collision:
        verdict = 'COLLISION' if row.norm > threshold else 'fail-safe'
    if row.truth_collision:
        truth = f'collision {row.collision_force:5.1f} N'
    elif row.manipulation_force > 0.0:
        truth = f'manipulation {row.manipulation_force:5.1f} N'
    else:
        truth = 'free'
    return (f'{t:8.2f} s  No.{row.command}  ||tau_n|| {row.norm:6.2f} N·m  threshold '
            f'{threshold:5.2f}  {verdict:<9}  truth: {truth}')


def _float(values: dict[str, str], key: str) -> float | None:
    try:
        value = float(values[key])
    except (KeyError, ValueError):
        return None
    return value if math.isfinite(value) else None


def run_demo(*, duration: float | None = None, scenario: str = 'paper_u_cycle',
             rate_hz: float | None = None, seed: int = 0, params: str | None = None,
             threshold: float | str | None = None, log_dir: str | None = None,
             live: TextIO = sys.stdout) -> dict[str, Any]:
    """Run the mock and the detector as processes, watch them, return the summary.

    Args:
        duration: how long to run [s]; None: one cycle of the scenario.
        scenario: the mock's scenario.
        rate_hz: the mock's rate [Hz]; None: the scenario's.
        seed: the mock's noise seed.
        params: detector parameters file (None: the shipped ones, see
            :func:`detector_setup`).
        threshold: the threshold [N·m], ``'auto'`` or None (see :func:`detector_setup`).
        log_dir: keep the children's logs and the detector's parameters file there (None: a
            temporary directory, removed at the end).
        live: where the live lines go.

    Returns:
        The summary (see :func:`summarize`) with ``scenario``, ``duration_s``, ``rate_hz``,
        ``domain_id``, ``config_source``, ``threshold_note``, ``processing_p50_us``,
        ``processing_p99_us`` (the detector's diagnostics), ``fail_safe_alarms`` (collision
        messages the detector sent for no sample: stale or invalid input),
        ``samples_unmatched`` (detector or ground-truth halves whose other half never came),
        ``interrupted``.

    Raises:
        InvalidValue: a bad duration, rate or seed.
        ConfigError: bad detector parameters, or a child that fails to start (with its last
            output lines).
    """
    from ..sim import Simulator

    if duration is not None and not (math.isfinite(duration) and duration > 0.0):
        raise InvalidValue('--duration', duration, 'a positive time [s]')
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InvalidValue('--seed', seed, 'a non-negative integer')
    sim = Simulator(scenario, seed=seed, rate_hz=rate_hz)
    rate = sim.rate_hz
    if duration is None:
        duration = sim.cycle_samples / rate
    expected = max(1, round(duration * rate))

    def say(text: str) -> None:
        print(text, file=live, flush=True)

    say(f'demo: scenario {sim.scenario.name} at {rate:g} Hz for {duration:.2f} s; preparing '
        f'the detector parameters')
    setup = detector_setup(params, threshold=threshold, scenario=scenario, rate_hz=rate,
                           seed=seed)
    cfg = setup.config
    with DomainLease() as lease, _work_dir(log_dir) as tmp:
        domain = lease.domain_id
        env = ros_environment(domain)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.setdefault('RMW_IMPLEMENTATION', env['RMW_IMPLEMENTATION'])
        params_file = write_ros_params(cfg, Path(tmp) / 'detector.yaml')
        say(f'demo: ROS domain {domain} (DDS on loopback only)')
        say(f'demo: detector parameters {setup.source}; threshold {cfg.threshold:.3f} N·m '
            f'({setup.threshold_note})')

        import rclpy
        from rclpy.context import Context

        context = Context()
        rclpy.init(context=context, domain_id=domain)
        monitor = _Monitor(context)
        children: list[Child] = []
        rows: list[DemoRow] = []
        interrupted = True
        try:
            with _StopOnSignal() as stop:
                detector = Child('detector', [
                    *console_command('detector', 'nullspace_collision.nodes.detector_node'),
                    '--ros-args', '--params-file', str(params_file),
                    '-r', f'joint_states:={JOINT_STATES}'], env, Path(tmp) / 'detector.log')
                children.append(detector)
                deadline = time.monotonic() + STARTUP_TIMEOUT
                while not stop.requested and not monitor.detector_matched():
                    _check_alive(children)
                    if time.monotonic() > deadline:
                        raise ConfigError(f'detector: not up after {STARTUP_TIMEOUT:g} s:\n'
                                          f'{detector.tail()}')
                    monitor.spin(0.05)
                if not stop.requested:
                    mock = Child('mock_xarm', [
                        *console_command('mock_xarm',
                                         'nullspace_collision.nodes.mock_xarm_node'),
                        '--ros-args', '-r', f'__ns:={MOCK_NAMESPACE}',
                        '-p', f'scenario:={scenario}', '-p', f'rate_hz:={rate!r}',
                        '-p', f'seed:={seed}', '-p', 'loop:=true',
                        '-p', 'wait_for_subscribers:=2'],
                        env, Path(tmp) / 'mock_xarm.log')
                    children.append(mock)
                    say(f'demo: started detector (pid {detector.process.pid}) and mock_xarm '
                        f'(pid {mock.process.pid}); waiting for the first sample')
                    rows, interrupted = _watch(monitor, stop, children, expected, rate,
                                               duration, cfg.threshold, say)
                for child in reversed(children):
                    child.stop()
        finally:
            for child in reversed(children):
                child.stop()
            diagnostics = dict(monitor.diagnostics)
            fail_safe, lost = monitor.fail_safe_alarms, monitor.lost
            monitor.close()
            context.try_shutdown()
    summary = summarize(rows, rate_hz=rate, threshold=cfg.threshold,
                        debounce_samples=cfg.debounce_samples, latch=cfg.latch,
                        expected=expected)
    summary.update({
        'scenario': sim.scenario.name, 'duration_s': round(duration, 3), 'rate_hz': rate,
        'seed': seed, 'domain_id': domain, 'config_source': setup.source,
        'threshold_note': setup.threshold_note,
        'processing_p50_us': _float(diagnostics, 'processing p50 [us]'),
        'processing_p99_us': _float(diagnostics, 'processing p99 [us]'),
        'fail_safe_alarms': fail_safe, 'samples_unmatched': lost,
        'interrupted': interrupted,
    })
    return summary


class _StopOnSignal:
    """While active, SIGINT and SIGTERM ask the demo to stop instead of killing it."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested: int | None = None
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        self.requested = signum

    def __enter__(self) -> _StopOnSignal:
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def _work_dir(path: str | None) -> Iterator[Path]:
    """Yield ``path`` (created), or a temporary directory removed afterwards."""
    if path is not None:
        folder = Path(path)
        folder.mkdir(parents=True, exist_ok=True)
        yield folder
        return
    with tempfile.TemporaryDirectory(prefix='ns-demo-') as tmp:
        yield Path(tmp)


def _check_alive(children: Sequence[Child]) -> None:
    for child in children:
        if not child.alive:
            code = child.process.returncode
            raise ConfigError(f'{child.name} exited with code {code}:\n{child.tail()}')


def _watch(monitor: _Monitor, stop: _StopOnSignal, children: Sequence[Child], expected: int,
           rate: float, duration: float, threshold: float,
           say: Any) -> tuple[list[DemoRow], bool]:
    """Collect rows until ``expected`` samples are in, the stream stalls, or shutdown."""
    period_ns = round(1e9 / rate)
    rows: list[DemoRow] = []
    first: int | None = None
    state: list[Any] = [None]  # the last state printed
    deadline = time.monotonic() + STARTUP_TIMEOUT
    interrupted = True
    while not stop.requested:
        monitor.spin(0.02)
        _check_alive(children)
        now = time.monotonic()
        if monitor.first_sample is None:
            if now > deadline:
                raise ConfigError(f'no joint_states from the mock after {STARTUP_TIMEOUT:g} '
                                  f's:\n{children[-1].tail()}')
            continue
        first = _take(monitor.resolve(), rows, first, expected, period_ns, threshold, say,
                      state)
        last = rows[-1].stamp_ns if rows else None
        if first is not None and last is not None and last >= first + (expected - 1) * period_ns:
            interrupted = False
            break
        if now > monitor.first_sample + duration + STALL_GRACE:
            say(f'demo: the stream stalled: {len(rows)} of {expected} samples seen')
            interrupted = False
            break
    _take(monitor.resolve(final=True), rows, first, expected, period_ns, threshold, say,
          state)
    return rows, interrupted


def _take(new: Iterator[DemoRow], rows: list[DemoRow], first: int | None, expected: int,
          period_ns: int, threshold: float, say: Any, state: list[Any]) -> int | None:
    """Append the new rows within the run, printing a line per change of state."""
    for row in new:
        if first is None:
            first = row.stamp_ns
        if not first <= row.stamp_ns < first + expected * period_ns:
            continue
        rows.append(row)
        key = (row.command, row.collision, row.truth_collision, row.manipulation_force > 0.0)
        if key != state[0]:
            state[0] = key
            say(_state_line(row, (row.stamp_ns - first) * 1e-9, threshold))
    return first


# -- the command ----------------------------------------------------------------------------------
def command(args: argparse.Namespace) -> int:
    """Run ``demo`` from parsed arguments; return the exit code (130 when interrupted)."""
    live = sys.stderr if args.json else sys.stdout
    threshold = args.threshold if args.threshold in (None, 'auto') else \
        _threshold(args.threshold)
    summary = run_demo(duration=args.duration, scenario=args.scenario, rate_hz=args.rate,
                       seed=args.seed, params=args.params, threshold=threshold,
                       log_dir=args.log_dir, live=live)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary), flush=True)
    return 130 if summary['interrupted'] else 0


def _threshold(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise InvalidValue('--threshold', repr(text), "'auto' or a positive torque [N·m]")
    return value


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``demo`` parser to ``subparsers``."""
    parser = subparsers.add_parser(
        'demo', help='the mock xArm 6 and the detector, live over DDS (loopback)',
        description='Start the mock xArm 6 and the detector as separate processes on a ROS '
                    'domain of their own (DDS on loopback), print one line per change of state '
                    'and a summary: collisions detected / applied, false alarms, detection '
                    'delays.')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='run length [s] (default: one cycle of the scenario)')
    parser.add_argument('--scenario', default='paper_u_cycle', metavar='NAME',
                        help='the mock\'s scenario (default paper_u_cycle)')
    parser.add_argument('--rate', type=float, default=None, metavar='HZ',
                        help='the mock\'s rate [Hz] (default: the scenario\'s, 100)')
    parser.add_argument('--seed', type=int, default=0, help='the mock\'s noise seed (default 0)')
    parser.add_argument('--params', default=None, metavar='FILE',
                        help='detector parameters file (default: config/xarm6_detector.yaml '
                             'with the identified compensation of the mock)')
    parser.add_argument('--threshold', default=None, metavar='auto|N·m',
                        help='override the threshold; auto: the paper\'s rule on a simulated '
                             'collision-free run (the default when the file sets none)')
    parser.add_argument('--log-dir', default=None, metavar='DIR',
                        help='keep the logs of the mock and the detector (and the detector\'s '
                             'parameters file) in DIR')
    parser.add_argument('--json', action='store_true',
                        help='print the summary as JSON on stdout (live lines on stderr)')
    parser.set_defaults(func=command)
    return parser
