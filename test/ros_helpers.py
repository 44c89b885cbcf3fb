# SPDX-License-Identifier: BSD-3-Clause
"""Helpers of the DDS integration tests: a leased ROS domain per module, node processes, a probe.

The conftest fixtures ``ros_domain`` and ``ros_context`` are per test; the reliability tests
run one ``detector`` process per module (start-up and discovery cost seconds on a shared
machine) and reset it between cases, so they need a domain held for the whole module:
:func:`leased_domain`. Nothing here mocks rclpy: the probe is a real node on a private
Context, spun by an executor in a thread of its own, talking to real processes over DDS on
loopback.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

from nullspace_collision.nodes.conversions import joint_state, stamp_to_ns
from nullspace_collision.nodes.spinning import BackgroundSpinner
from nullspace_collision.supervisor import Child, DomainLease
from nullspace_collision.supervisor import ros_environment as ros_env

ARM = tuple(f'joint{i}' for i in range(1, 7))
DETECTOR_MODULE = 'nullspace_collision.nodes.detector_node'
MOCK_MODULE = 'nullspace_collision.nodes.mock_xarm_node'
#: Discovery on a loaded two-core machine can take several seconds.
DISCOVERY_TIMEOUT = 30.0
ANSWER_TIMEOUT = 10.0
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
#: A posture away from singularities (projector gain about 1.5 for the paper's direction).
Q0 = np.array([0.3, -0.4, -0.9, 0.1, 1.2, 0.2])
#: First stamp of the test streams [ns] (2023-11-14T22:13:20Z).
STAMP0 = 1_700_000_000_000_000_000


def leased_domain() -> Iterator[int]:
    """Yield a ROS_DOMAIN_ID held for as long as the generator runs (for module fixtures)."""
    lease = DomainLease()
    try:
        yield lease.domain_id
    finally:
        lease.release()


def module_command(module: str, *params: str, params_file: Path | None = None,
                   ros_args: Sequence[str] = ()) -> list[str]:
    """Return the command line of a node module with ``-p`` parameters."""
    cmd = [sys.executable, '-m', module, '--ros-args']
    if params_file is not None:
        cmd += ['--params-file', str(params_file)]
    for p in params:
        cmd += ['-p', p]
    return cmd + list(ros_args)


def detector_command(*params: str, params_file: Path | None = None) -> list[str]:
    """Return the command line of the detector node with ``-p`` parameters."""
    return module_command(DETECTOR_MODULE, *params, params_file=params_file)


def values(status: Any) -> dict[str, str]:
    """Return a DiagnosticStatus's key/values."""
    return {kv.key: kv.value for kv in status.values}


@dataclass
class Probe:
    """The test's side of a detector: a JointState publisher and every output, recorded.

    A SingleThreadedExecutor spins the probe in a thread of its own, so messages are taken
    while the test publishes or waits; lists are only appended to.

    Args:
        context: an initialised private Context.
        detector: the detector's fully qualified name.
        topic: the joint_states topic the probe publishes on.
        publisher: whether to create the joint_states publisher (else subscribe to it).
        published: how many messages :meth:`publish` and :meth:`send` sent.
    """

    context: Context
    detector: str = '/detector'
    topic: str = 'joint_states'
    publisher: bool = True
    collision: list[bool] = field(default_factory=list)
    norm: list[float] = field(default_factory=list)
    tau_n: list[JointState] = field(default_factory=list)
    tau_ext: list[JointState] = field(default_factory=list)
    diagnostics: list[Any] = field(default_factory=list)
    inputs: list[JointState] = field(default_factory=list)
    published: int = 0

    def __post_init__(self) -> None:
        self.node = rclpy.create_node('probe', context=self.context)
        reliable = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
        n, d = self.node, self.detector
        self.pub = n.create_publisher(JointState, self.topic, reliable) if self.publisher else None
        self.subs = [
            n.create_subscription(Bool, f'{d}/collision',
                                  lambda m: self.collision.append(m.data), reliable),
            n.create_subscription(Float64, f'{d}/null_space_torque_norm',
                                  lambda m: self.norm.append(m.data), reliable),
            n.create_subscription(JointState, f'{d}/null_space_torque', self.tau_n.append,
                                  reliable),
            n.create_subscription(JointState, f'{d}/external_torque', self.tau_ext.append,
                                  reliable),
            n.create_subscription(DiagnosticArray, '/diagnostics',
                                  lambda m: self.diagnostics.extend(
                                      s for s in m.status if d.strip('/') in s.name), reliable),
        ]
        if not self.publisher:
            self.subs.append(n.create_subscription(JointState, self.topic, self.inputs.append,
                                                   reliable))
        self.spinner = BackgroundSpinner(self.node)

    def close(self) -> None:
        """Stop the executor thread and destroy the probe node."""
        self.spinner.stop()
        self.node.destroy_node()

    # -- waiting ---------------------------------------------------------------------------
    def wait_until(self, done: Callable[[], bool], what: str,
                   timeout: float = ANSWER_TIMEOUT) -> None:
        """Wait until ``done()`` or fail after ``timeout`` seconds, saying what was awaited."""
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                recent = [(s.level, s.message) for s in self.diagnostics[-3:]]
                raise AssertionError(f'timed out after {timeout:g} s waiting for {what}; last '
                                     f'diagnostics: {recent}')
            time.sleep(0.005)

    def connect(self, timeout: float = DISCOVERY_TIMEOUT) -> None:
        """Wait for discovery of the detector, both ways.

        The probe's view (publisher and subscription counts) can be ahead of the detector's;
        a first /diagnostics message (1 Hz) shows the detector's writers reach the probe too.
        """
        start = len(self.diagnostics)
        self.wait_until(lambda: (self.pub is None or self.pub.get_subscription_count() > 0)
                        and all(s.get_publisher_count() > 0 for s in self.subs)
                        and len(self.diagnostics) > start, 'discovery of the detector', timeout)

    def last_level(self) -> int | None:
        """Return the level of the last diagnostic, or None before the first."""
        return self.diagnostics[-1].level if self.diagnostics else None

    def wait_diagnostic(self, level: int, text: str = '', *, since: int = 0,
                        timeout: float = ANSWER_TIMEOUT) -> Any:
        """Wait for a diagnostic at ``level`` whose message contains ``text``; return it."""
        def found() -> Any:
            return next((s for s in self.diagnostics[since:]
                         if s.level == level and text in s.message), None)

        self.wait_until(lambda: found() is not None,
                        f'a diagnostic of level {int.from_bytes(level, "big")} about {text!r}',
                        timeout)
        return found()

    def wait_level(self, level: int, timeout: float = ANSWER_TIMEOUT) -> Any:
        """Wait until the last diagnostic has ``level``; return it."""
        self.wait_until(lambda: self.last_level() == level,
                        f'the last diagnostic at level {int.from_bytes(level, "big")}', timeout)
        return self.diagnostics[-1]

    # -- input -----------------------------------------------------------------------------
    def send(self, msgs: Sequence[JointState], *, expect: Sequence[int] | None = None,
             period: float = 0.002, timeout: float = ANSWER_TIMEOUT) -> list[JointState]:
        """Publish ``msgs`` (``period`` apart) and wait for the tau_n of each; return those.

        Args:
            msgs: messages with a stamp of their own each.
            expect: the stamps [ns] that must be answered (default: every message's).
            period: pause after each message [s].
            timeout: how long to wait for the answers [s] (a message lost on the best-effort
                input is sent again, twice at most).

        Returns:
            The tau_n messages of the ``expect`` stamps, in that order.
        """
        assert self.pub is not None
        wanted = [stamp_to_ns(m.header.stamp) for m in msgs] if expect is None else list(expect)
        first = len(self.tau_n)
        self.publish(msgs, period)
        for attempt in range(3):
            try:
                self.wait_until(lambda: self._answered(first, wanted),
                                f'the outputs of {len(wanted)} messages', timeout)
                break
            except AssertionError:
                if attempt == 2:
                    raise
                got = {stamp_to_ns(m.header.stamp) for m in self.tau_n[first:]}
                self.publish([m for m in msgs if stamp_to_ns(m.header.stamp) in wanted
                              and stamp_to_ns(m.header.stamp) not in got], period)
        by_stamp = {stamp_to_ns(m.header.stamp): m for m in self.tau_n[first:]}
        return [by_stamp[s] for s in wanted]

    def _answered(self, first: int, wanted: Sequence[int]) -> bool:
        got = {stamp_to_ns(m.header.stamp) for m in self.tau_n[first:]}
        return all(s in got for s in wanted)

    def publish(self, msgs: Sequence[JointState], period: float = 0.002) -> None:
        """Publish ``msgs`` ``period`` apart without waiting for answers (counted)."""
        assert self.pub is not None
        for msg in msgs:
            self.pub.publish(msg)
            self.published += 1
            if period:
                time.sleep(period)

    # -- services and parameters -----------------------------------------------------------
    def call(self, srv_type: Any, name: str, request: Any,
             timeout: float = ANSWER_TIMEOUT) -> Any:
        """Call a service and return the response (clients are kept for the next call)."""
        clients = self.__dict__.setdefault('_clients', {})
        client = clients.get(name)
        if client is None:
            client = clients[name] = self.node.create_client(srv_type, name)
        self.wait_until(client.service_is_ready, f'service {name}', DISCOVERY_TIMEOUT)
        future = client.call_async(request)
        self.wait_until(future.done, f'the response of {name}', timeout)
        return future.result()

    def forget_clients(self) -> None:
        """Destroy the kept service clients (after the server restarted, say)."""
        for client in self.__dict__.pop('_clients', {}).values():
            self.node.destroy_client(client)

    def reset(self) -> Any:
        """Call the detector's ~/reset service; return the response."""
        return self.call(Trigger, f'{self.detector}/reset', Trigger.Request())

    def set_parameters(self, **changes: Any) -> list[Any]:
        """Set detector parameters one request each; return the SetParametersResults."""
        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg()
                              for k, v in changes.items()]
        return list(self.call(SetParameters, f'{self.detector}/set_parameters',
                              request).results)

    def set_parameter_msg(self, msg: ParameterMsg) -> Any:
        """Send one raw rcl_interfaces/Parameter; return the SetParametersResult."""
        request = SetParameters.Request(parameters=[msg])
        [result] = self.call(SetParameters, f'{self.detector}/set_parameters', request).results
        return result

    def get_parameter(self, name: str) -> Any:
        """Return a detector parameter's value."""
        response = self.call(GetParameters, f'{self.detector}/get_parameters',
                             GetParameters.Request(names=[name]))
        msg = ParameterMsg(name=name, value=response.values[0])
        return Parameter.from_parameter_msg(msg).value


def open_context(domain: int) -> Context:
    """Return an initialised private Context on ``domain``."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    return context


def leased_context() -> Iterator[Context]:
    """Yield a private Context on a leased domain, shut down at the end (for module fixtures)."""
    for domain in leased_domain():
        context = open_context(domain)
        try:
            yield context
        finally:
            context.try_shutdown()


class StampClock:
    """Increasing test stamps [ns]: ``period`` apart, never reused within a module."""

    def __init__(self, start: int = STAMP0, period: int = 2_000_000) -> None:
        self._next = start
        self.period = period

    def take(self, count: int) -> list[int]:
        """Return the next ``count`` stamps."""
        out = [self._next + k * self.period for k in range(count)]
        self._next += count * self.period
        return out


def arm_message(names: Sequence[str], q: np.ndarray, dq: np.ndarray | None,
                effort: np.ndarray | None, stamp: int, extra: float = 0.5,
                frame_id: str = 'base') -> JointState:
    """Return a JointState listing ``names``; arm joints take ``q``/``dq``/``effort``.

    Names that are not arm joints get ``extra`` in every field; ``None`` leaves a field empty.
    """
    index = {name: i for i, name in enumerate(ARM)}

    def pick(vals: np.ndarray | None) -> list[float] | None:
        if vals is None:
            return None
        return [float(vals[index[n]]) if n in index else extra for n in names]

    return joint_state(names, stamp=stamp, position=pick(q), velocity=pick(dq),
                       effort=pick(effort), frame_id=frame_id)


class DetectorSession:
    """One ``detector`` process on a leased domain with a connected probe (module fixtures).

    Args:
        params: ``name:=value`` parameters of the detector.
        logs: directory for the process output.
        params_file: a ``--params-file`` for the detector.

    Raises:
        AssertionError: the detector did not come up (with its output).
    """

    def __init__(self, params: Sequence[str], logs: Path, params_file: Path | None = None
                 ) -> None:
        self._lease = DomainLease()
        self.domain = self._lease.domain_id
        self.env = ros_env(self.domain)
        self.context = open_context(self.domain)
        self.process = Child('detector', detector_command(*params, params_file=params_file),
                             self.env, logs / 'detector.log')
        self.probe = Probe(self.context)
        self.stamps = StampClock()
        try:
            self.probe.connect()
        except AssertionError:
            self.close()
            raise AssertionError(f'detector did not come up:\n{self.process.output()}') from None

    def close(self) -> None:
        """Stop everything and give the domain back."""
        try:
            self.probe.close()
            self.process.stop()
        finally:
            self.context.try_shutdown()
            self._lease.release()
