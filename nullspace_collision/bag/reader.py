# SPDX-License-Identifier: BSD-3-Clause
"""Read rosbag2 MCAP bags as users have them: split, compressed, with unrelated topics.

A bag is a directory with ``metadata.yaml`` (versions 4 to 9) and the ``.mcap`` files it lists,
or a bare ``.mcap`` file. The reader opens the listed MCAP files with the ``mcap`` library
(:mod:`.mcap_file`) and takes topics, types and counts from them, never from
``metadata.yaml`` (rosbags' directory reader matches the two and silently yields nothing when
their QoS differ, which happens with bags written by rosbag2 itself).

Messages are decoded with a rosbags type store built from the definition stored in the bag
(the MCAP schema, ``ros2msg`` or ``ros2idl``), so a bag decodes as it was recorded. JointState
and the std_msgs scalar types also have a numpy fast path (:mod:`.cdr`), used when the bag's
definition equals the standard one; :func:`read_joint_states` and :func:`read_topic_arrays`
return whole topics as arrays.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
import contextlib
from dataclasses import dataclass
import logging
from pathlib import Path
import re
import tempfile
from types import MappingProxyType
from typing import Any, Literal

from mcap.records import Statistics
import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore
import zstandard

from ..exceptions import BagFormatError, InvalidValue
from .arrays import (
    BASE_DTYPES,
    DEFAULT_FIELDS,
    JOINT_STATE,
    JointStateArrays,
    TopicArrays,
    assemble_joint_states,
    attr,
    field_description,
    generic_joint_states,
    readonly,
    to_array,
)
from .cdr import decode_joint_states, decode_scalars
from .definitions import bag_typestore, deserialize, jazzy_typestore, same_definition
from .mcap_file import McapFile
from .metadata import METADATA_FILE, NEWEST_VERSION, BagMetadata, read_metadata

__all__ = [
    'JOINT_STATE',
    'Bag',
    'JointStateArrays',
    'TopicArrays',
    'TopicInfo',
    'open_bag',
    'read_joint_states',
    'read_topic_arrays',
]

_LOG = logging.getLogger(__name__)

#: Largest message payload accepted in ``message`` compression mode [byte].
_MAX_MESSAGE = 1 << 30

Decoder = Literal['auto', 'generic']


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag.

    Attributes:
        msgtype: message type, ``pkg/msg/Type``.
        count: number of messages.
    """

    msgtype: str
    count: int


@dataclass
class _Channel:
    """One MCAP channel of the bag (one topic in one file) and how to decode it."""

    file: int
    id: int
    topic: str
    msgtype: str
    count: int
    store: Typestore | None
    problem: str | None


def _split_index(path: Path) -> tuple[str, int]:
    match = re.search(r'_(\d+)\.mcap$', path.name)
    if match:
        return path.name[:match.start()], int(match.group(1))
    return path.name, -1


class Bag:
    """An open rosbag2 MCAP bag (use :func:`open_bag`).

    Attributes:
        path: what was opened (bag directory or ``.mcap`` file).
        files: the MCAP files, in order.
        metadata: the parsed ``metadata.yaml``, or None for a bare ``.mcap``.
        topics: topic name -> :class:`TopicInfo`, every topic of every file (also the
            skipped ones).
        skipped: topic name -> why its messages cannot be decoded (also logged once, at
            INFO level, when the bag is opened).
        start_ns: earliest log time [ns] (0 for an empty bag).
        end_ns: latest log time [ns] (0 for an empty bag).
        message_count: number of messages.

    Raises:
        BagFormatError: the path is missing, is not a bag, or a file is truncated or corrupt
            (the message names the file and the byte offset).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.metadata: BagMetadata | None = None
        self._mcaps: list[McapFile] = []
        self._stack = contextlib.ExitStack()
        try:
            self.files = tuple(self._locate())
            for file in self.files:
                self._mcaps.append(self._stack.enter_context(McapFile(file)))
            self._channels = self._index()
        except BaseException:
            self.close()
            raise
        self._summarize()

    # -- opening --------------------------------------------------------------------------

    def _locate(self) -> list[Path]:
        path = self.path
        if not path.exists():
            msg = f'{path}: no such bag (neither a bag directory nor an .mcap file exists there)'
            raise BagFormatError(msg)
        if path.is_file() and path.name == METADATA_FILE:
            self.path = path = path.parent
        if path.is_file():
            if path.suffix == '.db3':
                msg = (
                    f'{path}: a sqlite3 rosbag2 file; this package reads MCAP bags only '
                    f'(convert with `ros2 bag convert` to storage mcap)'
                )
                raise BagFormatError(msg)
            return [path]
        if not path.is_dir():
            msg = f'{path}: neither a bag directory nor an .mcap file'
            raise BagFormatError(msg)
        if not (path / METADATA_FILE).exists():
            found = sorted(path.glob('*.mcap'), key=_split_index)
            if not found:
                msg = (
                    f'{path}: not a bag: no {METADATA_FILE} and no .mcap file in the '
                    f'directory'
                )
                raise BagFormatError(msg)
            _LOG.warning(
                '%s: no %s; reading the .mcap files in the directory: %s', path,
                METADATA_FILE, ', '.join(f.name for f in found),
            )
            return found
        self.metadata = metadata = read_metadata(path / METADATA_FILE)
        if metadata.storage_identifier != 'mcap':
            msg = (
                f'{path / METADATA_FILE}: storage_identifier is '
                f'{metadata.storage_identifier!r}; this package reads MCAP bags only '
                f'(convert with `ros2 bag convert` to storage mcap)'
            )
            raise BagFormatError(msg)
        if metadata.version > NEWEST_VERSION:
            _LOG.warning(
                '%s: metadata version %d is newer than the %d this reader knows; reading the '
                'listed files anyway', path / METADATA_FILE, metadata.version, NEWEST_VERSION,
            )
        if not metadata.relative_file_paths:
            msg = f'{path / METADATA_FILE}: relative_file_paths lists no file'
            raise BagFormatError(msg)
        files = []
        for name in metadata.relative_file_paths:
            candidates = [path / name, path / Path(name).name]
            found_file = next((c for c in candidates if c.is_file()), None)
            if found_file is None:
                msg = (
                    f'{path}: {name!r} is listed in {METADATA_FILE} but missing from the bag '
                    f'directory'
                )
                raise BagFormatError(msg)
            files.append(found_file)
        if metadata.compression_mode == 'file':
            return self._decompress_files(files)
        if metadata.compression_mode not in ('', 'none', 'message'):
            msg = (
                f'{path / METADATA_FILE}: compression_mode is {metadata.compression_mode!r}, '
                f'expected empty, file or message'
            )
            raise BagFormatError(msg)
        return files

    def _check_compression_format(self) -> None:
        assert self.metadata is not None
        if self.metadata.compression_format != 'zstd':
            msg = (
                f'{self.path / METADATA_FILE}: compression_format is '
                f'{self.metadata.compression_format!r}; only zstd is supported'
            )
            raise BagFormatError(msg)

    def _decompress_files(self, files: list[Path]) -> list[Path]:
        self._check_compression_format()
        tmp = Path(self._stack.enter_context(tempfile.TemporaryDirectory(prefix='bag-')))
        out = []
        for file in files:
            target = tmp / file.name.removesuffix('.zstd')
            try:
                with open(file, 'rb') as src, open(target, 'wb') as dst:
                    zstandard.ZstdDecompressor().copy_stream(src, dst)
            except (OSError, zstandard.ZstdError) as err:
                msg = f'{file}: the zstd-compressed storage file does not decompress: {err}'
                raise BagFormatError(msg) from err
            out.append(target)
        return out

    def _index(self) -> list[_Channel]:
        channels = []
        stores: dict[tuple[str, str, bytes], Typestore | str] = {}
        self._stats: list[Statistics] = []
        for k, mcap in enumerate(self._mcaps):
            stats = mcap.statistics
            self._stats.append(stats)
            for channel in mcap.channels.values():
                schema = mcap.schemas.get(channel.schema_id)
                msgtype = schema.name if schema is not None else ''
                problem = None
                store = None
                if channel.message_encoding != 'cdr':
                    problem = f'message encoding {channel.message_encoding!r} is not cdr'
                elif schema is None:
                    problem = f'channel {channel.id} of {mcap.path.name} has no schema'
                else:
                    key = (schema.name, schema.encoding, schema.data)
                    if key not in stores:
                        try:
                            stores[key] = bag_typestore(*key)
                        except BagFormatError as err:
                            stores[key] = str(err)
                    found = stores[key]
                    if isinstance(found, str):
                        problem = found
                    else:
                        store = found
                channels.append(_Channel(
                    k, channel.id, channel.topic, msgtype,
                    stats.channel_message_counts.get(channel.id, 0), store, problem,
                ))
        return channels

    def _summarize(self) -> None:
        topics: dict[str, TopicInfo] = {}
        skipped: dict[str, str] = {}
        for channel in self._channels:
            known = topics.get(channel.topic)
            if known is None:
                topics[channel.topic] = TopicInfo(channel.msgtype, channel.count)
                continue
            topics[channel.topic] = TopicInfo(known.msgtype, known.count + channel.count)
            if channel.msgtype != known.msgtype:
                skipped[channel.topic] = (
                    f'the topic carries two types, {known.msgtype} and {channel.msgtype}'
                )
        for channel in self._channels:
            if channel.problem and channel.topic not in skipped:
                skipped[channel.topic] = channel.problem
        self.topics: Mapping[str, TopicInfo] = MappingProxyType(topics)
        self.skipped: Mapping[str, str] = MappingProxyType(skipped)
        busy = [stats for stats in self._stats if stats.message_count]
        self.start_ns = int(min(s.message_start_time for s in busy)) if busy else 0
        self.end_ns = int(max(s.message_end_time for s in busy)) if busy else 0
        self.message_count = int(sum(s.message_count for s in self._stats))
        if skipped:
            _LOG.info(
                '%s: skipping %d topic(s) that cannot be decoded: %s', self.path, len(skipped),
                '; '.join(f'{t}: {why}' for t, why in skipped.items()),
            )

    # -- life cycle -------------------------------------------------------------------------

    def close(self) -> None:
        """Close the files (idempotent)."""
        self._stack.close()
        self._mcaps = []

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f'Bag({str(self.path)!r}, topics={len(self.topics)}, messages={self.message_count})'

    @property
    def duration_ns(self) -> int:
        """Latest minus earliest log time [ns]."""
        return self.end_ns - self.start_ns

    @property
    def duration(self) -> float:
        """Latest minus earliest log time [s]."""
        return self.duration_ns * 1e-9

    # -- messages ---------------------------------------------------------------------------

    def _select(self, topics: Iterable[str] | None) -> list[_Channel]:
        if topics is None:
            return [c for c in self._channels if c.topic not in self.skipped]
        if isinstance(topics, str):
            topics = [topics]
        wanted = list(topics)
        for name in wanted:
            if name not in self.topics:
                msg = f'{self.path}: no topic {name!r}; the bag has: {self._listing()}'
                raise BagFormatError(msg)
            if name in self.skipped:
                msg = f'{self.path}: topic {name!r} cannot be decoded: {self.skipped[name]}'
                raise BagFormatError(msg)
        return [c for c in self._channels if c.topic in set(wanted)]

    def _listing(self) -> str:
        if not self.topics:
            return '(no topic)'
        return ', '.join(f'{n} ({t.msgtype}, {t.count})' for n, t in self.topics.items())

    def _raw(self, channels: Sequence[_Channel]) -> Iterator[tuple[_Channel, int, bytes]]:
        if not self._mcaps and self.files:
            msg = f'{self.path}: the bag is closed'
            raise BagFormatError(msg)
        compressed = self.metadata is not None and self.metadata.compression_mode == 'message'
        if compressed:
            self._check_compression_format()
        for k, mcap in enumerate(self._mcaps):
            by_id = {c.id: c for c in channels if c.file == k}
            if not by_id:
                continue
            for channel_id, log_time, data in mcap.messages(by_id):
                if compressed:
                    data = _decompress_message(data, mcap.path, log_time)
                yield by_id[channel_id], log_time, data

    def raw_messages(
        self, topics: Iterable[str] | None = None,
    ) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield serialized messages, in file order (files in order, each as stored).

        Args:
            topics: topic names to read; None for every topic that can be decoded.

        Yields:
            ``(topic, msgtype, log_time_ns, cdr)``; ``cdr`` is what a ROS 2 publisher sends
            (an rclpy publisher can publish it as is).

        Raises:
            BagFormatError: a topic is unknown or skipped; a file is corrupt.
        """
        for channel, log_time, data in self._raw(self._select(topics)):
            yield channel.topic, channel.msgtype, log_time, data

    def messages(
        self, topics: Iterable[str] | None = None,
    ) -> Iterator[tuple[str, str, int, Any]]:
        """Yield decoded messages, in file order (files in order, each as stored).

        Messages are rosbags dataclasses built from the bag's own definitions; primitive
        arrays are numpy arrays.

        Args:
            topics: topic names to read; None for every topic that can be decoded (the
                others are listed in :attr:`skipped`).

        Yields:
            ``(topic, msgtype, log_time_ns, message)``.

        Raises:
            BagFormatError: a topic is unknown or skipped; a file is corrupt; a message does
                not decode (names file, topic and log time).
        """
        for channel, log_time, data in self._raw(self._select(topics)):
            yield channel.topic, channel.msgtype, log_time, self._decode(channel, log_time, data)

    def _decode(self, channel: _Channel, log_time: int, data: bytes) -> Any:
        assert channel.store is not None
        try:
            return deserialize(channel.store, data, channel.msgtype)
        except BagFormatError as err:
            msg = (
                f'{self.files[channel.file]}: the message logged at {log_time} ns on '
                f'{channel.topic}: {err}'
            )
            raise BagFormatError(msg) from err

    def _collect(self, topic: str) -> tuple[list[_Channel], NDArray[np.int64], list[bytes],
                                            NDArray[np.int64]]:
        """Return a topic's channels, log times, payloads and each payload's channel index."""
        channels = self._select([topic])
        times: list[int] = []
        payloads: list[bytes] = []
        which: list[int] = []
        index = {id(c): k for k, c in enumerate(channels)}
        for channel, log_time, data in self._raw(channels):
            times.append(log_time)
            payloads.append(data)
            which.append(index[id(channel)])
        try:
            stamps = np.array(times, dtype=np.int64)
        except OverflowError as err:
            msg = f'{self.path}: topic {topic}: a log time is past 2**63 ns (corrupt file)'
            raise BagFormatError(msg) from err
        return channels, stamps, payloads, np.array(which, dtype=np.int64)


def _decompress_message(data: bytes, path: Path, log_time: int) -> bytes:
    try:
        reader = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True)
        out = reader.read(_MAX_MESSAGE + 1)
    except zstandard.ZstdError as err:
        msg = f'{path}: the message logged at {log_time} ns does not decompress: {err}'
        raise BagFormatError(msg) from err
    if len(out) > _MAX_MESSAGE:
        msg = f'{path}: the message logged at {log_time} ns decompresses to more than 1 GiB'
        raise BagFormatError(msg)
    return bytes(out)


def open_bag(path: str | Path) -> Bag:
    """Open a rosbag2 MCAP bag for reading.

    Args:
        path: a bag directory (with ``metadata.yaml``, or only ``.mcap`` files), its
            ``metadata.yaml``, or a bare ``.mcap`` file.

    Returns:
        The open :class:`Bag`; use it as a context manager.

    Raises:
        BagFormatError: the path is missing, is not a bag, or a file is truncated or corrupt.
    """
    return Bag(path)


def _opened(source: str | Path | Bag) -> contextlib.AbstractContextManager[Bag]:
    if isinstance(source, Bag):
        return contextlib.nullcontext(source)
    return open_bag(source)


def _joint_state_topic(bag: Bag, topic: str | None) -> str:
    if topic is not None:
        if topic not in bag.topics:
            msg = f'{bag.path}: no topic {topic!r}; the bag has: {bag._listing()}'
            raise BagFormatError(msg)
        if bag.topics[topic].msgtype != JOINT_STATE:
            msg = (
                f'{bag.path}: topic {topic!r} is {bag.topics[topic].msgtype}, not '
                f'{JOINT_STATE}'
            )
            raise BagFormatError(msg)
        return topic
    found = [n for n, t in bag.topics.items() if t.msgtype == JOINT_STATE]
    if not found:
        msg = f'{bag.path}: no {JOINT_STATE} topic; the bag has: {bag._listing()}'
        raise BagFormatError(msg)
    if len(found) == 1:
        return found[0]
    for rule in (
        lambda n: n.startswith('/xarm/') and n.endswith('joint_states'),
        lambda n: n.rsplit('/', 1)[-1] == 'joint_states',
    ):
        preferred = [n for n in found if rule(n)]
        if len(preferred) == 1:
            _LOG.info('%s: reading joint states from %s (of %s)', bag.path, preferred[0],
                      ', '.join(found))
            return preferred[0]
        if preferred:
            found = preferred
            break
    msg = (
        f'{bag.path}: several {JOINT_STATE} topics ({", ".join(found)}); pass topic= to '
        f'choose one'
    )
    raise BagFormatError(msg)


def read_joint_states(
    source: str | Path | Bag,
    topic: str | None = None,
    joint_names: Sequence[str] | None = None,
    *,
    decoder: Decoder = 'auto',
) -> JointStateArrays:
    """Read a sensor_msgs/JointState topic into arrays, matching joints by name.

    Messages may reorder their names, carry extra joints (a gripper) or leave a field empty;
    each value lands in the column of its joint name, and NaN marks what a message lacks.

    Args:
        source: a bag path (see :func:`open_bag`) or an open :class:`Bag`.
        topic: the JointState topic. None picks the only one; if there are several, the one
            under ``/xarm/`` ending in ``joint_states``, else the only one named
            ``.../joint_states``; otherwise it is an error that lists them.
        joint_names: columns to return, in this order; None for every joint seen, in order
            of first appearance.
        decoder: ``auto`` uses the numpy fast path when the bag's JointState definition is
            the standard one (and rosbags for the rest); ``generic`` decodes every message
            with rosbags.

    Returns:
        :class:`JointStateArrays`, rows sorted by log time (stable).

    Raises:
        BagFormatError: no JointState topic (lists the topics), several and none preferred,
            requested joints missing from every message (lists them and those present), a
            malformed message, a corrupt file.
        InvalidValue: ``joint_names`` has duplicates or non-strings, ``decoder`` unknown.
    """
    if decoder not in ('auto', 'generic'):
        raise InvalidValue('decoder', repr(decoder), "'auto' or 'generic'")
    wanted = None
    if joint_names is not None:
        wanted = tuple(joint_names)
        if isinstance(joint_names, str) or not all(isinstance(n, str) for n in wanted):
            raise InvalidValue('joint_names', repr(joint_names), 'a sequence of joint names')
        if len(set(wanted)) != len(wanted):
            dup = next(n for n in wanted if wanted.count(n) > 1)
            raise InvalidValue('joint_names', f'{dup!r} given twice', 'distinct names')
    with _opened(source) as bag:
        name = _joint_state_topic(bag, topic)
        channels, times, payloads, which = bag._collect(name)
        files, source_path = bag.files, bag.path

    def describe(i: int) -> str:
        channel = channels[int(which[i])]
        return (
            f'{files[channel.file]}: the {JOINT_STATE} message logged at {int(times[i])} ns '
            f'on {name}'
        )

    fast = decoder == 'auto' and all(
        c.store is not None and same_definition(c.store, jazzy_typestore(), JOINT_STATE)
        for c in channels
    )
    if fast:
        blocks, others = decode_joint_states(payloads, describe)
    else:
        blocks, others = [], list(range(len(payloads)))
    stores = [_store(channels[int(k)]) for k in which]
    blocks += generic_joint_states(stores, payloads, others, describe)
    return assemble_joint_states(name, blocks, times, wanted, describe,
                                 f'{source_path}: topic {name}')


def read_topic_arrays(
    source: str | Path | Bag, topic: str, *, field: str | None = None,
    decoder: Decoder = 'auto',
) -> TopicArrays:
    """Read one field of every message of a topic into an array.

    The default field suits the package's topics: ``data`` of the std_msgs scalars
    (``Bool`` of ground truth and detector, ``Int32`` command number, ``Float64`` norm),
    ``wrench`` of ``WrenchStamped``. Any dotted path works: the leaf becomes

    - a primitive -> (N,) of its type (``bool``, ``int32``, ``float64``...; ``string`` -> str);
    - ``builtin_interfaces/Time`` or ``Duration`` -> int64 [ns] (e.g. ``header.stamp``);
    - ``Vector3``/``Point`` -> (N, 3) xyz, ``Quaternion`` -> (N, 4) xyzw,
      ``Wrench`` -> (N, 6) force then torque [N, N·m], ``Twist``/``Accel`` -> (N, 6);
    - a numeric array or sequence -> (N, k) (every message must have the same length).

    Args:
        source: a bag path (see :func:`open_bag`) or an open :class:`Bag`.
        topic: the topic name.
        field: dotted path of the field; None for the type's default (see above).
        decoder: ``auto`` uses a numpy fast path for std_msgs scalars whose definition is
            the standard one; ``generic`` decodes every message with rosbags.

    Returns:
        :class:`TopicArrays` ``(log_time_ns, values)``, rows sorted by log time (stable).

    Raises:
        BagFormatError: unknown or undecodable topic, a malformed message, a corrupt file.
        InvalidValue: no default field for the type, a field that does not exist or cannot
            become an array, ``decoder`` unknown.
    """
    if decoder not in ('auto', 'generic'):
        raise InvalidValue('decoder', repr(decoder), "'auto' or 'generic'")
    with _opened(source) as bag:
        if topic not in bag.topics:
            msg = f'{bag.path}: no topic {topic!r}; the bag has: {bag._listing()}'
            raise BagFormatError(msg)
        msgtype = bag.topics[topic].msgtype
        defaulted = field is None
        if field is None:
            if msgtype not in DEFAULT_FIELDS:
                raise InvalidValue(
                    'field', 'None', f'a field of {msgtype} (no default for this type; '
                    f'defaults exist for {", ".join(sorted(DEFAULT_FIELDS))})',
                )
            field = DEFAULT_FIELDS[msgtype]
        channels, times, payloads, which = bag._collect(topic)
        files = bag.files
    order = np.argsort(times, kind='stable')
    store = channels[0].store if channels else jazzy_typestore()
    assert store is not None
    try:
        desc = field_description(store, msgtype, field)
    except InvalidValue as err:
        if defaulted:
            msg = (
                f'{files[0]}: topic {topic}: the bag\'s definition of {msgtype} lacks the '
                f'usual field {field!r} ({err})'
            )
            raise BagFormatError(msg) from err
        raise

    def describe(i: int) -> str:
        channel = channels[int(which[i])]
        return f'{files[channel.file]}: the message logged at {int(times[i])} ns on {topic}'

    values = None
    scalar = desc[0] == Nodetype.BASE and desc[1][0] in BASE_DTYPES
    if (scalar and decoder == 'auto' and len(store.fielddefs[msgtype][1]) == 1
            and all(c.store is not None and same_definition(c.store, jazzy_typestore(), msgtype)
                    for c in channels)):
        values = decode_scalars(payloads, np.dtype(BASE_DTYPES[desc[1][0]]), describe)
    if values is None:
        values = _decode_field(channels, which, payloads, msgtype, field, desc, describe)
    return TopicArrays(readonly(times[order].copy()), readonly(np.asarray(values)[order]))


def _decode_field(channels: Sequence[Any], which: Any, payloads: Sequence[bytes], msgtype: str,
                  field: str, desc: Any, describe: Any) -> Any:
    """Return ``field`` of every message decoded with rosbags, as one array."""
    decoded = []
    for i, payload in enumerate(payloads):
        channel = channels[int(which[i])]
        assert channel.store is not None
        try:
            message = deserialize(channel.store, payload, msgtype)
        except BagFormatError as err:
            msg = f'{describe(i)}: {err}'
            raise BagFormatError(msg) from err
        decoded.append(attr(message, field))
    return to_array(decoded, desc, field, describe)




def _store(channel: _Channel) -> Typestore:
    assert channel.store is not None
    return channel.store
