# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nodes/parameters.py: ROS descriptors and live changes derived from the declaration."""

from __future__ import annotations

from rclpy.parameter import Parameter

from nullspace_collision.config import PARAMETERS, SPECS
from nullspace_collision.nodes.parameters import descriptor, live_changes


def test_descriptors_follow_the_declaration() -> None:
    """Each descriptor: the description with its unit, the domain, read_only unless live."""
    for spec in PARAMETERS:
        d = descriptor(spec)
        assert d.description == spec.ros_description()
        assert d.additional_constraints == spec.expected()
        assert d.read_only is (not spec.live) and d.dynamic_typing
    threshold = descriptor(SPECS['threshold'])
    assert threshold.description.endswith('[N·m]')
    assert not threshold.floating_point_range  # no upper cap: ROS ranges need both ends
    (span,) = descriptor(SPECS['gain_limit']).floating_point_range
    assert (span.from_value, span.to_value) == (1.0, 1.0e6)
    (steps,) = descriptor(SPECS['debounce_samples']).integer_range
    assert (steps.from_value, steps.to_value, steps.step) == (1, 10_000, 1)
    assert not descriptor(SPECS['tcp_offset']).floating_point_range


def test_live_changes() -> None:
    """Live parameters pass through, others of the node are refused, foreign ones are left."""
    changes = live_changes([Parameter('threshold', value=3.0),
                            Parameter('task_directions', value=None),
                            Parameter('use_sim_time', value=False)])
    assert changes == {'threshold': 3.0, 'task_directions': []}
    refused = live_changes([Parameter('threshold', value=3.0),
                            Parameter('joint_names', value=['a'])])
    assert refused == 'joint_names is read-only: restart the node to change it'


def test_an_empty_list_in_a_params_file_is_an_empty_list(tmp_path, ros_domain) -> None:
    """``friction_viscous: []`` (no ROS type) reads as [] instead of failing the node's start."""
    import rclpy
    from rclpy.context import Context

    from nullspace_collision.nodes.overrides import parameter_overrides

    params = tmp_path / 'detector.yaml'
    params.write_text('/**:\n  ros__parameters:\n    friction_viscous: []\n    threshold: 3.0\n',
                      encoding='utf-8')
    context = Context()
    rclpy.init(args=['--ros-args', '--params-file', str(params)], context=context,
               domain_id=ros_domain)
    try:
        values = parameter_overrides('detector', context=context)
    finally:
        context.try_shutdown()
    assert values == {'friction_viscous': [], 'threshold': 3.0}
