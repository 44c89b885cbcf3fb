# SPDX-License-Identifier: BSD-3-Clause
"""The ``detector`` node or the bare relay, spun by an executor of rclpy's choosing.

The shipped node spins with ``rclpy.spin`` (the single-threaded executor); this script runs
the same node with ``SingleThreadedExecutor``, ``MultiThreadedExecutor`` or the experimental
``EventsExecutor``, so that ``bench/soak.py --executor`` can compare them on one stream.

Run: ``.venv/bin/python bench/executor_node.py {single,multi,events} {detector,relay}
[--ros-args ...]``.
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

from nullspace_collision.config import build_pipeline
from nullspace_collision.nodes.detector_node import DetectorNode
from nullspace_collision.nodes.parameters import read_detector_config
from nullspace_collision.nodes.spinning import run_node
from nullspace_collision.nodes.startup import init_ros

KINDS = ('single', 'multi', 'events')


def executor(kind: str) -> Any:
    """Return a new executor of ``kind`` on the default context."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return MultiThreadedExecutor() if kind == 'multi' else SingleThreadedExecutor()


def main(argv: list[str]) -> int:
    """Run the node until interrupted; return the exit code."""
    if len(argv) < 2 or argv[0] not in KINDS or argv[1] not in ('detector', 'relay'):
        print(f'usage: executor_node.py {{{",".join(KINDS)}}} {{detector,relay}} '
              f'[--ros-args ...]', file=sys.stderr)
        return 2
    kind, which, rest = argv[0], argv[1], argv[2:]
    problem = init_ros([sys.argv[0], *rest], which)
    if problem is not None:
        print(f'{which}: error: {problem}', file=sys.stderr)
        return 2
    if which == 'relay':
        from relay_node import RelayNode
        node: Any = RelayNode()
    else:
        config, _ = read_detector_config()
        node = DetectorNode(config, build_pipeline(config))
    return run_node(node, executor=executor(kind))


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
