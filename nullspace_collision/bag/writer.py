# SPDX-License-Identifier: BSD-3-Clause
"""Write rosbag2 MCAP bags in the layout ``ros2 bag record -s mcap`` produces on Jazzy.

A bag is a directory ``<path>/`` holding ``<name>_0.mcap`` (``_1``, ``_2``... when split)
and a version-9 ``metadata.yaml``. Each MCAP file has profile ``ros2``, one ``ros2msg``
schema per type, one ``cdr`` channel per topic with rosbag2's channel metadata
(``offered_qos_profiles``, ``topic_type_hash``), chunks compressed with zstd (default), lz4
or not at all, CRCs, a full summary, and a ``rosbag2`` metadata record
(``serialized_metadata``) like rosbag2's. rosbags and the mcap library both read it.

Output is deterministic: the files depend only on what the caller writes (no wall clock),
so sample bags can be regenerated and compared byte for byte.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import IO, Any, Literal

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
import numpy as np
from numpy.typing import ArrayLike
from rosbags.typesys.store import Typestore

from ..exceptions import BagFormatError, DimensionMismatch, InvalidValue
from .arrays import JOINT_STATE
from .definitions import bag_typestore, jazzy_typestore, message_definition, same_definition
from .messages import encode_joint_states, to_message
from .metadata import (
    DEFAULT_QOS,
    METADATA_FILE,
    BagMetadata,
    FileInformation,
    TopicMetadata,
    dump_metadata,
    normalize_qos,
    qos_to_yaml,
)

__all__ = [
    'DEFAULT_CHUNK_SIZE',
    'BagWriter',
]


#: Uncompressed chunk size [byte] at which a chunk is closed (libmcap's default, which
#: ``ros2 bag record`` uses).
DEFAULT_CHUNK_SIZE = 768 * 1024

#: Smallest ``max_file_size`` accepted [byte] (rosbag2's minimum split size for MCAP).
MIN_FILE_SIZE = 1024

#: The MCAP header's library field.
LIBRARY = 'nullspace_collision.bag'

Compression = Literal['zstd', 'lz4'] | None

_COMPRESSION = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    None: CompressionType.NONE,
    'none': CompressionType.NONE,
}

@dataclass
class _Topic:
    name: str
    msgtype: str
    msgdef: str
    qos: tuple[dict, ...]
    type_description_hash: str
    store: Typestore
    count: int = 0


@dataclass
class _File:
    path: Path
    stream: IO[bytes]
    writer: McapWriter
    schemas: dict[str, int] = field(default_factory=dict)
    channels: dict[str, int] = field(default_factory=dict)
    sequence: dict[str, int] = field(default_factory=dict)
    count: int = 0
    start: int | None = None
    end: int = 0


def _integer(name: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise InvalidValue(name, repr(value), f'an integer in [{low}, {high}]')
    if not low <= int(value) <= high:
        raise InvalidValue(name, int(value), f'an integer in [{low}, {high}]')
    return int(value)


class BagWriter:
    """Write a rosbag2 MCAP bag directory (a context manager).

    Args:
        path: the bag directory to create; it must not exist, or be empty.
        compression: chunk compression, ``'zstd'``, ``'lz4'`` or None.
        chunk_size: uncompressed size [byte] at which a chunk is written.
        max_file_size: start a new ``<name>_<k>.mcap`` once the current file reaches this
            size [byte] (checked as chunks are written); None for a single file.
        ros_distro: written to ``metadata.yaml``.
        custom_data: string map written to ``metadata.yaml``'s ``custom_data``.

    Raises:
        InvalidValue: the path exists and is not an empty directory, or an option is out of
            its domain.
        BagFormatError: the directory or file cannot be created.

    Example::

        with BagWriter(out) as bag:
            bag.write_joint_states('/xarm/joint_states', stamps, names, q, dq, current)
            bag.add_topic('/mock_xarm/ground_truth/collision', 'std_msgs/msg/Bool')
            bag.write('/mock_xarm/ground_truth/collision', t, {'data': True})
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        compression: Compression = 'zstd',
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        max_file_size: int | None = None,
        ros_distro: str = 'jazzy',
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        if compression not in _COMPRESSION:
            raise InvalidValue('compression', repr(compression), "'zstd', 'lz4' or None")
        self._compression = _COMPRESSION[compression]
        self._chunk_size = _integer('chunk_size', chunk_size, 1, 2**32)
        self._max_file_size = (None if max_file_size is None else
                               _integer('max_file_size', max_file_size, MIN_FILE_SIZE, 2**62))
        if not isinstance(ros_distro, str):
            raise InvalidValue('ros_distro', repr(ros_distro), 'a string such as jazzy')
        self._ros_distro = ros_distro
        custom = dict(custom_data or {})
        for key, value in custom.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise InvalidValue(f'custom_data[{key!r}]', repr(value), 'string keys and values')
        self._custom = custom
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise InvalidValue('path', str(self.path),
                               'a bag directory that does not exist yet (or is empty)')
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            msg = f'{self.path}: cannot create the bag directory: {err.strerror or err}'
            raise BagFormatError(msg) from err
        self._topics: dict[str, _Topic] = {}
        self._done: list[_File] = []
        self._file: _File | None = None
        self._closed = False
        self._open_file()

    # -- files ------------------------------------------------------------------------------

    @property
    def files(self) -> tuple[Path, ...]:
        """The MCAP files written so far, the current one last."""
        current = (self._file.path,) if self._file is not None else ()
        return tuple(f.path for f in self._done) + current

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.count for t in self._topics.values())

    def _open_file(self) -> None:
        index = len(self._done)
        path = self.path / f'{self.path.name}_{index}.mcap'
        try:
            stream = open(path, 'wb')  # closed in _finish_file
        except OSError as err:
            msg = f'{path}: cannot create: {err.strerror or err}'
            raise BagFormatError(msg) from err
        writer = McapWriter(stream, chunk_size=self._chunk_size, compression=self._compression)
        writer.start(profile='ros2', library=LIBRARY)
        self._file = _File(path, stream, writer)
        for topic in self._topics.values():
            self._register(topic)

    def _register(self, topic: _Topic) -> None:
        file = self._file
        assert file is not None
        if topic.msgtype not in file.schemas:
            file.schemas[topic.msgtype] = file.writer.register_schema(
                topic.msgtype, 'ros2msg', topic.msgdef.encode('utf-8'),
            )
        file.channels[topic.name] = file.writer.register_channel(
            topic.name, 'cdr', file.schemas[topic.msgtype],
            {'offered_qos_profiles': qos_to_yaml(topic.qos),
             'topic_type_hash': topic.type_description_hash},
        )
        file.sequence[topic.name] = 0

    def _metadata(self) -> BagMetadata:
        files = self._done + ([self._file] if self._file is not None else [])
        busy = [f for f in files if f.count]
        start = min(f.start for f in busy if f.start is not None) if busy else 0
        end = max(f.end for f in busy) if busy else 0
        return BagMetadata(
            version=9,
            storage_identifier='mcap',
            relative_file_paths=tuple(f.path.name for f in files),
            starting_time_ns=start,
            duration_ns=end - start,
            message_count=sum(f.count for f in files),
            topics=tuple(
                TopicMetadata(t.name, t.msgtype, 'cdr', t.qos, t.type_description_hash, t.count)
                for t in self._topics.values()
            ),
            files=tuple(
                FileInformation(f.path.name, f.start or 0, (f.end - f.start) if f.start else 0,
                                f.count)
                for f in files
            ),
            custom_data=self._custom,
            ros_distro=self._ros_distro,
        )

    def _finish_file(self) -> None:
        file = self._file
        assert file is not None
        file.writer.add_metadata('rosbag2', {
            'serialized_metadata': dump_metadata(self._metadata(), root=False),
        })
        file.writer.finish()
        file.stream.close()
        self._done.append(file)
        self._file = None

    def close(self) -> None:
        """Finish the MCAP file and write ``metadata.yaml`` (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._file is not None:
            self._finish_file()
        text = dump_metadata(self._metadata())
        tmp = self.path / (METADATA_FILE + '.tmp')
        tmp.write_text(text, encoding='utf-8')
        tmp.replace(self.path / METADATA_FILE)

    def flush(self) -> None:
        """Write the chunk in progress and flush the file (a crash then loses less)."""
        if self._file is not None:
            self._file.writer.flush()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        # Close even on error: what was recorded is worth keeping.
        self.close()

    # -- topics -----------------------------------------------------------------------------

    def add_topic(
        self,
        name: str,
        msgtype: str,
        msgdef: str | None = None,
        qos: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
        *,
        type_description_hash: str = '',
    ) -> None:
        """Declare a topic before writing to it.

        Args:
            name: topic name, absolute (``/xarm/joint_states``).
            msgtype: message type, ``pkg/msg/Type``.
            msgdef: ros2msg definition with its dependencies (blocks separated by a line of
                80 ``=`` then ``MSG: pkg/Type``); None to take it from rosbags' ROS 2 Jazzy
                type store (every standard type: JointState, Bool, Int32, Float64,
                WrenchStamped, DiagnosticArray, String, Clock...).
            qos: offered QoS profile(s) in the version-9 form (keys of
                :data:`~nullspace_collision.bag.metadata.DEFAULT_QOS`, enum names such as
                ``reliable``); missing keys take the default; None for the default.
            type_description_hash: ``RIHS01_...`` if known; may stay empty.

        Raises:
            InvalidValue: bad name, the topic exists already, unknown type without msgdef,
                a msgdef that does not parse, a malformed QoS profile.
        """
        self._check_open()
        if not isinstance(name, str) or not name.startswith('/'):
            raise InvalidValue('name', repr(name), 'an absolute topic name such as /joint_states')
        if name in self._topics:
            raise InvalidValue('name', repr(name), 'a topic not added yet')
        if not isinstance(msgtype, str) or msgtype.count('/') != 2:
            raise InvalidValue('msgtype', repr(msgtype), 'a type name pkg/msg/Type')
        if msgdef is None:
            text = message_definition(msgtype)
            store = jazzy_typestore()
        else:
            if not isinstance(msgdef, str):
                raise InvalidValue('msgdef', repr(msgdef), 'the ros2msg text of the type')
            text = msgdef
            try:
                store = bag_typestore(msgtype, 'ros2msg', msgdef.encode('utf-8'))
            except BagFormatError as err:
                raise InvalidValue('msgdef', f'the definition of {msgtype}', str(err)) from err
        profiles: tuple[dict[str, Any], ...]
        if qos is None:
            profiles = (dict(DEFAULT_QOS),)
        else:
            profiles = normalize_qos(qos, 'qos')
        if not isinstance(type_description_hash, str):
            raise InvalidValue('type_description_hash', repr(type_description_hash),
                               'a string (RIHS01_... or empty)')
        topic = _Topic(name, msgtype, text, tuple(profiles), type_description_hash, store)
        self._topics[name] = topic
        self._register(topic)

    def _check_open(self) -> None:
        if self._closed:
            msg = f'{self.path}: the bag writer is closed'
            raise BagFormatError(msg)

    def _topic(self, name: str) -> _Topic:
        if name not in self._topics:
            known = ', '.join(self._topics) or 'none yet'
            raise InvalidValue('topic', repr(name), f'a topic added with add_topic ({known})')
        return self._topics[name]

    # -- messages ---------------------------------------------------------------------------

    def _add(self, topic: _Topic, log_time_ns: int, data: bytes) -> None:
        file = self._file
        assert file is not None
        sequence = file.sequence[topic.name]
        file.writer.add_message(
            channel_id=file.channels[topic.name], log_time=log_time_ns, data=data,
            publish_time=log_time_ns, sequence=sequence & 0xFFFFFFFF,
        )
        file.sequence[topic.name] = sequence + 1
        topic.count += 1
        file.count += 1
        if file.start is None or log_time_ns < file.start:
            file.start = log_time_ns
        file.end = max(file.end, log_time_ns)
        if self._max_file_size is not None and file.stream.tell() >= self._max_file_size:
            self._finish_file()
            self._open_file()

    def write(self, topic: str, log_time_ns: int, message: Any) -> None:
        """Write one message.

        Args:
            topic: a topic added with :meth:`add_topic`.
            log_time_ns: receive time [ns] (what ``ros2 bag`` stores), a non-negative
                integer.
            message: serialized CDR (``bytes``/``bytearray``/``memoryview``, as an rclpy
                subscription with ``raw=True`` delivers), or a message to serialize: a
                ``dict`` of fields, a rosbags message, or any object with the fields as
                attributes (an rclpy message). Nested messages may be dicts too; every
                field must be given.

        Raises:
            InvalidValue: unknown topic, bad time, bytes that are not CDR, a message missing
                a field, with an unknown field, or with a value of the wrong type.
        """
        self._check_open()
        entry = self._topic(topic)
        stamp = _integer('log_time_ns', log_time_ns, 0, 2**63 - 1)
        if isinstance(message, bytes | bytearray | memoryview):
            data = bytes(message)
            if len(data) < 4 or data[:2] not in (b'\x00\x00', b'\x00\x01'):
                raise InvalidValue('message', f'{len(data)} bytes starting {data[:4].hex()}',
                                   'CDR starting with an encapsulation header 00 01 00 00')
        else:
            data = self._serialize(entry, message)
        self._add(entry, stamp, data)

    def _serialize(self, topic: _Topic, message: Any) -> bytes:
        obj = to_message(topic.store, topic.msgtype, message)
        try:
            return bytes(topic.store.serialize_cdr(obj, topic.msgtype))
        except Exception as err:  # rosbags raises struct.error, ValueError... on bad values
            raise InvalidValue('message', f'a {topic.msgtype} that does not serialize',
                               f'values that fit the field types ({err})') from err

    def write_joint_states(
        self,
        topic: str,
        stamp_ns: ArrayLike,
        names: Sequence[str],
        position: ArrayLike | None = None,
        velocity: ArrayLike | None = None,
        effort: ArrayLike | None = None,
        *,
        log_time_ns: ArrayLike | None = None,
        frame_id: str = '',
    ) -> None:
        """Write many JointState messages at once, serialized with numpy.

        The topic is added (type ``sensor_msgs/msg/JointState``, default QoS) if it was not.

        Args:
            topic: the topic.
            stamp_ns: ``header.stamp`` of each message [ns], integers (N,).
            names: joint names (n,), the same for every message.
            position: [rad] (N, n), or None / empty for none.
            velocity: [rad/s] (N, n), or None / empty for none.
            effort: (N, n) (motor current [A] or torque [N·m]), or None / empty for none.
            log_time_ns: receive times [ns] (N,); None to use ``stamp_ns``.
            frame_id: ``header.frame_id``.

        Raises:
            InvalidValue: the topic has another type or a non-standard JointState definition;
                bad stamps or names.
            DimensionMismatch: an array is not (N, n), or log_time_ns is not (N,).
        """
        self._check_open()
        if topic not in self._topics:
            self.add_topic(topic, JOINT_STATE)
        entry = self._topics[topic]
        if entry.msgtype != JOINT_STATE or not same_definition(
                entry.store, jazzy_typestore(), JOINT_STATE):
            raise InvalidValue('topic', repr(topic),
                               f'a topic of the standard {JOINT_STATE} type')
        rows = encode_joint_states(stamp_ns, names, position, velocity, effort, frame_id)
        if log_time_ns is None:
            times = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        else:
            times = np.asarray(log_time_ns)
            if times.ndim == 0:
                times = times.reshape(1)
            if times.shape != (rows.shape[0],):
                raise DimensionMismatch('log_time_ns', f'({rows.shape[0]},)', times.shape)
            if times.size and not np.issubdtype(times.dtype, np.integer):
                raise InvalidValue('log_time_ns', f'dtype {times.dtype}', 'integer nanoseconds')
            if times.size and times.min() < 0:
                raise InvalidValue('log_time_ns', int(times.min()), 'non-negative nanoseconds')
            times = times.astype(np.int64)
        for k in range(rows.shape[0]):
            self._add(entry, int(times[k]), rows[k].tobytes())

