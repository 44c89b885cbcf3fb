# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nodes/detector_status.py: the detector's diagnostic tasks on a real node.

A real :class:`~nullspace_collision.nodes.detector_node.DetectorNode` on a private rclpy
Context (its own ROS domain, loopback) gets messages through its callback, called directly,
and its DiagnosticStatus is read back.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from rclpy.context import Context
from ros_helpers import ARM, Q0, arm_message, leased_context, values

from nullspace_collision.config import DetectorConfig, build_pipeline
from nullspace_collision.nodes.detector_node import DetectorNode
from nullspace_collision.nodes.diagnostics import ERROR, OK, WARN

#: The detector's diagnostic keys (a contract of the node: dashboards and bench/ read them).
KEYS = {
    'collision', 'latched', 'input rate [Hz]', 'input age [s]', 'messages received',
    'messages processed', 'messages invalid', 'messages lost (DDS)',
    'messages lost (sequence gaps)', 'stamps zero', 'stamps repeated', 'stamps backwards',
    'joint_states publishers', 'velocity', 'internal errors', 'largest backlog taken at once',
    'last norm [N·m]', 'threshold [N·m]', 'effective threshold [N·m]', 'gain', 'gain_limit',
    'degraded', 'processing p50 [us]', 'processing p99 [us]', 'stale_timeout [s]',
    'fail_safe', 'fail-safe collisions sent', 'debounce_samples', 'latch', 'task_directions',
    'task_frame', 'effort_unit', 'plausible |effort| max', 'last error', 'dynamics',
    'task force', 'task force std', 'last channels', 'max_task_force',
    'max_task_force_rate [N/s]', 'contacts published', 'last contact',
}
#: ... and with dynamics momentum_observer also these.
OBSERVER_KEYS = {'observer_gain [1/s]', 'observer restarts', 'observer model',
                 'current delay [ms]'}


@pytest.fixture(scope='module')
def context() -> Iterator[Context]:
    """Return a private Context on a leased domain of this module's own."""
    yield from leased_context()


@pytest.fixture
def node(context: Context) -> Iterator[DetectorNode]:
    """Return a fresh DetectorNode in torque input with a long stale_timeout."""
    config = DetectorConfig.from_mapping({'stale_timeout': 60.0})
    detector = DetectorNode(config, build_pipeline(config), context=context,
                            node_name='detector_status')
    try:
        yield detector
    finally:
        detector.destroy_node()


def good(node: DetectorNode, stamp_ns: int) -> object:
    """Return a valid arm message at rest (efforts: the URDF gravity torques)."""
    return arm_message(ARM, Q0, np.zeros(6), node.pipeline.model.gravity(Q0), stamp_ns)


def test_the_keys_are_the_contract(node: DetectorNode, context: Context) -> None:
    """The status carries exactly the 42 keys of the node's diagnostics (46 with dynamics)."""
    status = node.diagnostic_status()
    assert set(values(status)) == KEYS and len(status.values) == len(KEYS)
    assert status.name.endswith('detector_status: collision detection')
    config = DetectorConfig.from_mapping({'stale_timeout': 60.0,
                                          'dynamics': 'momentum_observer'})
    dynamic = DetectorNode(config, build_pipeline(config), context=context,
                           node_name='detector_status_dynamic')
    try:
        shown = values(dynamic.diagnostic_status())
    finally:
        dynamic.destroy_node()
    assert set(shown) == KEYS | OBSERVER_KEYS
    assert shown['dynamics'] == 'momentum_observer' and shown['current delay [ms]'] == '0.00'


def test_levels_follow_the_input(node: DetectorNode) -> None:
    """OK after a valid sample, ERROR while invalid, ERROR stale later, WARN on odd stamps."""
    node.on_joint_state(good(node, 10**9), None)
    status = node.diagnostic_status()
    assert (status.level, status.message) == (OK, 'no collision')
    assert values(status)['messages processed'] == '1'
    bad = good(node, 2 * 10**9)
    bad.effort = []
    node.on_joint_state(bad, None)
    status = node.diagnostic_status()
    assert status.level == ERROR and status.message.startswith('invalid input: joint_states.')
    assert values(status)['messages invalid'] == '1'
    assert values(status)['last error'] in status.message
    later = node.health.last_fresh + 61.0
    assert node.diagnostic_status(later).message.startswith('invalid input')
    node.on_joint_state(good(node, 3 * 10**9), None)
    node.on_joint_state(good(node, 3 * 10**9), None)  # a repeated stamp
    status = node.diagnostic_status()
    assert status.level == WARN and 'repeat stamp 3000000000 ns' in status.message
    assert node.diagnostic_status(node.health.last_fresh + 61.0).message.startswith(
        'stale input: last new joint_states')
