# SPDX-License-Identifier: BSD-3-Clause
r"""The commanded motion: segments the position-controlled arm follows exactly.

A *program* is a tuple of segments run one after the other; each segment starts when the
previous one has reached its target (the paper's "the next pose command was executed once
the end effector reached the target pose"). Segment kinds:

- :class:`CartesianLine`: a straight TCP line at fixed orientation with a trapezoidal speed
  profile (xArm ``set_position``, linear motion);
- :class:`JointMove`: a synchronous joint-space move with a trapezoidal profile
  (``set_servo_angle``);
- :class:`JointSine`: one joint oscillating, :math:`q_i = c_i - A \cos(2\pi t / T)`, starting
  and ending at rest (friction identification);
- :class:`Dwell`: standing still (static postures, payload changes);
- :class:`TimedTrajectory`: a periodic joint trajectory sampled at a fixed rate (an
  excitation file, :mod:`.trajectory_file`), played as it is on its own time grid and
  between its samples by quintic Hermite interpolation of ``q`` from ``q, dq, ddq`` at both
  ends (so ``dq`` and ``ddq`` are the interpolant's derivatives, consistent with ``q``).

:func:`sample_program` turns a program into joint positions, velocities and accelerations on
a time grid. Cartesian lines are solved by inverse kinematics per sample, and the joint
velocity and acceleration follow from the exact differential kinematics
:math:`J \dot q = \dot x`, :math:`J \ddot q = \ddot x - \dot J \dot q`, so the true torque can
use RNEA without finite differences.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
import pinocchio as pin

from ..arrays import FloatArray
from ..core.model import RobotModel

__all__ = [
    'CartesianLine',
    'Dwell',
    'JointMove',
    'JointSine',
    'Payload',
    'Segment',
    'Trajectory',
    'TimedTrajectory',
    'TrapezoidProfile',
    'program_duration',
    'sample_program',
    'segment_start',
]



@dataclass(frozen=True)
class TrapezoidProfile:
    """A rest-to-rest trapezoidal (or triangular) profile over ``distance``, jerk-limited.

    With ``smoothing`` ``w > 0`` the trapezoid's position is averaged over a moving window of
    ``w`` seconds: the acceleration then ramps over ``w`` instead of jumping (jerk at most
    ``2 acceleration / w``; a trapezoidal acceleration, as the S-curves of robot controllers),
    with the same peak speed and acceleration, and the move lasts ``w`` longer. A step of the
    acceleration between two samples is a step of the motor torque no real drive makes: the
    controllers of arms limit jerk (the xArm's ``set_tcp_jerk`` and ``set_joint_jerk``).

    Attributes:
        distance: path length [m or rad] (``>= 0``).
        speed: cruise speed limit [m/s or rad/s] (``> 0``).
        acceleration: acceleration and deceleration [m/s² or rad/s²] (``> 0``).
        smoothing: the acceleration's ramp time ``w`` [s] (``0``: the plain trapezoid).
    """

    distance: float
    speed: float
    acceleration: float
    smoothing: float = 0.0

    @property
    def ramp_time(self) -> float:
        """Return the acceleration time [s] (shorter than ``speed/acceleration`` if triangular)."""
        full = self.speed / self.acceleration
        if self.acceleration * full * full >= self.distance:  # no cruise phase
            return math.sqrt(self.distance / self.acceleration)
        return full

    @property
    def peak_speed(self) -> float:
        """Return the highest speed reached [m/s or rad/s]."""
        return self.acceleration * self.ramp_time

    @property
    def duration(self) -> float:
        """Return the time from rest to rest [s]."""
        if self.distance == 0.0:
            return 0.0
        return self._trapezoid_duration() + self.smoothing

    def _trapezoid_duration(self) -> float:
        ramp = self.ramp_time
        cruise = (self.distance - self.acceleration * ramp * ramp) / self.peak_speed
        return 2.0 * ramp + max(cruise, 0.0)

    def _trapezoid(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray,
                                                  FloatArray]:
        """Return the plain trapezoid's integral of position, position, speed, acceleration."""
        a, ramp = self.acceleration, self.ramp_time
        total = self._trapezoid_duration() if self.distance > 0.0 else 0.0
        time = np.clip(t, 0.0, total)
        vmax = a * ramp
        area = np.empty_like(time)
        s = np.empty_like(time)
        v = np.empty_like(time)
        acc = np.zeros_like(time)
        up = time < ramp
        down = time > total - ramp
        cruise = ~(up | down)
        s_ramp, area_ramp = 0.5 * a * ramp**2, a * ramp**3 / 6.0
        s[up], v[up], acc[up] = 0.5 * a * time[up] ** 2, a * time[up], a
        area[up] = a * time[up] ** 3 / 6.0
        into = time[cruise] - ramp
        s[cruise], v[cruise] = s_ramp + vmax * into, vmax
        area[cruise] = area_ramp + s_ramp * into + 0.5 * vmax * into**2
        left = total - time[down]
        start = total - ramp  # where the deceleration begins
        area_start = area_ramp + s_ramp * (start - ramp) + 0.5 * vmax * (start - ramp) ** 2
        s[down], v[down], acc[down] = self.distance - 0.5 * a * left**2, a * left, -a
        area[down] = (area_start + self.distance * (time[down] - start)
                      - a * (ramp**3 - left**3) / 6.0)
        acc[time >= total] = 0.0
        after = np.maximum(np.asarray(t, dtype=float) - total, 0.0)  # at rest at the end
        return area + self.distance * after, s, v, acc

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return position, speed and acceleration along the path at times ``t`` [s].

        Times before 0 give the start at rest, after :attr:`duration` the end at rest.
        """
        time = np.asarray(t, dtype=float)
        area, s, v, acc = self._trapezoid(time)
        w = self.smoothing
        if w <= 0.0:
            return s, v, acc
        area_w, s_w, v_w, _ = self._trapezoid(time - w)
        return (area - area_w) / w, (s - s_w) / w, (v - v_w) / w


@dataclass(frozen=True)
class Payload:
    """A load hung on the flange (known to the identification; zero by default).

    Attributes:
        mass: payload mass [kg].
        com: its centre of mass in ``link_eef`` [m].
    """

    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class CartesianLine:
    """A straight TCP line at fixed orientation.

    Attributes:
        command: the command number (waypoint number of the target).
        start, end: TCP positions, base frame [m], (3,).
        rotation: the TCP orientation, base frame, (3, 3).
        profile: the speed profile along the line.
        q_start: the joint solution at ``start`` [rad] (seed for the per-sample IK).
        payload: the load on the flange during the segment.
    """

    command: int
    start: FloatArray
    end: FloatArray
    rotation: FloatArray
    profile: TrapezoidProfile
    q_start: FloatArray
    payload: Payload = Payload()

    @property
    def duration(self) -> float:
        """Return the segment's duration [s]."""
        return self.profile.duration


@dataclass(frozen=True)
class JointMove:
    """A synchronous joint move: every joint reaches its target at the same time.

    Attributes:
        command: the command number.
        q_start, q_end: postures [rad], (n,).
        profile: the profile of the largest joint displacement [rad].
        payload: the load on the flange during the segment.
    """

    command: int
    q_start: FloatArray
    q_end: FloatArray
    profile: TrapezoidProfile
    payload: Payload = Payload()

    @property
    def duration(self) -> float:
        """Return the segment's duration [s]."""
        return self.profile.duration


@dataclass(frozen=True)
class JointSine:
    """Joint ``joint`` oscillates as ``c - A cos(2 pi t / T)``; the others hold ``centre``.

    Attributes:
        command: the command number.
        centre: posture about which the joint oscillates [rad], (n,).
        joint: index of the oscillating joint.
        amplitude: ``A`` [rad].
        period: ``T`` [s].
        periods: number of full periods (starts and ends at ``c - A``, at rest).
        payload: the load on the flange during the segment.
    """

    command: int
    centre: FloatArray
    joint: int
    amplitude: float
    period: float
    periods: int
    payload: Payload = Payload()

    @property
    def duration(self) -> float:
        """Return the segment's duration [s]."""
        return self.period * self.periods

    @property
    def q_start(self) -> FloatArray:
        """Return the posture at the start and the end (``c - A`` on the joint) [rad]."""
        q = self.centre.copy()
        q[self.joint] -= self.amplitude
        return q


@dataclass(frozen=True)
class Dwell:
    """Standing still at ``q`` for ``duration``.

    Attributes:
        command: the command number.
        q: the posture [rad], (n,).
        duration: how long [s].
        payload: the load on the flange during the segment.
    """

    command: int
    q: FloatArray
    duration: float
    payload: Payload = Payload()


@dataclass(frozen=True, eq=False)
class TimedTrajectory:
    """A periodic joint trajectory given by samples ``k / rate_hz``, k = 0 .. N-1.

    Sample N would be sample 0 (one period, closed). At a sample time the sample is used as
    it is; between samples ``q`` is the quintic Hermite interpolant of ``q, dq, ddq`` at the
    two neighbouring samples and ``dq``, ``ddq`` are its first and second derivatives
    (error O(h^6), O(h^5), O(h^4) for a smooth trajectory sampled every ``h`` seconds).

    Attributes:
        command: the command number.
        rate_hz: the sample rate [Hz].
        q, dq, ddq: the samples [rad, rad/s, rad/s²], (N, n), read-only.
        source: the file it came from.
        payload: the load on the flange during the segment.
    """

    command: int
    rate_hz: float
    q: FloatArray
    dq: FloatArray
    ddq: FloatArray
    source: str = '<samples>'
    payload: Payload = Payload()

    @property
    def duration(self) -> float:
        """Return the period [s]."""
        return self.q.shape[0] / self.rate_hz

    @property
    def q_start(self) -> FloatArray:
        """Return the posture at the start (and the end) [rad]."""
        return self.q[0]

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return ``q, dq, ddq`` at times ``t`` [s] in ``[0, duration]`` (clipped), (N_t, n)."""
        size = self.q.shape[0]
        u = np.clip(np.asarray(t, dtype=float), 0.0, self.duration) * self.rate_hz
        k = np.floor(u)
        s = u - k
        on_grid = (s < 1e-9) | (s > 1.0 - 1e-9)  # a sample time: the sample as it is
        k = np.where(s > 1.0 - 1e-9, k + 1.0, k).astype(np.int64)
        s = np.where(on_grid, 0.0, s)[:, None]
        a, b = k % size, (k + 1) % size
        h = 1.0 / self.rate_hz
        s2, s3, s4, s5 = s**2, s**3, s**4, s**5
        p0, v0, a0 = self.q[a], h * self.dq[a], h * h * self.ddq[a]
        p1, v1, a1 = self.q[b], h * self.dq[b], h * h * self.ddq[b]
        q = (p0 * (1 - 10 * s3 + 15 * s4 - 6 * s5) + v0 * (s - 6 * s3 + 8 * s4 - 3 * s5)
             + a0 * (0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5)
             + p1 * (10 * s3 - 15 * s4 + 6 * s5) + v1 * (-4 * s3 + 7 * s4 - 3 * s5)
             + a1 * (0.5 * s3 - s4 + 0.5 * s5))
        dq = ((p1 - p0) * (30 * s2 - 60 * s3 + 30 * s4) + v0 * (1 - 18 * s2 + 32 * s3 - 15 * s4)
              + a0 * (s - 4.5 * s2 + 6 * s3 - 2.5 * s4) + v1 * (-12 * s2 + 28 * s3 - 15 * s4)
              + a1 * (1.5 * s2 - 4 * s3 + 2.5 * s4)) / h
        ddq = ((p1 - p0) * (60 * s - 180 * s2 + 120 * s3) + v0 * (-36 * s + 96 * s2 - 60 * s3)
               + a0 * (1 - 9 * s + 18 * s2 - 10 * s3) + v1 * (-24 * s + 84 * s2 - 60 * s3)
               + a1 * (3 * s - 12 * s2 + 10 * s3)) / (h * h)
        grid = on_grid
        q[grid], dq[grid], ddq[grid] = self.q[a[grid]], self.dq[a[grid]], self.ddq[a[grid]]
        return q, dq, ddq


Segment = CartesianLine | JointMove | JointSine | Dwell | TimedTrajectory


@dataclass(frozen=True)
class Trajectory:
    """A program sampled on a time grid (N samples).

    Attributes:
        t: time since the program start [s], (N,).
        q, dq, ddq: joint positions [rad], velocities [rad/s], accelerations [rad/s²], (N, n).
        command: command number per sample, (N,).
        segment: index of the active segment per sample, (N,).
    """

    t: FloatArray
    q: FloatArray
    dq: FloatArray
    ddq: FloatArray
    command: NDArray[np.int64]
    segment: NDArray[np.int64]


def program_duration(program: Sequence[Segment]) -> float:
    """Return the total duration of ``program`` [s]."""
    return float(sum(seg.duration for seg in program))


def _tcp_drift(model: RobotModel, q: FloatArray, dq: FloatArray) -> FloatArray:
    """Return ``dJ/dt dq`` of the TCP point, base-aligned ``[a; alpha]`` (6,)."""
    mdl, data = model.model, model.data
    fid = model.frame_id(model.tip_frame)
    pin.forwardKinematics(mdl, data, q, dq, np.zeros_like(q))
    pin.updateFramePlacements(mdl, data)
    frame = pin.LOCAL_WORLD_ALIGNED
    acc = pin.getFrameClassicalAcceleration(mdl, data, fid, frame)
    vel = pin.getFrameVelocity(mdl, data, fid, frame)
    arm = data.oMf[fid].rotation @ model.tcp_offset
    omega = vel.angular
    linear = acc.linear + np.cross(acc.angular, arm) + np.cross(omega, np.cross(omega, arm))
    return np.concatenate([linear, acc.angular])


def _sample_line(seg: CartesianLine, tau: FloatArray, model: RobotModel,
                 q_seed: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    length = float(np.linalg.norm(seg.end - seg.start))
    direction = (seg.end - seg.start) / length if length > 0.0 else np.zeros(3)
    s, v, a = seg.profile.evaluate(tau)
    n = model.n
    q_out = np.empty((tau.size, n))
    dq_out = np.empty((tau.size, n))
    ddq_out = np.empty((tau.size, n))
    target = np.eye(4)
    target[:3, :3] = seg.rotation
    q = q_seed
    for k in range(tau.size):
        target[:3, 3] = seg.start + s[k] * direction
        q = model.inverse_kinematics(target, q, tolerance=1e-12)
        jac = model.jacobian(q)
        twist = np.concatenate([v[k] * direction, np.zeros(3)])
        dq = np.linalg.solve(jac, twist)
        accel = np.concatenate([a[k] * direction, np.zeros(3)])
        ddq = np.linalg.solve(jac, accel - _tcp_drift(model, q, dq))
        q_out[k], dq_out[k], ddq_out[k] = q, dq, ddq
    return q_out, dq_out, ddq_out


def _sample_segment(seg: Segment, tau: FloatArray, model: RobotModel,
                    q_seed: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    n = model.n
    if isinstance(seg, CartesianLine):
        return _sample_line(seg, tau, model, q_seed)
    if isinstance(seg, JointMove):
        delta = seg.q_end - seg.q_start
        span = seg.profile.distance
        s, v, a = seg.profile.evaluate(tau)
        unit = delta / span if span > 0.0 else np.zeros(n)
        return (seg.q_start + s[:, None] * unit, v[:, None] * unit, a[:, None] * unit)
    if isinstance(seg, TimedTrajectory):
        return seg.evaluate(tau)
    if isinstance(seg, JointSine):
        omega = 2.0 * math.pi / seg.period
        time = np.clip(tau, 0.0, seg.duration)
        q = np.tile(seg.centre, (tau.size, 1))
        dq = np.zeros((tau.size, n))
        ddq = np.zeros((tau.size, n))
        amp = seg.amplitude
        q[:, seg.joint] = seg.centre[seg.joint] - amp * np.cos(omega * time)
        dq[:, seg.joint] = amp * omega * np.sin(omega * time)
        ddq[:, seg.joint] = amp * omega**2 * np.cos(omega * time)
        return q, dq, ddq
    return np.tile(seg.q, (tau.size, 1)), np.zeros((tau.size, n)), np.zeros((tau.size, n))


def segment_start(seg: Segment) -> FloatArray:
    """Return the posture a segment starts from [rad]."""
    return seg.q if isinstance(seg, Dwell) else seg.q_start


def sample_program(program: Sequence[Segment], t: ArrayLike, model: RobotModel) -> Trajectory:
    """Sample ``program`` at times ``t`` [s] (ascending, from 0); after its end it holds still.

    Args:
        program: the segments, run back to back.
        t: sample times since the program start [s], (N,), ascending.
        model: the kinematic model (TCP offset included) used for the Cartesian lines.

    Returns:
        The sampled :class:`Trajectory`; a sample at a segment boundary belongs to the
        segment that starts there.
    """
    times = np.asarray(t, dtype=float)
    starts = np.concatenate([[0.0], np.cumsum([seg.duration for seg in program])])
    index = np.searchsorted(starts[1:], times, side='right')
    index = np.minimum(index, len(program) - 1)
    n = model.n
    q = np.empty((times.size, n))
    dq = np.empty((times.size, n))
    ddq = np.empty((times.size, n))
    command = np.empty(times.size, dtype=np.int64)
    for i, seg in enumerate(program):
        mask = index == i
        if not np.any(mask):
            continue
        seed = segment_start(seg)
        q[mask], dq[mask], ddq[mask] = _sample_segment(seg, times[mask] - starts[i], model, seed)
        command[mask] = seg.command
    return Trajectory(t=times, q=q, dq=dq, ddq=ddq, command=command,
                      segment=index.astype(np.int64))
