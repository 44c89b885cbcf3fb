# SPDX-License-Identifier: BSD-3-Clause
"""Write rosbag2 MCAP bags in the layout ``ros2 bag record -s mcap`` produces on Jazzy.

A bag is a directory ``<path>/`` holding ``<name>_0.mcap`` (``_1``, ``_2``... when split) and
a version-9 ``metadata.yaml``. ``mcap``'s :class:`~mcap.writer.Writer` writes the files:
profile ``ros2``, ``ros2msg`` schemas, ``cdr`` channels with rosbag2's channel metadata
(``offered_qos_profiles``, ``topic_type_hash``), zstd, lz4 or no chunk compression, CRCs, a
full summary and rosbag2's ``rosbag2`` metadata record; rosbags serializes the messages.
rosbags' own rosbag2 writer cannot do this part: it neither splits by size nor writes lz4,
has a fixed chunk size and leaves no index when closed on an error. The output depends only
on what is written (no wall clock), so sample bags regenerate byte for byte.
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
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

from ..exceptions import BagFormatError, DimensionMismatch, InvalidValue
from ..values import is_number
from .arrays import BASE_DTYPES
from .cdr import JOINT_STATE, encode_joint_states
from .definitions import bag_typestore, jazzy_typestore, message_definition, same_definition
from .metadata import DEFAULT_QOS, METADATA_FILE, NEWEST_VERSION, ROOT, dump_yaml, normalize_qos

__all__ = ['DEFAULT_CHUNK_SIZE', 'BagWriter', 'to_message']

DEFAULT_CHUNK_SIZE = 768 * 1024  # [byte] libmcap's, which ``ros2 bag record`` uses
MIN_FILE_SIZE = 1024  # smallest ``max_file_size`` [byte], rosbag2's for MCAP

_COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                None: CompressionType.NONE, 'none': CompressionType.NONE}


@dataclass
class _Topic:
    name: str
    msgtype: str
    msgdef: str
    qos: tuple[dict[str, Any], ...]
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
    if not is_number(value, integer=True) or not low <= int(value) <= high:
        raise InvalidValue(name, repr(value), f'an integer in [{low}, {high}]')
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
        self, path: str | os.PathLike[str], *, compression: Literal['zstd', 'lz4'] | None = 'zstd',
        chunk_size: int = DEFAULT_CHUNK_SIZE, max_file_size: int | None = None,
        ros_distro: str = 'jazzy', custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        if compression not in _COMPRESSION:
            raise InvalidValue('compression', repr(compression), "'zstd', 'lz4' or None")
        self._compression = _COMPRESSION[compression]
        self._chunk_size = _integer('chunk_size', chunk_size, 1, 2**32)
        self._max_file_size = None if max_file_size is None else \
            _integer('max_file_size', max_file_size, MIN_FILE_SIZE, 2**62)
        if not isinstance(ros_distro, str):
            raise InvalidValue('ros_distro', repr(ros_distro), 'a string such as jazzy')
        self._ros_distro = ros_distro
        self._custom = dict(custom_data or {})
        for key, value in self._custom.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise InvalidValue(f'custom_data[{key!r}]', repr(value), 'string keys and values')
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise InvalidValue('path', str(self.path),
                               'a bag directory that does not exist yet (or is empty)')
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            msg = f'{self.path}: cannot create the bag directory: {err.strerror or err}'
            raise BagFormatError(msg) from err
        self._topics: dict[str, _Topic] = {}
        self._files: list[_File] = []
        self._closed = False
        self._open_file()

    @property
    def files(self) -> tuple[Path, ...]:
        """The MCAP files written so far, the current one last."""
        return tuple(f.path for f in self._files)

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.count for t in self._topics.values())

    def _open_file(self) -> None:
        path = self.path / f'{self.path.name}_{len(self._files)}.mcap'
        try:
            stream = open(path, 'wb')  # closed in _finish_file
        except OSError as err:
            raise BagFormatError(f'{path}: cannot create: {err.strerror or err}') from err
        writer = McapWriter(stream, chunk_size=self._chunk_size, compression=self._compression)
        writer.start(profile='ros2', library='nullspace_collision.bag')
        self._files.append(_File(path, stream, writer))
        for topic in self._topics.values():
            self._register(topic)

    def _register(self, topic: _Topic) -> None:
        file = self._files[-1]
        if topic.msgtype not in file.schemas:
            file.schemas[topic.msgtype] = file.writer.register_schema(
                topic.msgtype, 'ros2msg', topic.msgdef.encode('utf-8'))
        file.channels[topic.name] = file.writer.register_channel(
            topic.name, 'cdr', file.schemas[topic.msgtype],
            {'offered_qos_profiles': dump_yaml(list(topic.qos)).strip() if topic.qos else '',
             'topic_type_hash': topic.type_description_hash})
        file.sequence[topic.name] = 0

    def _metadata(self) -> dict[str, Any]:
        """Return the version-9 metadata of what was written, keys in rosbag2's order."""
        starts = [f.start for f in self._files if f.start is not None]
        start = min(starts, default=0)
        end = max((f.end for f in self._files if f.start is not None), default=0)
        return {
            'version': NEWEST_VERSION, 'storage_identifier': 'mcap',
            'duration': {'nanoseconds': end - start},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(f.count for f in self._files),
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': t.name, 'type': t.msgtype, 'serialization_format': 'cdr',
                    'offered_qos_profiles': list(t.qos),
                    'type_description_hash': t.type_description_hash},
                 'message_count': t.count} for t in self._topics.values()],
            'compression_format': '', 'compression_mode': '',
            'relative_file_paths': [f.path.name for f in self._files],
            'files': [{'path': f.path.name,
                       'starting_time': {'nanoseconds_since_epoch': f.start or 0},
                       'duration': {'nanoseconds': f.end - f.start if f.start else 0},
                       'message_count': f.count} for f in self._files],
            'custom_data': self._custom or None, 'ros_distro': self._ros_distro,
        }

    def _finish_file(self) -> None:
        file = self._files[-1]
        file.writer.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(self._metadata())})
        file.writer.finish()
        file.stream.close()

    def close(self) -> None:
        """Finish the MCAP file and write ``metadata.yaml`` (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._finish_file()
        tmp = self.path / (METADATA_FILE + '.tmp')
        tmp.write_text(dump_yaml({ROOT: self._metadata()}), encoding='utf-8')
        tmp.replace(self.path / METADATA_FILE)

    def flush(self) -> None:
        """Write the chunk in progress and flush the file (a crash then loses less)."""
        if not self._closed:
            self._files[-1].writer.flush()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()  # even on error: what was recorded is worth keeping

    def add_topic(
        self, name: str, msgtype: str, msgdef: str | None = None,
        qos: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None, *,
        type_description_hash: str = '',
    ) -> None:
        """Declare a topic before writing to it.

        Args:
            name: topic name, absolute (``/xarm/joint_states``).
            msgtype: message type, ``pkg/msg/Type``.
            msgdef: ros2msg definition with its dependencies (blocks separated by a line of
                80 ``=`` then ``MSG: pkg/Type``); None to take it from rosbags' ROS 2 Jazzy
                type store (every standard type).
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
        if msgdef is not None and not isinstance(msgdef, str):
            raise InvalidValue('msgdef', repr(msgdef), 'the ros2msg text of the type')
        text = message_definition(msgtype) if msgdef is None else msgdef
        try:
            store = bag_typestore(msgtype, 'ros2msg', text.encode('utf-8'))
        except BagFormatError as err:
            raise InvalidValue('msgdef', f'the definition of {msgtype}', str(err)) from err
        profiles = normalize_qos(DEFAULT_QOS if qos is None else qos, 'qos')
        if not isinstance(type_description_hash, str):
            raise InvalidValue('type_description_hash', repr(type_description_hash),
                               'a string (RIHS01_... or empty)')
        self._topics[name] = _Topic(name, msgtype, text, profiles, type_description_hash, store)
        self._register(self._topics[name])

    def _check_open(self) -> None:
        if self._closed:
            raise BagFormatError(f'{self.path}: the bag writer is closed')

    def _add(self, topic: _Topic, log_time_ns: int, data: bytes) -> None:
        file = self._files[-1]
        sequence = file.sequence[topic.name]
        file.writer.add_message(channel_id=file.channels[topic.name], log_time=log_time_ns,
                                data=data, publish_time=log_time_ns,
                                sequence=sequence & 0xFFFFFFFF)
        file.sequence[topic.name] = sequence + 1
        topic.count += 1
        file.count += 1
        file.start = log_time_ns if file.start is None else min(file.start, log_time_ns)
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
                a field, with an unknown field, or with a value of the wrong type (named by
                its path, ``message.wrench.force.x``).
        """
        self._check_open()
        if topic not in self._topics:
            known = ', '.join(self._topics) or 'none yet'
            raise InvalidValue('topic', repr(topic), f'a topic added with add_topic ({known})')
        entry = self._topics[topic]
        stamp = _integer('log_time_ns', log_time_ns, 0, 2**63 - 1)
        if isinstance(message, bytes | bytearray | memoryview):
            data = bytes(message)
            if len(data) < 4 or data[:2] not in (b'\x00\x00', b'\x00\x01'):
                raise InvalidValue('message', f'{len(data)} bytes starting {data[:4].hex()}',
                                   'CDR starting with an encapsulation header 00 01 00 00')
        else:
            obj = to_message(entry.store, entry.msgtype, message)
            try:
                data = bytes(entry.store.serialize_cdr(obj, entry.msgtype))
            except Exception as err:  # rosbags raises struct.error, ValueError... on bad values
                raise InvalidValue('message', f'a {entry.msgtype} that does not serialize',
                                   f'values that fit the field types ({err})') from err
        self._add(entry, stamp, data)

    def write_joint_states(
        self, topic: str, stamp_ns: ArrayLike, names: Sequence[str],
        position: ArrayLike | None = None, velocity: ArrayLike | None = None,
        effort: ArrayLike | None = None, *, log_time_ns: ArrayLike | None = None,
        frame_id: str = '',
    ) -> None:
        """Write many JointState messages at once, serialized with numpy (:mod:`.cdr`).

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
        if entry.msgtype != JOINT_STATE or not same_definition(entry.store, jazzy_typestore(),
                                                                JOINT_STATE):
            raise InvalidValue('topic', repr(topic), f'a topic of the standard {JOINT_STATE} type')
        rows = encode_joint_states(stamp_ns, names, position, velocity, effort, frame_id)
        times = np.atleast_1d(np.asarray(stamp_ns if log_time_ns is None else log_time_ns))
        if times.shape != (rows.shape[0],):
            raise DimensionMismatch('log_time_ns', f'({rows.shape[0]},)', times.shape)
        if times.size and (not np.issubdtype(times.dtype, np.integer) or times.min() < 0):
            raise InvalidValue('log_time_ns', f'{times.dtype} from {times.min()}',
                               'non-negative integer nanoseconds')
        for stamp, row in zip(times.astype(np.int64).tolist(), rows, strict=True):
            self._add(entry, stamp, row.tobytes())


def to_message(store: Typestore, msgtype: str, value: Any, where: str = 'message') -> Any:
    """Build the type store's message from a dict or an object with the fields as attributes.

    Raises:
        InvalidValue: a field is missing, unknown or of the wrong type (names its path).
    """
    if isinstance(value, store.types[msgtype]):
        return value
    fields = store.fielddefs[msgtype][1]
    names = [n for n, _ in fields]
    mapping = isinstance(value, Mapping)
    if mapping and set(value) - set(names):
        raise InvalidValue(f'{where}.{sorted(set(value) - set(names))[0]}', 'an unknown field',
                           f'a field of {msgtype} ({", ".join(names)})')
    if not mapping and not all(hasattr(value, n) for n in names):
        raise InvalidValue(where, type(value).__name__,
                           f'a dict or an object with the fields of {msgtype}')
    if mapping and set(names) - set(value):
        missing = next(n for n in names if n not in value)
        raise InvalidValue(f'{where}.{missing}', 'missing', f'every field of {msgtype}')
    return store.types[msgtype](**{
        name: _to_field(store, desc, value[name] if mapping else getattr(value, name),
                        f'{where}.{name}') for name, desc in fields})


def _to_field(store: Typestore, desc: Any, value: Any, where: str) -> Any:
    kind, detail = desc
    if kind == Nodetype.NAME:
        return to_message(store, detail, value, where)
    if kind == Nodetype.BASE:
        base = detail[0]
        if base in ('string', 'bounded_string'):
            if not isinstance(value, str):
                raise InvalidValue(where, repr(value), 'a string')
            return value
        if base == 'bool':
            if not isinstance(value, bool | np.bool_):
                raise InvalidValue(where, repr(value), 'true or false')
            return bool(value)
        if base.startswith('float'):
            if not is_number(value):
                raise InvalidValue(where, repr(value), f'a number ({base})')
            return float(value)
        if not is_number(value, integer=True):
            raise InvalidValue(where, repr(value), f'an integer ({base})')
        return int(value)
    inner, size = detail
    arr: Any
    if inner[0] == Nodetype.BASE and inner[1][0] in BASE_DTYPES:
        dtype = np.dtype(BASE_DTYPES[inner[1][0]])
        try:
            arr = np.frombuffer(bytes(value), dtype=np.uint8).astype(dtype) if isinstance(
                value, bytes | bytearray) else np.asarray(value, dtype=dtype).reshape(-1)
        except (TypeError, ValueError) as err:
            raise InvalidValue(where, repr(value)[:60], f'a sequence of {inner[1][0]}') from err
    elif isinstance(value, str | bytes) or not hasattr(value, '__len__'):
        raise InvalidValue(where, repr(value)[:60], 'a sequence')
    else:
        arr = [_to_field(store, inner, v, f'{where}[{k}]') for k, v in enumerate(value)]
    if kind == Nodetype.ARRAY and len(arr) != size:
        raise InvalidValue(where, f'{len(arr)} elements', f'exactly {size}')
    if kind == Nodetype.SEQUENCE and size and len(arr) > size:
        raise InvalidValue(where, f'{len(arr)} elements', f'at most {size}')
    return arr
