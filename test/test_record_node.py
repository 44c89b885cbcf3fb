# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.nodes.record_node: record over real DDS, read back elsewhere.

``record`` runs as a separate process on the test's own ROS domain (loopback only); the
test process publishes, then reads the bag with rosbags, with the mcap library and with this
package's reader.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
import yaml

from nullspace_collision.bag import BagWriter, open_bag, read_joint_states, read_topic_arrays
from nullspace_collision.bag.definitions import bag_typestore, jazzy_typestore, same_definition
from nullspace_collision.exceptions import InvalidValue
from nullspace_collision.nodes.record_node import RecordNode, installed_definition, message_class

BIN = Path(sys.executable).parent
JOINTS = [f'joint{k}' for k in range(1, 7)]
COUNT = 60
DEADLINE = 30.0  # bounded waits for discovery and delivery [s], never fixed sleeps
TS = get_typestore(Stores.ROS2_JAZZY)


def wait_for(predicate, timeout: float = DEADLINE, step: float = 0.02) -> bool:
    """Poll ``predicate()`` until it holds or the deadline passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


def record(out: Path, *topics: str, extra: tuple[str, ...] = ()) -> subprocess.Popen:
    """Start ``record -o out topics...`` with its output captured."""
    return subprocess.Popen([str(BIN / 'record'), '-o', str(out), *topics, *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))


class Publishers:
    """A node publishing a JointState (reliable) and a Bool (best effort) topic."""

    def __init__(self, context):
        from rclpy.node import Node
        from rclpy.qos import (
            DurabilityPolicy,
            QoSProfile,
            ReliabilityPolicy,
            qos_profile_sensor_data,
        )
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool

        self.node = Node('talker', context=context)
        # Transient-local, keeping every sample: DDS discovery is not symmetric, so the
        # recorder's reader may match this writer after the writer has matched it and the
        # first samples are sent; a late-matching reader still gets all of them.
        latched = QoSProfile(depth=COUNT, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.js = self.node.create_publisher(JointState, '/xarm/joint_states', latched)
        self.flag = self.node.create_publisher(Bool, 'flag', qos_profile_sensor_data)
        self.JointState, self.Bool = JointState, Bool
        self.rng = np.random.default_rng(7)
        self.sent: list[tuple[int, np.ndarray, bool]] = []

    def matched(self) -> bool:
        """Tell whether both topics have a subscriber."""
        return self.js.get_subscription_count() > 0 and self.flag.get_subscription_count() > 0

    def publish(self, count: int) -> None:
        """Publish ``count`` JointStates, then, once the recorder has them all, ``count`` Bools.

        The reliable topic's acknowledgement shows that the recorder's side of discovery is
        done too; only then can the best-effort flags, which nothing repeats, all arrive.
        """
        from rclpy.duration import Duration

        first = len(self.sent)
        for k in range(first, first + count):
            values = self.rng.normal(size=6)
            msg = self.JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_000 + k, 1000 * k
            msg.header.frame_id = 'joint-state data'
            msg.name = JOINTS
            msg.position = values.tolist()
            msg.velocity = (2 * values).tolist()
            msg.effort = (-values).tolist()
            self.js.publish(msg)
            self.sent.append((msg.header.stamp.sec * 10**9 + 1000 * k, values, k % 3 == 0))
            time.sleep(0.002)
        assert self.js.wait_for_all_acked(Duration(seconds=DEADLINE)), \
            'the recorder never acknowledged the joint states'
        for _, _, flag in self.sent[first:]:
            self.flag.publish(self.Bool(data=flag))
            time.sleep(0.002)

    def close(self) -> None:
        """Destroy the node."""
        self.node.destroy_node()


@pytest.fixture
def talker(ros_context):
    """Return publishers on the test's own domain."""
    pubs = Publishers(ros_context)
    yield pubs
    pubs.close()


def recorded_until_close(out: Path, talker: Publishers, stop_signal: int | None,
                         extra: tuple[str, ...] = ()) -> tuple[int, str]:
    """Record the talker's topics (and /never), publish COUNT pairs, stop; return rc, stderr."""
    process = record(out, '/xarm/joint_states', 'flag', '/never', extra=extra)
    try:
        assert wait_for(talker.matched), 'record never subscribed'
        talker.publish(COUNT)
        if stop_signal is not None:
            time.sleep(0.5)  # a delivery allowance for the last messages (discovery is done)
            process.send_signal(stop_signal)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    return process.returncode, err


def check_bag(out: Path, talker: Publishers, err: str) -> None:
    """The bag holds what was published; rosbags, mcap and this package agree.

    ``err`` is the recorder's output (its summary counts what it wrote), shown on a failure.
    """
    sent_stamps = [s for s, _, _ in talker.sent]
    # rosbags' rosbag2 reader (directory + metadata.yaml).
    with RosbagsReader(out) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics == {'/xarm/joint_states': 'sensor_msgs/msg/JointState',
                          '/flag': 'std_msgs/msg/Bool'}
        stamps, flags = [], []
        for connection, _, raw in reader.messages():
            msg = TS.deserialize_cdr(raw, connection.msgtype)
            if connection.topic == '/flag':
                flags.append(bool(msg.data))
            else:
                stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
                assert list(msg.name) == JOINTS and msg.header.frame_id == 'joint-state data'
    assert stamps == sent_stamps, err
    assert flags == [f for _, _, f in talker.sent], err
    # The mcap library, with the definitions the bag carries.
    files = sorted(out.glob('*.mcap'))
    decoded = 0
    for file in files:
        with open(file, 'rb') as stream:
            mcap = make_reader(stream, decoder_factories=[DecoderFactory()])
            assert mcap.get_header().profile == 'ros2'
            for _, channel, message, ros_msg in mcap.iter_decoded_messages():
                decoded += 1
                assert message.log_time > 0
                if channel.topic == '/xarm/joint_states':
                    assert list(ros_msg.name) == JOINTS
    assert decoded == 2 * COUNT
    # This package's reader: values exact, log times = receive times, non-decreasing.
    arrays = read_joint_states(out, '/xarm/joint_states', JOINTS)
    values = np.array([v for _, v, _ in talker.sent])
    np.testing.assert_array_equal(arrays.position, values)
    np.testing.assert_array_equal(arrays.velocity, 2 * values)
    np.testing.assert_array_equal(arrays.effort, -values)
    assert np.all(np.diff(arrays.log_time_ns) >= 0)
    assert read_topic_arrays(out, '/flag').values.tolist() == [f for _, _, f in talker.sent]


def test_record_writes_a_bag_that_rosbags_and_mcap_read(tmp_path, talker):
    """A --duration recording has version-9 metadata, QoS, type hashes, installed definitions."""
    out = tmp_path / 'bag'
    code, err = recorded_until_close(out, talker, None, extra=('--duration', '6', '--wait', '1'))
    assert code == 0, err
    check_bag(out, talker, err)
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert meta['message_count'] == 2 * COUNT
    by_name = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    js, flag = by_name['/xarm/joint_states'], by_name['/flag']
    assert js['message_count'] == COUNT and flag['message_count'] == COUNT
    assert js['topic_metadata']['type_description_hash'].startswith('RIHS01_')
    assert js['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert js['topic_metadata']['offered_qos_profiles'][0]['durability'] == 'transient_local'
    assert flag['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'best_effort'
    with open(next(out.glob('*.mcap')), 'rb') as stream:
        schemas = {s.name: s for s in make_reader(stream).get_summary().schemas.values()}
    schema = schemas['sensor_msgs/msg/JointState']
    assert schema.encoding == 'ros2msg'
    assert schema.data.decode().startswith(
        (Path(sys.prefix) / 'share/sensor_msgs/msg/JointState.msg').read_text().rstrip('\n'))
    assert 'never appeared: /never' in err
    assert '/never' in err and 'did not appear within 1 s' in err


@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGTERM],
                         ids=['SIGINT', 'SIGTERM'])
def test_record_closes_the_bag_cleanly_on_a_signal(tmp_path, talker, stop_signal):
    """Ctrl-C or SIGTERM ends record with exit 0 and a complete, readable bag."""
    out = tmp_path / 'bag'
    code, err = recorded_until_close(out, talker, stop_signal, extra=('--wait', '1'))
    assert code == 0, err
    assert (out / 'metadata.yaml').is_file()
    check_bag(out, talker, err)
    with open_bag(out) as bag:
        assert bag.metadata is not None and bag.metadata.message_count == 2 * COUNT


def test_a_stop_still_writes_what_has_arrived(tmp_path, talker, ros_context):
    """Messages DDS has delivered but no callback has taken yet are written by drain()."""
    from rclpy.executors import SingleThreadedExecutor

    with BagWriter(tmp_path / 'bag') as writer:
        node = RecordNode(writer, ['/xarm/joint_states'], context=ros_context)
        executor = SingleThreadedExecutor(context=ros_context)
        executor.add_node(node)
        try:
            deadline = time.monotonic() + DEADLINE
            while not (node.topics['/xarm/joint_states'].recording
                       and talker.js.get_subscription_count() > 0):
                assert time.monotonic() < deadline, 'record never subscribed'
                executor.spin_once(timeout_sec=0.02)
            talker.publish(COUNT)  # acknowledged, so queued in the recorder's subscription
            assert node.message_count == 0  # nothing spun since: no callback has run
            assert node.drain(executor) == COUNT
            assert node.drain(executor, limit=0.5) == 0  # bounded when nothing is left
        finally:
            executor.shutdown()
            node.destroy_node()
    arrays = read_joint_states(tmp_path / 'bag', '/xarm/joint_states', JOINTS)
    np.testing.assert_array_equal(arrays.position, np.array([v for _, v, _ in talker.sent]))


def test_record_exits_1_when_no_topic_appears(tmp_path, ros_domain):
    """No requested topic in the graph: exit 1, an empty but valid bag, the topic named."""
    out = tmp_path / 'bag'
    result = subprocess.run([str(BIN / 'record'), '-o', str(out), '/nobody', '--duration', '1',
                             '--wait', '0.5'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert 'never appeared: /nobody' in result.stderr
    with open_bag(out) as bag:
        assert bag.message_count == 0


def test_record_refuses_an_existing_output(tmp_path, ros_domain):
    """An output directory that holds files: exit 2, one line, nothing overwritten."""
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'keep.txt').write_text('mine')
    result = subprocess.run([str(BIN / 'record'), '-o', str(out), '/x', '--duration', '1'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and 'path' in lines[0] and str(out) in lines[0]
    assert (out / 'keep.txt').read_text() == 'mine'


@pytest.mark.parametrize('msgtype', [
    'sensor_msgs/msg/JointState', 'std_msgs/msg/Bool', 'geometry_msgs/msg/WrenchStamped',
    'diagnostic_msgs/msg/DiagnosticArray', 'rosgraph_msgs/msg/Clock',
])
def test_installed_definition_matches_the_standard_type(msgtype):
    """The installed .msg text with its dependencies parses to the Jazzy type, field by field."""
    text = installed_definition(msgtype)
    store = bag_typestore(msgtype, 'ros2msg', text.encode())
    assert same_definition(store, jazzy_typestore(), msgtype)
    assert msgtype in get_types_from_msg(text, msgtype)


def test_message_class_names_what_is_missing():
    """An uninstalled type or a malformed name is refused with the name in the message."""
    from sensor_msgs.msg import JointState

    assert message_class('sensor_msgs/msg/JointState') is JointState
    with pytest.raises(InvalidValue, match='nullspace_test_msgs'):
        message_class('nullspace_test_msgs/msg/Sample')
    with pytest.raises(InvalidValue, match='NoSuchType'):
        message_class('std_msgs/msg/NoSuchType')
    with pytest.raises(InvalidValue, match='pkg/msg/Type'):
        message_class('JointState')
