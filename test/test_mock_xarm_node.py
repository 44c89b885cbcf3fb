# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.nodes.mock_xarm_node: the simulator as an xarm_ros2 driver.

The node runs in the test process on a private rclpy context (real DDS, loopback, the test's
own domain) and as a separate process started from its console script.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from nullspace_collision.exceptions import InvalidValue
from nullspace_collision.nodes.mock_xarm_node import MockSettings, MockXarmNode
from nullspace_collision.sim import EPOCH_NS, Simulator

BIN = Path(sys.executable).parent
JOINTS = [f'joint{k}' for k in range(1, 7)]
DEADLINE = 30.0  # bounded waits for discovery and delivery [s], never fixed sleeps
SAMPLES = 300  # 3 s at 100 Hz: the first samples of the U cycle, link6 approaching


def stamp_ns(header) -> int:
    """Return a header's stamp in nanoseconds."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


class Listener:
    """Subscribes to everything the mock publishes under ``namespace``."""

    def __init__(self, context, namespace: str = ''):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Int32

        self.node = Node('listener', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        truth = f'{namespace}/mock_xarm'
        self.joint_states: list = []
        self.collision: list[bool] = []
        self.command: list[int] = []
        self.manipulation: list = []
        self.collision_wrench: list = []
        self.diagnostics: list = []
        sub = self.node.create_subscription
        self.js_sub = sub(JointState, f'{namespace}/joint_states', self.joint_states.append, qos)
        sub(Bool, f'{truth}/ground_truth/collision', lambda m: self.collision.append(m.data),
            qos)
        sub(Int32, f'{truth}/command_number', lambda m: self.command.append(m.data), qos)
        sub(WrenchStamped, f'{truth}/ground_truth/manipulation_wrench',
            self.manipulation.append, qos)
        sub(WrenchStamped, f'{truth}/ground_truth/collision_wrench',
            self.collision_wrench.append, qos)
        sub(DiagnosticArray, '/diagnostics', self.diagnostics.append, 10)

    def spin_until(self, predicate, timeout: float = DEADLINE, extra=()) -> bool:
        """Spin this node (and ``extra`` nodes) until ``predicate()`` or the deadline."""
        for node in extra:
            self.executor.add_node(node)
        deadline = time.monotonic() + timeout
        try:
            while time.monotonic() < deadline:
                if predicate():
                    return True
                self.executor.spin_once(timeout_sec=0.01)
            return predicate()
        finally:
            for node in extra:
                self.executor.remove_node(node)

    def complete(self, count: int) -> bool:
        """Tell whether ``count`` samples of every stamped topic and the truth arrived."""
        return min(len(self.joint_states), len(self.collision), len(self.command),
                   len(self.manipulation), len(self.collision_wrench)) >= count

    def close(self) -> None:
        """Destroy the node."""
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def listener(ros_context):
    """Return a listener on the test's private context."""
    lst = Listener(ros_context)
    yield lst
    lst.close()


def mock_node(context, **values) -> MockXarmNode:
    """Return a mock node built like main() builds it."""
    settings = MockSettings.from_mapping(values)
    return MockXarmNode(settings, settings.simulator(), context=context)


def test_mock_publishes_the_xarm_ros2_layout_and_the_simulator_values(ros_context, listener):
    """joint_states is joint1..6, rad, rad/s, A, one stamp per period; truth matches the run."""
    node = mock_node(ros_context, start_time='epoch', seed=5, wait_for_subscribers=1)
    try:
        assert listener.spin_until(lambda: listener.complete(SAMPLES), extra=[node],
                                   timeout=60.0)
    finally:
        node.destroy_node()
    run = Simulator('paper_u_cycle', seed=5).run(SAMPLES / 100.0)
    js = listener.joint_states[:SAMPLES]
    for msg in js:
        assert list(msg.name) == JOINTS
        assert msg.header.frame_id == 'joint-state data'
        assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 6
    stamps = np.array([stamp_ns(m.header) for m in js])
    np.testing.assert_array_equal(stamps, run.stamp_ns)  # sample 0 first, nothing skipped
    assert set(np.diff(stamps)) == {10_000_000}
    assert stamps[0] == EPOCH_NS
    np.testing.assert_array_equal([m.position for m in js], run.q)
    np.testing.assert_array_equal([m.velocity for m in js], run.dq)
    np.testing.assert_array_equal([m.effort for m in js], run.effort)  # motor current [A]
    assert listener.collision[:SAMPLES] == run.collision.tolist()
    assert listener.command[:SAMPLES] == run.command.tolist()
    assert run.collision.any(), 'the window should hold the start of the No.1 collision'
    for name, values in (('manipulation', run.manipulation_wrench),
                         ('collision_wrench', run.collision_wrench)):
        msgs = getattr(listener, name)[:SAMPLES]
        assert [stamp_ns(m.header) for m in msgs] == stamps.tolist()
        assert {m.header.frame_id for m in msgs} == {'link_base'}
        got = [[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for m in msgs]
        np.testing.assert_array_equal(got, values)


def test_a_late_timer_publishes_the_missed_samples_one_period_apart(ros_context, listener):
    """When the timer falls behind, the missed samples go out at once, stamps unchanged."""
    node = mock_node(ros_context, start_time='epoch', rate_hz=50, wait_for_subscribers=1)
    try:
        assert listener.spin_until(lambda: len(listener.joint_states) >= 5, extra=[node])
        node._timer.cancel()  # stop the clock, then pretend 0.5 s went by without a tick
        published, late = node.published, node.late
        node._started_ns -= 25 * node.period_ns
        node._on_tick()
        assert node.published - published >= 25
        assert node.late - late >= 24
        status = node.diagnostic_status()
        assert listener.spin_until(lambda: len(listener.joint_states) >= node.published,
                                   extra=[node])
    finally:
        node.destroy_node()
    stamps = [stamp_ns(m.header) for m in listener.joint_states]
    assert stamps == [EPOCH_NS + k * 20_000_000 for k in range(len(stamps))]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == status.WARN and 'behind' in status.message
    assert int(values['samples published late']) == node.late


def test_the_mock_process_streams_under_a_namespace_with_wall_clock_stamps(ros_context):
    """-r __ns:=/xarm moves every topic; start_time now stamps from the wall clock at 1/rate.

    The samples are compared from the one the listener got first, found from the stamp of
    sample 0 that the diagnostics report: across processes DDS may lose the first samples
    (the subscriber's side of discovery matches a moment after the publisher's; one lost
    sample once showed as efforts off by 0.014 A, the change over one 5 ms period).
    """
    listener = Listener(ros_context, '/xarm')

    def mock_status():
        """Return the mock's last diagnostics status that reports the stamp of sample 0."""
        statuses = [s for d in listener.diagnostics for s in d.status
                    if s.name.startswith('/xarm/mock_xarm')
                    and any(kv.key == 'first stamp [ns]' and kv.value for kv in s.values)]
        return statuses[-1] if statuses else None

    before = time.time_ns()
    process = subprocess.Popen(
        [str(BIN / 'mock_xarm'), '--ros-args', '-r', '__ns:=/xarm', '-p', 'rate_hz:=200',
         '-p', 'wait_for_subscribers:=1', '-p', 'noise:=false'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    try:
        assert listener.spin_until(lambda: listener.complete(100) and mock_status() is not None,
                                   timeout=60.0)
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=10) == 0
    finally:
        if process.poll() is None:
            process.kill()
        _, err = process.communicate(timeout=10)
        listener.close()
    after = time.time_ns()
    status = mock_status()
    values = {kv.key: kv.value for kv in status.values}
    first = int(values['first stamp [ns]'])
    assert before <= first <= after  # the simulated clock started at now()
    stamps = np.array([stamp_ns(m.header) for m in listener.joint_states])
    assert set(np.diff(stamps)) == {5_000_000}
    skipped, rest = divmod(int(stamps[0]) - first, 5_000_000)
    assert rest == 0 and 0 <= skipped < 20, (skipped, rest)
    run = Simulator('paper_u_cycle', rate_hz=200, noise=False).run(
        (skipped + len(stamps)) / 200.0)
    np.testing.assert_array_equal([m.effort for m in listener.joint_states],
                                  run.effort[skipped:])
    assert values['rate [Hz]'] == '200' and values['scenario'] == 'paper_u_cycle'
    assert 'Traceback' not in err


@pytest.mark.parametrize('argument, name', [
    ('rate_hz:=-3.0', 'rate_hz'),
    ('rate_hz:=333.0', 'rate_hz'),
    ('scenario:=no_such_scenario', 'no_such_scenario'),
    ('seed:=-1', 'seed'),
    ('start_time:=later', 'start_time'),
    ('loop:=maybe', 'loop'),
])
def test_bad_parameters_refuse_to_start_with_one_line(argument, name, ros_domain):
    """A bad parameter ends mock_xarm with exit code 2 and one line naming it."""
    result = subprocess.run([str(BIN / 'mock_xarm'), '--ros-args', '-p', argument],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and name in lines[0] and lines[0].startswith('mock_xarm: error:')


def test_settings_validate_each_parameter():
    """MockSettings accepts the defaults and integers for rates, and names each bad value."""
    assert MockSettings.from_mapping({}) == MockSettings()
    assert MockSettings.from_mapping({'rate_hz': 250}).rate_hz == 250.0
    for values, field in (({'rate_hz': True}, 'rate_hz'), ({'seed': 1.5}, 'seed'),
                          ({'noise': 'yes'}, 'noise'), ({'scenario': ''}, 'scenario'),
                          ({'wait_for_subscribers': -1}, 'wait_for_subscribers')):
        with pytest.raises(InvalidValue, match=field):
            MockSettings.from_mapping(values)
