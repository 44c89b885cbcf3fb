# SPDX-License-Identifier: BSD-3-Clause
r"""The measured fast path: JointState and std_msgs scalars decoded in bulk with numpy.

rosbags decodes about 76,000 JointStates/s (2-core VM) and an hour at 250 Hz is 900,000 of
them. Messages of one topic nearly always share one *layout*: the same frame id, joint names
and array lengths, hence the same byte offsets. :func:`decode_joint_states` decodes the first
message of a layout with rosbags, derives the offsets of its float arrays from the CDR rules
(and checks them against what rosbags decoded), checks with numpy that the other messages of
the same length carry the same bytes outside the stamp and the floats, and slices stamps and
floats of all of them at once: 850,000 messages/s. On a 4-minute 250 Hz bag that keeps
``read_joint_states`` at about 135,000 samples/s, against 25,000 with rosbags decoding every
message (``decoder='generic'``). Messages that do not match start a layout of their
own (reordered names or an extra gripper joint cost one more rosbags decode); big-endian ones
are left to rosbags. The tests compare it with rosbags on any names, frame id and empty or full
fields, on shuffled layouts, big-endian and rclpy-serialized messages.

:func:`decode_scalars` reads a one-field message (Bool, Int32, Float64) at 2.7 M messages/s
against rosbags' 0.54 M: 1.4 s saved per ground-truth topic of the hour.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..arrays import FloatArray, IntArray
from ..exceptions import BagFormatError
from .definitions import deserialize, jazzy_typestore

__all__ = [
    'JointStateBlock',
    'JointStateLayout',
    'decode_joint_states',
    'decode_scalars',
    'joint_state_layout',
]


#: Encapsulation header of little-endian plain CDR.
CDR_LE = b'\x00\x01\x00\x00'

#: After this many distinct layouts within one message length, rosbags decodes the rest.
_MAX_LAYOUTS = 32


@dataclass(frozen=True)
class JointStateLayout:
    """Where the fields of one serialized JointState are.

    Attributes:
        frame_id: ``header.frame_id``.
        names: the ``name`` field.
        floats: ``(byte offset, count)`` of position, velocity and effort.
        spans: ``(start, stop)`` byte ranges other than the stamp and the floats; two
            messages with equal bytes there have the same layout.
    """

    frame_id: str
    names: tuple[str, ...]
    floats: tuple[tuple[int, int], ...]
    spans: tuple[tuple[int, int], ...]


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
    """Return the layout of one serialized JointState, decoded by rosbags.

    Returns:
        The layout, or None when the message is not little-endian CDR or its float arrays are
        not where XCDR1 puts them (then rosbags decodes it).

    Raises:
        BagFormatError: rosbags cannot decode the message.
    """
    if data[:2] != CDR_LE[:2]:
        return None
    message = deserialize(jazzy_typestore(), data, 'sensor_msgs/msg/JointState')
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
    return JointStateLayout(message.header.frame_id, tuple(message.name), tuple(floats), spans)


def _message(index: int) -> str:
    return f'message {index}'


def decode_joint_states(
    payloads: Sequence[bytes], describe: Callable[[int], str] = _message,
) -> tuple[list[JointStateBlock], list[int]]:
    """Decode serialized JointState messages in bulk.

    Args:
        payloads: serialized messages (CDR with encapsulation header).
        describe: names message ``k`` in error messages.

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
            msg = f'{describe(index)}: {len(payload)} bytes; a {dtype.name} message has {4 + size}'
            raise BagFormatError(msg)
    raw = b''.join([p[4:4 + size] for p in payloads])
    return np.frombuffer(raw, dtype=dtype.newbyteorder('<')).astype(dtype)
