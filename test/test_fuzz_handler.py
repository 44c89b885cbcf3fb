# SPDX-License-Identifier: BSD-3-Clause
"""Fuzzing the detector's message handler in-process: thousands of random JointStates.

A real :class:`~nullspace_collision.nodes.detector_node.DetectorNode` on a private rclpy
Context (its own ROS domain, loopback) gets random messages through its subscription
callback, called directly: any names (missing, repeated, foreign, empty), fields of any
length, NaN, infinities, huge and tiny values, any stamps and message infos. The handler must
never raise, must account for every message as processed or invalid, must never hit an
internal error, and must still process a good message exactly afterwards.
"""

from __future__ import annotations

from collections.abc import Iterator
import math

from builtin_interfaces.msg import Time
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rclpy.context import Context
from ros_helpers import ARM, Q0, arm_message, leased_context
from sensor_msgs.msg import JointState

from nullspace_collision.config import DetectorConfig, build_pipeline
from nullspace_collision.nodes.detector_node import DetectorNode

CONFIGS = {
    'torque': {'stale_timeout': 60.0, 'min_rate': 0.0},
    'current with friction': {
        'stale_timeout': 60.0, 'min_rate': 0.0, 'effort_unit': 'current',
        'torque_constants': [10.0, 10.0, 6.4, 6.4, 6.4, 4.0], 'friction_compensation': True,
        'friction_s': [0.3] * 6, 'friction_alpha': [20.0] * 6, 'debounce_samples': 3,
        'latch': True, 'task_directions': [0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
                                           0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        'task_frame': 'tool'},
}
NAMES = st.sampled_from([*ARM, *ARM, 'gripper', '', 'joint7', 'JOINT1', 'joint1 ', 'ジョイント'])
FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-4.0, 4.0),
    st.sampled_from([0.0, -0.0, 1e9, -1e9, 1e-300, 5e-324, 1e308, math.nan, math.inf]),
)


#: Plausible ranges, so that many messages get through to the pipeline.
PLAUSIBLE = {'position': st.floats(-1.5, 0.6), 'velocity': st.floats(-3.0, 3.0),
             'effort': st.floats(-5.0, 5.0)}


@st.composite
def joint_states(draw: st.DrawFn) -> JointState:
    """Return a random JointState: many valid arm messages, and every kind of damage."""
    intact = draw(st.integers(0, 2)) == 0  # a third are valid (or almost)
    if intact or draw(st.booleans()):
        names = draw(st.permutations([*ARM, 'gripper']))
        names = names if intact else names[:draw(st.integers(5, 7))]
        if not intact and draw(st.booleans()):
            names = [*names, draw(NAMES)]
    else:
        names = draw(st.lists(NAMES, max_size=9))
    msg = JointState()
    msg.name = list(names)
    n = len(names)
    for field in ('position', 'velocity', 'effort'):
        lengths = [n] if intact else [n, n, n, 0, max(n - 1, 0), n + 1]
        if field == 'velocity':
            lengths = [n, 0]
        length = draw(st.sampled_from(lengths))
        element = PLAUSIBLE[field] if intact or draw(st.integers(0, 3)) else FLOATS
        setattr(msg, field, draw(st.lists(element, min_size=length, max_size=length)))
    msg.header.stamp = Time(sec=draw(st.sampled_from([0, 1, 1_700_000_000, 2**31 - 1])),
                            nanosec=draw(st.integers(0, 999_999_999)))
    msg.header.frame_id = draw(st.text(max_size=8))
    return msg


INFOS = st.one_of(
    st.none(),
    st.just({}),
    st.fixed_dictionaries({'publication_sequence_number': st.one_of(
        st.none(), st.integers(-5, 2**64 - 1), st.sampled_from([0, 1, 2, 3]))}),
)


@pytest.fixture(scope='module')
def context() -> Iterator[Context]:
    """Return a private Context on a leased domain of this module's own."""
    yield from leased_context()


@pytest.fixture(scope='module', params=list(CONFIGS))
def node(request: pytest.FixtureRequest, context: Context) -> Iterator[DetectorNode]:
    """Return a DetectorNode with one of the configurations."""
    config = DetectorConfig.from_mapping(CONFIGS[request.param])
    detector = DetectorNode(config, build_pipeline(config), context=context,
                            node_name=f'detector_{len(request.param)}')
    try:
        yield detector
    finally:
        detector.destroy_node()


def check_good_message_after(node: DetectorNode) -> None:
    """A good message after the fuzzing is processed with the core's numbers."""
    node.pipeline.reset()
    before = node.counts['processed']
    gravity = node.pipeline.model.gravity(Q0)
    effort = gravity / node.pipeline.estimator.torque_constants
    if node.config.effort_unit == 'torque':
        effort = gravity
    msg = arm_message(ARM, Q0, np.zeros(6), effort, 2**31 * 10**9 - 1)
    node.on_joint_state(msg, None)
    assert node.counts['processed'] == before + 1
    result = node.last_result
    assert result is not None and result.norm < 1e-9 and not result.collision


@settings(max_examples=1500, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(batch=st.lists(st.tuples(joint_states(), INFOS), min_size=1, max_size=4))
def _fuzz(node: DetectorNode, batch: list[tuple[JointState, object]]) -> None:
    for msg, info in batch:
        before = node.counts
        node.on_joint_state(msg, info)  # must not raise
        after = node.counts
        assert after['received'] == before['received'] + 1
        assert after['processed'] + after['invalid'] == after['received']
        assert after['internal errors'] == 0, node.diagnostic_status().message
        status = node.diagnostic_status()
        assert status.level in (b'\x00', b'\x01', b'\x02')


def test_handler_never_raises(node: DetectorNode) -> None:
    """Random JointStates never raise, never hit an internal error, and all are accounted for."""
    _fuzz(node)
    counts = node.counts
    assert counts['received'] >= 1500
    assert counts['processed'] > 100 and counts['invalid'] > 100  # both paths exercised
    check_good_message_after(node)
    print(f'fuzz: {counts}')
