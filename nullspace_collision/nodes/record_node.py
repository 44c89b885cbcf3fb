# SPDX-License-Identifier: BSD-3-Clause
"""The ``record`` node: record topics into a rosbag2 MCAP bag, without rosbag2.

::

    record -o BAG TOPIC... [--duration S] [--wait S] [--compression zstd|lz4|none]
           [--max-file-size BYTES] [--ros-args ...]

Each topic's type is discovered from the ROS graph (the recorder waits up to ``--wait``
seconds for every topic to appear, subscribes to each as soon as it does, then names the ones
that never appeared and keeps looking for them while it records). Subscriptions are raw
(``raw=True``): the serialized CDR goes into the bag untouched, with

- log time = receive time [ns] on the node's clock (system time, or ``/clock`` with
  ``use_sim_time``);
- the message definition of the *installed* type (its ``.msg`` files, with dependencies, in
  rosbag2's concatenated ``ros2msg`` form), the publishers' type hash and offered QoS;
- a QoS adapted to the publishers, as ``ros2 bag record`` does: reliable only when every
  publisher is, transient-local only when every publisher is.

The bag is written through :class:`~nullspace_collision.bag.BagWriter` (``metadata.yaml``
version 9). Recording stops on Ctrl-C or SIGTERM, or after ``--duration``; the messages
that have already arrived are then written (up to :data:`DRAIN_LIMIT`) and the bag is closed
cleanly (``metadata.yaml`` written). Topic names are resolved like a node's: relative
names take the node's namespace (``-r __ns:=/xarm``).

Exit codes: 0 when something was recorded, 1 when none of the topics ever appeared, 2 on a
usage error or an unusable output path.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
import importlib
import os
from pathlib import Path
import sys
import time
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.utilities import remove_ros_args
from rosbags.interfaces import Nodetype
from rosbags.typesys import get_types_from_msg

from ..bag import BagWriter
from ..bag.definitions import message_definition as bundled_definition
from ..cli import OneLineParser
from ..exceptions import InvalidValue, NullspaceCollisionError
from ..supervisor import StopOnSignal
from .spinning import spin_until

__all__ = [
    'NODE_NAME',
    'RecordNode',
    'TopicState',
    'adapted_qos',
    'installed_definition',
    'main',
    'message_class',
    'offered_qos',
]

NODE_NAME = 'record'

#: Queue depth of each raw subscription (a burst is written late rather than lost).
DEPTH = 100
#: Separator of the blocks of a concatenated ros2msg definition (rosbag2, MCAP).
SEPARATOR = '=' * 80
#: How often the graph is polled for topics not found yet [s].
POLL_PERIOD = 0.1
#: How often the chunk in progress is flushed to disk [s].
FLUSH_PERIOD = 1.0
#: Default bounded wait for the topics to appear [s].
DEFAULT_WAIT = 10.0
#: Longest time spent writing the messages that arrived before the stop [s].
DRAIN_LIMIT = 2.0


def message_class(msgtype: str) -> Any:
    """Return the installed Python class of a ROS 2 message type.

    ``sensor_msgs/msg/JointState`` is ``sensor_msgs.msg.JointState``.

    Args:
        msgtype: the type name, ``pkg/msg/Type``.

    Returns:
        The message class (rclpy can publish and subscribe with it).

    Raises:
        InvalidValue: the name is not ``pkg/msg/Type``, or the type is not installed (the
            message says what import failed).
    """
    parts = msgtype.split('/') if isinstance(msgtype, str) else []
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise InvalidValue('msgtype', repr(msgtype), 'a message type name pkg/msg/Type')
    package, _, name = parts
    try:
        module = importlib.import_module(f'{package}.msg')
    except ImportError as err:
        raise InvalidValue(f'type {msgtype}', 'not installed',
                           f'an importable {package}.msg Python package ({err})') from err
    cls = getattr(module, name, None)
    if cls is None or not hasattr(type(cls), '_TYPE_SUPPORT'):
        raise InvalidValue(f'type {msgtype}', 'not installed',
                           f'{package}.msg to define the message {name}')
    return cls


def _share_dirs() -> list[Path]:
    """Return the ``share`` directories to search for ``.msg`` files, in order."""
    dirs = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share')
    dirs.append(Path(sys.prefix) / 'share')
    return dirs


def _msg_file(msgtype: str) -> Path | None:
    package, kind, name = msgtype.split('/')
    for share in _share_dirs():
        path = share / package / kind / f'{name}.msg'
        if path.is_file():
            return path
    return None


def _dependencies(fields: Sequence[tuple[str, Any]]) -> list[str]:
    out = []
    for _, desc in fields:
        while desc[0] in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            desc = desc[1][0]
        if desc[0] == Nodetype.NAME:
            out.append(desc[1])
    return out


def installed_definition(msgtype: str) -> str:
    """Return the ros2msg definition of an installed type, with its dependencies.

    The text is what ``ros2 bag record`` stores: the type's ``.msg`` file, then for each
    type it uses (depth first, once each) a line of 80 ``=``, ``MSG: pkg/Type`` and that
    type's ``.msg`` file. The files are looked up in the ``share`` directories of
    ``AMENT_PREFIX_PATH`` and of this Python environment. When a file is missing (a Python
    only install), rosbags' bundled ROS 2 Jazzy definition is used if it knows the type.

    Args:
        msgtype: the type name, ``pkg/msg/Type``.

    Returns:
        The definition text.

    Raises:
        InvalidValue: neither the installed files nor the bundled definitions have the type
            or one of its dependencies.
    """
    blocks: list[tuple[str, str]] = []
    seen: set[str] = set()

    def visit(name: str) -> None:
        if name in seen:
            return
        seen.add(name)
        path = _msg_file(name)
        if path is None:
            raise LookupError(name)
        text = path.read_text(encoding='utf-8')
        blocks.append((name, text.rstrip('\n')))
        for dep in _dependencies(get_types_from_msg(text, name)[name][1]):
            visit(dep)

    try:
        visit(msgtype)
    except (LookupError, OSError, ValueError, KeyError) as err:
        try:
            return bundled_definition(msgtype)
        except InvalidValue:
            raise InvalidValue(
                f'definition of {msgtype}', 'not found',
                f'its .msg file (and those of {err}) under share/ of AMENT_PREFIX_PATH or '
                f'{sys.prefix}, or a ROS 2 Jazzy type known to rosbags') from err
    parts = [blocks[0][1]]
    for name, text in blocks[1:]:
        package, _, short = name.split('/')
        parts.append(f'{SEPARATOR}\nMSG: {package}/{short}\n{text}')
    return '\n'.join(parts) + '\n'


def _duration(ns: int) -> dict[str, int]:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def offered_qos(profile: QoSProfile) -> dict[str, Any]:
    """Return a publisher's QoS as a version-9 ``offered_qos_profiles`` entry."""
    return {
        'history': HistoryPolicy(profile.history).name.lower(),
        'depth': int(profile.depth),
        'reliability': ReliabilityPolicy(profile.reliability).name.lower(),
        'durability': DurabilityPolicy(profile.durability).name.lower(),
        'deadline': _duration(profile.deadline.nanoseconds),
        'lifespan': _duration(profile.lifespan.nanoseconds),
        'liveliness': profile.liveliness.name.lower(),
        'liveliness_lease_duration': _duration(profile.liveliness_lease_duration.nanoseconds),
        'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
    }


def adapted_qos(publishers: Sequence[TopicEndpointInfo], depth: int = DEPTH) -> QoSProfile:
    """Return the subscription QoS that matches every publisher and loses the least.

    Reliable when every publisher is reliable (else best effort, which matches both);
    transient-local when every publisher is (else volatile). Keep last ``depth``.
    """
    profiles = [p.qos_profile for p in publishers]
    reliable = bool(profiles) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


@dataclass
class TopicState:
    """What the recorder knows of one requested topic.

    Attributes:
        name: the fully qualified topic name.
        msgtype: its type once discovered (``pkg/msg/Type``), else ``''``.
        count: messages written.
        skipped: why it cannot be recorded (type not installed...), else ``''``.
    """

    name: str
    msgtype: str = ''
    count: int = 0
    skipped: str = ''

    @property
    def recording(self) -> bool:
        """Whether the topic is subscribed."""
        return bool(self.msgtype) and not self.skipped


class RecordNode(Node):
    """The ``record`` node: raw subscriptions written to a :class:`BagWriter`.

    Args:
        writer: the open bag writer (the node writes to it; the caller closes it).
        topics: topic names to record (relative names take the node's namespace).
        wait: how long to wait for every topic to appear before naming the missing ones [s].
        duration: stop after this long [s]; None to record until shut down.
        node_name: the node's name.
        **kwargs: passed to :class:`rclpy.node.Node` (``context``, ``namespace``...).

    Raises:
        InvalidValue: no topic, a topic name that does not resolve, a negative wait.
    """

    def __init__(self, writer: BagWriter, topics: Sequence[str], *, wait: float = DEFAULT_WAIT,
                 duration: float | None = None, node_name: str = NODE_NAME,
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        if not topics:
            raise InvalidValue('topics', '[]', 'at least one topic to record')
        if not (wait >= 0.0):
            raise InvalidValue('wait', wait, 'a non-negative time [s]')
        if duration is not None and not (duration > 0.0):
            raise InvalidValue('duration', duration, 'a positive time [s]')
        self._writer = writer
        self.topics: dict[str, TopicState] = {}
        for topic in topics:
            try:
                name = self.resolve_topic_name(topic)
            except Exception as err:  # rclpy raises its own error types on invalid names
                raise InvalidValue('topic', repr(topic), f'a valid ROS topic name ({err})') \
                    from err
            self.topics.setdefault(name, TopicState(name))
        self._raw_subscriptions: list[Any] = []
        self._wait = float(wait)
        self._duration = duration
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._started = time.monotonic()
        self._reported_missing = False
        self.done = False
        self._poll_timer = self.create_timer(POLL_PERIOD, self._discover, clock=self._steady)
        self._flush_timer = self.create_timer(FLUSH_PERIOD, self._writer.flush,
                                              clock=self._steady)
        self.get_logger().info(
            f'recording {", ".join(self.topics)} to {writer.path}'
            + (f' for {duration:g} s' if duration is not None else ' until Ctrl-C'))
        self._discover()

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.count for t in self.topics.values())

    def missing(self) -> list[str]:
        """Return the requested topics that have not appeared (yet)."""
        return [t.name for t in self.topics.values() if not t.msgtype and not t.skipped]

    # -- discovery --------------------------------------------------------------------------
    def _discover(self) -> None:
        now = time.monotonic()
        if self._duration is not None and now - self._started >= self._duration:
            self.done = True
        missing = self.missing()
        if missing:
            graph = dict(self.get_topic_names_and_types())
            for name in missing:
                if name in graph and graph[name]:
                    self._start(self.topics[name], graph[name])
        if not self._reported_missing and now - self._started >= self._wait:
            self._reported_missing = True
            still = self.missing()
            if still:
                self.get_logger().warning(
                    f'{len(still)} topic(s) did not appear within {self._wait:g} s: '
                    f'{", ".join(still)} (still watching for them)')

    def _start(self, topic: TopicState, types: Sequence[str]) -> None:
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(
                f'{topic.name} carries several types ({", ".join(types)}); recording {msgtype}')
        topic.msgtype = msgtype
        try:
            cls = message_class(msgtype)
            definition = installed_definition(msgtype)
        except InvalidValue as err:
            topic.skipped = str(err)
            self.get_logger().warning(f'skipping {topic.name}: {err}')
            return
        publishers = self.get_publishers_info_by_topic(topic.name)
        hashes = {str(p.topic_type_hash) for p in publishers
                  if str(p.topic_type_hash).startswith('RIHS')}
        type_hash = hashes.pop() if len(hashes) == 1 else ''
        qos = [offered_qos(p.qos_profile) for p in publishers]
        try:
            self._writer.add_topic(topic.name, msgtype, definition, qos or None,
                                   type_description_hash=type_hash)
        except NullspaceCollisionError as err:
            topic.skipped = str(err)
            self.get_logger().warning(f'skipping {topic.name}: {err}')
            return
        self._raw_subscriptions.append(self.create_subscription(
            cls, topic.name, self._writer_callback(topic), adapted_qos(publishers), raw=True))
        self.get_logger().info(f'subscribed to {topic.name} ({msgtype})')

    def _writer_callback(self, topic: TopicState) -> Callable[[bytes], None]:
        clock = self.get_clock()
        write = self._writer.write
        name = topic.name

        def on_message(data: bytes) -> None:
            write(name, clock.now().nanoseconds, data)
            topic.count += 1

        return on_message

    def drain(self, executor: Executor, limit: float = DRAIN_LIMIT,
              quiet: float = 0.05) -> int:
        """Stop discovering and flushing, then write what is already queued; return how many.

        A stop (Ctrl-C, SIGTERM, ``--duration``) can come while the subscriptions hold
        messages that DDS has delivered and acknowledged but no callback has taken yet (up to
        :data:`DEPTH` per topic). They are written here, until nothing arrives for ``quiet``
        seconds or ``limit`` seconds [s] have passed.
        """
        self._poll_timer.cancel()
        self._flush_timer.cancel()
        before = self.message_count
        deadline = time.monotonic() + limit
        context = executor.context
        while context.ok() and time.monotonic() < deadline:
            count = self.message_count
            executor.spin_once(timeout_sec=quiet)
            if self.message_count == count:
                break
        return self.message_count - before

    def summary(self) -> str:
        """Return one line: messages per topic, and what was not recorded."""
        parts = [f'{t.name} {t.count}' for t in self.topics.values() if t.recording]
        text = (f'wrote {self.message_count} message(s) to {self._writer.path}: '
                f'{", ".join(parts) or "no topic"}')
        never = self.missing()
        if never:
            text += f'; never appeared: {", ".join(never)}'
        skipped = [t.name for t in self.topics.values() if t.skipped]
        if skipped:
            text += f'; skipped: {", ".join(skipped)}'
        return text


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``record``."""
    parser = OneLineParser(prog=NODE_NAME, description=(
        'Record topics into a rosbag2 MCAP bag (metadata.yaml version 9), raw CDR with the '
        'installed message definitions. ROS arguments go after --ros-args.'))
    parser.add_argument('-o', '--output', required=True, metavar='BAG',
                        help='bag directory to create (must not exist, or be empty)')
    parser.add_argument('topics', nargs='+', metavar='TOPIC', help='topics to record')
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help='stop after S seconds (default: until Ctrl-C / SIGTERM)')
    parser.add_argument('--wait', type=float, default=DEFAULT_WAIT, metavar='S',
                        help=f'wait up to S seconds for the topics to appear before naming '
                        f'the missing ones (default {DEFAULT_WAIT:g})')
    parser.add_argument('--compression', choices=('zstd', 'lz4', 'none'), default='zstd',
                        help='MCAP chunk compression (default zstd)')
    parser.add_argument('--max-file-size', type=int, default=None, metavar='BYTES',
                        help='split the bag into files of about this size')
    return parser


def main(args: list[str] | None = None) -> int:
    """Run ``record``; return the process exit code."""
    argv = sys.argv if args is None else args
    options = build_parser().parse_args(remove_ros_args(argv)[1:])
    if options.duration is not None and not options.duration > 0.0:
        print(f'{NODE_NAME}: error: --duration: {options.duration} is invalid, expected a '
              f'positive time [s]', file=sys.stderr)
        return 2
    try:
        # The signals are handled here, not by rclpy: its handler shuts the context down at
        # once, and the messages already queued would be lost.
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as err:  # rclpy's RCLError: malformed --ros-args
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        print(f'{NODE_NAME}: error: {first}', file=sys.stderr)
        return 2
    with StopOnSignal() as stop:
        return _record(options, lambda: stop.requested is not None)


def _record(options: argparse.Namespace, stopped: Callable[[], bool]) -> int:
    """Record as ``options`` say until done or ``stopped()``; return the exit code."""
    compression = None if options.compression == 'none' else options.compression
    try:
        writer = BagWriter(options.output, compression=compression,
                           max_file_size=options.max_file_size)
    except NullspaceCollisionError as err:
        print(f'{NODE_NAME}: error: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    node = None
    try:
        node = RecordNode(writer, options.topics, wait=options.wait,
                          duration=options.duration)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin_until(executor, lambda: node.done or stopped())
        node.drain(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except NullspaceCollisionError as err:
        print(f'{NODE_NAME}: error: {err}', file=sys.stderr)
        return 2
    finally:
        writer.close()
        if node is not None:
            print(f'{NODE_NAME}: {node.summary()}', file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    if node is None or all(not t.recording for t in node.topics.values()):
        return 1
    return 0

if __name__ == '__main__':
    sys.exit(main())
