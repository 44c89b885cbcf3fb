# SPDX-License-Identifier: BSD-3-Clause
"""Messages from Python values: rosbags messages from dicts, JointState rows from arrays.

:func:`to_message` turns a dict, an rclpy message or any object with the fields as attributes
into the rosbags message of a type store, checking each field so that a wrong value is named
by its path (``message.wrench.force.x``) before rosbags serializes it.
:func:`encode_joint_states` serializes a batch of JointState messages that share names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from rosbags.interfaces import Nodetype
from rosbags.typesys.store import Typestore

from ..exceptions import DimensionMismatch, InvalidValue
from .arrays import BASE_DTYPES, JOINT_STATE
from .cdr import joint_state_layout
from .definitions import jazzy_typestore

__all__ = ['encode_joint_states', 'to_message']

#: Largest stamp :func:`encode_joint_states` accepts [ns]: ``sec`` is an int32.
_MAX_STAMP_NS = (2**31 - 1) * 10**9 + 999_999_999


def _float_rows(
    name: str, value: ArrayLike | None, rows: int, n: int,
) -> NDArray[np.float64] | None:
    if value is None:
        return None
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.size == 0 and (arr.ndim == 1 or (arr.ndim == 2 and arr.shape[0] in (0, rows))):
        return None
    if arr.ndim == 1 and rows == 1:
        arr = arr.reshape(1, -1)
    if arr.shape != (rows, n):
        raise DimensionMismatch(name, f'({rows}, {n}) (one row per stamp, one column per name)',
                                arr.shape)
    return arr


def _check_text(name: str, value: object) -> None:
    ok = isinstance(value, str) and '\x00' not in value
    if ok:
        try:
            str(value).encode('utf-8')
        except UnicodeEncodeError:
            ok = False
    if not ok:
        raise InvalidValue(name, repr(value), 'a UTF-8 encodable string without NUL characters')


def encode_joint_states(
    stamp_ns: ArrayLike,
    names: Sequence[str],
    position: ArrayLike | None = None,
    velocity: ArrayLike | None = None,
    effort: ArrayLike | None = None,
    frame_id: str = '',
) -> NDArray[np.uint8]:
    """Serialize JointState messages, one per stamp: rosbags' bytes, filled in by numpy.

    rosbags serializes one message of the layout (names, frame id, which fields); the rows
    are copies of it with the stamps and floats written in by numpy, at the offsets
    :func:`~nullspace_collision.bag.cdr.joint_state_layout` finds. Serializing every message
    with rosbags (0.11 M messages/s) made ``write_bag`` of the one-hour benchmark bag take
    54 s instead of 40 s; this is as fast as a hand-written encoder and has rosbags define
    the bytes (the tests compare them with ``serialize_cdr`` for any layout).

    Args:
        stamp_ns: ``header.stamp`` [ns], integers, shape (N,) or a scalar.
        names: joint names (n,), the same for every message.
        position: joint positions [rad] (N, n); None or empty for none.
        velocity: joint velocities [rad/s] (N, n); None or empty for none.
        effort: efforts (N, n) (motor current [A] or torque [N·m]); None or empty for none.
        frame_id: ``header.frame_id``.

    Returns:
        ``(N, L)`` uint8, row ``k`` the serialized message ``k``.

    Raises:
        InvalidValue: a stamp is not an integer in ``[0, 2**31 s)``, a name or the frame id
            is not a UTF-8 encodable string without NUL.
        DimensionMismatch: an array is not (N, n).
    """
    stamps = np.asarray(stamp_ns)
    if stamps.ndim == 0:
        stamps = stamps.reshape(1)
    if stamps.ndim != 1:
        raise DimensionMismatch('stamp_ns', '(N,)', stamps.shape)
    if stamps.size and not np.issubdtype(stamps.dtype, np.integer):
        raise InvalidValue('stamp_ns', f'dtype {stamps.dtype}', 'integer nanoseconds')
    stamps = stamps.astype(np.int64)
    if stamps.size and (stamps.min() < 0 or stamps.max() > _MAX_STAMP_NS):
        bad = stamps[(stamps < 0) | (stamps > _MAX_STAMP_NS)][0]
        raise InvalidValue('stamp_ns', int(bad), f'an integer in [0, {_MAX_STAMP_NS}] ns')
    names = tuple(names)
    for k, name in enumerate(names):
        _check_text(f'names[{k}]', name)
    _check_text('frame_id', frame_id)
    rows, n = stamps.size, len(names)
    arrays = [
        _float_rows('position', position, rows, n),
        _float_rows('velocity', velocity, rows, n),
        _float_rows('effort', effort, rows, n),
    ]

    store, empty = jazzy_typestore(), np.empty(0)
    first = store.types[JOINT_STATE](
        store.types['std_msgs/msg/Header'](
            store.types['builtin_interfaces/msg/Time'](0, 0), frame_id),
        list(names), *[empty if a is None else np.zeros(n) for a in arrays])
    template = bytes(store.serialize_cdr(first, JOINT_STATE))
    layout = joint_state_layout(template)
    assert layout is not None  # rosbags' own little-endian output
    out = np.tile(np.frombuffer(template, dtype=np.uint8), (rows, 1))
    if not rows:
        return out
    sec, nanosec = np.divmod(stamps, 1_000_000_000)
    out[:, 4:8] = sec.astype('<i4').view(np.uint8).reshape(rows, 4)
    out[:, 8:12] = nanosec.astype('<u4').view(np.uint8).reshape(rows, 4)
    for arr, (start, count) in zip(arrays, layout.floats, strict=True):
        if arr is not None:
            out[:, start:start + 8 * count] = arr.astype('<f8').view(np.uint8).reshape(rows, -1)
    return out


def to_message(store: Typestore, msgtype: str, value: Any, where: str = 'message') -> Any:
    """Build the type store's message from a dict or an object with the fields as attributes.

    Raises:
        InvalidValue: a field is missing, unknown or of the wrong type (names its path).
    """
    if isinstance(value, store.types[msgtype]):
        return value
    fields = store.fielddefs[msgtype][1]
    names = [n for n, _ in fields]
    if isinstance(value, Mapping):
        extra = sorted(set(value) - set(names))
        if extra:
            raise InvalidValue(f'{where}.{extra[0]}', 'an unknown field',
                               f'a field of {msgtype} ({", ".join(names)})')
    kwargs = {}
    for name, desc in fields:
        if isinstance(value, Mapping):
            if name not in value:
                raise InvalidValue(f'{where}.{name}', 'missing', f'every field of {msgtype}')
            item = value[name]
        elif hasattr(value, name):
            item = getattr(value, name)
        else:
            raise InvalidValue(where, type(value).__name__,
                               f'a dict or an object with the fields of {msgtype}')
        kwargs[name] = _to_field(store, desc, item, f'{where}.{name}')
    return store.types[msgtype](**kwargs)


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
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise InvalidValue(where, repr(value), f'a number ({base})')
            return float(value)
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise InvalidValue(where, repr(value), f'an integer ({base})')
        return int(value)
    inner, size = detail
    arr: Any
    if inner[0] == Nodetype.BASE and inner[1][0] in BASE_DTYPES:
        dtype = np.dtype(BASE_DTYPES[inner[1][0]])
        try:
            if isinstance(value, bytes | bytearray):
                arr = np.frombuffer(bytes(value), dtype=np.uint8).astype(dtype)
            else:
                arr = np.asarray(value, dtype=dtype).reshape(-1)
        except (TypeError, ValueError) as err:
            raise InvalidValue(where, repr(value)[:60], f'a sequence of {inner[1][0]}') from err
    else:
        if isinstance(value, str | bytes) or not hasattr(value, '__len__'):
            raise InvalidValue(where, repr(value)[:60], 'a sequence')
        arr = [_to_field(store, inner, v, f'{where}[{k}]') for k, v in enumerate(value)]
    if kind == Nodetype.ARRAY and len(arr) != size:
        raise InvalidValue(where, f'{len(arr)} elements', f'exactly {size}')
    if kind == Nodetype.SEQUENCE and size and len(arr) > size:
        raise InvalidValue(where, f'{len(arr)} elements', f'at most {size}')
    return arr
