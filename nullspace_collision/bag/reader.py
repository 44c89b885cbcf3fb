# SPDX-License-Identifier: BSD-3-Clause
"""Read rosbag2 MCAP bags as users have them: split, compressed, with unrelated topics.

A bag is a directory with ``metadata.yaml`` (versions 4 to 9) and the ``.mcap`` files it lists,
or a bare ``.mcap`` file. Topics, types and counts come from the MCAP files (:mod:`.mcap_file`),
never from ``metadata.yaml``: rosbags' directory reader matches the two and silently yields
nothing when their QoS differ, which happens with bags written by rosbag2 itself. Messages
decode with a rosbags type store built from the bag's own definitions (:mod:`.definitions`);
:func:`read_joint_states` and :func:`read_topic_arrays` return whole topics as arrays, through
the numpy fast paths of :mod:`.cdr` when the bag's definition is the standard one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
import contextlib
from dataclasses import dataclass
import functools
import logging
from pathlib import Path
import re
import tempfile
from types import MappingProxyType
from typing import Any, Literal, NamedTuple

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore
import zstandard

from ..arrays import IntArray
from ..exceptions import BagFormatError, InvalidValue
from .arrays import (
    BASE_DTYPES,
    DEFAULT_FIELDS,
    JointStateArrays,
    TopicArrays,
    assemble_joint_states,
    attr,
    field_description,
    generic_joint_states,
    to_array,
)
from .cdr import JOINT_STATE, decode_joint_states, decode_scalars
from .definitions import bag_typestore, deserialize, jazzy_typestore, same_definition
from .mcap_file import McapFile
from .metadata import METADATA_FILE, NEWEST_VERSION, BagMetadata, read_metadata

__all__ = ['JOINT_STATE', 'Bag', 'JointStateArrays', 'TopicArrays', 'TopicInfo', 'open_bag',
           'read_joint_states', 'read_topic_arrays']

_LOG = logging.getLogger(__name__)
_MAX_MESSAGE = 1 << 30  # largest payload accepted in ``message`` compression mode [byte]
_MCAP_ONLY = 'this package reads MCAP bags only (convert with `ros2 bag convert` to storage mcap)'


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a bag: its message type (``pkg/msg/Type``) and number of messages."""

    msgtype: str
    count: int


class _Channel(NamedTuple):
    """One MCAP channel (one topic in one file), its type store and why it cannot decode."""

    file: int
    id: int
    topic: str
    msgtype: str
    store: Typestore
    problem: str | None


def _split_order(path: Path) -> tuple[str, int]:
    match = re.fullmatch(r'(.*)_(\d+)\.mcap', path.name)
    return (match[1], int(match[2])) if match else (path.name, -1)


class Bag:
    """An open rosbag2 MCAP bag (use :func:`open_bag`).

    Attributes:
        path: what was opened (bag directory or ``.mcap`` file).
        files: the MCAP files, in order.
        metadata: the parsed ``metadata.yaml``, or None for a bare ``.mcap``.
        topics: topic name -> :class:`TopicInfo`, every topic of every file.
        skipped: topic name -> why its messages cannot be decoded (logged once, at INFO).
        start_ns, end_ns: earliest and latest log time [ns] (0 for an empty bag).
        message_count: number of messages.

    Raises:
        BagFormatError: the path is missing, is not a bag, or a file is truncated or corrupt
            (the message names the file and the byte offset).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.metadata: BagMetadata | None = None
        self._stack = contextlib.ExitStack()
        try:
            self.files = tuple(self._locate())
            self._mcaps = [self._stack.enter_context(McapFile(f)) for f in self.files]
            self._index()
        except BaseException:
            self.close()
            raise

    def _locate(self) -> list[Path]:
        path = self.path = self.path.parent if self.path.name == METADATA_FILE and \
            self.path.is_file() else self.path
        if not path.exists():
            raise BagFormatError(f'{path}: no such bag (neither a bag directory nor an .mcap '
                                 f'file exists there)')
        if path.is_file():
            if path.suffix == '.db3':
                raise BagFormatError(f'{path}: a sqlite3 rosbag2 file; {_MCAP_ONLY}')
            return [path]
        meta_path = path / METADATA_FILE
        if not meta_path.is_file():
            found = sorted(path.glob('*.mcap'), key=_split_order)
            if not found:
                raise BagFormatError(f'{path}: not a bag: no {METADATA_FILE} and no .mcap file '
                                     f'in the directory')
            _LOG.warning('%s: no %s; reading the .mcap files in the directory: %s', path,
                         METADATA_FILE, ', '.join(f.name for f in found))
            return found
        self.metadata = meta = read_metadata(meta_path)
        mode = meta.compression_mode
        for bad, why in (
                (meta.storage_identifier != 'mcap',
                 f'storage_identifier is {meta.storage_identifier!r}; {_MCAP_ONLY}'),
                (not meta.relative_file_paths, 'relative_file_paths lists no file'),
                (mode not in ('', 'none', 'message', 'file'),
                 f'compression_mode is {mode!r}, expected empty, file or message'),
                (mode in ('message', 'file') and meta.compression_format != 'zstd',
                 f'compression_format is {meta.compression_format!r}; only zstd is supported')):
            if bad:
                raise BagFormatError(f'{meta_path}: {why}')
        if meta.version > NEWEST_VERSION:
            _LOG.warning('%s: metadata version %d is newer than %d; reading the listed files '
                         'anyway', meta_path, meta.version, NEWEST_VERSION)
        files = []
        for name in meta.relative_file_paths:
            found = [c for c in (path / name, path / Path(name).name) if c.is_file()]
            if not found:
                raise BagFormatError(f'{path}: {name!r} is listed in {METADATA_FILE} but missing '
                                     f'from the bag directory')
            files.append(found[0])
        return self._decompress(files) if mode == 'file' else files

    def _decompress(self, files: list[Path]) -> list[Path]:
        """Return the storage files of ``file`` compression mode, decompressed (zstd)."""
        tmp = Path(self._stack.enter_context(tempfile.TemporaryDirectory(prefix='bag-')))
        out = [tmp / f.name.removesuffix('.zstd') for f in files]
        for file, target in zip(files, out, strict=True):
            try:
                with open(file, 'rb') as src, open(target, 'wb') as dst:
                    zstandard.ZstdDecompressor().copy_stream(src, dst)
            except (OSError, zstandard.ZstdError) as err:
                msg = f'{file}: the zstd-compressed storage file does not decompress: {err}'
                raise BagFormatError(msg) from err
        return out

    def _index(self) -> None:
        """Give each channel its type store; list topics, skipped topics and times."""
        self._channels: list[_Channel] = []
        topics: dict[str, TopicInfo] = {}
        skipped: dict[str, str] = {}
        for k, mcap in enumerate(self._mcaps):
            for channel in mcap.channels.values():
                schema = mcap.schemas.get(channel.schema_id)
                msgtype, store, problem = schema.name if schema else '', jazzy_typestore(), None
                try:
                    if channel.message_encoding != 'cdr':
                        raise BagFormatError(f'message encoding {channel.message_encoding!r} '
                                             f'is not cdr')
                    if schema is None:
                        raise BagFormatError(f'channel {channel.id} of {mcap.path.name} has no '
                                             f'schema')
                    store = bag_typestore(schema.name, schema.encoding, schema.data)
                except BagFormatError as err:
                    problem = str(err)
                self._channels.append(_Channel(k, channel.id, channel.topic, msgtype, store,
                                               problem))
                known = topics.get(channel.topic, TopicInfo(msgtype, 0))
                topics[channel.topic] = TopicInfo(
                    known.msgtype, known.count + mcap.counts.get(channel.id, 0))
                if msgtype != known.msgtype:
                    skipped[channel.topic] = (f'the topic carries two types, {known.msgtype} '
                                              f'and {msgtype}')
                if problem:
                    skipped.setdefault(channel.topic, problem)
        self.topics: Mapping[str, TopicInfo] = MappingProxyType(topics)
        self.skipped: Mapping[str, str] = MappingProxyType(skipped)
        busy = [m for m in self._mcaps if sum(m.counts.values())]
        self.start_ns = int(min((m.start_ns for m in busy), default=0))
        self.end_ns = int(max((m.end_ns for m in busy), default=0))
        self.message_count = int(sum(sum(m.counts.values()) for m in self._mcaps))
        if skipped:
            _LOG.info('%s: skipping %d topic(s) that cannot be decoded: %s', self.path,
                      len(skipped), '; '.join(f'{t}: {why}' for t, why in skipped.items()))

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

    def _listing(self) -> str:
        return ', '.join(f'{n} ({t.msgtype}, {t.count})' for n, t in self.topics.items()) or \
            '(no topic)'

    def _topic(self, name: str, msgtype: str | None = None) -> str:
        """Return ``name`` if the bag has it (of ``msgtype`` if given), else raise."""
        if name not in self.topics:
            raise BagFormatError(f'{self.path}: no topic {name!r}; the bag has: '
                                 f'{self._listing()}')
        if msgtype is not None and self.topics[name].msgtype != msgtype:
            raise BagFormatError(f'{self.path}: topic {name!r} is {self.topics[name].msgtype}, '
                                 f'not {msgtype}')
        return name

    def _raw(self, topics: Iterable[str] | None) -> Iterator[tuple[_Channel, int, bytes]]:
        """Yield ``(channel, log_time_ns, cdr)`` of ``topics`` (None: all that decode)."""
        if topics is None:
            wanted = set(self.topics) - set(self.skipped)
        else:
            wanted = {self._topic(n) for n in ([topics] if isinstance(topics, str) else topics)}
            bad = sorted(wanted & set(self.skipped))
            if bad:
                raise BagFormatError(f'{self.path}: topic {bad[0]!r} cannot be decoded: '
                                     f'{self.skipped[bad[0]]}')
        if not self._mcaps and self.files:
            raise BagFormatError(f'{self.path}: the bag is closed')
        compressed = self.metadata is not None and self.metadata.compression_mode == 'message'
        for k, mcap in enumerate(self._mcaps):
            by_id = {c.id: c for c in self._channels if c.file == k and c.topic in wanted}
            for channel_id, log_time, data in mcap.messages(by_id) if by_id else ():
                yield by_id[channel_id], log_time, _decompress(data, mcap.path, log_time) \
                    if compressed else data

    def raw_messages(
        self, topics: Iterable[str] | None = None,
    ) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield ``(topic, msgtype, log_time_ns, cdr)`` in file order (files in order).

        ``cdr`` is what a ROS 2 publisher sends (an rclpy publisher can publish it as is).
        ``topics`` are the topic names to read; None for every topic that can be decoded.

        Raises:
            BagFormatError: a topic is unknown or skipped; a file is corrupt.
        """
        for channel, log_time, data in self._raw(topics):
            yield channel.topic, channel.msgtype, log_time, data

    def messages(
        self, topics: Iterable[str] | None = None,
    ) -> Iterator[tuple[str, str, int, Any]]:
        """Yield ``(topic, msgtype, log_time_ns, message)`` like :meth:`raw_messages`, decoded.

        Messages are rosbags dataclasses built from the bag's own definitions; primitive
        arrays are numpy arrays.

        Raises:
            BagFormatError: a topic is unknown or skipped; a file is corrupt; a message does
                not decode (names file, topic and log time).
        """
        for channel, log_time, data in self._raw(topics):
            yield channel.topic, channel.msgtype, log_time, _decode(
                channel, data, functools.partial(self._where, channel), log_time)

    def _where(self, channel: _Channel, log_time: int, what: str = 'message') -> str:
        return f'{self.files[channel.file]}: the {what} logged at {log_time} ns on {channel.topic}'

    def _collect(self, topic: str, what: str) -> _Topic:
        """Return every message of ``topic``, undecoded, with what names them in errors."""
        times: list[int] = []
        payloads: list[bytes] = []
        channels: list[_Channel] = []
        for channel, log_time, data in self._raw([topic]):
            times.append(log_time)
            payloads.append(data)
            channels.append(channel)
        try:
            stamps = np.array(times, dtype=np.int64)
        except OverflowError as err:
            msg = f'{self.path}: topic {topic}: a log time is past 2**63 ns (corrupt file)'
            raise BagFormatError(msg) from err
        own = [c for c in self._channels if c.topic == topic]
        return _Topic(stamps, payloads, channels, own,
                      lambda i: self._where(channels[i], times[i], what))


class _Topic(NamedTuple):
    """The messages of one topic as :meth:`Bag._collect` gathers them."""

    times: IntArray
    payloads: list[bytes]
    channels: list[_Channel]  # the channel of each message
    own: list[_Channel]  # the topic's channels
    describe: Callable[[int], str]  # message index -> where it is, for error messages

    def standard(self, msgtype: str) -> bool:
        """Tell whether every channel's definition of ``msgtype`` is the Jazzy one."""
        return all(same_definition(c.store, jazzy_typestore(), msgtype) for c in self.own)


def _decode(channel: _Channel, data: bytes, where: Callable[[int], str], key: int) -> Any:
    try:
        return deserialize(channel.store, data, channel.msgtype)
    except BagFormatError as err:
        raise BagFormatError(f'{where(key)}: {err}') from err


def _decompress(data: bytes, path: Path, log_time: int) -> bytes:
    """Return a message of ``message`` compression mode, decompressed (zstd, at most 1 GiB)."""
    try:
        out = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True).read(
            _MAX_MESSAGE + 1)
    except zstandard.ZstdError as err:
        msg = f'{path}: the message logged at {log_time} ns does not decompress: {err}'
        raise BagFormatError(msg) from err
    if len(out) > _MAX_MESSAGE:
        msg = f'{path}: the message logged at {log_time} ns decompresses to more than 1 GiB'
        raise BagFormatError(msg)
    return bytes(out)


def open_bag(path: str | Path) -> Bag:
    """Open a bag for reading; use it as a context manager.

    ``path`` is a bag directory (with ``metadata.yaml``, or only ``.mcap`` files), its
    ``metadata.yaml`` or a bare ``.mcap``.

    Raises:
        BagFormatError: the path is missing, is not a bag, or a file is truncated or corrupt.
    """
    return Bag(path)


def _opened(source: str | Path | Bag, decoder: str) -> contextlib.AbstractContextManager[Bag]:
    if decoder not in ('auto', 'generic'):
        raise InvalidValue('decoder', repr(decoder), "'auto' or 'generic'")
    return contextlib.nullcontext(source) if isinstance(source, Bag) else open_bag(source)


def _joint_state_topic(bag: Bag, topic: str | None) -> str:
    if topic is not None:
        return bag._topic(topic, JOINT_STATE)
    found = [n for n, t in bag.topics.items() if t.msgtype == JOINT_STATE]
    if not found:
        raise BagFormatError(f'{bag.path}: no {JOINT_STATE} topic; the bag has: '
                             f'{bag._listing()}')
    if len(found) == 1:
        return found[0]
    for rule in (lambda n: n.startswith('/xarm/') and n.endswith('joint_states'),
                 lambda n: n.rsplit('/', 1)[-1] == 'joint_states'):
        preferred = [n for n in found if rule(n)]
        if len(preferred) == 1:
            _LOG.info('%s: reading joint states from %s (of %s)', bag.path, preferred[0],
                      ', '.join(found))
            return preferred[0]
        if preferred:
            found = preferred
            break
    raise BagFormatError(f'{bag.path}: several {JOINT_STATE} topics ({", ".join(found)}); pass '
                         f'topic= to choose one')


def read_joint_states(
    source: str | Path | Bag, topic: str | None = None,
    joint_names: Sequence[str] | None = None, *, decoder: Literal['auto', 'generic'] = 'auto',
) -> JointStateArrays:
    """Read a sensor_msgs/JointState topic into arrays, rows by log time, joints by name.

    Messages may reorder their names, carry extra joints (a gripper) or leave a field empty;
    each value lands in the column of its joint name, and NaN marks what a message lacks.

    Args:
        source: a bag path (see :func:`open_bag`) or an open :class:`Bag`.
        topic: the topic; None picks the only one, else the one under ``/xarm/`` ending in
            ``joint_states``, else the only ``.../joint_states``, else it is an error.
        joint_names: the columns, in order; None for every joint seen, in order of appearance.
        decoder: ``auto`` uses the numpy fast path when the bag's JointState definition is
            the standard one (rosbags for the rest); ``generic`` decodes all with rosbags.

    Raises:
        BagFormatError: no JointState topic or several (lists them), requested joints in no
            message (lists those present), a malformed message, a corrupt file.
        InvalidValue: ``joint_names`` has duplicates or non-strings, ``decoder`` unknown.
    """
    wanted = None if joint_names is None else tuple(joint_names)
    if wanted is not None and (isinstance(joint_names, str)
                               or not all(isinstance(n, str) for n in wanted)):
        raise InvalidValue('joint_names', repr(joint_names), 'a sequence of joint names')
    if wanted is not None and len(set(wanted)) != len(wanted):
        dup = next(n for n in wanted if wanted.count(n) > 1)
        raise InvalidValue('joint_names', f'{dup!r} given twice', 'distinct names')
    with _opened(source, decoder) as bag:
        name = _joint_state_topic(bag, topic)
        got = bag._collect(name, f'{JOINT_STATE} message')
        blocks, others = decode_joint_states(got.payloads, got.describe) \
            if decoder == 'auto' and got.standard(JOINT_STATE) else ([], range(len(got.times)))
        blocks += generic_joint_states([c.store for c in got.channels], got.payloads, others,
                                       got.describe)
        return assemble_joint_states(name, blocks, got.times, wanted, got.describe,
                                     f'{bag.path}: topic {name}')


def read_topic_arrays(
    source: str | Path | Bag, topic: str, *, field: str | None = None,
    decoder: Literal['auto', 'generic'] = 'auto',
) -> TopicArrays:
    """Read one field of every message of a topic: ``(log_time_ns, values)``, by log time.

    The leaf of the dotted ``field`` becomes: a primitive -> (N,) of its type (``string`` ->
    str); ``Time``/``Duration`` -> int64 [ns] (``header.stamp``); a message of numbers ->
    (N, k) in field order (``Vector3`` xyz, ``Quaternion`` xyzw, ``Wrench`` force then torque
    [N, N·m]); a numeric array -> (N, k). ``field`` None takes the type's default: ``data`` of
    the std_msgs scalars, ``wrench`` of ``WrenchStamped``... ``decoder`` ``auto`` reads std_msgs
    scalars of the standard definition with numpy, ``generic`` decodes all with rosbags.

    Raises:
        BagFormatError: unknown or undecodable topic, a malformed message, a corrupt file.
        InvalidValue: no default field for the type, a field that does not exist or cannot
            become an array, ``decoder`` unknown.
    """
    with _opened(source, decoder) as bag:
        msgtype = bag.topics[bag._topic(topic)].msgtype
        if field is None and msgtype not in DEFAULT_FIELDS:
            raise InvalidValue('field', 'None', f'a field of {msgtype} (no default for this '
                               f'type; defaults exist for {", ".join(sorted(DEFAULT_FIELDS))})')
        path = DEFAULT_FIELDS[msgtype] if field is None else field
        got = bag._collect(topic, 'message')
        store = got.own[0].store if got.own else jazzy_typestore()
        try:
            desc = field_description(store, msgtype, path)
        except InvalidValue as err:
            if field is not None:
                raise
            msg = (f'{bag.files[0]}: topic {topic}: the bag\'s definition of {msgtype} lacks '
                   f'the usual field {path!r} ({err})')
            raise BagFormatError(msg) from err
        if (desc[0] == Nodetype.BASE and desc[1][0] in BASE_DTYPES and decoder == 'auto'
                and len(store.fielddefs[msgtype][1]) == 1 and got.standard(msgtype)):
            values = decode_scalars(got.payloads, np.dtype(BASE_DTYPES[desc[1][0]]),
                                    got.describe)
            if values is not None:
                return TopicArrays.sorted(got.times, values)
        decoded = [attr(_decode(got.channels[i], p, got.describe, i), path)
                   for i, p in enumerate(got.payloads)]
        try:
            return TopicArrays.sorted(got.times, to_array(store, decoded, desc, path,
                                                          got.describe))
        except InvalidValue:
            raise
        except (AttributeError, TypeError, ValueError) as err:  # an odd definition in the bag
            msg = f'{bag.path}: topic {topic}: {path} of the bag\'s {msgtype} ({err})'
            raise BagFormatError(msg) from err
