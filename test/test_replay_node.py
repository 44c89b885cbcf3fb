# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.nodes.replay_node: bags played back over real DDS.

The bags are written in tmp_path by the bag library from the simulator; ``replay`` and the
``detector`` run as separate processes on the test's own ROS domain (loopback only), and
the test process subscribes to what they publish.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from repo_files import NOMINAL

from nullspace_collision.bag import BagWriter, read_joint_states
from nullspace_collision.config import build_pipeline, load_detector_config
from nullspace_collision.detector_setup import write_ros_params
from nullspace_collision.nodes.replay_node import time_ordered
from nullspace_collision.sim import Simulator

BIN = Path(sys.executable).parent
JOINT_STATES = '/xarm/joint_states'
TRUTH = '/xarm/mock_xarm/ground_truth/collision'
CUSTOM = '/xarm/custom'
CUSTOM_TYPE = 'nullspace_test_msgs/msg/Sample'
SAMPLES = 240
DEADLINE = 30.0  # bounded waits for discovery and delivery [s], never fixed sleeps


def write_sim_bag(path: Path, samples: int = SAMPLES, seed: int = 3) -> Path:
    """Write a bag of the simulated U cycle (joint states, ground truth, an uninstalled type)."""
    run = Simulator('paper_u_cycle', seed=seed).run(samples / 100.0)
    with BagWriter(path) as bag:
        bag.write_joint_states(JOINT_STATES, run.stamp_ns, run.joint_names, run.q, run.dq,
                               run.effort, frame_id='joint-state data')
        bag.add_topic(TRUTH, 'std_msgs/msg/Bool')
        bag.add_topic(CUSTOM, CUSTOM_TYPE, msgdef='float64 value\n')
        for k, stamp in enumerate(run.stamp_ns):
            bag.write(TRUTH, int(stamp), {'data': bool(run.collision[k])})
            if k % 10 == 0:
                bag.write(CUSTOM, int(stamp), {'value': float(k)})
    return path


def start(argv: list[str]) -> subprocess.Popen:
    """Start a console script of the venv with its output captured."""
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))


def stop(process: subprocess.Popen) -> tuple[str, str]:
    """Stop a child (SIGINT, then kill, bounded) and return its output."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            return process.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
    return process.communicate(timeout=10)


def wait_for(predicate, node=None, executor=None, timeout: float = DEADLINE) -> bool:
    """Spin (if given) until ``predicate()`` holds or the deadline passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if executor is not None:
            executor.spin_once(timeout_sec=0.02)
        else:
            time.sleep(0.02)
    return predicate()


@pytest.fixture
def sim_bag(tmp_path: Path) -> Path:
    """Return a bag of the simulated xArm 6 written by the bag library."""
    return write_sim_bag(tmp_path / 'sim')


def test_replay_drives_the_detector_to_the_offline_norms(sim_bag, tmp_path, ros_context):
    """Replayed through DDS, the detector's tau_n equals DetectionPipeline.process to 1e-9."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool

    config = load_detector_config(NOMINAL)
    params = write_ros_params(config, tmp_path / 'detector.yaml')
    arrays = read_joint_states(sim_bag, JOINT_STATES, config.joint_names)
    offline = build_pipeline(config).process(arrays.position, arrays.velocity, arrays.effort)
    expected = dict(zip(arrays.stamp_ns.tolist(), offline.tau_n, strict=True))

    node = Node('checker', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    got: dict[int, np.ndarray] = {}
    truth: list[bool] = []
    clock: list[int] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

    def on_tau_n(msg):
        got[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = np.array(msg.effort)

    tau_sub = node.create_subscription(JointState, '/detector/null_space_torque', on_tau_n, qos)
    node.create_subscription(Bool, TRUTH, lambda m: truth.append(m.data), qos)
    node.create_subscription(Clock, '/clock',
                             lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec), 10)
    detector = start([str(BIN / 'detector'), '--ros-args', '--params-file', str(params),
                      '-r', f'joint_states:={JOINT_STATES}'])
    replay = None
    try:
        assert wait_for(lambda: tau_sub.get_publisher_count() > 0, executor=executor), \
            'the detector never came up'
        replay = start([str(BIN / 'replay'), str(sim_bag), '--rate', '2', '--clock', '50',
                        '--wait-for-subscribers', str(DEADLINE)])
        assert wait_for(lambda: replay.poll() is not None and len(got) >= SAMPLES,
                        executor=executor, timeout=60.0)
        wait_for(lambda: len(truth) >= SAMPLES, executor=executor, timeout=2.0)
        assert replay.wait(timeout=10) == 0
    finally:
        replay_out = stop(replay) if replay is not None else ('', '')
        stop(detector)
        executor.shutdown()
        node.destroy_node()
    assert len(got) == SAMPLES, f'{len(got)} of {SAMPLES} samples reached the detector'
    for stamp, tau_n in got.items():
        np.testing.assert_allclose(tau_n, expected[stamp], rtol=0, atol=1e-9)
        assert abs(np.linalg.norm(tau_n) - np.linalg.norm(expected[stamp])) <= 1e-9
    assert truth == list(np.asarray(
        Simulator('paper_u_cycle', seed=3).run(SAMPLES / 100.0).collision))
    assert clock, 'no /clock message'
    assert min(clock) >= int(arrays.stamp_ns[0]) and max(clock) <= int(arrays.stamp_ns[-1])
    assert clock == sorted(clock)
    assert 'skipping 1 topic' in replay_out[1] and CUSTOM in replay_out[1]
    assert CUSTOM_TYPE in replay_out[1] and 'not installed' in replay_out[1]


def test_replay_of_a_missing_bag_fails_with_one_line(tmp_path, ros_domain):
    """A path that is no bag ends replay with exit code 1 and one line naming the path."""
    result = subprocess.run([str(BIN / 'replay'), str(tmp_path / 'nope')], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(tmp_path / 'nope') in lines[0]
    assert 'Traceback' not in result.stderr


def test_replay_of_a_corrupt_bag_fails_with_one_line(sim_bag, ros_domain):
    """A truncated MCAP file ends replay with exit code 1 and one line, no traceback."""
    mcap = next(sim_bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    result = subprocess.run([str(BIN / 'replay'), str(sim_bag)], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 1
    assert 'Traceback' not in result.stderr
    errors = [line for line in result.stderr.splitlines() if 'error' in line]
    assert len(errors) == 1 and mcap.name in errors[0]


def test_replay_refuses_a_topic_the_bag_lacks(sim_bag, ros_domain):
    """--topics naming a topic not in the bag exits 2 and lists the bag's topics."""
    result = subprocess.run([str(BIN / 'replay'), str(sim_bag), '--topics', '/nope'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert '/nope' in result.stderr and JOINT_STATES in result.stderr
    assert 'Traceback' not in result.stderr


def test_replay_filters_topics_and_loops_until_interrupted(sim_bag, ros_context):
    """A bare .mcap plays; --topics limits it; --loop replays until SIGINT, then exits 0."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool

    node = Node('looper', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    stamps: list[int] = []
    truth: list[bool] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(
        JointState, JOINT_STATES,
        lambda m: stamps.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), qos)
    node.create_subscription(Bool, TRUTH, lambda m: truth.append(m.data), qos)
    replay = start([str(BIN / 'replay'), str(next(sim_bag.glob('*.mcap'))), '--rate', '8',
                    '--loop',
                    '--start-offset', '1.0', '--topics', JOINT_STATES,
                    '--wait-for-subscribers', str(DEADLINE)])
    try:
        assert wait_for(lambda: len(stamps) > 2 * (SAMPLES - 100), executor=executor,
                        timeout=60.0)
        replay.send_signal(signal.SIGINT)
        assert replay.wait(timeout=10) == 0
    finally:
        stop(replay)
        executor.shutdown()
        node.destroy_node()
    first = min(stamps)
    assert stamps.count(first) >= 2, 'the bag was not played twice'
    # The start offset skips the first second: 100 samples at 100 Hz.
    run = Simulator('paper_u_cycle', seed=3).run(SAMPLES / 100.0)
    assert first == int(run.stamp_ns[100])
    assert not truth


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(0, 1000), max_size=60), st.integers(1, 8))
def test_time_ordered_sorts_within_its_window(times, window):
    """Messages displaced by less than the window come out in log-time order, none lost."""
    items = [('/t', 'x/msg/Y', t, bytes([k % 256])) for k, t in enumerate(sorted(times))]
    shuffled = list(items)
    for k in range(0, len(shuffled) - 1, 2):  # each message moves by one place at most
        shuffled[k], shuffled[k + 1] = shuffled[k + 1], shuffled[k]
    out = list(time_ordered(shuffled, window=window))
    assert sorted(out) == sorted(items)
    assert [m[2] for m in out] == sorted(times)
