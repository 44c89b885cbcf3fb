# SPDX-License-Identifier: BSD-3-Clause
"""rosbag2's ``metadata.yaml``: read versions 4 to 9, write version 9 (the Jazzy layout).

QoS profiles are parsed and dumped by rosbags (``parse_qos`` reads the YAML string of
versions 4 to 8 and the list of version 9, integer enums or names; ``dump_qos_v9`` writes the
names). rosbags reads the rest of the file only inside its directory reader, which opens the
storage too and then yields nothing when the QoS of file and metadata differ; the keys the
reader needs are read here, an error naming the key and its value.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
import yaml

from ..exceptions import BagFormatError, InvalidValue, YamlFileError
from ..values import load_yaml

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
    def ignore_aliases(self, data: Any) -> bool:
        return True  # rosbag2 writes no anchors


def dump_yaml(doc: Any) -> str:
    """Return ``doc`` as rosbag2 writes YAML: block style, keys in the given order."""
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, allow_unicode=True)


@dataclass(frozen=True)
class TopicMetadata:
    """One entry of ``topics_with_message_count`` (QoS profiles in the version-9 form)."""

    name: str
    type: str
    offered_qos_profiles: tuple[dict[str, Any], ...]
    message_count: int


@dataclass(frozen=True)
class BagMetadata:
    """What the reader takes from ``metadata.yaml`` (modes and formats lower case).

    ``files`` (the per-file entries) is empty before version 5, ``custom_data`` before 6,
    ``ros_distro`` None before 8.
    """

    version: int
    storage_identifier: str
    relative_file_paths: tuple[str, ...]
    message_count: int
    topics: tuple[TopicMetadata, ...]
    compression_format: str
    compression_mode: str
    files: tuple[Mapping[str, Any], ...]
    custom_data: Mapping[str, str]
    ros_distro: str | None


def normalize_qos(profiles: Any, where: str) -> tuple[dict[str, Any], ...]:
    """Return QoS profiles in the version-9 form, whatever version wrote them.

    Args:
        profiles: a YAML string (versions 4 to 8, MCAP channel metadata), a list of mappings
            (version 9), one mapping, or empty; missing keys take :data:`DEFAULT_QOS`'s.
        where: name of the field, for error messages.

    Raises:
        InvalidValue: not a list of QoS mappings, an unknown key or enum name (named).
    """
    try:
        items = yaml.safe_load(profiles) if isinstance(profiles, str) else profiles
        merged = [{**DEFAULT_QOS, **item} for item in (
            [items] if isinstance(items, Mapping) else items or ())]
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


def _get(path: Path, node: Any, key: str, kind: type, default: Any = ..., where: str = '',
         ) -> Any:
    """Return ``node[key]`` if it is a ``kind`` (or ``default`` if absent); else raise."""
    if not isinstance(node, Mapping):
        raise BagFormatError(f'{path}: {where.rstrip(".") or "the file"} is not a mapping')
    value = node.get(key)
    if value is None and default is not ...:
        return default
    if value is None:
        raise BagFormatError(f'{path}: {where}{key} is missing')
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        text = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + '...'
        raise BagFormatError(f'{path}: {where}{key} is {text}, expected a {kind.__name__}')
    return value


def read_metadata(path: str | Path) -> BagMetadata:
    """Read a bag's ``metadata.yaml`` (versions 4 to 9), given it or its directory.

    Raises:
        BagFormatError: missing or unreadable file, invalid YAML (with the line), a
            required key missing or of the wrong type (names the key), a version before 4.
    """
    path = Path(path) / METADATA_FILE if Path(path).is_dir() else Path(path)
    try:
        doc = load_yaml(path)
    except YamlFileError as err:
        raise BagFormatError(str(err)) from err
    info = _get(path, doc if isinstance(doc, Mapping) else {}, ROOT, dict)
    if (version := _get(path, info, 'version', int)) < 4:
        raise BagFormatError(f'{path}: version is {version}, expected 4 to {NEWEST_VERSION} '
                             f'(older bags predate MCAP storage)')
    files = _get(path, info, 'relative_file_paths', list)
    for k, name in enumerate(files):
        if not isinstance(name, str) or not name:
            raise BagFormatError(f'{path}: relative_file_paths[{k}] is {name!r}, expected a file')
    topics = []
    for k, entry in enumerate(_get(path, info, 'topics_with_message_count', list, [])):
        outer = f'topics_with_message_count[{k}].'
        meta = _get(path, entry, 'topic_metadata', dict, where=outer)
        where = outer + 'topic_metadata.'
        try:
            qos = normalize_qos(meta.get('offered_qos_profiles'),
                                f'{path}: {where}offered_qos_profiles')
        except InvalidValue as err:
            raise BagFormatError(str(err)) from err
        topics.append(TopicMetadata(
            _get(path, meta, 'name', str, where=where), _get(path, meta, 'type', str, where=where),
            qos, _get(path, entry, 'message_count', int, 0, outer)))
    per_file = _get(path, info, 'files', list, [])
    for k, entry in enumerate(per_file):
        _get(path, entry, 'path', str, '', where=f'files[{k}].')
    custom = _get(path, info, 'custom_data', dict, {})
    return BagMetadata(
        version=version, storage_identifier=_get(path, info, 'storage_identifier', str),
        relative_file_paths=tuple(files),
        message_count=_get(path, info, 'message_count', int, 0), topics=tuple(topics),
        compression_format=_get(path, info, 'compression_format', str, '').lower(),
        compression_mode=_get(path, info, 'compression_mode', str, '').lower(),
        files=tuple(per_file),
        custom_data=MappingProxyType({str(k): str(v) for k, v in custom.items()}),
        ros_distro=_get(path, info, 'ros_distro', str, None),
    )
