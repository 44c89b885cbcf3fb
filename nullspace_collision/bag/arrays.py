# SPDX-License-Identifier: BSD-3-Clause
"""Decoded messages as numpy arrays: JointState matched by joint name, any field of a topic.

The functions here take what :class:`~nullspace_collision.bag.reader.Bag` collected (payloads
and log times) and turn them into arrays: JointState with rosbags' deserializer (the generic
path) or :mod:`.cdr` (the fast path), a field of any type through its rosbags definition.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

from ..arrays import FloatArray, IntArray
from ..exceptions import BagFormatError, InvalidValue
from .cdr import JOINT_STATE, JointStateBlock
from .definitions import deserialize

__all__ = ['BASE_DTYPES', 'DEFAULT_FIELDS', 'JointStateArrays', 'TopicArrays',
           'assemble_joint_states', 'field_description', 'generic_joint_states', 'to_array']

Describe = Callable[[int], str]

BASE_DTYPES: Mapping[str, str] = MappingProxyType({
    'bool': 'bool', 'byte': 'uint8', 'char': 'uint8', 'int8': 'int8', 'uint8': 'uint8',
    'int16': 'int16', 'uint16': 'uint16', 'int32': 'int32', 'uint32': 'uint32',
    'int64': 'int64', 'uint64': 'uint64', 'float32': 'float32', 'float64': 'float64',
})

_TIMES = ('builtin_interfaces/msg/Time', 'builtin_interfaces/msg/Duration')
_FIELDS = ('position', 'velocity', 'effort')

#: Field read when none is given.
DEFAULT_FIELDS: Mapping[str, str] = MappingProxyType({
    **{f'std_msgs/msg/{t}': 'data' for t in (
        'Bool', 'Byte', 'Char', 'Int8', 'UInt8', 'Int16', 'UInt16', 'Int32', 'UInt32',
        'Int64', 'UInt64', 'Float32', 'Float64', 'String')},
    'geometry_msgs/msg/WrenchStamped': 'wrench',
    'geometry_msgs/msg/Wrench': '',
    'geometry_msgs/msg/Vector3Stamped': 'vector',
    'geometry_msgs/msg/PointStamped': 'point',
    'geometry_msgs/msg/TwistStamped': 'twist',
    'rosgraph_msgs/msg/Clock': 'clock',
})


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class JointStateArrays:
    """A JointState topic as arrays, rows in log-time order, columns matched by joint name.

    Attributes:
        topic: the topic read.
        names: joint names, the order of the columns.
        stamp_ns: ``header.stamp`` [ns], int64 (N,).
        log_time_ns: time the recorder received each message [ns], int64 (N,).
        position: [rad] (N, n); NaN where a message lacks the field or the joint.
        velocity: [rad/s] (N, n); NaN likewise (xArm drivers may publish it empty).
        effort: (N, n) as published (motor current [A] or torque [N·m]); NaN likewise.
    """

    topic: str
    names: tuple[str, ...]
    stamp_ns: IntArray
    log_time_ns: IntArray
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])


class TopicArrays(NamedTuple):
    """A topic as arrays, rows in log-time order.

    Attributes:
        log_time_ns: time the recorder received each message [ns], int64 (N,).
        values: the field's values, (N,) or (N, k) (see
            :func:`~nullspace_collision.bag.reader.read_topic_arrays`).
    """

    log_time_ns: IntArray
    values: NDArray[Any]

    @classmethod
    def sorted(cls, times: IntArray, values: Any) -> TopicArrays:
        """Return the rows ordered by log time (stable), read-only."""
        order = np.argsort(times, kind='stable')
        return cls(_readonly(times[order]), _readonly(np.asarray(values)[order]))


def _stack(rows: list[tuple[Any, ...]], column: int, n: int, describe: Describe,
           ) -> FloatArray | None:
    """Return one field of messages with ``n`` names as (k, n), NaN where empty (None: all)."""
    values = []
    for row in rows:
        try:
            values.append(np.asarray(row[column], dtype=np.float64).reshape(-1))
        except (TypeError, ValueError) as err:
            raise BagFormatError(f'{describe(row[0])}: {_FIELDS[column - 2]}: {err}') from err
        if values[-1].size not in (0, n):
            raise BagFormatError(f'{describe(row[0])}: {_FIELDS[column - 2]} has '
                                 f'{values[-1].size} values for {n} joint names (expected 0 '
                                 f'or {n})')
    if not any(v.size for v in values):
        return None
    out = np.full((len(rows), n), np.nan)
    for k, v in enumerate(values):
        if v.size:
            out[k] = v
    return out


def generic_joint_states(
    stores: Sequence[Typestore], payloads: Sequence[bytes], indices: Iterable[int],
    describe: Describe,
) -> list[JointStateBlock]:
    """Decode JointStates one by one with rosbags (``stores[i]`` for message ``i``).

    Returns:
        Blocks of consecutive messages with equal names.
    """
    runs: list[tuple[tuple[str, ...], list[tuple[Any, ...]]]] = []
    for i in indices:
        try:
            m = deserialize(stores[i], payloads[i], JOINT_STATE)
            names = tuple(m.name)
            row = (i, m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m.position,
                   m.velocity, m.effort)
        except (BagFormatError, AttributeError, TypeError) as err:  # the bag's own definition
            raise BagFormatError(f'{describe(i)}: {err}') from err
        if not runs or runs[-1][0] != names:
            runs.append((names, []))
        runs[-1][1].append(row)
    return [JointStateBlock(
        np.array([r[0] for r in rows], dtype=np.int64), names,
        np.array([r[1] for r in rows], dtype=np.int64),
        *(_stack(rows, column, len(names), describe) for column in (2, 3, 4)),
    ) for names, rows in runs]


def assemble_joint_states(
    topic: str, blocks: list[JointStateBlock], times: IntArray,
    wanted: tuple[str, ...] | None, describe: Describe, where: str,
) -> JointStateArrays:
    """Place decoded blocks in columns by joint name and rows by log time."""
    blocks.sort(key=lambda b: int(b.index[0]))
    for block in blocks:
        if len(set(block.names)) != len(block.names):
            dup = next(n for n in block.names if block.names.count(n) > 1)
            msg = f'{describe(int(block.index[0]))}: joint name {dup!r} appears twice'
            raise BagFormatError(msg)
    names = wanted if wanted is not None else \
        tuple(dict.fromkeys(n for b in blocks for n in b.names))
    column = {n: k for k, n in enumerate(names)}
    stamp = np.zeros(times.size, dtype=np.int64)
    arrays = {f: np.full((times.size, len(names)), np.nan) for f in _FIELDS}
    present = np.zeros(len(names), dtype=bool)
    for block in blocks:
        src = np.array([k for k, n in enumerate(block.names) if n in column], dtype=np.int64)
        dst = np.array([column[block.names[k]] for k in src], dtype=np.int64)
        stamp[block.index] = block.stamp_ns
        present[dst] = True
        for field, out in arrays.items():
            values = getattr(block, field)
            if values is not None and src.size:
                out[np.ix_(block.index, dst)] = values[:, src]
    if times.size and not present.all():
        missing = [n for n, p in zip(names, present, strict=True) if not p]
        seen = sorted({n for b in blocks for n in b.names})
        msg = (f'{where}: joint(s) {", ".join(missing)} missing from every message; the '
               f'messages name: {", ".join(seen) or "(no joint)"}')
        raise BagFormatError(msg)
    order = np.argsort(times, kind='stable')
    return JointStateArrays(topic, names, _readonly(stamp[order]), _readonly(times[order]),
                            *(_readonly(arrays[f][order]) for f in _FIELDS))


def attr(obj: Any, path: str) -> Any:
    """Return ``obj.a.b`` for ``path`` ``a.b``."""
    for part in path.split('.') if path else ():
        obj = getattr(obj, part)
    return obj


def field_description(store: Typestore, msgtype: str, field: str) -> tuple[Any, ...]:
    """Return the rosbags field description of ``field`` (dotted path) in ``msgtype``.

    Raises:
        InvalidValue: the path leaves the message fields (lists the fields there).
    """
    desc: tuple[Any, ...] = (Nodetype.NAME, msgtype)
    for part in field.split('.') if field else ():
        if desc[0] != Nodetype.NAME:
            raise InvalidValue('field', repr(field), 'a path through message fields')
        fields = dict(store.fielddefs[desc[1]][1])
        if part not in fields:
            raise InvalidValue('field', repr(field),
                               f'a field of {desc[1]} ({", ".join(fields)})')
        desc = fields[part]
    return desc


def _numbers(store: Typestore, msgtype: str, prefix: str = '') -> list[str] | None:
    """Return the dotted paths of a message's numeric leaves, or None if one is not a number."""
    paths: list[str] = []
    for name, (kind, detail) in store.fielddefs[msgtype][1]:
        inner = _numbers(store, str(detail), f'{prefix}{name}.') if kind == Nodetype.NAME else \
            [f'{prefix}{name}'] if kind == Nodetype.BASE and detail[0] in BASE_DTYPES else None
        if inner is None:
            return None
        paths += inner
    return paths


def to_array(store: Typestore, decoded: list[Any], desc: tuple[Any, ...], field: str,
             describe: Describe) -> Any:
    """Stack decoded field values into an array (see read_topic_arrays for the mapping).

    Raises:
        InvalidValue: the field's type does not map to an array.
        BagFormatError: a numeric sequence changes length between messages.
    """
    kind, detail, count = desc[0], desc[1], len(decoded)
    if kind == Nodetype.BASE and detail[0] in BASE_DTYPES:
        return np.array(decoded, dtype=BASE_DTYPES[detail[0]]).reshape(count)
    if kind == Nodetype.BASE and detail[0] in ('string', 'bounded_string'):
        return np.array(decoded, dtype=str).reshape(count)
    if kind == Nodetype.NAME and detail in _TIMES:
        return np.array([v.sec * 1_000_000_000 + v.nanosec for v in decoded],
                        dtype=np.int64).reshape(count)
    paths = _numbers(store, detail) if kind == Nodetype.NAME else None
    if paths:
        return np.array([[float(attr(v, p)) for p in paths] for v in decoded],
                        dtype=np.float64).reshape(count, len(paths))
    inner = detail[0] if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE) else None
    if inner is not None and inner[0] == Nodetype.BASE and inner[1][0] in BASE_DTYPES:
        dtype = BASE_DTYPES[inner[1][0]]
        rows = [np.asarray(v, dtype=dtype).reshape(-1) for v in decoded]
        odd = next((k for k, r in enumerate(rows) if r.size != rows[0].size), None)
        if odd is not None:
            msg = (f'{describe(odd)}: {field} has {rows[odd].size} values where the first '
                   f'message has {rows[0].size}; a varying length cannot be an array')
            raise BagFormatError(msg)
        return np.array(rows, dtype=dtype).reshape(count, rows[0].size if rows else 0)
    raise InvalidValue('field', repr(field), 'a field that maps to an array (a number, a '
                       'string, Time/Duration, a message of numbers, a numeric array)')
