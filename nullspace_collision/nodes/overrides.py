# SPDX-License-Identifier: BSD-3-Clause
"""The parameter overrides a node's ROS arguments give, read before the node is built."""

from __future__ import annotations

from typing import Any

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

__all__ = ['parameter_overrides']


def parameter_overrides(node_name: str, namespace: str | None = None,
                        context: Context | None = None) -> dict[str, Any]:
    """Return the overrides (``-p``, ``--params-file``) for a node named ``node_name``.

    A short-lived node of that name collects them, so that ``__node`` remapping and per-node
    sections of a params file apply; the caller's loader validates the values. A parameter
    given as an empty list (``task_directions: []``) has no ROS type; it comes back as ``[]``.
    """
    # rclpy has no public way to list a node's overrides: declaring them automatically raises
    # ValueError for an untyped one (an empty list), so they are read from the attribute rclpy
    # fills from the ROS arguments before it declares anything.
    probe = Node(node_name, namespace=namespace, context=context,
                 start_parameter_services=False, enable_rosout=False,
                 allow_undeclared_parameters=True,
                 automatically_declare_parameters_from_overrides=False)
    try:
        raw = dict(probe._parameter_overrides)
    finally:
        probe.destroy_node()
    return {name: [] if param.type_ == Parameter.Type.NOT_SET else param.value
            for name, param in raw.items()}
