# SPDX-License-Identifier: BSD-3-Clause
"""The ``replay`` node: play a rosbag2 MCAP bag back with its recorded timing, no rosbag2.

::

    replay BAG [--rate F] [--loop] [--start-offset S] [--topics T...] [--clock [HZ]]
           [--wait-for-subscribers S] [--ros-args ...]

``BAG`` is a bag directory (``metadata.yaml`` and its split ``.mcap`` files) or a single
``.mcap``. Messages are published in log-time order at the recorded spacing divided by
``--rate``, as the *serialized* CDR stored in the bag (nothing is deserialized), on their
recorded (absolute) topic names; remap them with ``--ros-args -r /xarm/joint_states:=/js``.

A topic is republished when its message type's Python package is installed (the class is
imported from the type name: ``sensor_msgs/msg/JointState`` is ``sensor_msgs.msg.JointState``).
The topics that cannot be republished are named once, with the reason (type not installed,
or not CDR). ``--clock`` publishes ``/clock`` (rosgraph_msgs/Clock) with the bag time at HZ
(default 40 Hz) for nodes running with ``use_sim_time``. ``--wait-for-subscribers S`` holds
the start (up to S seconds) until every replayed topic has a subscriber, so that the first
messages are not published before discovery has matched anyone.

Exit codes: 0 at the end of the bag (with ``--loop``: when stopped by Ctrl-C or SIGTERM),
1 when the bag is missing or corrupt, 2 on a usage error (bad option, a topic not in the
bag, nothing that can be republished).
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Iterator, Sequence
import heapq
import sys
import time
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock as ClockMsg

from ..bag import Bag, open_bag
from ..cli import OneLineParser
from ..exceptions import BagFormatError, InvalidValue, NullspaceCollisionError
from .conversions import ns_to_stamp
from .record_node import message_class

__all__ = ['NODE_NAME', 'ReplayNode', 'main', 'replayable_topics', 'time_ordered']

NODE_NAME = 'replay'

#: Queue depth of each publisher.
DEPTH = 100
#: Messages held back to put a file's messages in log-time order.
REORDER_WINDOW = 4096
#: Longest single sleep, so that shutdown and /clock stay responsive [s].
MAX_SLEEP = 0.05
#: Default /clock rate with --clock [Hz].
DEFAULT_CLOCK_HZ = 40.0


def time_ordered(
    messages: Iterable[tuple[str, str, int, bytes]], window: int = REORDER_WINDOW,
) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield ``(topic, msgtype, log_time_ns, data)`` in log-time order (stable).

    A recorder writes messages nearly in order; up to ``window`` messages are held back to
    sort them. A message later than that is yielded when it is met.

    Args:
        messages: messages in file order (:meth:`Bag.raw_messages`).
        window: how many messages to hold back.
    """
    heap: list[tuple[int, int, tuple[str, str, int, bytes]]] = []
    for seq, item in enumerate(messages):
        heapq.heappush(heap, (item[2], seq, item))
        if len(heap) > window:
            yield heapq.heappop(heap)[2]
    while heap:
        yield heapq.heappop(heap)[2]


def replayable_topics(
    bag: Bag, wanted: Sequence[str] | None = None,
) -> tuple[dict[str, tuple[str, Any]], dict[str, str]]:
    """Split a bag's topics into those that can be republished and those that cannot.

    Args:
        bag: the open bag.
        wanted: topic names to replay (None: every topic).

    Returns:
        ``(replay, skipped)``: topic -> ``(msgtype, message class)``, and topic -> reason.

    Raises:
        InvalidValue: a wanted topic is not in the bag (the message lists the bag's topics).
    """
    names = list(bag.topics) if wanted is None else list(dict.fromkeys(wanted))
    unknown = [n for n in names if n not in bag.topics]
    if unknown:
        listing = ', '.join(f'{n} ({t.msgtype})' for n, t in bag.topics.items()) or 'none'
        raise InvalidValue('--topics', ', '.join(unknown),
                           f'topics of {bag.path} (it has: {listing})')
    replay: dict[str, tuple[str, Any]] = {}
    skipped: dict[str, str] = {}
    for name in names:
        msgtype = bag.topics[name].msgtype
        if name in bag.skipped:
            skipped[name] = bag.skipped[name]
            continue
        try:
            replay[name] = (msgtype, message_class(msgtype))
        except InvalidValue as err:
            skipped[name] = f'{msgtype}: {err.value}, {err.expected}'
    return replay, skipped


def _qos(bag: Bag, topic: str) -> QoSProfile:
    """Reliable (it matches every subscriber); transient-local if the recording's was."""
    latched = False
    if bag.metadata is not None:
        for meta in bag.metadata.topics:
            if meta.name == topic and meta.offered_qos_profiles:
                latched = all(p.get('durability') == 'transient_local'
                              for p in meta.offered_qos_profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class ReplayNode(Node):
    """The ``replay`` node: publishers for a bag's topics and the timed playback loop.

    Args:
        bag: the open bag (the caller closes it).
        rate: playback speed factor (2: twice as fast).
        loop: start again at the end, until shut down.
        start_offset: skip this much of the bag's beginning [s].
        topics: topics to replay (None: every topic that can be).
        clock_hz: publish ``/clock`` at this rate [Hz] (0: not at all).
        wait_for_subscribers: wait up to this long for a subscriber on every replayed topic
            before starting [s] (0: start at once).
        node_name: the node's name.
        **kwargs: passed to :class:`rclpy.node.Node` (``context``, ``namespace``...).

    Raises:
        InvalidValue: a bad option, a topic not in the bag, or nothing left to replay.
    """

    def __init__(self, bag: Bag, *, rate: float = 1.0, loop: bool = False,
                 start_offset: float = 0.0, topics: Sequence[str] | None = None,
                 clock_hz: float = 0.0, wait_for_subscribers: float = 0.0,
                 node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        if not (rate > 0.0 and rate < float('inf')):
            raise InvalidValue('--rate', rate, 'a positive speed factor')
        if not (start_offset >= 0.0):
            raise InvalidValue('--start-offset', start_offset, 'a non-negative time [s]')
        if start_offset > 0.0 and start_offset * 1e9 > bag.duration_ns:
            raise InvalidValue('--start-offset', f'{start_offset:g} s',
                               f'at most the bag\'s duration, {bag.duration:.3f} s')
        if not (clock_hz >= 0.0 and clock_hz <= 1000.0):
            raise InvalidValue('--clock', clock_hz, 'a rate in (0, 1000] Hz')
        if not (wait_for_subscribers >= 0.0):
            raise InvalidValue('--wait-for-subscribers', wait_for_subscribers,
                               'a non-negative time [s]')
        self.bag = bag
        self.rate = float(rate)
        self.loop = bool(loop)
        self.start_ns = bag.start_ns + round(start_offset * 1e9)
        self._wait = float(wait_for_subscribers)
        replay, self.skipped = replayable_topics(bag, topics)
        if self.skipped:
            self.get_logger().warning(
                f'skipping {len(self.skipped)} topic(s) that cannot be republished: '
                + '; '.join(f'{t} ({why})' for t, why in self.skipped.items()))
        if not replay:
            raise InvalidValue('topics', 'none replayable',
                               f'at least one topic of {bag.path} whose type is installed')
        self.publishers_by_topic = {
            name: self.create_publisher(cls, name, _qos(bag, name))
            for name, (_, cls) in replay.items()}
        self._clock_period_ns = round(1e9 / clock_hz) if clock_hz > 0.0 else 0
        self._clock_pub = (self.create_publisher(ClockMsg, '/clock', 10)
                           if clock_hz > 0.0 else None)
        self._clock_msg = ClockMsg()
        self._next_clock = self.start_ns
        self.published = 0
        counts = ', '.join(f'{n} ({bag.topics[n].count})' for n in replay)
        self.get_logger().info(
            f'replaying {bag.path}: {counts}; {bag.duration:.3f} s at rate {rate:g}'
            + (f' from {start_offset:g} s' if start_offset else '')
            + (', looping' if loop else '') + (f', /clock at {clock_hz:g} Hz'
                                              if clock_hz else ''))

    def _ok(self) -> bool:
        return self.context.ok()

    def wait_for_subscribers(self) -> list[str]:
        """Wait (bounded) until each replayed topic has a subscriber; return those without."""
        deadline = time.monotonic() + self._wait
        while True:
            lonely = [n for n, p in self.publishers_by_topic.items()
                      if p.get_subscription_count() == 0]
            if not lonely or time.monotonic() >= deadline or not self._ok():
                return lonely
            time.sleep(0.02)

    def _publish_clock(self, bag_ns: int) -> None:
        assert self._clock_pub is not None
        self._clock_msg.clock = ns_to_stamp(max(0, bag_ns))
        self._clock_pub.publish(self._clock_msg)

    def _sleep_until(self, due_ns: int, wall0: int) -> bool:
        """Sleep until monotonic ``due_ns``, publishing /clock on the way; False on shutdown."""
        while self._ok():
            now = time.monotonic_ns()
            if now >= due_ns:
                return True
            step = due_ns - now
            if self._clock_pub is not None:
                bag_now = self.start_ns + round((now - wall0) * self.rate)
                if bag_now >= self._next_clock:
                    self._publish_clock(bag_now)
                    self._next_clock = bag_now + self._clock_period_ns
                step = min(step, round((self._next_clock - bag_now) / self.rate))
            time.sleep(max(0.0, min(step * 1e-9, MAX_SLEEP)))
        return False

    def play_once(self) -> bool:
        """Play the bag once from the start offset; return False if shut down meanwhile.

        Raises:
            BagFormatError: the bag turns out corrupt while reading.
        """
        wall0 = time.monotonic_ns()
        self._next_clock = self.start_ns
        if self._clock_pub is not None:
            self._publish_clock(self.start_ns)
            self._next_clock = self.start_ns + self._clock_period_ns
        publishers = self.publishers_by_topic
        for topic, _, log_time, data in time_ordered(self.bag.raw_messages(list(publishers))):
            if log_time < self.start_ns:
                continue
            due = wall0 + round((log_time - self.start_ns) / self.rate)
            if not self._sleep_until(due, wall0):
                return False
            publishers[topic].publish(data)
            self.published += 1
        return self._ok()

    def play(self) -> bool:
        """Wait for subscribers if asked, then play once or, with ``loop``, until shut down.

        Returns:
            True when the bag was played to its end (never with ``loop``).

        Raises:
            BagFormatError: the bag turns out corrupt while reading.
        """
        if self._wait > 0.0:
            lonely = self.wait_for_subscribers()
            if lonely:
                self.get_logger().warning(
                    f'no subscriber after {self._wait:g} s on: {", ".join(lonely)}; '
                    f'playing anyway')
        start = time.monotonic()
        while True:
            if not self.play_once():
                return False
            if not self.loop:
                self.get_logger().info(
                    f'done: {self.published} message(s) in {time.monotonic() - start:.2f} s')
                return True


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``replay``."""
    parser = OneLineParser(prog=NODE_NAME, description=(
        'Play a rosbag2 MCAP bag (directory or .mcap) with its recorded timing, republishing '
        'the stored CDR. ROS arguments go after --ros-args.'))
    parser.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    parser.add_argument('--rate', type=float, default=1.0, metavar='F',
                        help='playback speed factor (default 1)')
    parser.add_argument('--loop', action='store_true', help='start again at the end')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                        help='replay only these topics (default: all)')
    parser.add_argument('--clock', type=float, nargs='?', const=DEFAULT_CLOCK_HZ, default=0.0,
                        metavar='HZ', help=f'publish /clock (rosgraph_msgs/Clock) with the bag '
                        f'time at HZ (default {DEFAULT_CLOCK_HZ:g} Hz), for use_sim_time')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds for a subscriber on every replayed topic '
                        'before starting (default: start at once)')
    return parser


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def main(args: list[str] | None = None) -> int:
    """Run ``replay``; return the process exit code."""
    argv = sys.argv if args is None else args
    options = build_parser().parse_args(remove_ros_args(argv)[1:])
    try:
        bag = open_bag(options.bag)
    except BagFormatError as err:
        print(f'{NODE_NAME}: error: {_first_line(err)}', file=sys.stderr)
        return 1
    try:
        rclpy.init(args=argv)
    except RuntimeError as err:  # rclpy's RCLError: malformed --ros-args
        print(f'{NODE_NAME}: error: {_first_line(err)}', file=sys.stderr)
        bag.close()
        return 2
    node = None
    code = 0
    try:
        node = ReplayNode(bag, rate=options.rate, loop=options.loop,
                          start_offset=options.start_offset, topics=options.topics,
                          clock_hz=options.clock,
                          wait_for_subscribers=options.wait_for_subscribers)
        node.play()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagFormatError as err:
        print(f'{NODE_NAME}: error: {_first_line(err)}', file=sys.stderr)
        code = 1
    except NullspaceCollisionError as err:
        print(f'{NODE_NAME}: error: {_first_line(err)}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        bag.close()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
