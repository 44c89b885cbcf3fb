# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.bag.writer: bags that rosbags and the mcap library read back.

Every bag is written in tmp_path and read by a library other than the writer (rosbags'
rosbag2 reader, mcap's reader with the mcap-ros2-support decoder), then by this package.
"""

from __future__ import annotations

import dataclasses

from bag_messages import DT, JS, T0, TS, XARM, js_message
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_ros2._dynamic import generate_dynamic
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_types_from_msg
import yaml

from nullspace_collision.bag import BagWriter, open_bag, read_joint_states, read_topic_arrays
from nullspace_collision.bag.cdr import encode_joint_states
from nullspace_collision.bag.definitions import message_definition
from nullspace_collision.exceptions import BagFormatError, DimensionMismatch, InvalidValue


def arm_arrays(n, seed=0):
    """Return stamps (n,) and position, velocity, effort (n, 6) from a seeded generator."""
    rng = np.random.default_rng(seed)
    return (T0 + DT * np.arange(n), rng.normal(size=(n, 6)), rng.normal(size=(n, 6)),
            rng.normal(size=(n, 6)))


def plain(value):
    """Return a message as nested dicts and lists, to compare across libraries."""
    if dataclasses.is_dataclass(value):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if hasattr(value, '__slots__') and not isinstance(value, str | bytes):
        return {name: plain(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, np.ndarray | list | tuple):
        return [plain(v) for v in value]
    return value


def wrench(t, k):
    return {'header': {'stamp': {'sec': t // 10**9, 'nanosec': t % 10**9},
                       'frame_id': 'link_base'},
            'wrench': {'force': {'x': float(k), 'y': 0.5, 'z': -1.0},
                       'torque': {'x': 0.0, 'y': 0.25, 'z': float(-k)}}}


def sample_bag(path, n=200, **options):
    """Write the kinds of topics the package records; return the arrays written."""
    stamps, q, dq, i = arm_arrays(n)
    with BagWriter(path, **options) as bag:
        bag.write_joint_states('/xarm/joint_states', stamps, XARM, q, dq, i)
        bag.add_topic('/mock_xarm/ground_truth/collision', 'std_msgs/msg/Bool')
        bag.add_topic('/mock_xarm/ground_truth/collision_wrench',
                      'geometry_msgs/msg/WrenchStamped')
        bag.add_topic('/mock_xarm/command_number', 'std_msgs/msg/Int32')
        for k in range(0, n, 10):
            t = int(stamps[k])
            bag.write('/mock_xarm/ground_truth/collision', t, {'data': k % 20 == 0})
            bag.write('/mock_xarm/ground_truth/collision_wrench', t, wrench(t, k))
            bag.write('/mock_xarm/command_number', t, {'data': k // 10})
    return stamps, q, dq, i


# -- read back by others -------------------------------------------------------------------------


def test_rosbags_reads_every_message(tmp_path):
    """The rosbags rosbag2 Reader lists the topics with counts and decodes every message."""
    stamps, q, dq, i = sample_bag(tmp_path / 'b')
    with RosbagsReader(tmp_path / 'b') as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {'/xarm/joint_states': 200, '/mock_xarm/ground_truth/collision': 20,
                          '/mock_xarm/ground_truth/collision_wrench': 20,
                          '/mock_xarm/command_number': 20}
        assert reader.ros_distro == 'jazzy' and reader.message_count == 260
        assert reader.start_time == T0
        rows = []
        for connection, t, data in reader.messages():
            message = TS.deserialize_cdr(data, connection.msgtype)
            if connection.topic == '/xarm/joint_states':
                rows.append((t, message))
    assert len(rows) == 200
    for k, (t, message) in enumerate(rows):
        assert t == stamps[k]
        assert message.name == XARM
        np.testing.assert_array_equal(message.position, q[k])
        np.testing.assert_array_equal(message.velocity, dq[k])
        np.testing.assert_array_equal(message.effort, i[k])


def test_mcap_reads_every_message_with_the_ros2_decoder(tmp_path):
    """The mcap reader with mcap-ros2-support decodes every message; channels carry QoS."""
    stamps, q, _, _ = sample_bag(tmp_path / 'b')
    with open(tmp_path / 'b' / 'b_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2'
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
            assert qos[0]['reliability'] == 'reliable'
            assert 'topic_type_hash' in channel.metadata
        positions, wrenches = [], []
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            if channel.topic == '/xarm/joint_states':
                positions.append(list(decoded.position))
                assert message.log_time == decoded.header.stamp.sec * 10**9 + \
                    decoded.header.stamp.nanosec
            elif schema.name == 'geometry_msgs/msg/WrenchStamped':
                wrenches.append(decoded.wrench.torque.z)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    np.testing.assert_array_equal(np.array(positions), q)
    assert wrenches == [float(-k) for k in range(0, 200, 10)]
    assert 'serialized_metadata' in metadata['rosbag2']
    inner = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert inner['version'] == 9 and inner['message_count'] == 260


def test_this_reader_reads_it_back(tmp_path):
    """This package's reader returns exactly what was written."""
    stamps, q, dq, i = sample_bag(tmp_path / 'b')
    arrays = read_joint_states(tmp_path / 'b')
    np.testing.assert_array_equal(arrays.stamp_ns, stamps)
    np.testing.assert_array_equal(arrays.position, q)
    np.testing.assert_array_equal(arrays.velocity, dq)
    np.testing.assert_array_equal(arrays.effort, i)
    t, v = read_topic_arrays(tmp_path / 'b', '/mock_xarm/command_number')
    np.testing.assert_array_equal(t, stamps[::10])
    np.testing.assert_array_equal(v, np.arange(20))


@pytest.mark.parametrize(('compression', 'stored'), [('zstd', 'zstd'), ('lz4', 'lz4'),
                                                      (None, '')])
def test_chunk_compression_choice(tmp_path, compression, stored):
    """Chunks are compressed as asked, and the bag reads back with rosbags either way."""
    sample_bag(tmp_path / 'b', compression=compression, chunk_size=4096)
    with open(tmp_path / 'b' / 'b_0.mcap', 'rb') as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    assert len(indexes) > 1 and {c.compression for c in indexes} == {stored}
    with RosbagsReader(tmp_path / 'b') as reader:
        assert sum(1 for _ in reader.messages()) == 260


def test_split_files_are_listed_and_read_by_rosbags(tmp_path):
    """max_file_size splits the bag into files listed in order; rosbags reads them all."""
    stamps, q, _, _ = arm_arrays(4000)
    with BagWriter(tmp_path / 'b', max_file_size=50_000, chunk_size=8192) as bag:
        bag.write_joint_states('/xarm/joint_states', stamps, XARM, q)
        files = bag.files
    meta = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert len(files) > 2
    assert info['relative_file_paths'] == [f'b_{k}.mcap' for k in range(len(files))]
    assert sum(f['message_count'] for f in info['files']) == 4000
    assert info['files'][1]['starting_time']['nanoseconds_since_epoch'] == \
        info['files'][0]['starting_time']['nanoseconds_since_epoch'] + \
        DT * info['files'][0]['message_count']
    with RosbagsReader(tmp_path / 'b') as reader:
        times = [t for _, t, _ in reader.messages()]
    np.testing.assert_array_equal(times, stamps)
    arrays = read_joint_states(tmp_path / 'b')
    np.testing.assert_array_equal(arrays.position, q)
    assert np.isnan(arrays.velocity).all() and np.isnan(arrays.effort).all()


# -- metadata.yaml --------------------------------------------------------------------------


def test_metadata_is_version_9_in_rosbag2_layout(tmp_path):
    """metadata.yaml has rosbag2's version-9 keys in order, list QoS with names, no aliases."""
    stamps, *_ = sample_bag(tmp_path / 'b', custom_data={'robot': 'xarm6'})
    text = (tmp_path / 'b' / 'metadata.yaml').read_text()
    assert '&id' not in text and '*id' not in text
    info = yaml.safe_load(text)['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy' and info['custom_data'] == {'robot': 'xarm6'}
    assert info['starting_time'] == {'nanoseconds_since_epoch': T0}
    assert info['duration'] == {'nanoseconds': int(stamps[-1] - stamps[0])}
    assert info['relative_file_paths'] == ['b_0.mcap']
    topic = info['topics_with_message_count'][0]
    assert topic['message_count'] == 200
    assert list(topic['topic_metadata']) == ['name', 'type', 'serialization_format',
                                             'offered_qos_profiles', 'type_description_hash']
    (qos,) = topic['topic_metadata']['offered_qos_profiles']
    assert qos == {'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
                   'durability': 'volatile',
                   'deadline': {'sec': 9223372036, 'nsec': 854775807},
                   'lifespan': {'sec': 9223372036, 'nsec': 854775807},
                   'liveliness': 'automatic',
                   'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
                   'avoid_ros_namespace_conventions': False}


def test_qos_given_is_merged_and_stored_in_both_places(tmp_path):
    """A partial QoS is completed from the default and lands in metadata and channel alike."""
    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray',
                      qos={'history': 'keep_last', 'depth': 10, 'durability': 'transient_local'})
    with RosbagsReader(tmp_path / 'b') as reader:
        (connection,) = reader.connections
        (profile,) = connection.ext.offered_qos_profiles
        assert profile.depth == 10 and profile.durability.name == 'TRANSIENT_LOCAL'
    with open_bag(tmp_path / 'b') as bag:
        assert bag.topics['/diagnostics'].count == 0


def test_close_on_error_keeps_what_was_written(tmp_path):
    """Leaving the context on an exception still finishes the file and metadata."""
    stamps, q, _, _ = arm_arrays(10)
    with pytest.raises(RuntimeError), BagWriter(tmp_path / 'b') as bag:
        bag.write_joint_states('/joint_states', stamps, XARM, q)
        raise RuntimeError('recorder stopped')
    np.testing.assert_array_equal(read_joint_states(tmp_path / 'b').position, q)


def test_output_is_deterministic(tmp_path):
    """The same input gives byte-identical files (no wall clock inside)."""
    sample_bag(tmp_path / 'a' / 'bag')
    sample_bag(tmp_path / 'b' / 'bag')
    for name in ('bag_0.mcap', 'metadata.yaml'):
        assert (tmp_path / 'a' / 'bag' / name).read_bytes() == \
            (tmp_path / 'b' / 'bag' / name).read_bytes()


# -- serialization ------------------------------------------------------------------------------


TEXT = st.characters(blacklist_characters='\x00', blacklist_categories=('Cs',))


@settings(max_examples=150, derandomize=True, deadline=None)
@given(
    names=st.lists(st.text(TEXT, max_size=10), max_size=8, unique=True),
    rows=st.integers(1, 4),
    frame=st.text(TEXT, max_size=12),
    fields=st.tuples(st.booleans(), st.booleans(), st.booleans()),
    seed=st.integers(0, 2**32 - 1),
)
def test_numpy_joint_state_cdr_equals_rosbags_byte_for_byte(names, rows, frame, fields, seed):
    """encode_joint_states gives exactly rosbags' serialize_cdr bytes, for any layout."""
    rng = np.random.default_rng(seed)
    n = len(names)
    stamps = rng.integers(0, 2**31 * 10**9, size=rows)
    arrays = [rng.normal(size=(rows, n)) if keep else None for keep in fields]
    encoded = encode_joint_states(stamps, names, *arrays, frame_id=frame)
    for k in range(rows):
        values = [a[k] if a is not None else () for a in arrays]
        expected = bytes(TS.serialize_cdr(js_message(stamps[k], names, *values, frame), JS))
        assert encoded[k].tobytes() == expected


def test_write_joint_states_equals_writing_messages(tmp_path):
    """write_joint_states stores the same bytes as write() of the same messages."""
    stamps, q, dq, i = arm_arrays(20)
    with BagWriter(tmp_path / 'b') as bag:
        bag.write_joint_states('/a', stamps, XARM, q, None, i, frame_id='link_base')
        bag.add_topic('/b', JS)
        for k, t in enumerate(stamps):
            bag.write('/b', int(t), js_message(t, XARM, q[k], (), i[k], 'link_base'))
    with open_bag(tmp_path / 'b') as bag:
        a = [d for _, _, _, d in bag.raw_messages(['/a'])]
        b = [d for _, _, _, d in bag.raw_messages(['/b'])]
    assert a == b


def test_messages_as_dicts_objects_and_bytes(tmp_path):
    """write() takes a dict, a rosbags message, an rclpy message or raw CDR, all the same."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Bool, Float64

    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/flag', 'std_msgs/msg/Bool')
        bag.add_topic('/norm', 'std_msgs/msg/Float64')
        bag.write('/flag', 1, {'data': True})
        bag.write('/flag', 2, TS.types['std_msgs/msg/Bool'](data=False))
        bag.write('/flag', 3, Bool(data=True))
        bag.write('/flag', 4, serialize_message(Bool(data=False)))
        bag.write('/norm', 5, Float64(data=2.5))
        bag.write('/norm', 6, {'data': 3})
    _, v = read_topic_arrays(tmp_path / 'b', '/flag')
    assert v.tolist() == [True, False, True, False]
    _, v = read_topic_arrays(tmp_path / 'b', '/norm')
    assert v.tolist() == [2.5, 3.0]


DEFAULT_TYPES = [JS, 'std_msgs/msg/Bool', 'std_msgs/msg/Int32', 'std_msgs/msg/Float64',
                 'geometry_msgs/msg/WrenchStamped', 'diagnostic_msgs/msg/DiagnosticArray',
                 'std_msgs/msg/String', 'rosgraph_msgs/msg/Clock']


@pytest.mark.parametrize('msgtype', DEFAULT_TYPES)
def test_default_definitions_parse_in_both_libraries(msgtype):
    """The built-in definitions parse with mcap-ros2-support and rosbags as the Jazzy type."""
    text = message_definition(msgtype)
    assert msgtype in generate_dynamic(msgtype, text)
    types = get_types_from_msg(text, msgtype)
    for name, (_, fields) in types.items():
        assert fields == TS.fielddefs[name][1]
    deps = len(types) - 1
    assert text.count('=' * 80 + '\nMSG: ') == deps


def test_nested_message_round_trip(tmp_path):
    """A DiagnosticArray given as nested dicts reads back equal through mcap's decoder."""
    status = {'level': 1, 'name': 'detector', 'message': 'ok', 'hardware_id': 'xarm6',
              'values': [{'key': 'tau_n', 'value': '0.3'}, {'key': 'sigma', 'value': '1.2'}]}
    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')
        bag.write('/diagnostics', 7, {'header': {'stamp': {'sec': 1, 'nanosec': 2},
                                                 'frame_id': ''}, 'status': [status]})
    with open(tmp_path / 'b' / 'b_0.mcap', 'rb') as stream:
        (_, _, _, decoded), = make_reader(
            stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
    assert plain(decoded.status[0]) == status


def test_custom_definition_round_trip(tmp_path):
    """A type unknown to the Jazzy store is written from the given msgdef and read back."""
    msgdef = 'float64[6] torque\nstring label\nbool latched\n'
    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/custom', 'my_msgs/msg/Sample', msgdef)
        bag.write('/custom', 1, {'torque': np.arange(6.0), 'label': 'a', 'latched': True})
    with open_bag(tmp_path / 'b') as bag:
        (_, msgtype, _, message), = bag.messages()
    assert msgtype == 'my_msgs/msg/Sample'
    assert message.torque.tolist() == list(range(6)) and message.latched
    _, v = read_topic_arrays(tmp_path / 'b', '/custom', field='torque')
    assert v.shape == (1, 6)


# -- clear errors -------------------------------------------------------------------------------


def test_path_must_be_new_or_empty(tmp_path):
    """Writing into a non-empty directory is refused, naming the path."""
    (tmp_path / 'b').mkdir()
    (tmp_path / 'b' / 'x').write_text('')
    with pytest.raises(InvalidValue, match='does not exist yet'):
        BagWriter(tmp_path / 'b')
    with pytest.raises(InvalidValue, match='compression'):
        BagWriter(tmp_path / 'c', compression='gzip')
    with pytest.raises(InvalidValue, match='max_file_size'):
        BagWriter(tmp_path / 'd', max_file_size=10)


def test_add_topic_errors(tmp_path):
    """Duplicate topics, unknown types without msgdef, bad msgdefs and bad QoS are refused."""
    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/a', 'std_msgs/msg/Bool')
        with pytest.raises(InvalidValue, match='not added yet'):
            bag.add_topic('/a', 'std_msgs/msg/Bool')
        with pytest.raises(InvalidValue, match='pass msgdef'):
            bag.add_topic('/b', 'my_msgs/msg/Nope')
        with pytest.raises(InvalidValue, match='msgdef'):
            bag.add_topic('/c', 'my_msgs/msg/Nope', 'float64[[ x\n')
        with pytest.raises(InvalidValue, match=r'qos\[0\]\.reliability'):
            bag.add_topic('/d', 'std_msgs/msg/Bool', qos={'reliability': 'sometimes'})
        with pytest.raises(InvalidValue, match='absolute topic name'):
            bag.add_topic('relative', 'std_msgs/msg/Bool')


def test_write_errors_name_the_field(tmp_path):
    """Unknown topics, missing or unknown fields, wrong types and non-CDR bytes are refused."""
    with BagWriter(tmp_path / 'b') as bag:
        bag.add_topic('/w', 'geometry_msgs/msg/WrenchStamped')
        with pytest.raises(InvalidValue, match="topic: '/nope'"):
            bag.write('/nope', 1, {'data': True})
        incomplete = wrench(1, 1)
        del incomplete['wrench']['torque']
        with pytest.raises(InvalidValue, match=r'message\.wrench\.torque: missing'):
            bag.write('/w', 1, incomplete)
        extra = wrench(1, 1)
        extra['colour'] = 'red'
        with pytest.raises(InvalidValue, match=r'message\.colour'):
            bag.write('/w', 1, extra)
        wrong = wrench(1, 1)
        wrong['wrench']['force']['x'] = 'strong'
        with pytest.raises(InvalidValue, match=r'message\.wrench\.force\.x'):
            bag.write('/w', 1, wrong)
        with pytest.raises(InvalidValue, match='encapsulation header'):
            bag.write('/w', 1, b'\xff\xff')
        with pytest.raises(InvalidValue, match='log_time_ns'):
            bag.write('/w', -1, wrench(1, 1))
    with pytest.raises(BagFormatError, match='closed'):
        bag.write('/w', 1, wrench(1, 1))


def test_write_joint_states_checks_shapes(tmp_path):
    """Arrays that are not (N, n) and stamps that are not integers are refused."""
    stamps, q, _, _ = arm_arrays(5)
    with BagWriter(tmp_path / 'b') as bag:
        with pytest.raises(DimensionMismatch, match=r'position: expected shape \(5, 6\)'):
            bag.write_joint_states('/j', stamps, XARM, q[:, :5])
        with pytest.raises(InvalidValue, match='stamp_ns'):
            bag.write_joint_states('/j', stamps * 1.0, XARM, q)
        with pytest.raises(InvalidValue, match=r'names\[1\]'):
            bag.write_joint_states('/j', stamps, ['a', 'b\x00', 'c', 'd', 'e', 'f'], q)
        with pytest.raises(InvalidValue, match='frame_id'):
            bag.write_joint_states('/j', stamps, XARM, q, frame_id='\ud800')
        with pytest.raises(DimensionMismatch, match='log_time_ns'):
            bag.write_joint_states('/j', stamps, XARM, q, log_time_ns=stamps[:3])
        bag.add_topic('/flag', 'std_msgs/msg/Bool')
        with pytest.raises(InvalidValue, match='standard sensor_msgs/msg/JointState'):
            bag.write_joint_states('/flag', stamps, XARM, q)
