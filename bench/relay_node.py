# SPDX-License-Identifier: BSD-3-Clause
"""A bare relay node: the transport floor the ``detector`` node's latency is compared with.

Subscribes ``joint_states`` (sensor_msgs/JointState) with the detector's input QoS and
republishes every message unchanged on ``~/joint_states`` with the detector's output depth,
spun by the same executor as the detector (``rclpy.spin``: the default single-threaded
executor). Whatever latency it shows is DDS plus one Python callback; what the detector adds
on top is its own work.

Run: ``.venv/bin/python bench/relay_node.py [--ros-args ...]`` (node name ``relay``).
"""

from __future__ import annotations

import sys
from typing import Any

import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState

from nullspace_collision.nodes.detector_node import INPUT_QOS, OUTPUT_DEPTH
from nullspace_collision.nodes.spinning import run_node

NODE_NAME = 'relay'


class RelayNode(Node):
    """Republishes ``joint_states`` on ``~/joint_states``, message for message.

    Args:
        node_name: the node's name.
        **kwargs: passed to :class:`rclpy.node.Node` (``context``, ``namespace``...).
    """

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.publisher = self.create_publisher(JointState, '~/joint_states', OUTPUT_DEPTH)
        self.subscription = self.create_subscription(
            JointState, 'joint_states', self.publisher.publish, INPUT_QOS)


def main(args: list[str] | None = None) -> int:
    """Run the relay until interrupted; return the exit code."""
    rclpy.init(args=args)
    return run_node(RelayNode())


if __name__ == '__main__':
    sys.exit(main())
