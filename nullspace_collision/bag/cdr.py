# SPDX-License-Identifier: BSD-3-Clause
r"""CDR of the messages handled in bulk (sensor_msgs/JointState, std_msgs scalars), with numpy.

ROS 2 serializes messages as CDR (XCDR1): a 4-byte encapsulation header (``00 01 00 00`` for
little endian) then the fields in order, each aligned to its size counted from the end of the
header; a string is a ``uint32`` length (including the terminating NUL) and its bytes; a
sequence is a ``uint32`` count then the elements (no alignment when the count is 0, as
Fast-CDR and rosbags write it). A JointState is::

    int32 sec, uint32 nanosec, string frame_id,
    string[] name, float64[] position, float64[] velocity, float64[] effort

Messages of one topic nearly always share one *layout*: the same frame id, joint names and
array lengths, hence the same byte offsets. :func:`decode_joint_states` parses the layout of
one message, checks with numpy that every other message of the same length has the same
structural bytes (the counts, lengths and names: everything the parse read except the
stamp and the floats), and then slices stamps and floats for all of them at once. Messages
that do not match start a layout of their own, so reordered names or an extra gripper joint
only cost a second parse.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import struct

import numpy as np
from numpy.typing import NDArray

from ..exceptions import BagFormatError

__all__ = [
    'JointStateBlock',
    'JointStateLayout',
    'decode_joint_states',
    'decode_scalars',
    'joint_state_layout',
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Encapsulation header of little-endian plain CDR.
CDR_LE = b'\x00\x01\x00\x00'

_U32 = struct.Struct('<I')

#: After this many distinct layouts within one message length, parse message by message.
_MAX_LAYOUTS = 32


@dataclass(frozen=True)
class JointStateLayout:
    """Where the fields of one serialized JointState are.

    Attributes:
        frame_id: ``header.frame_id``.
        names: the ``name`` field.
        position: ``(byte offset, count)`` of the position floats (offset of the first one).
        velocity: idem for velocity.
        effort: idem for effort.
        spans: ``(start, stop)`` byte ranges that the parse read, other than the stamp and
            the floats; two messages with equal bytes there have the same layout.
        size: bytes the fields occupy (the message may carry trailing padding).
    """

    frame_id: str
    names: tuple[str, ...]
    position: tuple[int, int]
    velocity: tuple[int, int]
    effort: tuple[int, int]
    spans: tuple[tuple[int, int], ...]
    size: int


@dataclass(frozen=True)
class JointStateBlock:
    """Decoded JointState messages that share joint names, in input order.

    Attributes:
        index: positions of these messages in the decoded sequence, shape (k,).
        names: joint names, the columns of the arrays.
        stamp_ns: ``header.stamp`` [ns], int64 (k,).
        position: [rad] (k, n), or None when these messages carry no position.
        velocity: [rad/s] (k, n) or None.
        effort: (k, n) or None (motor current [A] or torque [N·m], as published).
    """

    index: IntArray
    names: tuple[str, ...]
    stamp_ns: IntArray
    position: FloatArray | None
    velocity: FloatArray | None
    effort: FloatArray | None


def joint_state_layout(data: bytes) -> JointStateLayout | None:
    """Parse the layout of one serialized JointState (little-endian CDR).

    Args:
        data: the serialized message, with its encapsulation header.

    Returns:
        The layout, or None when the message is not little-endian plain CDR (then a
        generic decoder must handle it).

    Raises:
        BagFormatError: the message is truncated or inconsistent (names the field).
    """
    if len(data) < 4 or data[:2] != CDR_LE[:2]:
        return None
    end = len(data)
    spans: list[tuple[int, int]] = [(0, 4)]
    pos = 12  # after header (4), sec (4), nanosec (4)
    if pos > end:
        msg = f'header.stamp: needs 8 bytes, the message has {end - 4} after its header'
        raise BagFormatError(msg)

    def u32(field: str) -> int:
        nonlocal pos
        pos += -(pos - 4) % 4
        if pos + 4 > end:
            msg = f'{field}: truncated at byte {pos} of {end}'
            raise BagFormatError(msg)
        value = int(_U32.unpack_from(data, pos)[0])
        spans.append((pos, pos + 4))
        pos += 4
        return value

    def string(field: str) -> str:
        nonlocal pos
        size = u32(f'length of {field}')
        if pos + size > end:
            msg = f'{field}: string of {size} bytes at byte {pos} runs past the end ({end})'
            raise BagFormatError(msg)
        raw = data[pos:pos + size]
        spans.append((pos, pos + size))
        pos += size
        if raw.endswith(b'\x00'):
            raw = raw[:-1]
        try:
            return raw.decode('utf-8')
        except UnicodeDecodeError as err:
            msg = f'{field}: not UTF-8 ({err})'
            raise BagFormatError(msg) from err

    def floats(field: str, n_names: int) -> tuple[int, int]:
        nonlocal pos
        count = u32(f'length of {field}')
        if count == 0:
            return pos, 0
        if count != n_names:
            msg = f'{field}: {count} values for {n_names} joint names (expected 0 or {n_names})'
            raise BagFormatError(msg)
        pos += -(pos - 4) % 8
        if pos + 8 * count > end:
            msg = f'{field}: {count} float64 at byte {pos} run past the end ({end})'
            raise BagFormatError(msg)
        start = pos
        pos += 8 * count
        return start, count

    frame_id = string('header.frame_id')
    n = u32('length of name')
    if 4 * n > end - pos:
        msg = f'name: {n} names cannot fit in the {end - pos} bytes left'
        raise BagFormatError(msg)
    names = tuple(string(f'name[{k}]') for k in range(n))
    position = floats('position', n)
    velocity = floats('velocity', n)
    effort = floats('effort', n)
    return JointStateLayout(frame_id, names, position, velocity, effort, _merge(spans), pos)


def _merge(spans: list[tuple[int, int]]) -> tuple[tuple[int, int], ...]:
    out: list[tuple[int, int]] = []
    for start, stop in spans:
        if out and out[-1][1] == start:
            out[-1] = (out[-1][0], stop)
        elif stop > start:
            out.append((start, stop))
    return tuple(out)


def _message(index: int) -> str:
    return f'message {index}'


def decode_joint_states(
    payloads: Sequence[bytes], describe: Callable[[int], str] = _message,
) -> tuple[list[JointStateBlock], list[int]]:
    """Decode serialized JointState messages in bulk (the fast path).

    Args:
        payloads: serialized messages (CDR with encapsulation header).
        describe: names message ``k`` in error messages.

    Returns:
        ``(blocks, others)``: the decoded messages grouped by layout, and the indices of the
        messages this decoder does not handle (not little-endian CDR), for a generic decoder.

    Raises:
        BagFormatError: a message is malformed (named by ``describe``, then the field).
    """
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=len(payloads))
    blocks: list[JointStateBlock] = []
    others: list[int] = []
    for length in np.unique(lengths):
        members = np.flatnonzero(lengths == length)
        rows = np.frombuffer(b''.join([payloads[int(i)] for i in members]), dtype=np.uint8)
        rows = rows.reshape(members.size, int(length))
        left = np.arange(members.size)
        layouts = 0
        while left.size:
            first = int(left[0])
            layout = _layout_of(payloads, int(members[first]), describe)
            if layout is None:
                others.append(int(members[first]))
                left = left[1:]
                continue
            candidates = rows if left.size == members.size else rows[left]
            if layouts < _MAX_LAYOUTS:
                same = np.ones(left.size, dtype=bool)
                ref = candidates[0]
                for start, stop in layout.spans:
                    same &= (candidates[:, start:stop] == ref[start:stop]).all(axis=1)
            else:
                same = np.zeros(left.size, dtype=bool)
                same[0] = True
            layouts += 1
            if same.all():
                blocks.append(_slice(candidates, members[left], layout))
                break
            blocks.append(_slice(candidates[same], members[left[same]], layout))
            left = left[~same]
    return blocks, others


def _layout_of(
    payloads: Sequence[bytes], index: int, describe: Callable[[int], str],
) -> JointStateLayout | None:
    try:
        return joint_state_layout(payloads[index])
    except BagFormatError as err:
        msg = f'{describe(index)}: {err}'
        raise BagFormatError(msg) from err


def _slice(rows: NDArray[np.uint8], index: IntArray, layout: JointStateLayout) -> JointStateBlock:
    sec = np.ascontiguousarray(rows[:, 4:8]).view('<i4')[:, 0].astype(np.int64)
    nanosec = np.ascontiguousarray(rows[:, 8:12]).view('<u4')[:, 0].astype(np.int64)

    def floats(where: tuple[int, int]) -> FloatArray | None:
        start, count = where
        if count == 0:
            return None
        raw = np.ascontiguousarray(rows[:, start:start + 8 * count])
        return raw.view('<f8').astype(np.float64, copy=False)

    return JointStateBlock(
        index=index.astype(np.int64),
        names=layout.names,
        stamp_ns=sec * 1_000_000_000 + nanosec,
        position=floats(layout.position),
        velocity=floats(layout.velocity),
        effort=floats(layout.effort),
    )


def decode_scalars(
    payloads: Sequence[bytes], dtype: np.dtype, describe: Callable[[int], str] = _message,
) -> NDArray | None:
    """Decode messages made of one primitive field (std_msgs Bool, Int32, Float64 ...).

    Args:
        payloads: serialized messages (CDR with encapsulation header).
        dtype: numpy dtype of the field (its little-endian form is read).
        describe: names message ``k`` in error messages.

    Returns:
        The values, shape (N,), or None when a message is not little-endian CDR.

    Raises:
        BagFormatError: a message is too short for the field.
    """
    dtype = np.dtype(dtype)
    size = dtype.itemsize
    for index, payload in enumerate(payloads):
        if payload[:2] != CDR_LE[:2]:
            return None
        if len(payload) < 4 + size:
            msg = (
                f'{describe(index)}: {len(payload)} bytes, a {dtype.name} message needs '
                f'{4 + size}'
            )
            raise BagFormatError(msg)
    raw = b''.join([p[4:4 + size] for p in payloads])
    return np.frombuffer(raw, dtype=dtype.newbyteorder('<')).astype(dtype)
