# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nodes/conversions.py: JointState to arrays and back, by joint name."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from nullspace_collision.exceptions import DimensionMismatch, InvalidValue
from nullspace_collision.nodes.conversions import (
    JointStateReader,
    JointStateWriter,
    joint_state,
    ns_to_stamp,
    stamp_to_ns,
)

ARM = tuple(f'joint{i}' for i in range(1, 7))


@settings(max_examples=100, derandomize=True, deadline=None)
@given(order=st.permutations(list(ARM) + ['drive_joint', 'left_finger']), seed=st.integers(0, 99))
def test_read_matches_by_name(order: list[str], seed: int) -> None:
    """Any order, with extra joints, gives the arrays in the reader's order."""
    rng = np.random.default_rng(seed)
    truth = {name: rng.normal(size=3) for name in order}
    msg = joint_state(order, stamp=123, position=[truth[n][0] for n in order],
                      velocity=[truth[n][1] for n in order],
                      effort=[truth[n][2] for n in order])
    sample = JointStateReader(ARM).read(msg)
    np.testing.assert_array_equal(sample.q, [truth[n][0] for n in ARM])
    np.testing.assert_array_equal(sample.dq, [truth[n][1] for n in ARM])
    np.testing.assert_array_equal(sample.effort, [truth[n][2] for n in ARM])
    assert sample.stamp_ns == 123


def test_name_cache_follows_changes() -> None:
    """A reader reused on messages whose name order changes still matches by name."""
    reader = JointStateReader(ARM)
    forward = joint_state(ARM, position=np.arange(6.0), effort=np.zeros(6))
    backward = joint_state(ARM[::-1], position=np.arange(6.0)[::-1], effort=np.zeros(6))
    for msg in (forward, backward, forward):
        np.testing.assert_array_equal(reader.read(msg).q, np.arange(6.0))


def test_missing_joint_is_named() -> None:
    """A message without a configured joint raises InvalidValue naming it."""
    msg = joint_state(ARM[:5] + ('gripper',), position=np.zeros(6), effort=np.zeros(6))
    with pytest.raises(InvalidValue, match=r'^joint_states\.name: .*missing joint6'):
        JointStateReader(ARM).read(msg)


def test_repeated_joint_is_refused() -> None:
    """A configured joint listed twice is refused (which value would be meant?)."""
    msg = joint_state(ARM + ('joint3',), position=np.zeros(7), effort=np.zeros(7))
    with pytest.raises(InvalidValue, match="'joint3' appears twice"):
        JointStateReader(ARM).read(msg)


def test_missing_effort_and_velocity() -> None:
    """Empty effort is refused; empty velocity only when required, else None."""
    reader = JointStateReader(ARM)
    no_effort = joint_state(ARM, position=np.zeros(6), velocity=np.zeros(6))
    with pytest.raises(InvalidValue, match=r'^joint_states\.effort: empty'):
        reader.read(no_effort)
    no_velocity = joint_state(ARM, position=np.zeros(6), effort=np.zeros(6))
    assert reader.read(no_velocity).dq is None
    with pytest.raises(InvalidValue, match=r'^joint_states\.velocity: empty'):
        reader.read(no_velocity, require_velocity=True)
    with pytest.raises(InvalidValue, match=r'^joint_states\.position: empty'):
        reader.read(joint_state(ARM, effort=np.zeros(6)))


def test_length_mismatch() -> None:
    """A field whose length differs from name's is a DimensionMismatch naming the field."""
    msg = joint_state(ARM, position=np.zeros(6), effort=np.zeros(6))
    msg.effort = [0.0] * 5
    with pytest.raises(DimensionMismatch, match=r'^joint_states\.effort'):
        JointStateReader(ARM).read(msg)


def test_non_finite_values() -> None:
    """NaN in a configured joint is refused naming the joint; NaN in an extra joint is not."""
    names = ARM + ('gripper',)
    effort = np.zeros(7)
    effort[6] = np.nan
    msg = joint_state(names, position=np.zeros(7), effort=effort)
    assert np.all(np.isfinite(JointStateReader(ARM).read(msg).effort))
    effort[2] = np.inf
    msg = joint_state(names, position=np.zeros(7), effort=effort)
    with pytest.raises(InvalidValue, match=r'^joint_states\.effort: inf at joint3'):
        JointStateReader(ARM).read(msg)


def test_reader_needs_distinct_names() -> None:
    """A reader for no joints or repeated joints is refused."""
    with pytest.raises(InvalidValue, match='joint_names'):
        JointStateReader([])
    with pytest.raises(InvalidValue, match='joint_names'):
        JointStateReader(['a', 'a'])


@settings(max_examples=200, derandomize=True, deadline=None)
@given(ns=st.integers(0, 2**31 * 10**9 - 1))
def test_stamp_round_trip(ns: int) -> None:
    """Integer nanoseconds survive a round trip through builtin_interfaces/Time."""
    stamp = ns_to_stamp(ns)
    assert 0 <= stamp.nanosec < 10**9
    assert stamp_to_ns(stamp) == ns


def test_stamp_out_of_range() -> None:
    """Negative or too large nanoseconds are refused."""
    with pytest.raises(InvalidValue, match='stamp'):
        ns_to_stamp(-1)
    with pytest.raises(InvalidValue, match='stamp'):
        ns_to_stamp(2**31 * 10**9)


def test_joint_state_serialises() -> None:
    """A built JointState survives the real rclpy serialisation with its values and stamp."""
    msg = joint_state(ARM, stamp=Time(sec=5, nanosec=7), position=np.arange(6.0),
                      velocity=np.ones(6), effort=-np.arange(6.0), frame_id='base')
    back = deserialize_message(serialize_message(msg), JointState)
    assert list(back.name) == list(ARM) and back.header.frame_id == 'base'
    assert stamp_to_ns(back.header.stamp) == 5 * 10**9 + 7
    np.testing.assert_array_equal(back.effort, -np.arange(6.0))
    with pytest.raises(DimensionMismatch, match='velocity'):
        joint_state(ARM, velocity=np.ones(5))


def test_writer_fills_the_same_message() -> None:
    """The writer reuses one message: names once, header and values per fill."""
    writer = JointStateWriter(ARM)
    first = writer.fill(Time(sec=1), np.arange(6.0), 'f')
    assert list(first.effort) == list(np.arange(6.0)) and first.header.frame_id == 'f'
    second = writer.fill(Time(sec=2), np.ones(6))
    assert second is first and list(second.effort) == [1.0] * 6
    assert second.header.stamp.sec == 2 and list(second.name) == list(ARM)
    back = deserialize_message(serialize_message(second), JointState)
    assert list(back.effort) == [1.0] * 6
    with pytest.raises(DimensionMismatch):
        writer.fill(Time(), np.ones(5))
    with pytest.raises(InvalidValue, match='field'):
        JointStateWriter(ARM, field='torque')


def test_plausibility_bounds_follow_their_parameters_and_name_them() -> None:
    """A wider position_margin and plausibility_factor accept an arm beyond a narrow URDF."""
    from nullspace_collision.exceptions import InvalidValue
    from nullspace_collision.nodes.conversions import InputBounds

    lower, upper = np.full(6, -2.618), np.full(6, 2.618)  # a URDF's +-150 degrees
    narrow = InputBounds.from_limits(lower, upper, np.full(6, 3.14), np.full(6, 30.0))
    wide = InputBounds.from_limits(lower, upper, np.full(6, 3.14), np.full(6, 30.0),
                                   factor=6.0, margin=0.6)
    q = np.full(6, np.pi)  # the arm really reaches +-180 degrees
    with pytest.raises(InvalidValue, match='position_margin 0.5 rad'):
        narrow.check('position', q, ARM)
    wide.check('position', q, ARM)
    tau = np.full(6, 174.0)  # and really applies 174 N·m
    with pytest.raises(InvalidValue, match='plausibility_factor 4 x'):
        narrow.check('effort', tau, ARM)
    wide.check('effort', tau, ARM)
