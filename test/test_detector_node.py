# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nodes/detector_node.py: the real ``detector`` process over DDS on loopback.

Each test starts the node as a subprocess on the test's own ROS domain and talks to it from
a probe node on a private rclpy Context: JointStates in, the four output topics,
/diagnostics, the reset service and the parameter services out.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
import os
import signal
import subprocess
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, WrenchStamped
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

from nullspace_collision.config import DetectorConfig, build_pipeline
from nullspace_collision.nodes.conversions import joint_state, stamp_to_ns
from nullspace_collision.nodes.processing import FAIL_SAFE_NO_SAMPLE

ARM = tuple(f'joint{i}' for i in range(1, 7))
#: Names as a driver with a gripper might send them: shuffled, with an extra joint.
SENT = ('joint3', 'gripper', 'joint1', 'joint6', 'joint2', 'joint5', 'joint4')
DEADLINE = 20.0
MODULE = 'nullspace_collision.nodes.detector_node'
OK, ERROR, STALE = DiagnosticStatus.OK, DiagnosticStatus.ERROR, DiagnosticStatus.STALE


def node_command(*params: str) -> list[str]:
    """Return the command line of the detector with ``-p`` parameters."""
    cmd = [sys.executable, '-m', MODULE, '--ros-args']
    for p in params:
        cmd += ['-p', p]
    return cmd


@dataclass
class Probe:
    """The test's side: a JointState publisher and subscribers to every detector output."""

    context: Context
    collision: list[bool] = field(default_factory=list)
    norm: list[float] = field(default_factory=list)
    tau_n: list[JointState] = field(default_factory=list)
    tau_ext: list[JointState] = field(default_factory=list)
    stamped: list[DiagnosticArray] = field(default_factory=list)
    diagnostics: list[Any] = field(default_factory=list)

    def __post_init__(self) -> None:
        import rclpy

        self.node = rclpy.create_node('probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.node.create_publisher(JointState, 'joint_states', reliable)
        n = self.node
        self.subs = [
            n.create_subscription(Bool, '/detector/collision',
                                  lambda m: self.collision.append(m.data), reliable),
            n.create_subscription(Float64, '/detector/null_space_torque_norm',
                                  lambda m: self.norm.append(m.data), reliable),
            n.create_subscription(JointState, '/detector/null_space_torque',
                                  self.tau_n.append, reliable),
            n.create_subscription(JointState, '/detector/external_torque',
                                  self.tau_ext.append, reliable),
            n.create_subscription(DiagnosticArray, '/detector/collision_stamped',
                                  self.stamped.append, reliable),
            n.create_subscription(DiagnosticArray, '/diagnostics',
                                  lambda m: self.diagnostics.extend(
                                      s for s in m.status if 'detector' in s.name), reliable),
        ]

    def spin_until(self, done: Callable[[], bool], what: str,
                   timeout: float = DEADLINE) -> None:
        """Spin until ``done()`` or fail after ``timeout`` seconds, saying what was awaited."""
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                recent = [(s.level, s.message) for s in self.diagnostics[-3:]]
                raise AssertionError(f'timed out waiting for {what}; last diagnostics: '
                                     f'{recent}')
            self.executor.spin_once(timeout_sec=0.02)

    def connect(self) -> None:
        """Wait for discovery of the detector's subscription and outputs, both ways.

        The probe's view (publisher and subscription counts) can be ahead of the detector's;
        a first /diagnostics message (1 Hz) shows the detector's writers reach the probe too.
        """
        self.spin_until(lambda: self.pub.get_subscription_count() > 0
                        and all(s.get_publisher_count() > 0 for s in self.subs)
                        and bool(self.diagnostics), 'discovery of the detector')

    def send(self, msg: JointState) -> None:
        """Publish ``msg`` and wait for its tau_n (best-effort input: resend if lost)."""
        count = len(self.tau_n)
        flags = len(self.collision)
        for _ in range(5):
            self.pub.publish(msg)
            try:
                self.spin_until(lambda: len(self.tau_n) > count, 'the outputs', timeout=2.0)
                self.spin_until(lambda: min(len(self.norm), len(self.tau_ext)) >= len(self.tau_n)
                                and len(self.collision) > flags, 'the outputs', 2.0)
                return
            except AssertionError:
                continue
        raise AssertionError('the detector never answered a JointState')

    def send_invalid(self, msg: JointState, text: str) -> Any:
        """Publish a bad ``msg`` until an ERROR diagnostic containing ``text`` arrives."""
        start = len(self.diagnostics)
        for _ in range(5):
            self.pub.publish(msg)
            try:
                self.spin_until(lambda: any(s.level == ERROR and text in s.message
                                            for s in self.diagnostics[start:]),
                                f'an ERROR diagnostic about {text!r}', timeout=2.0)
                break
            except AssertionError:
                continue
        return next(s for s in self.diagnostics[start:] if s.level == ERROR and text in s.message)

    def call(self, srv_type: Any, name: str, request: Any) -> Any:
        """Call a service of the detector and return the response."""
        client = self.node.create_client(srv_type, name)
        self.spin_until(client.service_is_ready, f'service {name}')
        future = client.call_async(request)
        self.spin_until(future.done, f'the response of {name}')
        self.node.destroy_client(client)
        return future.result()

    def set_parameters(self, **values: Any) -> list[Any]:
        """Set detector parameters through /detector/set_parameters; return the results."""
        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg()
                              for k, v in values.items()]
        return list(self.call(SetParameters, '/detector/set_parameters', request).results)

    def get_parameter(self, name: str) -> Any:
        """Return a detector parameter's value through /detector/get_parameters."""
        response = self.call(GetParameters, '/detector/get_parameters',
                             GetParameters.Request(names=[name]))
        msg = ParameterMsg(name=name, value=response.values[0])
        return Parameter.from_parameter_msg(msg).value


def values(status: Any) -> dict[str, str]:
    """Return a DiagnosticStatus's key/values."""
    return {kv.key: kv.value for kv in status.values}


@pytest.fixture
def start(ros_context: Context) -> Iterator[Callable[..., tuple[Probe, subprocess.Popen]]]:
    """Return a function that starts the detector with parameters and connects a probe."""
    procs: list[subprocess.Popen] = []
    probes: list[Probe] = []

    def run(*params: str) -> tuple[Probe, subprocess.Popen]:
        proc = subprocess.Popen(node_command(*params), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=os.environ.copy())
        procs.append(proc)
        probe = Probe(ros_context)
        probes.append(probe)
        try:
            probe.connect()
        except AssertionError:
            proc.kill()
            _, err = proc.communicate(timeout=10)
            msg = f'detector did not come up: rc {proc.returncode}\n{err}'
            raise AssertionError(msg) from None
        return probe, proc

    yield run
    for probe in probes:
        probe.executor.shutdown()
        probe.node.destroy_node()
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def message(q: np.ndarray, dq: np.ndarray, effort: np.ndarray, stamp_ns: int) -> JointState:
    """Return a JointState in the SENT order (gripper value 0.5 everywhere)."""
    index = {name: i for i, name in enumerate(ARM)}

    def pick(values: np.ndarray) -> list[float]:
        return [float(values[index[n]]) if n in index else 0.5 for n in SENT]

    return joint_state(SENT, stamp=stamp_ns, position=pick(q), velocity=pick(dq),
                       effort=pick(effort), frame_id='base')


def quiet_effort(config: DetectorConfig, q: np.ndarray) -> np.ndarray:
    """Return the torque effort that gives tau_ext = 0 (gravity only)."""
    return build_pipeline(config).model.gravity(q)


Q0 = np.array([0.3, -0.4, -0.9, 0.1, 1.2, 0.2])


@pytest.mark.parametrize('dynamics', ['static', 'momentum_observer'])
def test_outputs_equal_the_core(start: Callable, dynamics: str) -> None:
    """Every output equals the core pipeline's on the same samples, to 1e-9."""
    params = ('threshold:=3.0', 'stale_timeout:=60.0', 'min_rate:=0.0',
              f'dynamics:={dynamics}')
    probe, proc = start(*params)
    config = DetectorConfig.from_mapping({'threshold': 3.0, 'stale_timeout': 60.0,
                                          'min_rate': 0.0, 'dynamics': dynamics})
    rng = np.random.default_rng(1)
    count = 30
    q = Q0 + rng.normal(0.0, 0.2, (count, 6))
    dq = rng.normal(0.0, 0.2, (count, 6))
    effort = quiet_effort(config, q) + rng.normal(0.0, 3.0, (count, 6))
    stamps = [1_700_000_000_000_000_000 + k * 10_000_000 for k in range(count)]
    for k in range(count):
        probe.send(message(q[k], dq[k], effort[k], stamps[k]))
    expected = build_pipeline(config).process(q, dq, effort, np.array(stamps))
    assert [stamp_to_ns(m.header.stamp) for m in probe.tau_n] == stamps
    assert [list(m.name) for m in probe.tau_n] == [list(ARM)] * count
    assert all(m.header.frame_id == 'base' for m in probe.tau_ext)
    np.testing.assert_allclose([m.effort for m in probe.tau_n], expected.tau_n, atol=1e-9)
    np.testing.assert_allclose([m.effort for m in probe.tau_ext], expected.tau_ext, atol=1e-9)
    np.testing.assert_allclose(probe.norm, expected.norm, atol=1e-9)
    assert probe.collision == list(expected.collision)
    assert 0 < sum(probe.collision) < count
    # The stamped decision: the input's stamp and frame, ERROR exactly where Bool is true.
    probe.spin_until(lambda: len(probe.stamped) >= count, 'the stamped decisions')
    decisions = [m for m in probe.stamped if m.status[0].message != FAIL_SAFE_NO_SAMPLE]
    assert [stamp_to_ns(m.header.stamp) for m in decisions] == stamps
    assert all(m.header.frame_id == 'base' for m in decisions)
    assert [m.status[0].level == ERROR for m in decisions] == list(expected.collision)
    assert all(m.status[0].level in (OK, ERROR) for m in decisions)
    probe.spin_until(lambda: any(values(s).get('messages processed') == str(count)
                                 for s in probe.diagnostics), 'diagnostics with the count')
    last = values(probe.diagnostics[-1])
    every = {k: v for status in probe.diagnostics for k, v in values(status).items()}
    assert every['dynamics'] == dynamics
    assert ('observer restarts' in every) == (dynamics == 'momentum_observer')
    assert float(last['processing p50 [us]']) > 0.0
    assert float(last['processing p99 [us]']) >= float(last['processing p50 [us]'])
    assert proc.poll() is None


def test_reset_service_clears_the_latch(start: Callable) -> None:
    """With latch a collision holds on quiet samples until ~/reset is called."""
    probe, _ = start('threshold:=1.0', 'latch:=true', 'stale_timeout:=60.0', 'min_rate:=0.0')
    config = DetectorConfig.default()
    quiet = quiet_effort(config, Q0)
    hit = quiet + np.array([0.0, 8.0, -6.0, 0.0, 3.0, 0.0])
    zeros = np.zeros(6)
    probe.send(message(Q0, zeros, hit, 1))
    probe.send(message(Q0, zeros, quiet, 2))
    probe.send(message(Q0, zeros, quiet, 3))
    assert probe.collision == [True, True, True]
    assert probe.norm[1] < 1e-9  # quiet samples really are quiet
    response = probe.call(Trigger, '/detector/reset', Trigger.Request())
    assert response.success and 'latched true' in response.message
    probe.send(message(Q0, zeros, quiet, 4))
    assert probe.collision[-1] is False


def test_live_parameter_changes(start: Callable) -> None:
    """Threshold and debounce_samples change live; bad or read-only changes are refused."""
    probe, _ = start('threshold:=100.0', 'stale_timeout:=60.0', 'min_rate:=0.0')
    config = DetectorConfig.default()
    effort = quiet_effort(config, Q0) + np.array([0.0, 8.0, -6.0, 0.0, 3.0, 0.0])
    zeros = np.zeros(6)
    stamp = iter(range(1, 100))
    probe.send(message(Q0, zeros, effort, next(stamp)))
    assert probe.collision[-1] is False and probe.norm[-1] > 1.0
    [ok] = probe.set_parameters(threshold=1.0)
    assert ok.successful
    probe.send(message(Q0, zeros, effort, next(stamp)))
    assert probe.collision[-1] is True
    [ok] = probe.set_parameters(debounce_samples=3)
    assert ok.successful
    probe.send(message(Q0, zeros, quiet_effort(config, Q0), next(stamp)))  # count back to 0
    for expected in (False, False, True):
        probe.send(message(Q0, zeros, effort, next(stamp)))
        assert probe.collision[-1] is expected
    for name, bad, word in (('threshold', -1.0, 'threshold'),
                            ('task_directions', [0.0] * 6, 'task_directions'),
                            ('task_directions', [0.0, 1.0, 0.0], 'task_directions'),
                            ('debounce_samples', 0, 'debounce_samples'),
                            ('robot_description_file', 'other.urdf', 'read-only')):
        [result] = probe.set_parameters(**{name: bad})
        assert not result.successful, name
        assert word in result.reason, result.reason
    assert probe.get_parameter('threshold') == 1.0
    assert probe.get_parameter('debounce_samples') == 3
    [ok] = probe.set_parameters(task_directions=[0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    assert ok.successful
    probe.send(message(Q0, zeros, effort, next(stamp)))
    local = build_pipeline(config.with_changes({'task_directions': [0.0, 0.0, 1.0, 0, 0, 0]}))
    assert probe.norm[-1] == pytest.approx(local.step(Q0, zeros, effort).norm, abs=1e-9)


@pytest.mark.parametrize('fail_safe', [True, False])
def test_stale_input(start: Callable, fail_safe: bool) -> None:
    """Input that stops is an ERROR diagnostic; with fail_safe ~/collision turns true."""
    probe, _ = start('stale_timeout:=0.3', 'min_rate:=0.0', f'fail_safe:={str(fail_safe).lower()}')
    config = DetectorConfig.default()
    quiet = quiet_effort(config, Q0)
    probe.send(message(Q0, np.zeros(6), quiet, 1))
    probe.spin_until(lambda: bool(probe.diagnostics) and probe.diagnostics[-1].level == OK,
                     'an OK diagnostic')
    # One writer keeps its order: the sample's False comes after any start-up fail-safe flag.
    probe.spin_until(lambda: False in probe.collision, "the sample's decision")
    seen = len(probe.collision) - probe.collision[::-1].index(False)
    probe.spin_until(lambda: probe.diagnostics[-1].level == ERROR, 'the stale ERROR diagnostic')
    stale = probe.diagnostics[-1]
    assert 'stale' in stale.message
    if fail_safe:
        probe.spin_until(lambda: len(probe.collision) > seen, 'a fail-safe collision')
        assert all(probe.collision[seen:])
        # On the stamped topic: STALE, said to be for no sample, after the sample's OK.
        probe.spin_until(lambda: probe.stamped[-1].status[0].message == FAIL_SAFE_NO_SAMPLE,
                         'a stamped fail-safe message')
        ok = [stamp_to_ns(m.header.stamp) for m in probe.stamped if m.status[0].level == OK]
        assert ok == [1]
        assert probe.stamped[-1].status[0].level == STALE
    else:
        assert values(stale)['fail-safe collisions sent'] == '0'
        assert len(probe.collision) == seen
    probe.send(message(Q0, np.zeros(6), quiet, 2))
    probe.spin_until(lambda: probe.collision[-1] is False, 'no collision after recovery')
    probe.spin_until(lambda: probe.diagnostics[-1].level == OK, 'recovery to OK')


def test_bad_messages_are_diagnosed_and_dropped(start: Callable) -> None:
    """Missing effort, missing joints and NaN give an ERROR naming the problem; the node lives."""
    probe, proc = start('stale_timeout:=60.0', 'min_rate:=0.0')
    config = DetectorConfig.default()
    quiet = quiet_effort(config, Q0)
    good = message(Q0, np.zeros(6), quiet, 1)
    no_effort = message(Q0, np.zeros(6), quiet, 2)
    no_effort.effort = []
    wrong_names = message(Q0, np.zeros(6), quiet, 3)
    wrong_names.name = ['j' + n for n in wrong_names.name]
    nan = message(Q0, np.zeros(6), quiet, 4)
    nan.position[0] = float('nan')
    probe.send(good)
    for bad, text in ((no_effort, 'effort'), (wrong_names, 'missing joint1'),
                      (nan, 'finite')):
        before = len(probe.tau_n)
        status = probe.send_invalid(bad, text)
        assert status.message.startswith('invalid input: joint_states.')
        assert len(probe.tau_n) == before  # dropped: no numeric output
        assert probe.collision[-1] is True  # fail-safe output for the bad message
        probe.send(good)
        assert probe.collision[-1] is False
        probe.spin_until(lambda: probe.diagnostics[-1].level == OK, 'recovery to OK')
    assert int(values(probe.diagnostics[-1])['messages invalid']) >= 3
    assert proc.poll() is None


def test_the_observer_starts_again_after_a_bad_message_or_a_gap(start: Callable) -> None:
    """With the observer, a refused message and a gap over stale_timeout restart it at r = 0."""
    probe, proc = start('stale_timeout:=0.5', 'min_rate:=0.0', 'fail_safe:=false',
                        'dynamics:=momentum_observer')
    config = DetectorConfig.default()
    push = np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])  # a standing contact torque [N·m]
    stamp = 1_700_000_000_000_000_000

    def send(count: int) -> list[np.ndarray]:
        nonlocal stamp
        first = len(probe.tau_ext)
        for _ in range(count):
            stamp += 10_000_000
            probe.send(message(Q0, np.zeros(6), quiet_effort(config, Q0) + push, stamp))
        return [np.array(m.effort) for m in probe.tau_ext[first:]]

    settled_r = send(30)
    np.testing.assert_array_equal(settled_r[0], 0.0)  # the first sample starts the observer
    np.testing.assert_allclose(settled_r[-1], push, atol=1e-3)
    nan = message(Q0, np.zeros(6), quiet_effort(config, Q0), stamp + 5_000_000)
    nan.position[0] = float('nan')
    probe.send_invalid(nan, 'finite')
    after_bad = send(3)
    np.testing.assert_array_equal(after_bad[0], 0.0)
    assert 0.0 < after_bad[2][2] < push[2]
    stamp += 2_000_000_000  # the input stopped for 2 s
    after_gap = send(1)
    np.testing.assert_array_equal(after_gap[0], 0.0)
    probe.spin_until(lambda: any(values(d).get('observer restarts') == '3'
                                 for d in probe.diagnostics), 'three observer restarts')
    assert proc.poll() is None


@pytest.mark.parametrize(('param', 'words'), [
    ('threshold:=-1.0', ('threshold', '-1.0')),
    ('task_directions:=[0.0,0.0,0.0,0.0,0.0,0.0]', ('task_directions', 'zero')),
    ('effort_unit:=volts', ('effort_unit', 'volts')),
    ('joint_names:=[a,b,c,d,e,f]', ('joint_names', "'a'")),
])
def test_bad_startup_parameter(ros_domain: int, param: str, words: tuple[str, ...]) -> None:
    """A bad parameter stops the node with exit code 2 and one line naming it and the value."""
    result = subprocess.run(node_command(param), capture_output=True, text=True, timeout=60,
                            env=os.environ.copy())
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith('detector: error: ')
    for word in words:
        assert word in lines[0]
    assert 'Traceback' not in result.stderr + result.stdout


def test_the_whitened_statistic_is_published_and_decides(start: Callable) -> None:
    """With the whitened statistic ~/test_statistic is the core's Mahalanobis norm and decides."""
    sigma = np.diag([0.6, 0.5, 0.4, 0.2, 0.2, 0.1]) ** 2 + 0.001
    flat = '[' + ','.join(f'{v:.12g}' for v in sigma.ravel()) + ']'
    params = ('threshold:=6.0', 'stale_timeout:=60.0', 'min_rate:=0.0',
              'statistic:=whitened', 'projection:=orthogonal', f'noise_covariance:={flat}')
    probe, proc = start(*params)
    statistic: list[float] = []
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    sub = probe.node.create_subscription(Float64, '/detector/test_statistic',
                                         lambda m: statistic.append(m.data), reliable)
    probe.spin_until(lambda: sub.get_publisher_count() > 0, 'the ~/test_statistic publisher')
    config = DetectorConfig.from_mapping({
        'threshold': 6.0, 'stale_timeout': 60.0, 'min_rate': 0.0, 'statistic': 'whitened',
        'projection': 'orthogonal', 'noise_covariance': sigma.ravel().tolist()})
    rng = np.random.default_rng(2)
    count = 20
    q = Q0 + rng.normal(0.0, 0.2, (count, 6))
    effort = quiet_effort(config, q) + rng.normal(0.0, 1.0, (count, 6))
    stamps = [1_700_000_000_000_000_000 + k * 10_000_000 for k in range(count)]
    for k in range(count):
        probe.send(message(q[k], np.zeros(6), effort[k], stamps[k]))
    probe.spin_until(lambda: len(statistic) >= count, 'the whitened statistic')
    expected = build_pipeline(config).process(q, np.zeros((count, 6)), effort)
    np.testing.assert_allclose(statistic, expected.statistic, rtol=1e-9)
    np.testing.assert_allclose(probe.norm, expected.norm, atol=1e-9)
    assert probe.collision == list(expected.collision)
    assert probe.collision == list(expected.statistic > 6.0)
    assert 0 < sum(probe.collision) < count
    assert proc.poll() is None


def test_task_force_channel_and_contact_are_published(start: Callable) -> None:
    """The task force is published as the core's, and a press beyond the envelope is a collision.

    ``~/task_force`` is ``V x_hat`` with the input's stamp; a press beyond ``max_task_force`` is
    a collision on the task-force channel, with a ``~/contact`` and its point.
    """
    params = ('threshold:=3.0', 'stale_timeout:=60.0', 'min_rate:=0.0',
              'max_task_force:=[30.0]')
    probe, proc = start(*params)
    wrenches: list[WrenchStamped] = []
    contacts: list[WrenchStamped] = []
    points: list[PointStamped] = []
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    subs = [probe.node.create_subscription(WrenchStamped, '/detector/task_force',
                                           wrenches.append, reliable),
            probe.node.create_subscription(WrenchStamped, '/detector/contact',
                                           contacts.append, reliable),
            probe.node.create_subscription(PointStamped, '/detector/contact_point',
                                           points.append, reliable)]
    probe.spin_until(lambda: all(s.get_publisher_count() > 0 for s in subs),
                     'the task force and contact publishers')
    config = DetectorConfig.from_mapping({'threshold': 3.0, 'stale_timeout': 60.0,
                                          'min_rate': 0.0, 'max_task_force': [30.0]})
    pipe = build_pipeline(config)
    v = np.asarray(pipe.projector.directions)[:, 0]
    press = [0.0, 10.0, 20.0, 40.0, 40.0, 10.0]
    effort = np.array([pipe.model.gravity(Q0) + pipe.model.jacobian(Q0).T @ v * f
                       for f in press])
    stamps = [1_700_000_000_000_000_000 + k * 10_000_000 for k in range(len(press))]
    for k in range(len(press)):
        probe.send(message(Q0, np.zeros(6), effort[k], stamps[k]))
    probe.spin_until(lambda: len(wrenches) >= len(press) and len(contacts) >= 2
                     and len(points) >= 2, 'the task forces and the contacts')
    assert [stamp_to_ns(m.header.stamp) for m in wrenches] == stamps
    assert {m.header.frame_id for m in wrenches} == {pipe.model.model.frames[1].name}
    np.testing.assert_allclose([m.wrench.force.y for m in wrenches], press, atol=1e-6)
    assert probe.collision == [f > 30.0 for f in press]
    assert [stamp_to_ns(m.header.stamp) for m in contacts] == stamps[3:5]
    assert all(m.header.frame_id.startswith('link') for m in contacts)
    assert [m.header.frame_id for m in points] == [m.header.frame_id for m in contacts]
    messages = [m.status[0].message for m in probe.stamped
                if m.status[0].message != FAIL_SAFE_NO_SAMPLE]
    assert messages[3] == 'collision (task force)'
    probe.spin_until(lambda: any(values(s).get('contacts published') == '2'
                                 for s in probe.diagnostics), 'diagnostics with the contacts')
    assert proc.poll() is None

