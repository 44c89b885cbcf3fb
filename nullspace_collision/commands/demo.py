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

The demo itself subscribes to the mock's joint states and ground truth and to the detector's
stamped outputs, and joins them per sample by ``header.stamp``
(:class:`~nullspace_collision.live_recording.LiveRecorder`): the decision comes from
``~/collision_stamped``, which carries the input's stamp and tells the detector's fail-safe
apart, so its fail-safe messages for stale input between samples are counted apart
(``fail_safe_alarms``) and the decisions it took for a sample while the input was stale too
(``fail_safe_samples``), neither taken for detections. It prints one line per change of state
(time, command No., ``||tau_n||``, threshold, COLLISION/ok, ground truth) and at the end the
report of :func:`nullspace_collision.analysis.analyze` over what it received (the same
findings and the same text and JSON as ``nullspace-collision analyze`` on a bag, see
:mod:`nullspace_collision.report`): detection events, the collisions applied and detected
with their delays (ms and samples), false alarms, the flags raised in manipulation phases,
and the detector's own processing time from its diagnostics. ``--json`` prints the summary as
one JSON object on stdout (the live lines then go to stderr).

It stops after ``--duration`` (default: one full cycle of the scenario) or on Ctrl-C /
SIGTERM, and always stops its children: SIGINT, then SIGTERM, then SIGKILL, each with a
bounded wait (on Linux they also get SIGTERM if the demo itself dies). Exit code 0, 130 when
interrupted (the summary of what was seen is still printed), 2 on an error (one line).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator, Sequence
import contextlib
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Any, TextIO

from .. import report
from ..analysis import analyze
from ..config import build_model, build_pipeline
from ..detector_setup import DetectorSetup, detector_setup, write_ros_params
from ..exceptions import ConfigError, InvalidValue
from ..live_recording import LiveRecorder, LiveSample, live_inputs
from ..supervisor import Child, DomainLease, StopOnSignal, console_command, ros_environment
from ..values import is_number

__all__ = [
    'add_arguments',
    'command',
    'format_summary',
    'run_demo',
    'summarize',
]

#: Namespace of the mock (like xarm_ros2's ``hw_ns``).
MOCK_NAMESPACE = '/xarm'
JOINT_STATES = f'{MOCK_NAMESPACE}/joint_states'
TRUTH = f'{MOCK_NAMESPACE}/mock_xarm'
DETECTOR = '/detector'
#: The ground truth the demo joins, by key of :class:`~nullspace_collision.analysis.
#: GroundTruth` (the collision is the collision wrench's force, by stamp).
TRUTH_TOPICS = {
    'collision': f'{TRUTH}/ground_truth/collision_wrench',
    'collision_wrench': f'{TRUTH}/ground_truth/collision_wrench',
    'manipulation_wrench': f'{TRUTH}/ground_truth/manipulation_wrench',
    'command': f'{TRUTH}/command_number',
}
#: Bounded waits [s].
STARTUP_TIMEOUT = 60.0
STALL_GRACE = 10.0

Say = Callable[[str], None]


# -- the live monitor -----------------------------------------------------------------------------
def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _wrench(msg: Any) -> tuple[float, ...]:
    f, m = msg.wrench.force, msg.wrench.torque
    return (f.x, f.y, f.z, m.x, m.y, m.z)


class _Monitor:
    """The demo's own node: every callback hands its message to a :class:`LiveRecorder`."""

    def __init__(self, context: Any, recorder: LiveRecorder) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Int32

        from ..nodes.processing import FAIL_SAFE_NO_SAMPLE

        self.recorder = recorder
        self.node = Node('demo_monitor', context=context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        sub = self.node.create_subscription
        self.detector_subs = [
            sub(DiagnosticArray, f'{DETECTOR}/collision_stamped', self._on_decision, deep),
            sub(JointState, f'{DETECTOR}/null_space_torque',
                lambda m: self._on_torque('tau_n', m), deep),
            sub(JointState, f'{DETECTOR}/external_torque',
                lambda m: self._on_torque('tau_ext', m), deep),
        ]
        sub(JointState, JOINT_STATES, self._on_joint_state, deep)
        sub(Int32, TRUTH_TOPICS['command'], self._on_command, deep)
        for kind in ('collision_wrench', 'manipulation_wrench'):
            sub(WrenchStamped, TRUTH_TOPICS[kind],
                lambda m, kind=kind: recorder.add_wrench(kind, _stamp_ns(m.header), _wrench(m)),
                deep)
        sub(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.first_sample: float | None = None
        self.diagnostics: dict[str, str] = {}
        self._ok, self._stale = DiagnosticStatus.OK, DiagnosticStatus.STALE
        self._no_sample = FAIL_SAFE_NO_SAMPLE

    def spin(self, duration: float) -> None:
        """Run callbacks for ``duration`` [s]."""
        end = time.monotonic() + duration
        while (left := end - time.monotonic()) > 0.0:
            self.executor.spin_once(timeout_sec=left)

    def detector_matched(self) -> bool:
        """Tell whether the detector's outputs reach the demo."""
        return all(s.get_publisher_count() > 0 for s in self.detector_subs)

    def _on_decision(self, msg: Any) -> None:
        status = msg.status[0]
        if status.message == self._no_sample:
            self.recorder.add_fail_safe()
            return
        self.recorder.add_decision(_stamp_ns(msg.header), status.level != self._ok,
                                   status.level == self._stale)

    def _on_torque(self, kind: str, msg: Any) -> None:
        self.recorder.add_torque(kind, _stamp_ns(msg.header), msg.name, msg.effort)

    def _on_joint_state(self, msg: Any, info: Any) -> None:
        if self.first_sample is None:
            self.first_sample = time.monotonic()
        self.recorder.add_joint_state(_stamp_ns(msg.header), int(info['received_timestamp']),
                                      msg.name, msg.position, msg.velocity, msg.effort)

    def _on_command(self, msg: Any, info: Any) -> None:
        self.recorder.add_command(int(info['received_timestamp']), int(msg.data))

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name.startswith(f'{DETECTOR}:'):
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    def close(self) -> None:
        """Stop the executor and destroy the node."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def _norm(values: Sequence[float]) -> float:
    return math.sqrt(sum(v * v for v in values))


def _force(wrench: Sequence[float]) -> float:
    return _norm(wrench[:3])


def _state_key(sample: LiveSample) -> tuple[Any, ...]:
    return (sample.command, sample.decision, sample.fail_safe,
            _force(sample.collision_wrench) > 0.0, _force(sample.manipulation_wrench) > 0.0)


def _state_line(sample: LiveSample, t: float, threshold: float) -> str:
    verdict = 'ok'
    if sample.decision:
        verdict = 'fail-safe' if sample.fail_safe else 'COLLISION'
    collision, manipulation = _force(sample.collision_wrench), _force(
        sample.manipulation_wrench)
    if collision > 0.0:
        truth = f'collision {collision:5.1f} N'
    elif manipulation > 0.0:
        truth = f'manipulation {manipulation:5.1f} N'
    else:
        truth = 'free'
    return (f'{t:8.2f} s  No.{sample.command}  ||tau_n|| {_norm(sample.tau_n):6.2f} N·m  '
            f'threshold {threshold:5.2f}  {verdict:<9}  truth: {truth}')


def _float(values: dict[str, str], key: str) -> float | None:
    try:
        value = float(values[key])
    except (KeyError, ValueError):
        return None
    return value if math.isfinite(value) else None


# -- the run --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Plan:
    """What the demo runs: the scenario, its rate, how long, and the detector's setup."""

    scenario: str
    name: str
    rate: float
    seed: int
    duration: float
    expected: int
    setup: DetectorSetup


@dataclass
class _Seen:
    """What a run received: the joined samples and the rest the summary needs."""

    samples: list[LiveSample]
    recorder: LiveRecorder
    diagnostics: dict[str, str]
    domain: int
    interrupted: bool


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
        The summary, see :func:`summarize`.

    Raises:
        InvalidValue: a bad duration, rate or seed.
        ConfigError: bad detector parameters, or a child that fails to start (with its last
            output lines).
    """
    def say(text: str) -> None:
        print(text, file=live, flush=True)

    plan = _plan(duration, scenario, rate_hz, seed, params, threshold, say)
    seen = _run(plan, log_dir, say)
    return summarize(seen.samples, plan.setup, expected=plan.expected,
                     fail_safe_alarms=_fail_safe_alarms(seen), lost=_unmatched(seen, plan),
                     diagnostics=seen.diagnostics, interrupted=seen.interrupted,
                     run={'scenario': plan.name, 'seed': plan.seed, 'domain_id': seen.domain})


def _plan(duration: float | None, scenario: str, rate_hz: float | None, seed: int,
          params: str | None, threshold: float | str | None, say: Say) -> _Plan:
    """Check the arguments, load the scenario and choose the detector's parameters."""
    from ..sim import Simulator

    if duration is not None and not (is_number(duration) and math.isfinite(duration)
                                     and duration > 0.0):
        raise InvalidValue('--duration', duration, 'a positive time [s]')
    if not is_number(seed, integer=True) or seed < 0:
        raise InvalidValue('--seed', seed, 'a non-negative integer')
    sim = Simulator(scenario, seed=seed, rate_hz=rate_hz)
    rate = sim.rate_hz
    if duration is None:
        duration = sim.cycle_samples / rate
    say(f'demo: scenario {sim.scenario.name} at {rate:g} Hz for {duration:.2f} s; preparing '
        f'the detector parameters')
    setup = detector_setup(params, threshold=threshold, scenario=scenario, rate_hz=rate,
                           seed=seed)
    return _Plan(scenario, sim.scenario.name, rate, seed, duration,
                 max(1, round(duration * rate)), setup)


def _run(plan: _Plan, log_dir: str | None, say: Say) -> _Seen:
    """Start the children on a domain of the demo's own, watch them, always stop them."""
    import rclpy
    from rclpy.context import Context

    cfg = plan.setup.config
    recorder = LiveRecorder(build_model(cfg).joint_names)
    with DomainLease() as lease, _work_dir(log_dir) as tmp:
        domain = lease.domain_id
        env = ros_environment(domain)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.setdefault('RMW_IMPLEMENTATION', env['RMW_IMPLEMENTATION'])
        params_file = write_ros_params(cfg, Path(tmp) / 'detector.yaml')
        say(f'demo: ROS domain {domain} (DDS on loopback only)')
        say(f'demo: detector parameters {plan.setup.source}; threshold {cfg.threshold:.3f} '
            f'N·m ({plan.setup.threshold_note})')
        context = Context()
        rclpy.init(context=context, domain_id=domain)
        monitor = _Monitor(context, recorder)
        children: list[Child] = []
        samples: list[LiveSample] = []
        interrupted = True
        try:
            with StopOnSignal() as stop:
                children.append(_start_detector(params_file, env, Path(tmp)))
                if _wait_for_detector(monitor, stop, children):
                    children.append(_start_mock(plan, env, Path(tmp)))
                    say(f'demo: started detector (pid {children[0].process.pid}) and '
                        f'mock_xarm (pid {children[1].process.pid}); waiting for the first '
                        f'sample')
                    samples, interrupted = _watch(monitor, stop, children, plan, say)
                for child in reversed(children):
                    child.stop()
        finally:
            for child in reversed(children):
                child.stop()
            diagnostics = dict(monitor.diagnostics)
            monitor.close()
            context.try_shutdown()
    return _Seen(samples, recorder, diagnostics, domain, interrupted)


def _start_detector(params_file: Path, env: dict[str, str], tmp: Path) -> Child:
    return Child('detector', [
        *console_command('detector', 'nullspace_collision.nodes.detector_node'),
        '--ros-args', '--params-file', str(params_file),
        '-r', f'joint_states:={JOINT_STATES}'], env, tmp / 'detector.log')


def _start_mock(plan: _Plan, env: dict[str, str], tmp: Path) -> Child:
    return Child('mock_xarm', [
        *console_command('mock_xarm', 'nullspace_collision.nodes.mock_xarm_node'),
        '--ros-args', '-r', f'__ns:={MOCK_NAMESPACE}',
        '-p', f'scenario:={plan.scenario}', '-p', f'rate_hz:={plan.rate!r}',
        '-p', f'seed:={plan.seed}', '-p', 'loop:=true', '-p', 'wait_for_subscribers:=2'],
        env, tmp / 'mock_xarm.log')


def _wait_for_detector(monitor: _Monitor, stop: StopOnSignal,
                       children: Sequence[Child]) -> bool:
    """Wait until the detector's outputs reach the demo; False if asked to stop first."""
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while not stop.requested and not monitor.detector_matched():
        _check_alive(children)
        if time.monotonic() > deadline:
            raise ConfigError(f'detector: not up after {STARTUP_TIMEOUT:g} s:\n'
                              f'{children[0].tail()}')
        monitor.spin(0.05)
    return not stop.requested


def _unmatched(seen: _Seen, plan: _Plan) -> int:
    """Samples of the run (from its first, ``expected`` periods) not received on every topic.

    Without a first sample, every one dropped; after the run, the mock's next samples still
    in flight when the demo stopped are not counted.
    """
    if not seen.samples:
        return seen.recorder.lost
    first = min(s.stamp_ns for s in seen.samples)
    end = first + plan.expected * round(1e9 / plan.rate)
    return sum(1 for stamp in seen.recorder.unmatched if first <= stamp < end)


def _fail_safe_alarms(seen: _Seen) -> int:
    """Fail-safe messages for no sample between the run's first and last sample."""
    if not seen.samples:
        return 0
    stamps = [s.stamp_ns for s in seen.samples]
    return seen.recorder.fail_safe_between(min(stamps), max(stamps))


def summarize(samples: Sequence[LiveSample], setup: DetectorSetup, *, expected: int,
              fail_safe_alarms: int = 0, lost: int = 0,
              diagnostics: dict[str, str] | None = None, interrupted: bool = False,
              run: dict[str, Any] | None = None) -> dict[str, Any]:
    """Return the demo's summary: :func:`nullspace_collision.report.summarize` of the live run.

    The samples go through :func:`~nullspace_collision.live_recording.live_inputs` and
    :func:`~nullspace_collision.analysis.analyze`, as a bag through ``analyze``; the
    detector's fail-safe decisions are left out of the findings and counted apart.

    Args:
        samples: the joined samples of the run, in time order.
        setup: the detector's parameters.
        expected: samples the run should have had.
        fail_safe_alarms: fail-safe messages for no sample during the run.
        lost: samples with a part that never came.
        diagnostics: the detector's last diagnostic key/values.
        interrupted: the run was stopped before its end.
        run: more keys to put first (``scenario``, ``seed``, ``domain_id``).

    Returns:
        ``run``'s keys, ``samples_expected``, ``samples_unmatched``, ``fail_safe_samples``,
        ``fail_safe_alarms``, ``processing_p50_us``, ``processing_p99_us`` (the detector's
        diagnostics), ``interrupted``, and the report's keys (``samples``, ``detector``,
        ``events``, ``collisions``, ``detected``, ``missed``, ``false_alarms``,
        ``manipulations``, ``collision_free``, ...; ``degraded_samples`` is None: the live
        outputs do not say).
    """
    diagnostics = diagnostics or {}
    samples = sorted(samples, key=lambda s: s.stamp_ns)
    out: dict[str, Any] = {
        **(run or {}), 'samples_expected': expected, 'samples_unmatched': lost,
        'fail_safe_samples': sum(1 for s in samples if s.fail_safe),
        'fail_safe_alarms': fail_safe_alarms,
        'processing_p50_us': _float(diagnostics, 'processing p50 [us]'),
        'processing_p99_us': _float(diagnostics, 'processing p99 [us]'),
        'interrupted': interrupted,
    }
    if not samples:
        return {**out, 'samples': 0}
    cfg = setup.config
    recording, result = live_inputs(
        samples, source=f'live {JOINT_STATES}', topic=JOINT_STATES,
        joint_names=build_model(cfg).joint_names, threshold=cfg.threshold,
        truth_topics=TRUTH_TOPICS)
    found = analyze(recording, result, debounce_samples=cfg.debounce_samples,
                    threshold=cfg.threshold, pipeline=build_pipeline(cfg))
    return {**out, **report.summarize(recording, found, setup), 'degraded_samples': None}


def format_summary(summary: dict[str, Any]) -> str:
    """Return the demo's summary as text for a terminal: the run, then the report."""
    lines = ['', f"demo {summary.get('scenario', '')}, ROS domain {summary.get('domain_id')}"]
    unmatched = summary['samples_unmatched']
    lines.append(f"samples     {summary['samples']} of {summary['samples_expected']} sent"
                 + (f', {unmatched} not matched on every topic' if unmatched else ''))
    if summary['samples']:
        lines += report.format_findings(summary)
    if summary['fail_safe_alarms'] or summary['fail_safe_samples']:
        lines.append(f"fail-safe   {summary['fail_safe_samples']} sample(s) flagged and "
                     f"{summary['fail_safe_alarms']} message(s) between samples for stale "
                     f"input (the detector's watchdog, not detections)")
    p50, p99 = summary['processing_p50_us'], summary['processing_p99_us']
    if p50 is not None:
        lines.append(f'processing  detector per message: p50 {p50:.0f} us, p99 {p99:.0f} us '
                     f'(its diagnostics)')
    if summary['interrupted']:
        lines.append('(interrupted before the end)')
    return '\n'.join(lines)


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


def _watch(monitor: _Monitor, stop: StopOnSignal, children: Sequence[Child], plan: _Plan,
           say: Say) -> tuple[list[LiveSample], bool]:
    """Collect samples until ``expected`` are in, the stream stalls, or shutdown."""
    window = _Window(plan, say)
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
        window.take(monitor.recorder.complete())
        if window.full:
            interrupted = False
            break
        if now > monitor.first_sample + plan.duration + STALL_GRACE:
            say(f'demo: the stream stalled: {len(window.samples)} of {plan.expected} samples '
                f'seen')
            interrupted = False
            break
    window.take(monitor.recorder.complete(final=True))
    return window.samples, interrupted


class _Window:
    """The run's samples: ``expected`` from the first, a live line per change of state."""

    def __init__(self, plan: _Plan, say: Say) -> None:
        self.samples: list[LiveSample] = []
        self._period_ns = round(1e9 / plan.rate)
        self._expected = plan.expected
        self._threshold = plan.setup.config.threshold
        self._say = say
        self._first: int | None = None
        self._state: tuple[Any, ...] | None = None

    @property
    def full(self) -> bool:
        """Whether the last sample of the run is in."""
        return bool(self.samples) and self._first is not None and (
            self.samples[-1].stamp_ns >= self._first + (self._expected - 1) * self._period_ns)

    def take(self, new: Iterator[LiveSample]) -> None:
        """Keep the new samples within the run, printing a line per change of state."""
        for sample in new:
            if self._first is None:
                self._first = sample.stamp_ns
            if not (self._first <= sample.stamp_ns
                    < self._first + self._expected * self._period_ns):
                continue
            self.samples.append(sample)
            key = _state_key(sample)
            if key != self._state:
                self._state = key
                self._say(_state_line(sample, (sample.stamp_ns - self._first) * 1e-9,
                                      self._threshold))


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


#: One line for ``nullspace-collision --help``.
HELP = 'the mock xArm 6 and the detector, live over DDS (loopback)'

#: The text above the options in ``nullspace-collision demo --help``.
DESCRIPTION = """\
Start the mock xArm 6 and the detector as separate processes on a ROS domain of their own (DDS
on loopback), print one line per change of state and the report of analyze over what was
received: collisions detected / applied, detection delays, false alarms, flags during
manipulation.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``demo`` options to its parser."""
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
