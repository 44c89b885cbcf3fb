# SPDX-License-Identifier: BSD-3-Clause
"""rosbag2's ``metadata.yaml``: read versions 4 to 9, write version 9 (the Jazzy layout).

QoS profiles are parsed and dumped by rosbags (:func:`rosbags.rosbag2.metadata.parse_qos`
reads the YAML string of versions 4 to 8 and the list of version 9, integer enums or names;
``dump_qos_v9`` writes the names). rosbags parses the rest of the file only inside its
directory reader, which also opens the storage and then yields nothing when the QoS of file
and metadata differ, so the few keys the reader needs are read here, naming the key when one
is wrong.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
import yaml

from ..exceptions import BagFormatError, InvalidValue

__all__ = ['DEFAULT_QOS', 'BagMetadata', 'TopicMetadata', 'dump_yaml', 'normalize_qos',
           'read_metadata']

METADATA_FILE = 'metadata.yaml'
ROOT = 'rosbag2_bagfile_information'
NEWEST_VERSION = 9

_INFINITE = {'sec': 9223372036, 'nsec': 854775807}  # rmw's "infinite" duration

#: The offered QoS that ``ros2 bag record`` writes for a default publisher (history and depth
#: are not part of what DDS discovery reports, hence ``unknown`` and 0).
DEFAULT_QOS: Mapping[str, Any] = MappingProxyType({
    'history': 'unknown', 'depth': 0, 'reliability': 'reliable', 'durability': 'volatile',
    'deadline': _INFINITE, 'lifespan': _INFINITE, 'liveliness': 'automatic',
    'liveliness_lease_duration': _INFINITE, 'avoid_ros_namespace_conventions': False,
})


class _Dumper(yaml.SafeDumper):
    """Block-style YAML without anchors and aliases (rosbag2 writes none)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def dump_yaml(doc: Any) -> str:
    """Return ``doc`` as rosbag2 writes YAML: block style, keys in the given order."""
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True)


@dataclass(frozen=True)
class TopicMetadata:
    """One entry of ``topics_with_message_count`` (QoS profiles in the version-9 form)."""

    name: str
    type: str
    offered_qos_profiles: tuple[dict[str, Any], ...] = ()
    message_count: int = 0


@dataclass(frozen=True)
class BagMetadata:
    """The content of a ``metadata.yaml`` (times [ns]; modes and formats lower case).

    ``files`` (the per-file entries, as dicts) is empty before version 5, ``custom_data``
    before 6, ``ros_distro`` None before 8.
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
    files: tuple[Mapping[str, Any], ...] = ()
    custom_data: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    ros_distro: str | None = None


def normalize_qos(profiles: Any, where: str) -> tuple[dict[str, Any], ...]:
    """Return QoS profiles in the version-9 form, whatever version wrote them.

    Args:
        profiles: a YAML string (versions 4 to 8, MCAP channel metadata), a list of mappings
            (version 9), one mapping, or empty; missing keys are taken from
            :data:`DEFAULT_QOS`.
        where: name of the field, for error messages.

    Raises:
        InvalidValue: not a list of QoS mappings, an unknown key or enum name (named).
    """
    try:
        items = yaml.safe_load(profiles) if isinstance(profiles, str) else profiles
        items = [items] if isinstance(items, Mapping) else list(items or ())
        merged = [{**DEFAULT_QOS, **item} for item in items]
        out = tuple(dict(p) for p in dump_qos_v9(parse_qos(merged)))  # type: ignore[arg-type]
    except (yaml.YAMLError, ReaderError, TypeError, KeyError, ValueError) as err:
        raise InvalidValue(where, repr(profiles)[:80], f'a list of QoS profiles ({err})') from err
    for k, (item, profile) in enumerate(zip(merged, out, strict=True)):
        for key, value in item.items():
            if key not in DEFAULT_QOS:
                raise InvalidValue(f'{where}[{k}].{key}', 'an unknown key',
                                   f'one of {", ".join(DEFAULT_QOS)}')
            if isinstance(value, str) and value.lower() != profile[key]:
                raise InvalidValue(f'{where}[{k}].{key}', repr(value), 'a name rmw knows '
                                   '(keep_last, reliable, transient_local, automatic...)')
    return out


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
    if not isinstance(doc, Mapping) or not isinstance(doc.get(ROOT), Mapping):
        msg = f'{path}: not a rosbag2 metadata file (no {ROOT!r} mapping at the top)'
        raise BagFormatError(msg)
    info = _Node(path, doc[ROOT])
    version = info.get('version', int)
    if version < 4:
        msg = (f'{path}: version is {version}, expected 4 to {NEWEST_VERSION} (older bags '
               f'predate MCAP storage)')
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
        topics.append(TopicMetadata(meta.get('name', str), meta.get('type', str), qos,
                                    entry.get('message_count', int, 0)))
    custom = info.get('custom_data', dict, {})
    return BagMetadata(
        version=version, storage_identifier=storage, relative_file_paths=tuple(files),
        starting_time_ns=info.ns('starting_time', 'nanoseconds_since_epoch'),
        duration_ns=info.ns('duration', 'nanoseconds'),
        message_count=info.get('message_count', int, 0), topics=tuple(topics),
        compression_format=info.get('compression_format', str, '').lower(),
        compression_mode=info.get('compression_mode', str, '').lower(),
        files=tuple(f.node for f in info.items('files')),
        custom_data=MappingProxyType({str(k): str(v) for k, v in custom.items()}),
        ros_distro=info.get('ros_distro', str, None),
    )
