# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the detector's raw input: serialized JointStates read as rclpy would read them.

Every message is serialized by rclpy; :class:`RawJointStateReader` must give what
:class:`JointStateReader` gives on rclpy's own deserialisation: the same sample, or the same
error (type, field and text), on the first message of a layout (read in full) and on the
next ones (the numpy path).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from nullspace_collision.config import DetectorConfig, build_pipeline
from nullspace_collision.exceptions import NullspaceCollisionError
from nullspace_collision.nodes.conversions import (
    JointStateReader,
    RawJointStateReader,
    joint_state,
)
from nullspace_collision.nodes.detector_node import input_bounds

ARM = tuple(f'joint{i}' for i in range(1, 7))
Q0 = np.array([0.3, -0.4, -0.9, 0.1, 1.2, 0.2])


def readers() -> tuple[JointStateReader, RawJointStateReader]:
    """Return a checking reader (bounds of the default pipeline) and its raw twin."""
    pipe = build_pipeline(DetectorConfig.default())
    bounds = input_bounds(pipe, 4.0, 0.5)
    return JointStateReader(ARM, bounds), RawJointStateReader(JointStateReader(ARM, bounds))


def outcome(read, msg):  # type: ignore[no-untyped-def]
    """Return the sample's arrays, or the error's type, field and text."""
    try:
        sample = read(msg)
    except NullspaceCollisionError as err:
        return ('error', type(err).__name__, getattr(err, 'field', ''), str(err))
    if isinstance(sample, tuple):
        header, sample = sample
        stamp = (header.stamp.sec, header.stamp.nanosec, header.frame_id)
    else:
        stamp = None
    return ('sample', sample.stamp_ns, sample.q.tolist(),
            None if sample.dq is None else sample.dq.tolist(),
            None if sample.effort is None else sample.effort.tolist(), stamp)


def shapes() -> dict[str, object]:
    """Return named messages: the shapes a driver sends and the bad ones the node refuses."""
    rng = np.random.default_rng(4)
    q, dq, effort = Q0, rng.normal(0, 0.3, 6), rng.normal(0, 3.0, 6)
    grip = (*ARM, 'drive_joint')
    out: dict[str, object] = {
        'arm': joint_state(ARM, stamp=5, position=q, velocity=dq, effort=effort,
                           frame_id='base'),
        'gripper joint': joint_state(grip, stamp=6, position=[*q, 0.4],
                                     velocity=[*dq, 0.0], effort=[*effort, 1.0]),
        'reordered': joint_state(ARM[::-1], stamp=7, position=q[::-1], velocity=dq[::-1],
                                 effort=effort[::-1], frame_id='world'),
        'no velocity': joint_state(ARM, stamp=8, position=q, effort=effort),
        'no effort': joint_state(ARM, stamp=9, position=q, velocity=dq),
        'no position': joint_state(ARM, stamp=9, velocity=dq, effort=effort),
        'missing joint': joint_state(ARM[:5], stamp=10, position=q[:5], velocity=dq[:5],
                                     effort=effort[:5]),
        'nan effort': joint_state(ARM, stamp=11, position=q, velocity=dq,
                                  effort=[*effort[:3], math.nan, *effort[4:]], frame_id='base'),
        'implausible velocity': joint_state(ARM, stamp=12, position=q,
                                            velocity=[*dq[:5], 900.0], effort=effort),
        'far position': joint_state(ARM, stamp=13, position=[*q[:2], 40.0, *q[3:]],
                                    velocity=dq, effort=effort, frame_id='base'),
    }
    short = joint_state(ARM, stamp=14, position=q, velocity=dq, effort=effort)
    short.effort = short.effort[:5]
    out['short effort'] = short
    return out


@pytest.mark.parametrize('name', list(shapes()))
def test_raw_reads_as_rclpy_reads(name: str) -> None:
    """First (full read) and second (numpy path) message of each shape: rclpy's outcome."""
    plain, raw = readers()
    msg = shapes()[name]
    expected = outcome(plain.read, msg)
    data = serialize_message(msg)
    for _ in range(2):  # the first learns the layout, the second takes the numpy path
        got = outcome(raw.read, data)
        assert got[:5] == expected[:5]
        if got[0] == 'sample':
            header = msg.header  # type: ignore[attr-defined]
            assert got[5] == (header.stamp.sec, header.stamp.nanosec, header.frame_id)


def test_a_bad_value_on_the_numpy_path_is_refused_as_rclpy_would() -> None:
    """After a good message, one of the same layout with a bad value: the same error."""
    plain, raw = readers()
    good, bad = shapes()['arm'], shapes()['nan effort']
    raw.read(serialize_message(good))
    assert raw._matches(serialize_message(bad))  # the same layout: the numpy path
    assert outcome(raw.read, serialize_message(bad)) == outcome(plain.read, bad)
    far = shapes()['far position']
    assert outcome(raw.read, serialize_message(far)) == outcome(plain.read, far)


@pytest.mark.parametrize('bounded', [True, False])
@pytest.mark.parametrize('field,joint,value', [
    ('position', 0, math.inf), ('position', 2, 40.0), ('velocity', 5, 900.0),
    ('velocity', 1, -math.inf), ('effort', 3, math.nan), ('effort', 0, -1e6),
])
def test_each_bad_value_on_the_numpy_path_gets_rclpys_error(field: str, joint: int,
                                                             value: float,
                                                             bounded: bool) -> None:
    """One range test covers all values; a value outside it gets its field's own error.

    Without bounds only non-finite values are refused, as :class:`JointStateReader` does.
    """
    plain, raw = readers()
    if not bounded:
        plain, raw = JointStateReader(ARM), RawJointStateReader(JointStateReader(ARM))
    good = shapes()['arm']
    raw.read(serialize_message(good))
    values = {f: list(getattr(good, f)) for f in ('position', 'velocity', 'effort')}
    values[field][joint] = value
    bad = joint_state(ARM, stamp=20, frame_id='base', **values)
    assert raw._matches(serialize_message(bad))
    expected = outcome(plain.read, bad)
    assert outcome(raw.read, serialize_message(bad))[:5] == expected[:5]
    assert expected[0] == ('error' if bounded or not math.isfinite(value) else 'sample')


def test_a_stream_of_one_layout_takes_the_numpy_path_and_keeps_stamps() -> None:
    """Stamps and values of each message of a stream are its own."""
    _, raw = readers()
    rng = np.random.default_rng(8)
    for k in range(20):
        q = Q0 + rng.normal(0, 0.05, 6)
        msg = joint_state(ARM, stamp=1_700_000_000_000_000_000 + k * 4_000_000, position=q,
                          velocity=np.zeros(6), effort=rng.normal(0, 1, 6), frame_id='base')
        data = serialize_message(msg)
        if k:
            assert raw._matches(data)
        header, sample = raw.read(data)
        assert sample.stamp_ns == 1_700_000_000_000_000_000 + k * 4_000_000
        assert header.frame_id == 'base'
        np.testing.assert_array_equal(sample.q, q)


def test_garbage_bytes_are_one_clear_error() -> None:
    """Bytes rclpy cannot deserialize: an InvalidValue naming joint_states, not a crash."""
    _, raw = readers()
    with pytest.raises(NullspaceCollisionError, match='joint_states'):
        raw.read(b'\x00\x01\x00\x00\xff\xff\xff\x7f')
