# SPDX-License-Identifier: BSD-3-Clause
"""Bad input to a running ``detector``: it keeps running, says what is wrong, and recovers.

One detector process serves the whole module (its own ROS domain, DDS on loopback); each case
publishes its bad messages over DDS, checks the node's answer (diagnostic level and text, the
fail-safe collision, what is and is not processed), and then checks that the node still
detects a real collision: after ``~/reset``, a good stream with and without a collision torque
gives the core pipeline's numbers to 1e-9 and the right decisions.

The detector runs with torque efforts (``effort_unit: torque``), so a collision torque is
simply added to the effort, and with friction compensation on, so velocities matter.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
import time

import numpy as np
import pytest
from ros_helpers import (
    ARM,
    ERROR,
    OK,
    Q0,
    WARN,
    DetectorSession,
    arm_message,
    values,
)
from sensor_msgs.msg import JointState

from nullspace_collision.config import DetectorConfig, build_pipeline
from nullspace_collision.core.compensation import VelocityEstimator
from nullspace_collision.core.detector import DetectionPipeline
from nullspace_collision.nodes.conversions import InputBounds, stamp_to_ns
from nullspace_collision.nodes.detector_node import input_bounds

K_TAU = [10.0, 10.0, 6.4, 6.4, 6.4, 4.0]
SETTINGS = {
    'threshold': 3.0,
    'stale_timeout': 60.0,
    'min_rate': 0.0,
    'friction_compensation': True,
    'torque_constants': K_TAU,
    'friction_s': [0.3] * 6,
    'friction_alpha': [20.0] * 6,
}
#: Names as a driver with a gripper might send them: shuffled, with an extra joint.
SENT = ('joint3', 'gripper', 'joint1', 'joint6', 'joint2', 'joint5', 'joint4')
#: A collision torque [N·m] whose null-space part is well above the threshold at Q0.
HIT = np.array([0.0, 8.0, -6.0, 0.0, 3.0, 0.0])
#: A posture at an elbow singularity of the xArm 6 (smallest singular value of J ~1e-6).
Q_SINGULAR = np.array([-0.55283, -0.343504, -2.589446, -2.107529, -0.323474, 1.57762])


def _param(name: str, value: object) -> str:
    text = str(value).lower() if isinstance(value, bool) else str(value).replace(' ', '')
    return f'{name}:={text}'


PARAMS = tuple(_param(k, v) for k, v in SETTINGS.items())


@pytest.fixture(scope='module')
def session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DetectorSession]:
    """Return the module's detector process and its connected probe."""
    s = DetectorSession(PARAMS, tmp_path_factory.mktemp('bad_input'))
    try:
        yield s
    finally:
        s.close()


@pytest.fixture(scope='module')
def core() -> DetectionPipeline:
    """Return the core pipeline with the detector's configuration (for expected numbers)."""
    return build_pipeline(DetectorConfig.from_mapping(SETTINGS))


@dataclass
class Stream:
    """A stream of samples and the messages that carry them."""

    q: np.ndarray
    dq: np.ndarray
    effort: np.ndarray
    stamps: list[int]
    msgs: list[JointState]


def make_stream(session: DetectorSession, core: DetectionPipeline, count: int, *,
                q0: np.ndarray = Q0, hit: np.ndarray | None = None, seed: int = 0,
                noise: float = 0.2, names: Sequence[str] = SENT, velocity: bool = True,
                stamps: list[int] | None = None, amplitude: float = 0.02) -> Stream:
    """Return ``count`` samples about ``q0``: efforts that give ``tau_ext = hit + noise``.

    Joints swing by ``amplitude`` [rad] at 1 Hz (phases differ), 10 ms apart in the motion.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(count)[:, None] * 0.01
    q = q0 + amplitude * np.sin(2.0 * np.pi * t + np.arange(6))
    dq = 0.4 * np.cos(2.0 * np.pi * t + np.arange(6))
    tau_ext = rng.normal(0.0, noise, (count, 6)) + (0.0 if hit is None else hit)
    estimator = core.estimator
    effort = core.model.gravity(q) + estimator.friction_torque(dq) + tau_ext
    stamps = session.stamps.take(count) if stamps is None else stamps
    msgs = [arm_message(names, q[k], dq[k] if velocity else None, effort[k], stamps[k])
            for k in range(count)]
    return Stream(q, dq, effort, stamps, msgs)


def expected_tau_n(core: DetectionPipeline, stream: Stream,
                   dq: np.ndarray | None = None) -> np.ndarray:
    """Return the core's tau_n for the stream's samples (model joint order)."""
    return core.torques(stream.q, stream.dq if dq is None else dq, stream.effort).tau_n


def check_outputs(outputs: Sequence[JointState], expected: np.ndarray) -> None:
    """The detector's tau_n messages equal the core's, in joint order, to 1e-9."""
    assert all(list(m.name) == list(ARM) for m in outputs)
    np.testing.assert_allclose([list(m.effort) for m in outputs], expected, atol=1e-9)


def last_values(session: DetectorSession) -> dict[str, str]:
    """Return the key/values of the detector's last diagnostic."""
    return values(session.probe.diagnostics[-1])


def assert_detects(session: DetectorSession, core: DetectionPipeline) -> None:
    """After reset, quiet samples are quiet, a collision is flagged, and both match the core."""
    probe = session.probe
    assert session.process.alive, session.process.output()
    assert probe.reset().success
    quiet = make_stream(session, core, 5, seed=1)
    check_outputs(probe.send(quiet.msgs), expected_tau_n(core, quiet))
    probe.wait_until(lambda: probe.collision[-1] is False, 'no collision on quiet samples')
    hit = make_stream(session, core, 3, hit=HIT, seed=2)
    expected = expected_tau_n(core, hit)
    assert np.all(np.linalg.norm(expected, axis=-1) > SETTINGS['threshold'])  # a real one
    check_outputs(probe.send(hit.msgs), expected)
    probe.wait_until(lambda: probe.collision[-1] is True, 'the collision flagged')
    quiet = make_stream(session, core, 3, seed=3)
    check_outputs(probe.send(quiet.msgs), expected_tau_n(core, quiet))
    probe.wait_until(lambda: probe.collision[-1] is False, 'the collision cleared')
    probe.wait_level(OK)
    assert session.process.alive


def expect_invalid(session: DetectorSession, msgs: Sequence[JointState], text: str) -> None:
    """The messages are refused: ERROR naming ``text``, fail-safe collision, no numbers."""
    probe = session.probe
    tau_before, flags_before = len(probe.tau_n), len(probe.collision)
    diag_before = len(probe.diagnostics)
    status = None
    for _ in range(3):  # best-effort input: a message may be lost on the way
        probe.publish(msgs)
        try:
            status = probe.wait_diagnostic(ERROR, text, since=diag_before, timeout=3.0)
            break
        except AssertionError:
            continue
    assert status is not None, f'no ERROR diagnostic about {text!r}'
    assert status.message.startswith('invalid input: joint_states.'), status.message
    probe.wait_until(lambda: len(probe.collision) > flags_before, 'the fail-safe collision')
    assert all(probe.collision[flags_before:])
    assert len(probe.tau_n) == tau_before  # nothing processed
    assert session.process.alive


# -- invalid messages ----------------------------------------------------------------------
def _without(names: Sequence[str], drop: str) -> tuple[str, ...]:
    return tuple(n for n in names if n != drop)


def _edit(field: str, change: Callable[[list[float]], list[float]]
          ) -> Callable[[JointState], None]:
    def apply(msg: JointState) -> None:
        setattr(msg, field, change(list(getattr(msg, field))))

    return apply


def _set_arm(field: str, joint: str, value: float) -> Callable[[JointState], None]:
    def apply(msg: JointState) -> None:
        items = list(getattr(msg, field))
        items[list(msg.name).index(joint)] = value
        setattr(msg, field, items)

    return apply


def _names(names: Sequence[str]) -> Callable[[JointState], None]:
    def apply(msg: JointState) -> None:
        msg.name = list(names)

    return apply


def _degrees(msg: JointState) -> None:
    msg.position = [float(np.degrees(v)) for v in msg.position]


def _empty(msg: JointState) -> None:
    msg.name, msg.position, msg.velocity, msg.effort = [], [], [], []


INVALID: dict[str, tuple[Callable[[JointState], None], str]] = {
    'missing joint': (_names(('joint3', 'gripper', 'joint1', 'joint6', 'joint2', 'joint5',
                              'joint9')), 'missing joint4'),
    'foreign names': (_names([f'arm_{n}' for n in SENT]), 'missing joint1'),
    'empty message': (_empty, 'missing joint1'),
    'arm joint twice': (_names(('joint3', 'joint2', 'joint1', 'joint6', 'joint2', 'joint5',
                                'joint4')), "'joint2' appears twice"),
    'effort too short': (_edit('effort', lambda v: v[:-1]), 'joint_states.effort: expected'),
    'position too long': (_edit('position', lambda v: [*v, 0.0]),
                          'joint_states.position: expected'),
    'velocity too short': (_edit('velocity', lambda v: v[:3]),
                           'joint_states.velocity: expected'),
    'empty effort': (_edit('effort', lambda v: []), 'joint_states.effort: empty'),
    'empty position': (_edit('position', lambda v: []), 'joint_states.position: empty'),
    'NaN position': (_set_arm('position', 'joint2', float('nan')),
                     'joint_states.position: nan at joint2'),
    'inf effort': (_set_arm('effort', 'joint5', float('inf')),
                   'joint_states.effort: inf at joint5'),
    '-inf velocity': (_set_arm('velocity', 'joint6', float('-inf')),
                      'joint_states.velocity: -inf at joint6'),
    '1e9 effort': (_set_arm('effort', 'joint2', 1e9), 'joint_states.effort: 1e+09 at joint2'),
    '1e9 position': (_set_arm('position', 'joint1', 1e9), 'joint_states.position: 1e+09'),
    '1e9 velocity': (_set_arm('velocity', 'joint4', -1e9),
                     'joint_states.velocity: -1e+09 at joint4'),
    'degrees for radians': (_degrees, 'plausible position'),
}


@pytest.mark.parametrize('case', list(INVALID))
def test_invalid_message(session: DetectorSession, core: DetectionPipeline, case: str) -> None:
    """A malformed, non-finite or implausible message: ERROR naming it, fail-safe, recovery."""
    change, text = INVALID[case]
    msg = make_stream(session, core, 1).msgs[0]
    change(msg)
    expect_invalid(session, [msg], text)
    assert_detects(session, core)


def test_implausible_values_name_the_bound(session: DetectorSession,
                                           core: DetectionPipeline) -> None:
    """An effort beyond the plausibility bound names the bound; one just inside is processed."""
    bound = input_bounds(core).effort_max
    inside = make_stream(session, core, 1)
    index = SENT.index('joint2')
    inside.msgs[0].effort[index] = 0.99 * bound[1]
    inside.effort[0, 1] = 0.99 * bound[1]
    check_outputs(session.probe.send(inside.msgs), expected_tau_n(core, inside))
    beyond = make_stream(session, core, 1)
    beyond.msgs[0].effort[index] = -1.01 * bound[1]
    expect_invalid(session, beyond.msgs, f'|torque| <= {bound[1]:.4g} N·m')
    assert_detects(session, core)


def test_bad_messages_inside_a_good_stream(session: DetectorSession,
                                           core: DetectionPipeline) -> None:
    """Every other message NaN: the good ones are processed exactly, the bad ones answered."""
    probe = session.probe
    stream = make_stream(session, core, 21, seed=4)  # good, bad, ..., bad, good
    for msg in stream.msgs[1::2]:
        msg.effort[0] = float('nan')
    flags = len(probe.collision)
    outputs = probe.send(stream.msgs, expect=stream.stamps[::2])
    check_outputs(outputs, expected_tau_n(core, stream)[::2])
    probe.wait_until(lambda: len(probe.collision) >= flags + 21, 'an answer to every message')
    assert sum(probe.collision[flags:]) >= 10  # a fail-safe true for each NaN message
    probe.wait_level(OK)  # the last message was good
    assert int(last_values(session)['messages invalid']) >= 10
    assert_detects(session, core)


# -- valid but unusual messages ------------------------------------------------------------
def _extra_nan(msg: JointState) -> None:
    msg.name = [*msg.name, 'finger']
    msg.position = [*msg.position, float('nan')]
    msg.velocity = [*msg.velocity, float('inf')]
    msg.effort = [*msg.effort, 1e12]


def _extra_twice(msg: JointState) -> None:
    msg.name = [*msg.name, 'gripper']
    for field in ('position', 'velocity', 'effort'):
        setattr(msg, field, [*getattr(msg, field), 0.0])


UNUSUAL: dict[str, Callable[[JointState], None]] = {
    'extra joints with garbage': _extra_nan,
    'extra joint twice': _extra_twice,
    'arm order': _names(ARM + ('gripper',)),
    'reversed order': _names(('gripper', *ARM[::-1])),
}


@pytest.mark.parametrize('case', list(UNUSUAL))
def test_unusual_but_valid_message(session: DetectorSession, core: DetectionPipeline,
                                   case: str) -> None:
    """Extra joints (even with garbage values) and any order are matched by name, exactly."""
    stream = make_stream(session, core, 3, seed=5)
    if 'order' in case:
        # Rebuild with the new order so that values follow their names.
        names = (ARM + ('gripper',)) if case == 'arm order' else ('gripper', *ARM[::-1])
        stream = make_stream(session, core, 3, seed=5, names=names)
    else:
        for msg in stream.msgs:
            UNUSUAL[case](msg)
    check_outputs(session.probe.send(stream.msgs), expected_tau_n(core, stream))
    session.probe.wait_level(OK)
    assert_detects(session, core)


def test_missing_velocity_is_estimated(session: DetectorSession, core: DetectionPipeline
                                       ) -> None:
    """Without velocities the friction uses the causal finite-difference estimate, exactly."""
    probe = session.probe
    assert probe.reset().success  # also restarts the velocity estimate
    stream = make_stream(session, core, 12, seed=6, velocity=False)
    estimate = VelocityEstimator(6, 0.01).filter(np.array(stream.stamps), stream.q)
    expected = expected_tau_n(core, stream, dq=estimate)
    unused = expected_tau_n(core, stream, dq=np.zeros_like(stream.dq))
    assert np.abs(expected - unused).max() > 1e-3  # the velocity matters here
    check_outputs(probe.send(stream.msgs), expected)
    probe.wait_until(lambda: last_values(session)['velocity'] == 'estimated from positions',
                     'the diagnostics to name the velocity source')
    assert probe.last_level() == OK
    assert_detects(session, core)


# -- time stamps ---------------------------------------------------------------------------
def test_stamps_going_backwards(session: DetectorSession, core: DetectionPipeline) -> None:
    """A stamp that jumps back is processed and reported as a WARN saying by how much."""
    probe = session.probe
    first = make_stream(session, core, 4, seed=7)
    check_outputs(probe.send(first.msgs), expected_tau_n(core, first))
    since = len(probe.diagnostics)
    back = [s - 10_000_000_000 for s in session.stamps.take(4)]
    second = make_stream(session, core, 4, seed=8, stamps=back)
    check_outputs(probe.send(second.msgs), expected_tau_n(core, second))
    status = probe.wait_diagnostic(WARN, 'stamp went back by', since=since)
    assert 'processed' in status.message
    assert int(values(status)['stamps backwards']) >= 1
    assert_detects(session, core)


def test_repeated_stamps(session: DetectorSession, core: DetectionPipeline) -> None:
    """Repeated stamps are processed and reported as a WARN; the stream stays live."""
    probe = session.probe
    since, before = len(probe.diagnostics), len(probe.tau_n)
    stamp = session.stamps.take(1)[0]
    stream = make_stream(session, core, 5, seed=9, stamps=[stamp] * 5)
    probe.publish(stream.msgs)
    probe.wait_until(lambda: len(probe.tau_n) >= before + 5, 'five outputs')
    check_outputs(probe.tau_n[before:before + 5], expected_tau_n(core, stream))
    probe.wait_until(lambda: any(
        s.level == WARN and f'repeat stamp {stamp} ns' in s.message
        and int(values(s)['stamps repeated']) >= 4 for s in probe.diagnostics[since:]),
        'a WARN counting the four repeats')
    assert_detects(session, core)


def test_zero_stamps(session: DetectorSession, core: DetectionPipeline) -> None:
    """Unstamped messages (stamp 0) are processed and reported as a WARN."""
    probe = session.probe
    since, before = len(probe.diagnostics), len(probe.tau_n)
    stream = make_stream(session, core, 5, seed=10, stamps=[0] * 5)
    probe.publish(stream.msgs)
    probe.wait_until(lambda: len(probe.tau_n) >= before + 5, 'five outputs')
    check_outputs(probe.tau_n[before:before + 5], expected_tau_n(core, stream))
    assert all(stamp_to_ns(m.header.stamp) == 0 for m in probe.tau_n[before:before + 5])
    probe.wait_diagnostic(WARN, 'unstamped', since=since)
    assert_detects(session, core)


def test_frozen_driver_goes_stale(session: DetectorSession, core: DetectionPipeline) -> None:
    """Messages that keep repeating one stamp are not new: stale ERROR and fail-safe true."""
    probe = session.probe
    [ok] = probe.set_parameters(stale_timeout=0.3)
    assert ok.successful, ok.reason
    try:
        since = len(probe.diagnostics)
        stamp = session.stamps.take(1)[0]
        stream = make_stream(session, core, 100, seed=11, stamps=[stamp] * 100)
        probe.publish(stream.msgs, period=0.01)  # 1 s of one stamp at 100 Hz
        status = probe.wait_diagnostic(ERROR, 'a frozen driver', since=since)
        assert status.message.startswith('stale input')
        flags = len(probe.collision)
        probe.publish(stream.msgs[:10], period=0.01)
        probe.wait_until(lambda: len(probe.collision) >= flags + 10, 'more answers')
        assert all(probe.collision[flags:])  # the repeats are answered fail-safe
    finally:
        [ok] = probe.set_parameters(stale_timeout=60.0)
        assert ok.successful, ok.reason
    assert_detects(session, core)


# -- rates: bursts, gaps, a stream that stops ------------------------------------------------
def test_burst_at_10_khz(session: DetectorSession, core: DetectionPipeline) -> None:
    """A 10 kHz burst: every message is processed or counted lost (WARN); outputs stay exact."""
    probe = session.probe
    assert probe.reset().success
    assert probe.pub is not None
    start = last_values(session)
    since, before = len(probe.diagnostics), len(probe.tau_n)
    burst = make_stream(session, core, 2000, seed=12, noise=0.05)
    t0 = time.perf_counter()
    for k, msg in enumerate(burst.msgs):
        probe.pub.publish(msg)
        while time.perf_counter() < t0 + (k + 1) * 1e-4:
            pass
    rate = len(burst.msgs) / (time.perf_counter() - t0)
    follow = make_stream(session, core, 5, seed=13)  # reveals a lost tail as a gap
    sent = probe.published
    check_outputs(probe.send(follow.msgs), expected_tau_n(core, follow))
    total = len(burst.msgs) + probe.published - sent  # resent messages count too

    def accounted() -> int:
        now = last_values(session)
        got = int(now['messages received']) - int(start['messages received'])
        lost = (int(now['messages lost (sequence gaps)'])
                - int(start['messages lost (sequence gaps)']))
        return got + lost

    probe.wait_until(lambda: accounted() >= total, 'the diagnostics to count the burst')
    now = last_values(session)
    lost = int(now['messages lost (sequence gaps)']) - int(start['messages lost (sequence gaps)'])
    assert accounted() == total, (accounted(), total)
    print(f'burst: {len(burst.msgs)} messages at {rate:.0f} Hz, {lost} lost, '
          f'{total - lost} processed (with the follow-up)')
    if lost:
        status = probe.wait_diagnostic(WARN, 'messages lost', since=since)
        assert 'sequence numbers' in status.message
    index = {s: k for k, s in enumerate(burst.stamps)}
    got = [m for m in probe.tau_n[before:] if stamp_to_ns(m.header.stamp) in index]
    assert got, f'no output of the burst ({rate:.0f} Hz published, {lost} lost)'
    rows = [index[stamp_to_ns(m.header.stamp)] for m in got]
    check_outputs(got, expected_tau_n(core, burst)[rows])
    # Outputs of a backlog go out as a burst: none of them may be lost on the way.
    processed = len(burst.msgs) - lost
    probe.wait_until(lambda: len({stamp_to_ns(m.header.stamp) for m in probe.tau_n[before:]
                                  if stamp_to_ns(m.header.stamp) in index}) >= processed,
                     f'the outputs of all {processed} processed burst messages')
    assert_detects(session, core)


def test_gap_of_seconds(session: DetectorSession, core: DetectionPipeline) -> None:
    """A gap longer than stale_timeout: stale ERROR and fail-safe true, cleared by new data."""
    probe = session.probe
    [ok] = probe.set_parameters(stale_timeout=0.5)
    assert ok.successful, ok.reason
    try:
        before = make_stream(session, core, 5, seed=14)
        probe.send(before.msgs)
        since, flags = len(probe.diagnostics), len(probe.collision)
        status = probe.wait_diagnostic(ERROR, 'stale input', since=since)
        assert 'stale_timeout 0.5 s' in status.message
        probe.wait_until(lambda: len(probe.collision) > flags + 2, 'fail-safe collisions')
        assert all(probe.collision[flags:])
        time.sleep(1.0)  # a gap of seconds in all
        after = make_stream(session, core, 5, seed=15)
        check_outputs(probe.send(after.msgs), expected_tau_n(core, after))
        probe.wait_until(lambda: probe.collision[-1] is False, 'the decision back')
    finally:
        [ok] = probe.set_parameters(stale_timeout=60.0)
        assert ok.successful, ok.reason
    assert_detects(session, core)


def test_stopped_stream_without_fail_safe(session: DetectorSession,
                                          core: DetectionPipeline) -> None:
    """With fail_safe false a stopped stream is an ERROR but no collision is published."""
    probe = session.probe
    [ok, ok2] = probe.set_parameters(fail_safe=False, stale_timeout=0.3)
    assert ok.successful and ok2.successful
    try:
        probe.send(make_stream(session, core, 3, seed=16).msgs)
        since = len(probe.diagnostics)
        status = probe.wait_diagnostic(ERROR, 'stale input', since=since)
        flags = len(probe.collision)
        assert values(status)['fail_safe'] == 'false'
        sent = values(status)['fail-safe collisions sent']
        probe.wait_until(lambda: len(probe.diagnostics) > since + 2, 'two more diagnostics')
        assert len(probe.collision) == flags
        assert values(probe.diagnostics[-1])['fail-safe collisions sent'] == sent
    finally:
        results = probe.set_parameters(fail_safe=True, stale_timeout=60.0)
        assert all(r.successful for r in results)
    assert_detects(session, core)


def test_two_interleaved_publishers(session: DetectorSession, core: DetectionPipeline) -> None:
    """Two sources on joint_states: WARN that they interleave, no loss counted, exact numbers."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    probe = session.probe
    other = probe.node.create_publisher(
        JointState, 'joint_states', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    try:
        probe.wait_until(lambda: other.get_subscription_count() > 0, 'the second publisher')
        start = last_values(session)
        since, before = len(probe.diagnostics), len(probe.tau_n)
        stream = make_stream(session, core, 12, seed=20)
        for k, msg in enumerate(stream.msgs):
            (probe.pub if k % 2 else other).publish(msg)
            time.sleep(0.002)
        probe.wait_until(lambda: {stamp_to_ns(m.header.stamp) for m in probe.tau_n[before:]}
                         >= set(stream.stamps), 'every output')
        by_stamp = {stamp_to_ns(m.header.stamp): m for m in probe.tau_n[before:]}
        check_outputs([by_stamp[t] for t in stream.stamps], expected_tau_n(core, stream))
        status = probe.wait_diagnostic(WARN, 'of several publishers interleave', since=since)
        assert (values(status)['messages lost (sequence gaps)']
                == start['messages lost (sequence gaps)'])
    finally:
        probe.node.destroy_publisher(other)
    assert_detects(session, core)


# -- conditioning ----------------------------------------------------------------------------
def test_singularity_degrades_without_false_alarms(session: DetectorSession,
                                                   core: DetectionPipeline) -> None:
    """At and near a singularity: WARN degraded, threshold raised, no storm of false alarms."""
    probe = session.probe
    conditioning = core.projector.conditioning(core.model.jacobian(Q_SINGULAR))
    assert float(conditioning.sigma_min) < 1e-4  # really singular
    assert probe.reset().success
    since = len(probe.diagnostics)
    # Noise at the level the threshold is calibrated for: below it at every gain <= gain_limit.
    unguarded = build_pipeline(DetectorConfig.from_mapping({**SETTINGS, 'gain_limit': 1e6}))
    for seed, amplitude in ((17, 0.0005), (18, 0.02)):  # through the singularity, and near it
        flags = len(probe.collision)
        stream = make_stream(session, core, 40, q0=Q_SINGULAR, seed=seed, noise=0.1,
                             amplitude=amplitude)
        # Without the guard the same noise raises false alarms: the guard is what helps.
        storm = unguarded.process(stream.q, stream.dq, stream.effort).collision
        unguarded.reset()
        assert storm.sum() > 0
        check_outputs(probe.send(stream.msgs), expected_tau_n(core, stream))
        probe.wait_until(lambda n=flags + 40: len(probe.collision) >= n, 'every decision')
        assert not any(probe.collision[flags:])
    status = probe.wait_diagnostic(WARN, 'degraded: near a singularity', since=since)
    assert 'threshold raised to' in status.message
    assert 'only collisions above it are reported' in status.message
    assert values(status)['degraded'] == 'true'
    # A hard collision near the singularity is still reported above the raised threshold.
    q_near = Q_SINGULAR + 0.05
    trial = make_stream(session, core, 3, q0=q_near, hit=HIT * 4.0, seed=19, noise=0.0)
    batch = core.process(trial.q, trial.dq, trial.effort)
    assert np.all(batch.degraded) and np.all(batch.norm > batch.threshold)
    check_outputs(probe.send(trial.msgs), batch.tau_n)
    probe.wait_until(lambda: probe.collision[-1] is True, 'the hard collision')
    assert_detects(session, core)


def test_xarm6_plausibility_bounds() -> None:
    """The bounds are 4x the URDF limits: 200/128/80 N·m, 20 A, 12.6 rad/s, limits +-0.5 rad."""
    pipeline = build_pipeline(DetectorConfig.from_mapping(SETTINGS))
    bounds = input_bounds(pipeline)
    np.testing.assert_allclose(bounds.effort_max, [200.0, 200.0, 128.0, 128.0, 128.0, 80.0])
    np.testing.assert_allclose(bounds.velocity_max, 4.0 * 3.14)
    np.testing.assert_allclose(bounds.position_high - pipeline.model.upper, 0.5)
    current = build_pipeline(DetectorConfig.from_mapping({'effort_unit': 'current',
                                                          'torque_constants': K_TAU}))
    np.testing.assert_allclose(input_bounds(current).effort_max, 20.0)
    free = InputBounds.from_limits([-1.0], [np.inf], [0.0], [np.nan])
    assert free.position_high[0] == np.inf and free.velocity_max[0] == np.inf
    assert free.effort_max[0] == np.inf
