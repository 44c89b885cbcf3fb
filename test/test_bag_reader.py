# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.bag.reader (and the MCAP, CDR and metadata parsing under it).

Bags are written in tmp_path by other libraries than the reader: rosbags' rosbag2 writer,
mcap-ros2-support, the mcap core writer for hand-made oddities, and rclpy's own serializer
for message bytes exactly as the ROS 2 middleware produces them.
"""

from __future__ import annotations

import dataclasses
from datetime import timedelta
import io
import logging
from pathlib import Path
import shutil

from bag_messages import DT, JS, T0, TS, XARM, js_message
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from mcap_ros2.writer import Writer as McapRos2Writer
import numpy as np
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
import yaml
import zstandard

from nullspace_collision.bag import (
    BagWriter,
    open_bag,
    read_joint_states,
    read_metadata,
    read_topic_arrays,
)
from nullspace_collision.bag.cdr import decode_joint_states, joint_state_layout
from nullspace_collision.exceptions import BagFormatError, InvalidValue

# -- helpers ------------------------------------------------------------------------------------


def js_dict(stamp_ns, names, position=(), velocity=(), effort=(), frame_id=''):
    return {
        'header': {'stamp': {'sec': int(stamp_ns) // 10**9, 'nanosec': int(stamp_ns) % 10**9},
                   'frame_id': frame_id},
        'name': list(names), 'position': [float(x) for x in position],
        'velocity': [float(x) for x in velocity], 'effort': [float(x) for x in effort],
    }


def plain(value):
    """Return a message as nested dicts and lists, to compare across type stores."""
    if dataclasses.is_dataclass(value):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray | list | tuple):
        return [plain(v) for v in value]
    return value


def cdr(message, msgtype=JS):
    return bytes(TS.serialize_cdr(message, msgtype))


def arm_arrays(n, seed=0):
    """Return stamps (n,) and position, velocity, effort (n, 6) from a seeded generator."""
    rng = np.random.default_rng(seed)
    stamps = T0 + DT * np.arange(n)
    return stamps, rng.normal(size=(n, 6)), rng.normal(size=(n, 6)), rng.normal(size=(n, 6))


def write_rosbags(path, entries, mode=None):
    """Write ``(topic, msgtype, log_time, message)`` with rosbags' rosbag2 writer (MCAP)."""
    writer = RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if mode is not None:
        writer.set_compression(mode, CompressionFormat.ZSTD)
    connections = {}
    with writer:
        for topic, msgtype, log_time, message in entries:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=TS)
            writer.write(connections[topic], log_time, cdr(message, msgtype))
    return path


def write_mcap_ros2(path, entries, compression=CompressionType.ZSTD, chunk_size=1024):
    """Write ``(topic, msgtype, log_time, dict)`` to a bare .mcap with mcap-ros2-support."""
    schemas = {}
    with open(path, 'wb') as stream:
        writer = McapRos2Writer(stream, compression=compression, chunk_size=chunk_size)
        for topic, msgtype, log_time, message in entries:
            if msgtype not in schemas:
                schemas[msgtype] = writer.register_msgdef(
                    msgtype, TS.generate_msgdef(msgtype, ros_version=2)[0])
            writer.write_message(topic, schemas[msgtype], message, log_time=log_time)
        writer.finish()
    return path


def arm_entries(n, topic='/xarm/joint_states', seed=0, kind='dict'):
    stamps, q, dq, i = arm_arrays(n, seed)
    make = js_dict if kind == 'dict' else js_message
    return [(topic, JS, int(t), make(t, XARM, q[k], dq[k], i[k]))
            for k, t in enumerate(stamps)], (stamps, q, dq, i)


def metadata_v9(files, topics):
    return {'rosbag2_bagfile_information': {
        'version': 9, 'storage_identifier': 'mcap', 'duration': {'nanoseconds': 0},
        'starting_time': {'nanoseconds_since_epoch': 0}, 'message_count': 0,
        'topics_with_message_count': [
            {'topic_metadata': {'name': name, 'type': msgtype, 'serialization_format': 'cdr',
                                'offered_qos_profiles': [], 'type_description_hash': ''},
             'message_count': 0}
            for name, msgtype in topics],
        'compression_format': '', 'compression_mode': '', 'relative_file_paths': list(files),
        'files': [], 'custom_data': None, 'ros_distro': 'jazzy',
    }}


def small_bag(path, compression='zstd'):
    """Return a small bag (20 joint states, 5 Bool) written by this package's writer."""
    stamps, q, dq, i = arm_arrays(20)
    with BagWriter(path, compression=compression, chunk_size=512) as bag:
        bag.write_joint_states('/xarm/joint_states', stamps, XARM, q, dq, i)
        bag.add_topic('/flag', 'std_msgs/msg/Bool')
        for k in range(5):
            bag.write('/flag', int(stamps[4 * k]), {'data': bool(k % 2)})
    return path


# -- reading what others wrote ------------------------------------------------------------------


def test_reads_rosbags_directory(tmp_path):
    """A bag directory written by rosbags' rosbag2 writer reads back value for value."""
    entries, (stamps, q, dq, i) = arm_entries(50, kind='object')
    entries.append(('/chatter', 'std_msgs/msg/String', T0,
                    TS.types['std_msgs/msg/String'](data='hello')))
    path = write_rosbags(tmp_path / 'bag', entries)
    with open_bag(path) as bag:
        assert bag.topics['/xarm/joint_states'].count == 50
        assert bag.topics['/chatter'].msgtype == 'std_msgs/msg/String'
        assert bag.start_ns == T0 and bag.end_ns == int(stamps[-1])
        assert bag.message_count == 51 and bag.skipped == {}
        arrays = read_joint_states(bag)
    assert arrays.names == tuple(XARM)
    np.testing.assert_array_equal(arrays.stamp_ns, stamps)
    np.testing.assert_array_equal(arrays.log_time_ns, stamps)
    np.testing.assert_array_equal(arrays.position, q)
    np.testing.assert_array_equal(arrays.velocity, dq)
    np.testing.assert_array_equal(arrays.effort, i)


@pytest.mark.parametrize('compression', [CompressionType.ZSTD, CompressionType.LZ4,
                                         CompressionType.NONE])
def test_reads_bare_mcap_each_chunk_compression(tmp_path, compression):
    """A bare .mcap from mcap-ros2-support reads back with zstd, lz4 and uncompressed chunks."""
    entries, (stamps, q, dq, i) = arm_entries(40)
    path = write_mcap_ros2(tmp_path / 'x.mcap', entries, compression)
    arrays = read_joint_states(path)
    np.testing.assert_array_equal(arrays.position, q)
    np.testing.assert_array_equal(arrays.effort, i)
    np.testing.assert_array_equal(arrays.stamp_ns, stamps)


def test_split_bag_reads_every_listed_file_in_order(tmp_path):
    """A bag split in two .mcap files listed in metadata.yaml reads as one, in order."""
    entries, (stamps, q, _, _) = arm_entries(30)
    bag = tmp_path / 'split'
    bag.mkdir()
    write_mcap_ros2(bag / 'split_0.mcap', entries[:17])
    write_mcap_ros2(bag / 'split_1.mcap', entries[17:])
    text = yaml.safe_dump(metadata_v9(['split_0.mcap', 'split_1.mcap'],
                                      [('/xarm/joint_states', JS)]))
    (bag / 'metadata.yaml').write_text(text)
    with open_bag(bag) as opened:
        assert [f.name for f in opened.files] == ['split_0.mcap', 'split_1.mcap']
        assert opened.topics['/xarm/joint_states'].count == 30
        assert len(list(opened.raw_messages())) == 30
        arrays = read_joint_states(opened)
    np.testing.assert_array_equal(arrays.position, q)
    np.testing.assert_array_equal(arrays.stamp_ns, stamps)


def test_split_bag_from_this_writer_reads_back(tmp_path):
    """A bag this package's writer split by size reads back whole with both decoders."""
    stamps, q, dq, i = arm_arrays(3000)
    with BagWriter(tmp_path / 'b', max_file_size=64 * 1024, chunk_size=16 * 1024) as bag:
        bag.write_joint_states('/xarm/joint_states', stamps, XARM, q, dq, i)
    with open_bag(tmp_path / 'b') as opened:
        assert len(opened.files) > 1
        fast = read_joint_states(opened)
        generic = read_joint_states(opened, decoder='generic')
    np.testing.assert_array_equal(fast.position, q)
    np.testing.assert_array_equal(generic.position, q)
    np.testing.assert_array_equal(generic.stamp_ns, stamps)


def test_qos_mismatch_rosbags_yields_nothing_this_reader_yields_all(tmp_path):
    """With metadata.yaml's QoS unlike the channels', rosbags' Reader yields nothing; ours all."""
    path = small_bag(tmp_path / 'b')
    meta_path = path / 'metadata.yaml'
    meta = yaml.safe_load(meta_path.read_text())
    for topic in meta['rosbag2_bagfile_information']['topics_with_message_count']:
        profile = topic['topic_metadata']['offered_qos_profiles'][0]
        profile.update(history='keep_last', depth=10, reliability='best_effort')
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    with RosbagsReader(path) as reader:
        assert reader.message_count == 25  # it believes the metadata
        assert sum(1 for _ in reader.messages()) == 0  # and yields nothing
    with open_bag(path) as bag:
        assert sum(1 for _ in bag.messages()) == 25
        assert len(read_joint_states(bag)) == 20


def test_metadata_qos_is_not_needed_to_match(tmp_path):
    """Our reader yields the same with the original and with a QoS-mismatched metadata.yaml."""
    path = small_bag(tmp_path / 'b')
    before = list(open_bag(path).raw_messages())
    meta_path = path / 'metadata.yaml'
    meta_path.write_text(meta_path.read_text().replace('reliable', 'best_effort'))
    with open_bag(path) as bag:
        assert list(bag.raw_messages()) == before


def test_rosbag2_file_and_message_compression(tmp_path):
    """Bags with rosbag2 file (.mcap.zstd) or message compression read back."""
    entries, (_, q, _, _) = arm_entries(10, kind='object')
    for mode in (CompressionMode.FILE, CompressionMode.MESSAGE):
        path = write_rosbags(tmp_path / mode.name, entries, mode)
        np.testing.assert_array_equal(read_joint_states(path).position, q)


def test_directory_without_metadata_reads_mcap_files_with_a_warning(tmp_path, caplog):
    """A directory with .mcap files and no metadata.yaml is read in split order, warning once."""
    entries, (_, q, _, _) = arm_entries(12)
    bag = tmp_path / 'crashed'
    bag.mkdir()
    write_mcap_ros2(bag / 'crashed_10.mcap', entries[8:])
    write_mcap_ros2(bag / 'crashed_2.mcap', entries[:8])
    with caplog.at_level(logging.WARNING, logger='nullspace_collision.bag.reader'):
        arrays = read_joint_states(bag)
    np.testing.assert_array_equal(arrays.position, q)
    assert sum('no metadata.yaml' in r.getMessage() for r in caplog.records) == 1


def test_messages_decode_like_rosbags(tmp_path):
    """messages() yields, per message, what rosbags decodes from the same bytes."""
    path = small_bag(tmp_path / 'b')
    with open_bag(path) as bag:
        decoded = list(bag.messages())
        raw = list(bag.raw_messages())
    assert len(decoded) == 25
    for (topic, msgtype, t, message), (topic2, msgtype2, t2, data) in zip(decoded, raw,
                                                                           strict=True):
        assert (topic, msgtype, t) == (topic2, msgtype2, t2)
        assert plain(message) == plain(TS.deserialize_cdr(data, msgtype))


def test_chunks_without_the_wanted_topic_are_not_decompressed(tmp_path):
    """A damaged chunk holding only another topic does not stop reading the joint states."""
    stamps, q, dq, i = arm_arrays(50)
    with BagWriter(tmp_path / 'b', chunk_size=4096) as bag:
        bag.add_topic('/camera', 'std_msgs/msg/String')
        for k in range(50):
            bag.write('/camera', int(stamps[0]) - 1, {'data': f'frame {k} ' * 200})
        bag.write_joint_states('/xarm/joint_states', stamps, XARM, q, dq, i)
    mcap = tmp_path / 'b' / 'b_0.mcap'
    with open(mcap, 'rb') as stream:
        first = make_reader(stream).get_summary().chunk_indexes[0]
    data = bytearray(mcap.read_bytes())
    data[first.chunk_start_offset + first.chunk_length // 2] ^= 0x55
    mcap.write_bytes(bytes(data))
    np.testing.assert_array_equal(read_joint_states(tmp_path / 'b').position, q)
    with pytest.raises(BagFormatError, match=f'at byte {first.chunk_start_offset}, Chunk'):
        with open_bag(tmp_path / 'b') as bag:
            list(bag.messages())


@pytest.mark.parametrize('index_types', [IndexType.ALL, IndexType.CHUNK, IndexType.NONE])
@pytest.mark.parametrize('repeat', [True, False])
@pytest.mark.parametrize('use_chunking', [True, False])
@pytest.mark.parametrize('use_statistics', [True, False])
def test_every_summary_layout_of_the_mcap_writer_reads(tmp_path, index_types, repeat,
                                                       use_chunking, use_statistics):
    """Any mcap Writer summary layout reads in full (incomplete ones front to back)."""
    path = tmp_path / 'x.mcap'
    stamps, q, dq, i = arm_arrays(10)
    with open(path, 'wb') as stream:
        writer = McapWriter(stream, chunk_size=300, compression=CompressionType.NONE,
                            index_types=index_types, repeat_channels=repeat,
                            repeat_schemas=repeat, use_chunking=use_chunking,
                            use_statistics=use_statistics)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(JS, 'ros2msg', TS.generate_msgdef(JS, ros_version=2)[0]
                                        .encode())
        channel = writer.register_channel('/joint_states', 'cdr', schema)
        for k, t in enumerate(stamps):
            writer.add_message(channel, int(t), cdr(js_message(t, XARM, q[k], dq[k], i[k])),
                               int(t))
        writer.finish()
    with open_bag(path) as bag:
        assert bag.topics['/joint_states'].count == 10 and bag.message_count == 10
        arrays = read_joint_states(bag)
    np.testing.assert_array_equal(arrays.position, q)
    np.testing.assert_array_equal(arrays.stamp_ns, stamps)


# -- unrelated topics and types -----------------------------------------------------------------


def odd_channels_bag(path):
    """Write a bare .mcap with a JointState topic and four topics that cannot be decoded."""
    with open(path, 'wb') as stream:
        writer = McapWriter(stream, compression=CompressionType.NONE)
        writer.start(profile='ros2', library='test')
        js = writer.register_schema(JS, 'ros2msg', TS.generate_msgdef(JS, ros_version=2)[0]
                                    .encode())
        garbage = writer.register_schema('pkg/msg/Broken', 'ros2msg', b'float64[[ x !!\n')
        custom = writer.register_schema('pkg/msg/Custom', 'ros2msg', b'')
        jschema = writer.register_schema('Point', 'jsonschema', b'{}')
        channels = {
            '/xarm/joint_states': writer.register_channel('/xarm/joint_states', 'cdr', js),
            '/broken': writer.register_channel('/broken', 'cdr', garbage),
            '/custom': writer.register_channel('/custom', 'cdr', custom),
            '/json': writer.register_channel('/json', 'json', jschema),
            '/noschema': writer.register_channel('/noschema', 'cdr', 0),
        }
        stamps, q, dq, i = arm_arrays(5)
        for k, t in enumerate(stamps):
            data = cdr(js_message(t, XARM, q[k], dq[k], i[k]))
            writer.add_message(channels['/xarm/joint_states'], int(t), data, int(t))
            for name in ('/broken', '/custom', '/noschema'):
                writer.add_message(channels[name], int(t), b'\x00\x01\x00\x00\x01', int(t))
            writer.add_message(channels['/json'], int(t), b'{"x": 1}', int(t))
        writer.finish()
    return path, q


def test_unrelated_undecodable_topics_are_skipped_and_logged_once(tmp_path, caplog):
    """Topics that cannot be decoded are listed with a reason, logged once, and not yielded."""
    path, q = odd_channels_bag(tmp_path / 'odd.mcap')
    with caplog.at_level(logging.INFO, logger='nullspace_collision.bag.reader'):
        with open_bag(path) as bag:
            assert set(bag.skipped) == {'/broken', '/custom', '/json', '/noschema'}
            assert 'does not parse' in bag.skipped['/broken']
            assert 'no definition' in bag.skipped['/custom']
            assert 'json' in bag.skipped['/json']
            assert 'no schema' in bag.skipped['/noschema']
            assert {t for t, *_ in bag.messages()} == {'/xarm/joint_states'}
            with pytest.raises(BagFormatError, match='/broken.*cannot be decoded'):
                list(bag.messages(['/broken']))
            np.testing.assert_array_equal(read_joint_states(bag).position, q)
    skips = [r for r in caplog.records if 'skipping' in r.getMessage()]
    assert len(skips) == 1 and '/json' in skips[0].getMessage()


def test_definition_without_dependencies_falls_back_to_jazzy_types(tmp_path):
    """A schema holding the bare .msg text (no dependency blocks) still decodes."""
    path = tmp_path / 'bare.mcap'
    bare = 'std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n' \
           'float64[] effort\n'
    with open(path, 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(JS, 'ros2msg', bare.encode())
        channel = writer.register_channel('/joint_states', 'cdr', schema)
        writer.add_message(channel, T0, cdr(js_message(T0, ['a'], [1.5])), T0)
        writer.finish()
    arrays = read_joint_states(path)
    assert arrays.names == ('a',) and arrays.position[0, 0] == 1.5


# -- joint states matched by name ---------------------------------------------------------------


def shuffled_entries(n, seed=3):
    """Return JointState dicts with shuffled names, sometimes a gripper or no velocity.

    Also returns the expected arrays over XARM + ['drive_joint'] (NaN where absent).
    """
    rng = np.random.default_rng(seed)
    names = XARM + ['drive_joint']
    expect = {f: np.full((n, 7), np.nan) for f in ('position', 'velocity', 'effort')}
    entries = []
    for k in range(n):
        carried = list(rng.permutation(6 + bool(rng.random() < 0.3)))
        msg_names = [names[j] for j in carried]
        values = {f: rng.normal(size=len(carried)) for f in expect}
        if rng.random() < 0.4:
            values['velocity'] = np.array([])
        for field, arr in values.items():
            if arr.size:
                expect[field][k, carried] = arr
        entries.append(('/xarm/joint_states', JS, T0 + DT * k,
                        js_dict(T0 + DT * k, msg_names, values['position'], values['velocity'],
                                values['effort'])))
    return entries, expect


@pytest.mark.parametrize('decoder', ['auto', 'generic'])
def test_names_reordered_and_extra_gripper_are_matched_by_name(tmp_path, decoder):
    """Columns follow joint names whatever the order in each message; NaN where absent."""
    entries, expect = shuffled_entries(60)
    path = write_mcap_ros2(tmp_path / 'x.mcap', entries)
    arrays = read_joint_states(path, joint_names=XARM + ['drive_joint'], decoder=decoder)
    for field, values in expect.items():
        np.testing.assert_array_equal(getattr(arrays, field), values)


def test_joint_names_select_and_order_columns(tmp_path):
    """joint_names picks a subset in the asked order; the default is first-appearance order."""
    entries, expect = shuffled_entries(40, seed=5)
    path = write_mcap_ros2(tmp_path / 'x.mcap', entries)
    subset = read_joint_states(path, joint_names=['joint3', 'joint1'])
    np.testing.assert_array_equal(subset.position, expect['position'][:, [2, 0]])
    everything = read_joint_states(path)
    assert sorted(everything.names) == sorted(XARM + ['drive_joint'])
    assert everything.names[:6] == tuple(entries[0][3]['name'][:6])


def test_missing_joints_error_lists_them(tmp_path):
    """Asking for joints no message carries is a BagFormatError naming them and the present."""
    entries, _ = arm_entries(5)
    path = write_mcap_ros2(tmp_path / 'x.mcap', entries)
    with pytest.raises(BagFormatError, match=r'joint7, drive_joint missing.*joint1, joint2'):
        read_joint_states(path, joint_names=['joint1', 'joint7', 'drive_joint'])


def test_duplicate_joint_names_are_an_error(tmp_path):
    """A message naming one joint twice is a BagFormatError naming the joint and the time."""
    entries = [('/joint_states', JS, T0, js_dict(T0, ['a', 'b', 'a'], [1, 2, 3]))]
    path = write_mcap_ros2(tmp_path / 'x.mcap', entries)
    for decoder in ('auto', 'generic'):
        with pytest.raises(BagFormatError, match=f"logged at {T0} ns.*'a' appears twice"):
            read_joint_states(path, decoder=decoder)


def test_metadata_file_path_opens_its_bag(tmp_path):
    """Passing the metadata.yaml itself opens the bag directory."""
    path = small_bag(tmp_path / 'b')
    with open_bag(path / 'metadata.yaml') as bag:
        assert bag.path == path and bag.topics['/flag'].count == 5


def test_rows_follow_log_time(tmp_path):
    """Rows come out sorted by log time even when the file stores them out of order."""
    entries, (stamps, q, _, _) = arm_entries(20)
    order = np.random.default_rng(1).permutation(20)
    path = write_mcap_ros2(tmp_path / 'x.mcap', [entries[k] for k in order])
    arrays = read_joint_states(path)
    np.testing.assert_array_equal(arrays.log_time_ns, stamps)
    np.testing.assert_array_equal(arrays.position, q)
    assert not arrays.position.flags.writeable


def test_rclpy_serialized_bytes_decode_on_both_paths(tmp_path):
    """Bytes from rclpy's serializer (garbage padding, trailing bytes) decode on both paths."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    rng = np.random.default_rng(7)
    expected = []
    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/joint_states', JS)
        for k in range(30):
            n = int(rng.integers(1, 8))
            msg = JointState()
            msg.header.stamp.sec, msg.header.frame_id = k, 'f' * int(rng.integers(0, 5))
            msg.name = [f'j{m}' for m in range(n)]
            msg.position = rng.normal(size=n).tolist()
            msg.effort = rng.normal(size=n).tolist() if k % 3 else []
            expected.append(msg)
            bag.write('/joint_states', k, serialize_message(msg))
    fast = read_joint_states(tmp_path / 'b', joint_names=[f'j{m}' for m in range(7)])
    generic = read_joint_states(tmp_path / 'b', joint_names=[f'j{m}' for m in range(7)],
                                decoder='generic')
    for k, msg in enumerate(expected):
        n = len(msg.name)
        np.testing.assert_array_equal(fast.position[k, :n], msg.position)
        assert np.isnan(fast.position[k, n:]).all()
        assert np.isnan(fast.velocity[k]).all()
        if msg.effort:
            np.testing.assert_array_equal(fast.effort[k, :n], msg.effort)
    for field in ('stamp_ns', 'position', 'velocity', 'effort'):
        np.testing.assert_array_equal(getattr(fast, field), getattr(generic, field))


names_st = st.lists(st.text('abcdefgh_0123456789', min_size=0, max_size=9), min_size=0,
                    max_size=8, unique=True)


@settings(max_examples=200, derandomize=True, deadline=None)
@given(
    names=names_st,
    frame=st.text(min_size=0, max_size=12),
    fields=st.tuples(st.booleans(), st.booleans(), st.booleans()),
    sec=st.integers(0, 2**31 - 1), nanosec=st.integers(0, 999_999_999),
    seed=st.integers(0, 2**32 - 1),
)
def test_fast_path_equals_rosbags_on_any_joint_state(names, frame, fields, sec, nanosec, seed):
    """The numpy fast path decodes any JointState exactly as rosbags' deserializer does."""
    rng = np.random.default_rng(seed)
    n = len(names)
    arrays = [rng.normal(size=n) if keep else np.array([]) for keep in fields]
    data = cdr(js_message(sec * 10**9 + nanosec, names, *arrays, frame_id=frame))
    reference = TS.deserialize_cdr(data, JS)
    layout = joint_state_layout(data)
    assert layout is not None and layout.names == tuple(names) and layout.frame_id == frame
    (block,), others = decode_joint_states([data, data])
    assert others == [] and block.names == tuple(reference.name)
    assert list(block.index) == [0, 1]
    assert block.stamp_ns[0] == sec * 10**9 + nanosec
    for field in ('position', 'velocity', 'effort'):
        got, want = getattr(block, field), getattr(reference, field)
        if want.size == 0:
            assert got is None
        else:
            np.testing.assert_array_equal(got[1], want)


def test_fields_longer_or_shorter_than_the_names_are_a_bag_format_error(tmp_path):
    """A position with fewer values than names is a BagFormatError naming it, on both paths."""
    message = js_message(T0, ['a', 'b', 'c'], [1.0, 2.0])
    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/joint_states', JS)
        bag.write('/joint_states', T0, cdr(message))
    for decoder in ('auto', 'generic'):
        with pytest.raises(BagFormatError, match=f'logged at {T0} ns.*position has 2 values'):
            read_joint_states(tmp_path / 'b', decoder=decoder)


def test_fast_path_groups_layouts_and_big_endian_goes_generic(tmp_path):
    """Messages of several layouts and big-endian CDR decode the same on both paths."""
    entries, _ = shuffled_entries(30, seed=11)
    path = tmp_path / 'mixed.mcap'
    with open(path, 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(JS, 'ros2msg', TS.generate_msgdef(JS, ros_version=2)[0]
                                        .encode())
        channel = writer.register_channel('/joint_states', 'cdr', schema)
        for k, (_, _, t, d) in enumerate(entries):
            message = js_message(t, d['name'], d['position'], d['velocity'], d['effort'])
            data = bytes(TS.serialize_cdr(message, JS, little_endian=bool(k % 4)))
            writer.add_message(channel, t, data, t)
        writer.finish()
    fast = read_joint_states(path)
    generic = read_joint_states(path, decoder='generic', joint_names=fast.names)
    for field in ('stamp_ns', 'position', 'velocity', 'effort'):
        np.testing.assert_array_equal(getattr(fast, field), getattr(generic, field))


# -- choosing the topic -------------------------------------------------------------------------


def several_topics_bag(path, topics):
    entries = []
    for topic in topics:
        entries += arm_entries(3, topic=topic)[0]
    return write_mcap_ros2(path, entries)


def test_topic_choice_prefers_xarm_joint_states(tmp_path):
    """With several JointState topics, the one under /xarm ending in joint_states is chosen."""
    path = several_topics_bag(tmp_path / 'a.mcap', ['/detector/null_space_torque',
                                                    '/xarm/joint_states', '/joint_states'])
    assert read_joint_states(path).topic == '/xarm/joint_states'


def test_topic_choice_falls_back_to_a_single_joint_states_name(tmp_path):
    """Without /xarm, a single topic named .../joint_states is chosen over detector outputs."""
    path = several_topics_bag(tmp_path / 'a.mcap', ['/detector/external_torque',
                                                    '/mock_xarm/joint_states'])
    assert read_joint_states(path).topic == '/mock_xarm/joint_states'


def test_ambiguous_topics_are_an_error_listing_them(tmp_path):
    """Two equally good JointState topics are a BagFormatError that lists both."""
    path = several_topics_bag(tmp_path / 'a.mcap', ['/a/joint_states', '/b/joint_states'])
    with pytest.raises(BagFormatError, match='/a/joint_states, /b/joint_states.*topic='):
        read_joint_states(path)
    assert read_joint_states(path, topic='/b/joint_states').topic == '/b/joint_states'


def test_no_joint_state_topic_lists_the_topics(tmp_path):
    """A bag without JointState is a BagFormatError listing its topics with types."""
    path = write_mcap_ros2(tmp_path / 'a.mcap', [('/flag', 'std_msgs/msg/Bool', T0,
                                                  {'data': True})])
    with pytest.raises(BagFormatError, match=r'no sensor_msgs/msg/JointState topic.*'
                                             r'/flag \(std_msgs/msg/Bool, 1\)'):
        read_joint_states(path)
    with pytest.raises(BagFormatError, match='is std_msgs/msg/Bool'):
        read_joint_states(path, topic='/flag')


# -- other topics as arrays ---------------------------------------------------------------------


def truth_entries(n=25):
    entries = []
    for k in range(n):
        t = T0 + DT * k
        stamp = {'sec': t // 10**9, 'nanosec': t % 10**9}
        entries += [
            ('/mock_xarm/ground_truth/collision', 'std_msgs/msg/Bool', t, {'data': k % 3 == 0}),
            ('/mock_xarm/command_number', 'std_msgs/msg/Int32', t, {'data': k - 5}),
            ('/detector/null_space_torque_norm', 'std_msgs/msg/Float64', t, {'data': k / 7}),
            ('/mock_xarm/ground_truth/collision_wrench', 'geometry_msgs/msg/WrenchStamped', t,
             {'header': {'stamp': stamp, 'frame_id': 'link_base'},
              'wrench': {'force': {'x': k, 'y': 2.0, 'z': 3.0},
                         'torque': {'x': 0.5, 'y': -k, 'z': 0.0}}}),
        ]
    return entries


def test_topic_arrays_for_truth_and_detector_types(tmp_path):
    """Bool, Int32, Float64 and WrenchStamped topics become (log_time_ns, values) arrays."""
    path = write_mcap_ros2(tmp_path / 't.mcap', truth_entries())
    k = np.arange(25)
    times = T0 + DT * k
    t, v = read_topic_arrays(path, '/mock_xarm/ground_truth/collision')
    np.testing.assert_array_equal(t, times)
    assert v.dtype == bool and (v == (k % 3 == 0)).all()
    _, v = read_topic_arrays(path, '/mock_xarm/command_number')
    assert v.dtype == np.int32 and (v == k - 5).all()
    _, v = read_topic_arrays(path, '/detector/null_space_torque_norm')
    np.testing.assert_array_equal(v, k / 7)
    _, v = read_topic_arrays(path, '/mock_xarm/ground_truth/collision_wrench')
    assert v.shape == (25, 6)
    np.testing.assert_array_equal(v[:, 0], k)
    np.testing.assert_array_equal(v[:, 4], -k)
    _, v = read_topic_arrays(path, '/mock_xarm/ground_truth/collision_wrench',
                             field='header.stamp')
    np.testing.assert_array_equal(v, times)
    _, v = read_topic_arrays(path, '/mock_xarm/ground_truth/collision_wrench',
                             field='wrench.torque')
    assert v.shape == (25, 3)


def test_topic_arrays_flatten_any_message_of_numbers(tmp_path):
    """A message field made of numbers (Pose) becomes its numbers in field order; a string no."""
    entries = [('/pose', 'geometry_msgs/msg/PoseStamped', T0 + k,
                {'header': {'stamp': {'sec': 0, 'nanosec': k}, 'frame_id': 'base'},
                 'pose': {'position': {'x': k, 'y': 1.0, 'z': 2.0},
                          'orientation': {'x': 0.0, 'y': 0.0, 'z': 0.5, 'w': -k}}})
               for k in range(3)]
    path = write_mcap_ros2(tmp_path / 'p.mcap', entries)
    _, v = read_topic_arrays(path, '/pose', field='pose')
    np.testing.assert_array_equal(v, [[k, 1, 2, 0, 0, 0.5, -k] for k in range(3)])
    with pytest.raises(InvalidValue, match='maps to an array'):
        read_topic_arrays(path, '/pose', field='header')


def test_topic_arrays_fast_path_equals_generic(tmp_path):
    """The scalar fast path returns the same arrays as rosbags decoding."""
    path = write_mcap_ros2(tmp_path / 't.mcap', truth_entries())
    for topic in ('/mock_xarm/ground_truth/collision', '/mock_xarm/command_number',
                  '/detector/null_space_torque_norm'):
        fast = read_topic_arrays(path, topic)
        generic = read_topic_arrays(path, topic, decoder='generic')
        np.testing.assert_array_equal(fast.values, generic.values)
        assert fast.values.dtype == generic.values.dtype


def test_topic_arrays_bad_field_names_the_fields(tmp_path):
    """An unknown field is InvalidValue listing the fields; no default is InvalidValue too."""
    path = write_mcap_ros2(tmp_path / 't.mcap', truth_entries(2) + [
        ('/diag', 'diagnostic_msgs/msg/DiagnosticArray', T0,
         {'header': {'stamp': {'sec': 0, 'nanosec': 0}, 'frame_id': ''}, 'status': []})])
    with pytest.raises(InvalidValue, match=r'header, wrench'):
        read_topic_arrays(path, '/mock_xarm/ground_truth/collision_wrench', field='force')
    with pytest.raises(InvalidValue, match='no default'):
        read_topic_arrays(path, '/diag')
    with pytest.raises(BagFormatError, match="no topic '/nope'"):
        read_topic_arrays(path, '/nope')


# -- clear errors -------------------------------------------------------------------------------


def test_missing_path(tmp_path):
    """A path that does not exist is a BagFormatError naming it."""
    with pytest.raises(BagFormatError, match='nowhere: no such bag'):
        open_bag(tmp_path / 'nowhere')


def test_directory_that_is_not_a_bag(tmp_path):
    """A directory without metadata.yaml or .mcap files is not a bag."""
    (tmp_path / 'notes.txt').write_text('hello')
    with pytest.raises(BagFormatError, match='not a bag: no metadata.yaml and no .mcap'):
        open_bag(tmp_path)


def test_file_that_is_not_mcap(tmp_path):
    """A file without the MCAP magic is a BagFormatError naming it."""
    path = tmp_path / 'x.mcap'
    path.write_bytes(b'PK\x03\x04' + bytes(100))
    with pytest.raises(BagFormatError, match=r'x\.mcap: not an MCAP file'):
        open_bag(path)
    db3 = tmp_path / 'old.db3'
    db3.write_bytes(b'SQLite format 3\x00')
    with pytest.raises(BagFormatError, match='sqlite3'):
        open_bag(db3)


def test_truncated_file_names_file_and_offset(tmp_path):
    """A file cut short (recorder killed) is a BagFormatError naming file, byte and a remedy."""
    path = small_bag(tmp_path / 'b')
    mcap = path / 'b_0.mcap'
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagFormatError, match=rf'b_0\.mcap: truncated .*byte {len(data) // 2 - 8}'
                                             r'.*mcap recover'):
        open_bag(path)


def test_corrupt_chunk_names_the_chunk_offset(tmp_path):
    """A flipped byte inside a compressed chunk is reported with the chunk's byte offset."""
    path = small_bag(tmp_path / 'b')
    mcap = path / 'b_0.mcap'
    data = bytearray(mcap.read_bytes())
    data[200] ^= 0xFF
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagFormatError, match=r'b_0\.mcap: at byte \d+, Chunk record'):
        read_joint_states(path)


def test_zstd_frame_claiming_terabytes_is_a_bag_format_error(tmp_path):
    """A chunk whose zstd frame header claims 4 TiB is a BagFormatError naming the chunk."""
    path = small_bag(tmp_path / 'b')
    mcap = path / 'b_0.mcap'
    with open(mcap, 'rb') as stream:
        first = make_reader(stream).get_summary().chunk_indexes[0]
    frame = io.BytesIO()
    compressor = zstandard.ZstdCompressor().stream_writer(frame, size=2**42, closefd=False)
    compressor.write(bytes(100))
    compressor.flush(zstandard.FLUSH_BLOCK)
    data = bytearray(mcap.read_bytes())
    at = first.chunk_start_offset + 9 + 28 + 4 + len('zstd') + 8  # the compressed records
    data[at:at + len(frame.getvalue())] = frame.getvalue()
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagFormatError, match=f'at byte {first.chunk_start_offset}, Chunk'):
        read_joint_states(path)


def test_joint_state_definition_without_a_field_is_a_bag_format_error(tmp_path):
    """A bag whose own JointState definition lacks velocity raises BagFormatError naming it."""
    path = tmp_path / 'odd.mcap'
    text = 'std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] effort\n'
    with open(path, 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros2', library='test')
        channel = writer.register_channel(
            '/joint_states', 'cdr', writer.register_schema(JS, 'ros2msg', text.encode()))
        writer.add_message(channel, T0, cdr(js_message(T0, ['a'], [1.5], [], [2.0])), T0)
        writer.finish()
    with pytest.raises(BagFormatError, match=f"logged at {T0} ns.*no attribute 'velocity'"):
        read_joint_states(path)


def test_listed_file_missing_and_bad_metadata(tmp_path):
    """A listed file that is missing, or unparsable metadata.yaml, is a BagFormatError."""
    path = small_bag(tmp_path / 'b')
    shutil.copy(path / 'b_0.mcap', tmp_path / 'keep.mcap')
    (path / 'b_0.mcap').unlink()
    with pytest.raises(BagFormatError, match="'b_0.mcap' is listed in metadata.yaml but missing"):
        open_bag(path)
    (path / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed\n')
    with pytest.raises(BagFormatError, match=r'metadata.yaml: not valid YAML at line \d+'):
        open_bag(path)


# -- metadata versions --------------------------------------------------------------------------


QOS_V8 = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n'
          '    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n'
          '    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n'
          '    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false')


def metadata_text(version, name):
    """A minimal metadata.yaml of ``version`` as rosbag2 of that era wrote it, by hand."""
    topic = {'name': '/xarm/joint_states', 'type': JS, 'serialization_format': 'cdr'}
    if version >= 9:
        topic['offered_qos_profiles'] = [{
            'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
            'durability': 'volatile', 'deadline': {'sec': 9223372036, 'nsec': 854775807},
            'lifespan': {'sec': 9223372036, 'nsec': 854775807}, 'liveliness': 'automatic',
            'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
            'avoid_ros_namespace_conventions': False}]
    else:
        topic['offered_qos_profiles'] = QOS_V8
    if version >= 7:
        topic['type_description_hash'] = 'RIHS01_' + '0' * 64
    info = {
        'version': version, 'storage_identifier': 'mcap',
        'duration': {'nanoseconds': 9 * DT}, 'starting_time': {'nanoseconds_since_epoch': T0},
        'message_count': 10,
        'topics_with_message_count': [{'topic_metadata': topic, 'message_count': 10}],
        'compression_format': '', 'compression_mode': '', 'relative_file_paths': [name],
    }
    if version >= 5:
        info['files'] = [{'path': name, 'starting_time': {'nanoseconds_since_epoch': T0},
                          'duration': {'nanoseconds': 9 * DT}, 'message_count': 10}]
    if version >= 6:
        info['custom_data'] = {'operator': 'okabe'} if version == 6 else None
    if version >= 8:
        info['ros_distro'] = 'jazzy' if version == 9 else 'iron'
    return yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False)


@pytest.mark.parametrize('version', [4, 5, 6, 7, 8, 9])
def test_metadata_versions_4_to_9(tmp_path, version):
    """Hand-written metadata.yaml of versions 4 to 9 parse, QoS normalized, and the bag reads."""
    entries, (_, q, _, _) = arm_entries(10)
    bag = tmp_path / f'v{version}'
    bag.mkdir()
    write_mcap_ros2(bag / f'v{version}_0.mcap', entries)
    (bag / 'metadata.yaml').write_text(metadata_text(version, f'v{version}_0.mcap'))
    meta = read_metadata(bag)
    assert meta.version == version and meta.relative_file_paths == (f'v{version}_0.mcap',)
    (topic,) = meta.topics
    assert topic.message_count == 10
    assert topic.offered_qos_profiles[0]['reliability'] == 'reliable'
    assert topic.offered_qos_profiles[0]['durability'] == 'volatile'
    assert topic.offered_qos_profiles[0]['history'] == 'unknown'
    assert len(meta.files) == (1 if version >= 5 else 0)
    assert meta.ros_distro == {8: 'iron', 9: 'jazzy'}.get(version)
    assert dict(meta.custom_data) == ({'operator': 'okabe'} if version == 6 else {})
    np.testing.assert_array_equal(read_joint_states(bag).position, q)


def test_metadata_errors_name_the_key(tmp_path):
    """A version before 4, a missing key or a wrong type is a BagFormatError naming the key."""
    bag = tmp_path / 'b'
    bag.mkdir()
    text = metadata_text(9, 'b_0.mcap')
    (bag / 'metadata.yaml').write_text(text.replace('version: 9', 'version: 3'))
    with pytest.raises(BagFormatError, match='version is 3, expected 4 to 9'):
        read_metadata(bag)
    (bag / 'metadata.yaml').write_text(text.replace('relative_file_paths', 'files_paths'))
    with pytest.raises(BagFormatError, match='relative_file_paths is missing'):
        read_metadata(bag)
    (bag / 'metadata.yaml').write_text(text.replace('storage_identifier: mcap',
                                                    'storage_identifier: 7'))
    with pytest.raises(BagFormatError, match="storage_identifier is 7, expected a str"):
        read_metadata(bag)
    (bag / 'metadata.yaml').write_text(text.replace('storage_identifier: mcap',
                                                    'storage_identifier: sqlite3'))
    with pytest.raises(BagFormatError, match="'sqlite3'; this package reads MCAP bags only"):
        open_bag(bag)


# -- corrupt input: fuzzed ----------------------------------------------------------------------


def exercise(path: Path) -> None:
    """Read everything the way users do; only BagFormatError may escape."""
    with open_bag(path) as bag:
        list(bag.messages())
        if any(t.msgtype == JS for t in bag.topics.values()):
            read_joint_states(bag)
            read_joint_states(bag, decoder='generic')
        if '/flag' in bag.topics and bag.topics['/flag'].msgtype == 'std_msgs/msg/Bool':
            read_topic_arrays(bag, '/flag')


def uncompressed_bag_without_crcs(path):
    """Like ``ros2 bag record -s mcap`` by default: uncompressed chunks, no chunk CRC."""
    stamps, q, dq, i = arm_arrays(12)
    with open(path, 'wb') as stream:
        writer = McapWriter(stream, compression=CompressionType.NONE, enable_crcs=False,
                            chunk_size=400)
        writer.start(profile='ros2', library='test')
        js = writer.register_schema(JS, 'ros2msg',
                                    TS.generate_msgdef(JS, ros_version=2)[0].encode())
        flag = writer.register_schema('std_msgs/msg/Bool', 'ros2msg', b'bool data\n')
        jc = writer.register_channel('/xarm/joint_states', 'cdr', js)
        fc = writer.register_channel('/flag', 'cdr', flag)
        for k, t in enumerate(stamps):
            writer.add_message(jc, int(t), cdr(js_message(t, XARM, q[k], dq[k], i[k])), int(t))
            writer.add_message(fc, int(t), b'\x00\x01\x00\x00\x01', int(t))
        writer.finish()
    return path


@pytest.fixture(scope='module')
def fuzz_sources(tmp_path_factory):
    base = tmp_path_factory.mktemp('fuzz')
    return {
        'zstd': (small_bag(base / 'z') / 'z_0.mcap').read_bytes(),
        'lz4': (small_bag(base / 'l', 'lz4') / 'l_0.mcap').read_bytes(),
        'plain': uncompressed_bag_without_crcs(base / 'p.mcap').read_bytes(),
    }


def mutate(data: bytes, flips, cut) -> bytes:
    out = bytearray(data)
    for position, mask in flips:
        out[position % len(out)] ^= mask
    return bytes(out[:cut]) if cut is not None else bytes(out)


@pytest.mark.timeout(120)
@pytest.mark.parametrize('source', ['zstd', 'lz4', 'plain'])
@settings(max_examples=150, derandomize=True, deadline=timedelta(seconds=2),
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    flips=st.lists(st.tuples(st.integers(0, 2**20), st.integers(1, 255)), max_size=6),
    cut=st.one_of(st.none(), st.integers(0, 4000)),
)
def test_fuzzed_bags_raise_bag_format_error_or_read(tmp_path, fuzz_sources, source, flips,
                                                    cut):
    """Random byte flips and truncations never raise anything but BagFormatError, nor hang."""
    path = tmp_path / 'fuzz.mcap'
    path.write_bytes(mutate(fuzz_sources[source], flips, cut))
    try:
        exercise(path)
    except BagFormatError:
        pass


@pytest.mark.timeout(60)
@settings(max_examples=150, derandomize=True, deadline=timedelta(seconds=2))
@given(flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(1, 255)), min_size=1,
                      max_size=4),
       cut=st.one_of(st.none(), st.integers(0, 300)))
def test_fuzzed_joint_state_bytes_raise_bag_format_error_or_decode(flips, cut):
    """Corrupt JointState CDR makes the fast path raise BagFormatError or decode, never else."""
    data = cdr(js_message(T0, XARM + ['drive_joint'], np.arange(7.0), [], np.ones(7), 'base'))
    try:
        decode_joint_states([mutate(data, flips, cut)])
    except BagFormatError:
        pass


@pytest.mark.timeout(60)
@settings(max_examples=60, derandomize=True, deadline=timedelta(seconds=2),
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(position=st.integers(0, 10**6), char=st.sampled_from(list(':-[]{}\n #&*!|>\'"%@`0a')))
def test_fuzzed_metadata_raise_bag_format_error_or_read(tmp_path, position, char):
    """A metadata.yaml with one character changed reads or raises BagFormatError."""
    bag = tmp_path / 'm'
    if not bag.exists():
        small_bag(bag)
        (tmp_path / 'original.yaml').write_text((bag / 'metadata.yaml').read_text())
    text = (tmp_path / 'original.yaml').read_text()
    k = position % len(text)
    (bag / 'metadata.yaml').write_text(text[:k] + char + text[k + 1:])
    try:
        exercise(bag)
    except BagFormatError:
        pass
