# SPDX-License-Identifier: BSD-3-Clause
"""rosbag2's ``metadata.yaml``: read versions 4 to 9, write version 9 (the Jazzy layout).

Version history (rosbag2): 4 added QoS profiles (a YAML string) and relative file paths,
5 per-file information, 6 ``custom_data``, 7 ``type_description_hash``, 8 ``ros_distro``,
9 QoS profiles as a YAML list with names (``reliable``) instead of integer enums. QoS enums
are rosbags' (:mod:`rosbags.interfaces`), whose values are rmw's.

rosbags parses this file only inside its directory reader, which also opens the storage and
matches it against the metadata (and then yields nothing when their QoS differ); the reader
here needs only ``version``, ``storage_identifier`` and ``relative_file_paths``, and takes
topics and counts from the MCAP files, so this module parses the file on its own and names
the key when one is wrong.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import enum
from pathlib import Path
from types import MappingProxyType
from typing import Any

from rosbags.interfaces import QosDurability, QosHistory, QosLiveliness, QosReliability
import yaml

from ..exceptions import BagFormatError, InvalidValue

__all__ = [
    'DEFAULT_QOS',
    'BagMetadata',
    'FileInformation',
    'TopicMetadata',
    'dump_metadata',
    'normalize_qos',
    'qos_to_yaml',
    'read_metadata',
]

METADATA_FILE = 'metadata.yaml'
_ROOT = 'rosbag2_bagfile_information'

#: Oldest and newest metadata versions this module knows.
OLDEST_VERSION = 4
NEWEST_VERSION = 9

#: rmw's "infinite" duration as rosbag2 writes it.
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}

#: The offered QoS that ``ros2 bag record`` writes for a default publisher (history and depth
#: are not part of what DDS discovery reports, hence ``unknown`` and 0).
DEFAULT_QOS: Mapping[str, Any] = MappingProxyType({
    'history': 'unknown', 'depth': 0, 'reliability': 'reliable', 'durability': 'volatile',
    'deadline': dict(_INFINITE), 'lifespan': dict(_INFINITE), 'liveliness': 'automatic',
    'liveliness_lease_duration': dict(_INFINITE), 'avoid_ros_namespace_conventions': False,
})

_QOS_ENUMS: Mapping[str, type[enum.Enum]] = MappingProxyType({
    'history': QosHistory, 'reliability': QosReliability, 'durability': QosDurability,
    'liveliness': QosLiveliness,
})
_QOS_TIMES = ('deadline', 'lifespan', 'liveliness_lease_duration')


class _Dumper(yaml.SafeDumper):
    """Block-style YAML without anchors and aliases (rosbag2 writes none)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _dump(doc: Any) -> str:
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True)


@dataclass(frozen=True)
class TopicMetadata:
    """One entry of ``topics_with_message_count`` (QoS profiles in the version-9 form)."""

    name: str
    type: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: tuple[Mapping[str, Any], ...] = ()
    type_description_hash: str = ''
    message_count: int = 0


@dataclass(frozen=True)
class FileInformation:
    """One entry of ``files`` (version 5 and later); times [ns]."""

    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


@dataclass(frozen=True)
class BagMetadata:
    """The content of a ``metadata.yaml`` (times [ns]; modes and formats lower case).

    ``files`` is empty before version 5, ``custom_data`` before 6, ``ros_distro`` None
    before 8.
    """

    version: int
    storage_identifier: str
    relative_file_paths: tuple[str, ...]
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0
    topics: tuple[TopicMetadata, ...] = ()
    compression_format: str = ''
    compression_mode: str = ''
    files: tuple[FileInformation, ...] = ()
    custom_data: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    ros_distro: str | None = None


def _qos_value(key: str, value: Any, where: str) -> Any:
    if key in _QOS_ENUMS:
        members = {m.name.lower(): m for m in _QOS_ENUMS[key]}
        if isinstance(value, int) and not isinstance(value, bool):
            return next((n for n, m in members.items() if m.value == value), 'unknown')
        if not isinstance(value, str) or value.lower() not in members:
            raise InvalidValue(where, repr(value), f'one of {", ".join(members)}')
        return value.lower()
    if key in _QOS_TIMES:
        if (not isinstance(value, Mapping) or set(value) != {'sec', 'nsec'}
                or not all(isinstance(v, int) and v >= 0 for v in value.values())):
            raise InvalidValue(where, repr(value), '{sec: <int>, nsec: <int>}, both non-negative')
        return {'sec': int(value['sec']), 'nsec': int(value['nsec'])}
    if key == 'depth':
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise InvalidValue(where, repr(value), 'a non-negative integer')
        return value
    if not isinstance(value, bool):  # avoid_ros_namespace_conventions
        raise InvalidValue(where, repr(value), 'true or false')
    return value


def normalize_qos(profiles: Any, where: str = 'offered_qos_profiles') -> tuple[dict, ...]:
    """Return QoS profiles in the version-9 form, whatever version wrote them.

    Args:
        profiles: a YAML string (versions 4 to 8 and MCAP channel metadata), a list of
            mappings (version 9), a single mapping, or empty. Integer enums become their
            names; missing keys are taken from :data:`DEFAULT_QOS`.
        where: name of the field, for error messages.

    Returns:
        The profiles, each a dict with the nine keys of :data:`DEFAULT_QOS`.

    Raises:
        InvalidValue: not YAML, not a list of mappings, an unknown key or enum name, a
            malformed duration.
    """
    if isinstance(profiles, str):
        try:
            profiles = yaml.safe_load(profiles) if profiles.strip() else None
        except yaml.YAMLError as err:
            raise InvalidValue(where, 'unparsable YAML',
                               f'a YAML list of QoS profiles ({err})') from err
    if profiles is None:
        return ()
    if isinstance(profiles, Mapping):
        profiles = [profiles]
    if not isinstance(profiles, Sequence):
        raise InvalidValue(where, repr(profiles), 'a list of QoS profiles')
    out = []
    for k, item in enumerate(profiles):
        name = f'{where}[{k}]'
        if not isinstance(item, Mapping):
            raise InvalidValue(name, repr(item), 'a mapping of QoS policies')
        unknown = sorted(set(item) - set(DEFAULT_QOS))
        if unknown:
            raise InvalidValue(f'{name}.{unknown[0]}', 'an unknown key',
                               f'one of {", ".join(DEFAULT_QOS)}')
        profile = {k: dict(v) if isinstance(v, Mapping) else v for k, v in DEFAULT_QOS.items()}
        profile.update({key: _qos_value(key, value, f'{name}.{key}')
                        for key, value in item.items()})
        out.append(profile)
    return tuple(out)


def qos_to_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """Serialize version-9 QoS profiles as rosbag2 stores them in MCAP channel metadata."""
    return _dump([dict(p) for p in profiles]).strip() if profiles else ''


class _Node:
    """Typed access to one mapping of the file; errors name the key."""

    def __init__(self, path: Path, node: Any, where: str = '') -> None:
        if not isinstance(node, Mapping):
            raise BagFormatError(f'{path}: {where.rstrip(".") or "the file"} is not a mapping')
        self.path, self.node, self.where = path, node, where

    def get(self, key: str, kind: type, default: Any = ...) -> Any:
        value = self.node.get(key)
        if value is None:
            if default is ...:
                raise BagFormatError(f'{self.path}: {self.where}{key} is missing')
            return default
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            text = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + '...'
            raise BagFormatError(f'{self.path}: {self.where}{key} is {text}, expected a '
                                 f'{kind.__name__}')
        return value

    def ns(self, key: str, inner: str) -> int:
        return int(_Node(self.path, self.get(key, dict, {}), f'{self.where}{key}.')
                   .get(inner, int, 0))

    def items(self, key: str) -> list[_Node]:
        return [_Node(self.path, entry, f'{self.where}{key}[{k}].')
                for k, entry in enumerate(self.get(key, list, []))]


def read_metadata(path: str | Path) -> BagMetadata:
    """Read a bag's ``metadata.yaml`` (versions 4 to 9).

    Args:
        path: the bag directory or the ``metadata.yaml`` file.

    Returns:
        The parsed metadata, QoS profiles normalized to the version-9 form.

    Raises:
        BagFormatError: missing or unreadable file, invalid YAML (with line and column), a
            required key missing or of the wrong type (names the key), an unsupported version.
    """
    path = Path(path)
    path = path / METADATA_FILE if path.is_dir() else path
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError) as err:
        msg = f'{path}: cannot read: {getattr(err, "strerror", None) or err}'
        raise BagFormatError(msg) from err
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        msg = f'{path}: not valid YAML{where}: {getattr(err, "problem", None) or err}'
        raise BagFormatError(msg) from err
    if not isinstance(doc, Mapping) or not isinstance(doc.get(_ROOT), Mapping):
        msg = f'{path}: not a rosbag2 metadata file (no {_ROOT!r} mapping at the top)'
        raise BagFormatError(msg)
    info = _Node(path, doc[_ROOT])
    version = info.get('version', int)
    if not OLDEST_VERSION <= version:
        msg = (f'{path}: version is {version}, expected {OLDEST_VERSION} to {NEWEST_VERSION} '
               f'(older bags predate MCAP storage)')
        raise BagFormatError(msg)
    storage = info.get('storage_identifier', str)
    files = info.get('relative_file_paths', list)
    for k, name in enumerate(files):
        if not isinstance(name, str) or not name:
            raise BagFormatError(f'{path}: relative_file_paths[{k}] is {name!r}, expected a file')
    topics = []
    for entry in info.items('topics_with_message_count'):
        meta = _Node(path, entry.get('topic_metadata', dict), f'{entry.where}topic_metadata.')
        try:
            qos = normalize_qos(meta.node.get('offered_qos_profiles'),
                                f'{path}: {meta.where}offered_qos_profiles')
        except InvalidValue as err:
            raise BagFormatError(str(err)) from err
        topics.append(TopicMetadata(
            meta.get('name', str), meta.get('type', str),
            meta.get('serialization_format', str, 'cdr'), qos,
            meta.get('type_description_hash', str, ''), entry.get('message_count', int, 0)))
    file_info = tuple(FileInformation(
        f.get('path', str), f.ns('starting_time', 'nanoseconds_since_epoch'),
        f.ns('duration', 'nanoseconds'), f.get('message_count', int, 0))
        for f in info.items('files'))
    custom = info.get('custom_data', dict, {})
    return BagMetadata(
        version=version, storage_identifier=storage, relative_file_paths=tuple(files),
        starting_time_ns=info.ns('starting_time', 'nanoseconds_since_epoch'),
        duration_ns=info.ns('duration', 'nanoseconds'),
        message_count=info.get('message_count', int, 0), topics=tuple(topics),
        compression_format=info.get('compression_format', str, '').lower(),
        compression_mode=info.get('compression_mode', str, '').lower(), files=file_info,
        custom_data=MappingProxyType({str(k): str(v) for k, v in custom.items()}),
        ros_distro=info.get('ros_distro', str, None),
    )


def dump_metadata(metadata: BagMetadata, *, root: bool = True) -> str:
    """Serialize metadata in the version-9 layout (keys in rosbag2's order).

    Args:
        metadata: what to write (its ``version`` is ignored: the output is version 9).
        root: wrap in ``rosbag2_bagfile_information`` as ``metadata.yaml`` does; False gives
            the inner mapping, as rosbag2 stores it in the MCAP ``rosbag2`` metadata record.

    Returns:
        The YAML text.
    """
    def times(start: int, duration: int) -> dict[str, Any]:
        return {'starting_time': {'nanoseconds_since_epoch': int(start)},
                'duration': {'nanoseconds': int(duration)}}

    info = {
        'version': NEWEST_VERSION, 'storage_identifier': metadata.storage_identifier,
        'duration': {'nanoseconds': int(metadata.duration_ns)},
        'starting_time': {'nanoseconds_since_epoch': int(metadata.starting_time_ns)},
        'message_count': int(metadata.message_count),
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.name, 'type': t.type, 'serialization_format': t.serialization_format,
                'offered_qos_profiles': [dict(p) for p in t.offered_qos_profiles],
                'type_description_hash': t.type_description_hash},
             'message_count': int(t.message_count)}
            for t in metadata.topics],
        'compression_format': metadata.compression_format,
        'compression_mode': metadata.compression_mode,
        'relative_file_paths': list(metadata.relative_file_paths),
        'files': [{'path': f.path, **times(f.starting_time_ns, f.duration_ns),
                   'message_count': int(f.message_count)} for f in metadata.files],
        'custom_data': dict(metadata.custom_data) or None,
        'ros_distro': metadata.ros_distro or '',
    }
    return _dump({_ROOT: info} if root else info)
