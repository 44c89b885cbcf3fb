# SPDX-License-Identifier: BSD-3-Clause
"""The ``mock_xarm`` node: the simulated xArm 6 streamed like the xarm_ros2 driver.

Publishes ``joint_states`` (sensor_msgs/JointState) as xarm_ros2's driver does with
``report_type: dev`` and currents reported (``set_report_tau_or_i(1)``): names ``joint1`` ..
``joint6``, ``position`` [rad], ``velocity`` [rad/s], ``effort`` = motor current [A],
``header.frame_id`` ``joint-state data``, reliable, depth 10. Beside it, the simulator's
ground truth, published after each ``joint_states`` message of the same sample:

- ``~/command_number`` (std_msgs/Int32): the motion command running (paper's No.1-6);
- ``~/ground_truth/collision`` (std_msgs/Bool): a collision force acts;
- ``~/ground_truth/manipulation_wrench`` and ``~/ground_truth/collision_wrench``
  (geometry_msgs/WrenchStamped, ``frame_id`` ``link_base``, the sample's stamp): the tool's
  force at the TCP and the collision forces about the contact point, base axes [N, N·m];
- ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) at 1 Hz: samples published, samples
  published late to catch up, the largest lag.

Timing. A steady timer ticks at ``rate_hz``; the simulated clock advances one sample per
tick, so ``header.stamp`` spacing is exactly ``1 / rate_hz``. When the timer falls behind (a
busy machine), the missed samples are published at once to catch up, never skipped and
never stretched in time; the log and the diagnostics say so.

Parameters (read-only):

``scenario`` (``paper_u_cycle``)
    a shipped scenario's name, or a YAML file.
``rate_hz`` (0: the scenario's own rate, 100 Hz for the shipped ones)
    sample and publish rate [Hz], in (0, 1000] with a whole-nanosecond period.
``seed`` (0)
    noise seed: the same seed gives the same samples.
``loop`` (true)
    start the scenario again at its end; false: publish its ``cycles`` and exit.
``noise`` (true)
    add the driver's noise and quantisation; false: exact signals.
``start_time`` (``now``)
    ``now``: sample 0 is stamped with the node clock's ``now()`` when the stream starts,
    sample k ``k / rate_hz`` later, so stamps follow the wall clock like the real driver's
    (and the timer); ``epoch``: the simulator's own stamps (2023-11-14T22:13:20Z + k /
    rate_hz), the same on every run, for reproducible recordings.
``wait_for_subscribers`` (0)
    hold sample 0 until ``joint_states`` has this many subscribers, and then
    :data:`DISCOVERY_SETTLE` longer, so that nobody misses the start of the scenario (0:
    start at once). The publisher counts a subscriber as soon as it has discovered the
    subscriber's reader; the subscriber's side matches the publisher's writer a moment
    later, and a volatile reader loses what was published in between. In a separate
    process on a busy 2-core machine that lost sample 0 about once in three full test runs,
    so the mock waits a little past the count. The diagnostics give the stamp of sample 0
    (``first stamp [ns]``), from which a subscriber can tell which sample it got first.

Every topic is relative, so ``-r __ns:=/xarm`` and remapping work. A bad parameter stops the
node before it publishes, with one line naming it and exit code 2.
"""

from __future__ import annotations

import array
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
import numpy as np
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Int32

from ..exceptions import InvalidValue
from ..sim import EPOCH_NS, SimSample, Simulator
from ..values import is_number
from .conversions import ns_to_stamp
from .overrides import parameter_overrides
from .startup import node_main

__all__ = ['NODE_NAME', 'MockSettings', 'MockXarmNode', 'main', 'read_mock_settings']

NODE_NAME = 'mock_xarm'

#: ``header.frame_id`` of xarm_ros2's joint_states.
JOINT_STATE_FRAME = 'joint-state data'
#: Frame of the ground-truth wrenches.
BASE_FRAME = 'link_base'
#: Queue depths: joint_states like the driver; ground truth deeper, it is for evaluation.
JOINT_STATES_DEPTH = 10
TRUTH_DEPTH = 100
#: Most samples published in one timer tick when catching up (one second at 1 kHz).
MAX_BURST = 1000
#: Extra wait after ``wait_for_subscribers`` is met, for the subscriber's side of DDS
#: discovery to match the writer before sample 0 goes out [s].
DISCOVERY_SETTLE = 0.25
#: ROS parameters every node has (accepted, not the mock's).
_STANDARD = frozenset({'use_sim_time', 'start_type_description_service'})


@dataclass(frozen=True)
class MockSettings:
    """The mock's validated parameters (see the module docstring).

    Attributes:
        scenario: scenario name or YAML path.
        rate_hz: sample rate [Hz]; 0 for the scenario's own.
        seed: noise seed.
        loop: repeat the scenario forever.
        noise: add the driver's noise.
        start_time: ``'now'`` or ``'epoch'``.
        wait_for_subscribers: subscribers of ``joint_states`` to wait for before sample 0.
    """

    scenario: str = 'paper_u_cycle'
    rate_hz: float = 0.0
    seed: int = 0
    loop: bool = True
    noise: bool = True
    start_time: str = 'now'
    wait_for_subscribers: int = 0

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> MockSettings:
        """Return the validated settings; missing names take their defaults.

        Args:
            values: parameter name to value (ROS types; an integer passes for a rate).

        Raises:
            InvalidValue: a value of the wrong type or out of its domain (names it).
        """
        defaults = cls()
        get = {name: values.get(name, getattr(defaults, name)) for name in PARAMETER_NAMES}
        scenario = get['scenario']
        if not isinstance(scenario, str) or not scenario.strip():
            raise InvalidValue('scenario', repr(scenario),
                               'a shipped scenario name (paper_u_cycle...) or a YAML file')
        rate = get['rate_hz']
        if not is_number(rate) or not (rate == 0.0 or 0.0 < rate <= 1000.0):
            raise InvalidValue('rate_hz', repr(rate),
                               'a rate in (0, 1000] Hz, or 0 for the scenario\'s own')
        seed = get['seed']
        if not is_number(seed, integer=True) or seed < 0:
            raise InvalidValue('seed', repr(seed), 'a non-negative integer')
        for name in ('loop', 'noise'):
            if not isinstance(get[name], bool):
                raise InvalidValue(name, repr(get[name]), 'true or false')
        start = get['start_time']
        if start not in ('now', 'epoch'):
            raise InvalidValue('start_time', repr(start), "'now' or 'epoch'")
        wait = get['wait_for_subscribers']
        if not is_number(wait, integer=True) or not 0 <= wait <= 1000:
            raise InvalidValue('wait_for_subscribers', repr(wait),
                               'an integer in [0, 1000]')
        return cls(scenario=scenario.strip(), rate_hz=float(rate), seed=int(seed),
                   loop=get['loop'], noise=get['noise'], start_time=start,
                   wait_for_subscribers=int(wait))

    def simulator(self) -> Simulator:
        """Return the simulator these settings describe.

        Raises:
            UnknownName, ConfigError, InvalidValue: unknown scenario, malformed scenario
                file, a rate the simulator refuses.
        """
        return Simulator(self.scenario, seed=self.seed,
                         rate_hz=self.rate_hz if self.rate_hz > 0.0 else None,
                         noise=self.noise)


PARAMETER_NAMES = ('scenario', 'rate_hz', 'seed', 'loop', 'noise', 'start_time',
                   'wait_for_subscribers')

_DESCRIPTIONS = {
    'scenario': 'shipped scenario name (config/scenarios) or a scenario YAML file',
    'rate_hz': 'sample and publish rate [Hz] (0: the scenario\'s own, 100 Hz for the shipped '
               'ones)',
    'seed': 'noise seed (same seed, same samples)',
    'loop': 'start the scenario again at its end (false: exit after its cycles)',
    'noise': 'add the driver\'s noise and quantisation (false: exact signals)',
    'start_time': "now: stamps from the node clock's now() at the start; epoch: the "
                  "simulator's fixed stamps (reproducible recordings)",
    'wait_for_subscribers': 'hold sample 0 until joint_states has this many subscribers',
}


def read_mock_settings(context: Context | None = None, node_name: str = NODE_NAME,
                       namespace: str | None = None) -> tuple[MockSettings, list[str]]:
    """Return the settings the ROS arguments of ``context`` give, and unknown names.

    A short-lived node of the same name collects the overrides (so that ``__node``
    remapping and per-node sections of a params file apply).

    Raises:
        InvalidValue: a bad parameter (names it and the value).
    """
    values = parameter_overrides(node_name, namespace, context)
    unknown = sorted(k for k in values if k not in PARAMETER_NAMES and k not in _STANDARD)
    return MockSettings.from_mapping(values), unknown


def _wrench(msg: WrenchStamped, values: np.ndarray) -> None:
    force, torque = msg.wrench.force, msg.wrench.torque
    force.x, force.y, force.z = (float(v) for v in values[:3])
    torque.x, torque.y, torque.z = (float(v) for v in values[3:])


class MockXarmNode(Node):
    """The ``mock_xarm`` node (see the module docstring).

    Args:
        settings: the validated parameters (declared, read-only, as the node's parameters).
        simulator: the simulator built from them.
        node_name: the node's name.
        **kwargs: passed to :class:`rclpy.node.Node` (``context``, ``namespace``...).
    """

    def __init__(self, settings: MockSettings, simulator: Simulator, *,
                 node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.settings = settings
        self.simulator = simulator
        for name in PARAMETER_NAMES:
            value = getattr(settings, name)
            descriptor = ParameterDescriptor(description=_DESCRIPTIONS[name], read_only=True)
            if name == 'wait_for_subscribers':
                descriptor.integer_range = [IntegerRange(from_value=0, to_value=1000, step=1)]
            self.declare_parameter(name, value, descriptor, ignore_override=True)

        self.rate_hz = simulator.rate_hz
        self.period_ns = simulator.period_ns
        names = list(simulator.joint_names)
        self._joint_state = JointState()
        self._joint_state.name = names
        self._joint_state.header.frame_id = JOINT_STATE_FRAME
        self._collision = Bool()
        self._command = Int32()
        self._manipulation_wrench = WrenchStamped()
        self._manipulation_wrench.header.frame_id = BASE_FRAME
        self._collision_wrench = WrenchStamped()
        self._collision_wrench.header.frame_id = BASE_FRAME

        self.pub_joint_states = self.create_publisher(JointState, 'joint_states',
                                                      JOINT_STATES_DEPTH)
        self._pub_command = self.create_publisher(Int32, '~/command_number', TRUTH_DEPTH)
        self._pub_collision = self.create_publisher(Bool, '~/ground_truth/collision',
                                                    TRUTH_DEPTH)
        self._pub_manipulation = self.create_publisher(
            WrenchStamped, '~/ground_truth/manipulation_wrench', TRUTH_DEPTH)
        self._pub_collision_wrench = self.create_publisher(
            WrenchStamped, '~/ground_truth/collision_wrench', TRUTH_DEPTH)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)

        self._stream: Iterator[SimSample] = simulator.stream(loop=settings.loop)
        self._next: SimSample | None = next(self._stream, None)  # computes the cycle now
        self.published = 0
        self.late = 0
        self.max_lag = 0.0
        self._late_since_diag = 0
        self.finished = self._next is None
        self._started_ns: int | None = None
        self._subscribed_ns: int | None = None
        self._stamp0 = 0
        self._sample: SimSample | None = None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(1.0 / self.rate_hz, self._on_tick, clock=steady)
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        sc = simulator.scenario
        self.get_logger().info(
            f'scenario {sc.name} at {self.rate_hz:g} Hz (cycle {sc.cycle_duration:.2f} s, '
            f'seed {settings.seed}, noise {"on" if settings.noise else "off"}, loop '
            f'{"on" if settings.loop else "off"}), stamps from {settings.start_time}; '
            f'publishing {self.pub_joint_states.topic_name} and ground truth under '
            f'{self.get_fully_qualified_name()}/')
        if settings.wait_for_subscribers:
            self.get_logger().info(
                f'waiting for {settings.wait_for_subscribers} subscriber(s) on '
                f'{self.pub_joint_states.topic_name} before sample 0')

    # -- the stream --------------------------------------------------------------------------
    def _start(self) -> None:
        self._started_ns = time.monotonic_ns()
        if self.settings.start_time == 'now':
            self._stamp0 = self.get_clock().now().nanoseconds
        else:
            self._stamp0 = EPOCH_NS

    def _subscribers_ready(self) -> bool:
        """Tell whether sample 0 may go out: enough subscribers, matched for a while."""
        wanted = self.settings.wait_for_subscribers
        if not wanted:
            return True
        if self.pub_joint_states.get_subscription_count() < wanted:
            self._subscribed_ns = None
            return False
        now = time.monotonic_ns()
        if self._subscribed_ns is None:
            self._subscribed_ns = now
        return now - self._subscribed_ns >= DISCOVERY_SETTLE * 1e9

    def _on_tick(self) -> None:
        if self.finished:
            return
        if self._started_ns is None:
            if not self._subscribers_ready():
                return
            self._start()
        assert self._started_ns is not None
        # Sample k is due at start + k periods; rounding tolerates half a period of timer
        # jitter either way, so only a real delay counts as falling behind.
        elapsed = time.monotonic_ns() - self._started_ns
        due = (elapsed + self.period_ns // 2) // self.period_ns + 1
        missing = int(due - self.published)
        if missing <= 0:
            return
        burst = min(missing, MAX_BURST)
        if missing > 1:
            lag = (missing - 1) / self.rate_hz
            self.late += missing - 1
            self._late_since_diag += missing - 1
            self.max_lag = max(self.max_lag, lag)
            self.get_logger().warning(
                f'timer fell {missing - 1} sample(s) behind ({lag * 1e3:.1f} ms); publishing '
                f'them now (stamps stay {1e3 / self.rate_hz:g} ms apart)',
                throttle_duration_sec=5.0)
        for _ in range(burst):
            if not self._publish_next():
                return

    def _publish_next(self) -> bool:
        sample = self._next
        if sample is None:
            self._finish()
            return False
        stamp = ns_to_stamp(sample.stamp_ns - EPOCH_NS + self._stamp0)
        js = self._joint_state
        js.header.stamp = stamp
        js.position = array.array('d', sample.q.tobytes())
        js.velocity = array.array('d', sample.dq.tobytes())
        js.effort = array.array('d', sample.effort.tobytes())
        self.pub_joint_states.publish(js)
        self._command.data = int(sample.command)
        self._pub_command.publish(self._command)
        self._collision.data = bool(sample.collision)
        self._pub_collision.publish(self._collision)
        self._manipulation_wrench.header.stamp = stamp
        _wrench(self._manipulation_wrench, sample.manipulation_wrench)
        self._pub_manipulation.publish(self._manipulation_wrench)
        self._collision_wrench.header.stamp = stamp
        _wrench(self._collision_wrench, sample.collision_wrench)
        self._pub_collision_wrench.publish(self._collision_wrench)
        self.published += 1
        self._sample = sample
        self._next = next(self._stream, None)
        if self._next is None:
            self._finish()
        return self._next is not None

    def _finish(self) -> None:
        if not self.finished:
            self.finished = True
            self.get_logger().info(
                f'scenario finished: {self.published} sample(s) published '
                f'({self.published / self.rate_hz:.2f} s), {self.late} late')

    # -- diagnostics -------------------------------------------------------------------------
    def diagnostic_status(self) -> DiagnosticStatus:
        """Return the mock's status: OK, or WARN when samples were late since the last one."""
        sample = self._sample
        if self._started_ns is None and not self.finished:
            level, message = DiagnosticStatus.OK, (
                f'waiting for {self.settings.wait_for_subscribers} subscriber(s) on '
                f'{self.pub_joint_states.topic_name}')
        elif self._late_since_diag:
            level, message = DiagnosticStatus.WARN, (
                f'timer fell behind: {self._late_since_diag} sample(s) published late to '
                f'catch up')
        elif self.finished:
            level, message = DiagnosticStatus.OK, 'scenario finished'
        else:
            level, message = DiagnosticStatus.OK, f'streaming at {self.rate_hz:g} Hz'
        values = {
            'scenario': self.simulator.scenario.name,
            'rate [Hz]': f'{self.rate_hz:g}',
            'samples published': str(self.published),
            'samples published late': str(self.late),
            'largest lag [ms]': f'{self.max_lag * 1e3:.1f}',
            'cycle': '' if sample is None else str(sample.cycle),
            'command': '' if sample is None else str(sample.command),
            'collision': '' if sample is None else str(sample.collision).lower(),
            'start_time': self.settings.start_time,
            'first stamp [ns]': '' if self._started_ns is None else str(self._stamp0),
            'seed': str(self.settings.seed),
        }
        return DiagnosticStatus(
            level=level, name=f'{self.get_fully_qualified_name()}: simulated xArm 6',
            message=message, hardware_id='mock_xarm6',
            values=[KeyValue(key=k, value=v) for k, v in values.items()])

    def _publish_diagnostics(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostic_status()]
        self._pub_diag.publish(msg)
        self._late_since_diag = 0


def main(args: list[str] | None = None) -> int:
    """Run the ``mock_xarm`` node; return the process exit code (2: bad parameters)."""
    def build() -> tuple[MockXarmNode, list[str]]:
        settings, unknown = read_mock_settings()
        return MockXarmNode(settings, settings.simulator()), unknown

    return node_main(NODE_NAME, args, build, lambda node: node.finished)


if __name__ == '__main__':
    sys.exit(main())
