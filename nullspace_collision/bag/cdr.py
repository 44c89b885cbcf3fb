# SPDX-License-Identifier: BSD-3-Clause
r"""The measured fast paths: JointState and std_msgs scalars decoded and encoded with numpy.

rosbags decodes about 76,000 JointStates/s (2-core VM) and an hour at 250 Hz is 900,000 of
them. Messages of one topic nearly always share one *layout*: the same frame id, joint names
and array lengths, hence the same byte offsets. :func:`decode_joint_states` decodes the first
message of a layout with rosbags, derives the offsets of its float arrays from the CDR rules
(and checks them against what rosbags decoded), checks with numpy that the other messages of
the same length carry the same bytes outside the stamp and the floats, and slices stamps and
floats of all of them at once: 850,000 messages/s. On a 4-minute 250 Hz bag that keeps
``read_joint_states`` at about 135,000 samples/s, against 25,000 with rosbags decoding every
message (``decoder='generic'``). Messages that do not match start a layout of their own
(reordered names or an extra gripper joint cost one more rosbags decode); big-endian ones are
left to rosbags. The tests compare it with rosbags on any names, frame id and empty or full
fields, on shuffled layouts, big-endian and rclpy-serialized messages.

:func:`decode_scalars` reads a one-field message (Bool, Int32, Float64) at 2.7 M messages/s
against rosbags' 0.54 M: 1.4 s saved per ground-truth topic of the hour.

:func:`encode_joint_states` writes the other way: rosbags serializes one message of the
layout, numpy fills in the stamps and floats of every row. Serializing every message with
rosbags (0.11 M messages/s) made the one-hour benchmark bag take 54 s to write instead of 40 s;
the tests compare the bytes with ``serialize_cdr`` for any layout.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import FloatArray, IntArray
from ..exceptions import BagFormatError, DimensionMismatch, InvalidValue
from .definitions import deserialize, jazzy_typestore

__all__ = ['JOINT_STATE', 'JointStateBlock', 'JointStateLayout', 'decode_joint_states',
           'decode_scalars', 'encode_joint_states', 'joint_state_layout']

#: The type the fast path reads and writes.
JOINT_STATE = 'sensor_msgs/msg/JointState'

#: Encapsulation header of little-endian plain CDR.
CDR_LE = b'\x00\x01\x00\x00'

#: After this many distinct layouts within one message length, rosbags decodes the rest.
_MAX_LAYOUTS = 32

#: Largest stamp :func:`encode_joint_states` accepts [ns]: ``sec`` is an int32.
_MAX_STAMP_NS = (2**31 - 1) * 10**9 + 999_999_999


class JointStateLayout(NamedTuple):
    """Where the fields of one serialized JointState are.

    ``floats`` holds ``(byte offset, count)`` of position, velocity and effort; ``spans`` the
    ``(start, stop)`` byte ranges other than the stamp and the floats: two messages with equal
    bytes there have the same layout.
    """

    names: tuple[str, ...]
    frame_id: str
    floats: tuple[tuple[int, int], ...]
    spans: tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class JointStateBlock:
    """Decoded JointState messages that share joint names, in input order.

    ``index`` holds their positions in the decoded sequence (k,); ``stamp_ns`` is
    ``header.stamp`` [ns] (k,); position [rad], velocity [rad/s] and effort (as published)
    are (k, n) in the order of ``names``, or None when these messages leave the field empty.
    """

    index: IntArray
    names: tuple[str, ...]
    stamp_ns: IntArray
    position: FloatArray | None
    velocity: FloatArray | None
    effort: FloatArray | None


def joint_state_layout(data: bytes) -> JointStateLayout | None:
    """Return the layout of one serialized JointState, decoded by rosbags.

    None when the message is not little-endian CDR, its float arrays are not where XCDR1 puts
    them, or not as long as its names (then rosbags' path decodes it).

    Raises:
        BagFormatError: rosbags cannot decode the message.
    """
    if data[:2] != CDR_LE[:2]:
        return None
    message = deserialize(jazzy_typestore(), data, JOINT_STATE)
    pos = 12  # header, sec, nanosec

    def skip(size: int, align: int) -> None:
        nonlocal pos
        pos += -(pos - 4) % align + size

    def string(text: str) -> None:
        skip(4 + len(text.encode('utf-8')) + 1, 4)

    string(message.header.frame_id)
    skip(4, 4)  # the count of names
    for name in message.name:
        string(name)
    floats = []
    for values in (message.position, message.velocity, message.effort):
        if len(values) not in (0, len(message.name)):
            return None
        skip(4, 4)
        if len(values):
            skip(0, 8)
        floats.append((pos, len(values)))
        if data[pos:pos + 8 * len(values)] != np.asarray(values, '<f8').tobytes():
            return None
        pos += 8 * len(values)
    keep = np.zeros(len(data) + 1, dtype=np.int8)
    keep[:pos] = 1
    keep[4:12] = 0
    for start, count in floats:
        keep[start:start + 8 * count] = 0
    edges = np.flatnonzero(np.diff(np.concatenate(([0], keep))))
    spans = tuple((int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True))
    return JointStateLayout(tuple(message.name), message.header.frame_id, tuple(floats), spans)


def _message(index: int) -> str:
    return f'message {index}'


def decode_joint_states(
    payloads: Sequence[bytes], describe: Callable[[int], str] = _message,
) -> tuple[list[JointStateBlock], list[int]]:
    """Decode serialized JointState messages (CDR) in bulk; ``describe(k)`` names message k.

    Returns:
        ``(blocks, others)``: the decoded messages grouped by layout, and the indices of the
        messages left to rosbags (not little-endian, or too many layouts).

    Raises:
        BagFormatError: a message is malformed (named by ``describe``, then rosbags' error).
    """
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=len(payloads))
    blocks: list[JointStateBlock] = []
    others: list[int] = []
    for length in np.unique(lengths):
        members = np.flatnonzero(lengths == length)
        rows = np.frombuffer(b''.join([payloads[int(i)] for i in members]), dtype=np.uint8)
        rows = rows.reshape(members.size, int(length))
        left = np.arange(members.size)
        for _ in range(_MAX_LAYOUTS):
            first = int(members[left[0]])
            try:
                layout = joint_state_layout(payloads[first])
            except BagFormatError as err:
                msg = f'{describe(first)}: {err}'
                raise BagFormatError(msg) from err
            if layout is None:
                others.append(first)
                left = left[1:]
            else:
                candidates = rows if left.size == members.size else rows[left]
                same = np.ones(left.size, dtype=bool)
                for start, stop in layout.spans:
                    same &= (candidates[:, start:stop] == candidates[0, start:stop]).all(axis=1)
                blocks.append(_slice(candidates[same], members[left[same]], layout))
                left = left[~same]
            if not left.size:
                break
        others.extend(int(members[k]) for k in left)
    return blocks, others


def _slice(rows: NDArray[np.uint8], index: IntArray, layout: JointStateLayout) -> JointStateBlock:
    sec = np.ascontiguousarray(rows[:, 4:8]).view('<i4')[:, 0].astype(np.int64)
    nanosec = np.ascontiguousarray(rows[:, 8:12]).view('<u4')[:, 0].astype(np.int64)
    fields = []
    for start, count in layout.floats:
        raw = np.ascontiguousarray(rows[:, start:start + 8 * count])
        fields.append(raw.view('<f8').astype(np.float64, copy=False) if count else None)
    return JointStateBlock(index.astype(np.int64), layout.names,
                           sec * 1_000_000_000 + nanosec, *fields)


def decode_scalars(
    payloads: Sequence[bytes], dtype: np.dtype, describe: Callable[[int], str] = _message,
) -> NDArray | None:
    """Decode messages (CDR) made of one primitive field of ``dtype`` (std_msgs Bool...).

    Returns:
        The values, shape (N,), or None when a message is not little-endian CDR.

    Raises:
        BagFormatError: a message is too short for the field (named by ``describe``).
    """
    dtype = np.dtype(dtype)
    size = dtype.itemsize
    for index, payload in enumerate(payloads):
        if payload[:2] != CDR_LE[:2]:
            return None
        if len(payload) < 4 + size:
            msg = f'{describe(index)}: {len(payload)} bytes; a {dtype.name} message has {4 + size}'
            raise BagFormatError(msg)
    raw = b''.join([p[4:4 + size] for p in payloads])
    return np.frombuffer(raw, dtype=dtype.newbyteorder('<')).astype(dtype)


def _float_rows(name: str, value: ArrayLike | None, rows: int, n: int) -> FloatArray | None:
    arr = np.ascontiguousarray(() if value is None else value, dtype=np.float64)
    if arr.size == 0 and (arr.ndim == 1 or (arr.ndim == 2 and arr.shape[0] in (0, rows))):
        return None
    if arr.ndim == 1 and rows == 1:
        arr = arr.reshape(1, -1)
    if arr.shape != (rows, n):
        raise DimensionMismatch(name, f'({rows}, {n}) (one row per stamp, one column per name)',
                                arr.shape)
    return arr


def _check_text(name: str, value: object) -> None:
    try:
        ok = isinstance(value, str) and '\x00' not in value and len(value.encode('utf-8')) >= 0
    except UnicodeEncodeError:  # a lone surrogate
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
    stamps = np.atleast_1d(np.asarray(stamp_ns))
    if stamps.ndim != 1:
        raise DimensionMismatch('stamp_ns', '(N,)', stamps.shape)
    if stamps.size and not np.issubdtype(stamps.dtype, np.integer):
        raise InvalidValue('stamp_ns', f'dtype {stamps.dtype}', 'integer nanoseconds')
    stamps = stamps.astype(np.int64)
    bad = stamps[(stamps < 0) | (stamps > _MAX_STAMP_NS)]
    if bad.size:
        raise InvalidValue('stamp_ns', int(bad[0]), f'an integer in [0, {_MAX_STAMP_NS}] ns')
    names = tuple(names)
    for k, name in enumerate(names):
        _check_text(f'names[{k}]', name)
    _check_text('frame_id', frame_id)
    rows, n = stamps.size, len(names)
    arrays = [_float_rows(f, a, rows, n) for f, a in
              (('position', position), ('velocity', velocity), ('effort', effort))]
    store, empty = jazzy_typestore(), np.empty(0)
    first = store.types[JOINT_STATE](
        store.types['std_msgs/msg/Header'](
            store.types['builtin_interfaces/msg/Time'](0, 0), frame_id),
        list(names), *[empty if a is None else np.zeros(n) for a in arrays])
    template = bytes(store.serialize_cdr(first, JOINT_STATE))
    layout = joint_state_layout(template)
    assert layout is not None  # rosbags' own little-endian output
    out = np.tile(np.frombuffer(template, dtype=np.uint8), (rows, 1))
    sec, nanosec = np.divmod(stamps, 1_000_000_000)
    out[:, 4:8] = sec.astype('<i4').view(np.uint8).reshape(rows, 4)
    out[:, 8:12] = nanosec.astype('<u4').view(np.uint8).reshape(rows, 4)
    for arr, (start, count) in zip(arrays, layout.floats, strict=True):
        if arr is not None:
            out[:, start:start + 8 * count] = arr.astype('<f8').view(np.uint8).reshape(rows, -1)
    return out
