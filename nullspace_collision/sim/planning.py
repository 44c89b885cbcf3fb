# SPDX-License-Identifier: BSD-3-Clause
"""Planning: a scenario's ``motion`` section turned into the segments the arm follows.

One function per motion ``type`` (:data:`MOTION_KEYS`; their keys are described in
:mod:`.scenario`), each checking what it plans: targets reachable with the tool's orientation,
Cartesian paths within the joint limits and away from singularities, joint-space moves that
keep the wrist and the TCP above the base plane, trajectory files that fit the arm.
:func:`plan_motion` is the entry.
"""

from __future__ import annotations

from collections.abc import Mapping
import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..arrays import FloatArray
from ..core.model import RobotModel
from ..exceptions import InvalidValue
from ..values import is_number
from .arm import reach, wrist_frame
from .fields import Fields
from .motion import (
    CartesianLine,
    Dwell,
    JointMove,
    JointSine,
    Payload,
    Segment,
    TrapezoidProfile,
)
from .trajectory_file import read_trajectory

__all__ = ['MIN_HEIGHT', 'MOTION_KEYS', 'PATH_CHECK_STEP', 'SINGULARITY_MARGIN', 'plan_motion']

#: The keys of each motion ``type``.
MOTION_KEYS = {
    'cartesian': ('type', 'orientation_rpy', 'speed', 'acceleration', 'jerk', 'waypoints',
                  'sequence',
                  'q_seed'),
    'joint_sine': ('type', 'home', 'joint_speed', 'joint_acceleration', 'joint_jerk',
                   'segments'),
    'postures': ('type', 'joint_speed', 'joint_acceleration', 'joint_jerk', 'dwell', 'postures',
                 'random'),
    'trajectory': ('type', 'file'),
}
#: Cartesian paths are checked every this many metres.
PATH_CHECK_STEP = 0.002
#: Smallest singular value of the TCP Jacobian allowed along a path.
SINGULARITY_MARGIN = 0.02
#: Lowest height of the wrist and the TCP above the base plane [m] for joint-space motions.
MIN_HEIGHT = 0.05


def _joint_vector(f: Fields, name: str, value: Any, model: RobotModel) -> FloatArray:
    """Check a posture: n numbers within the joint limits [rad]."""
    q = f.check_vector(name, value, model.n, unit='rad')
    for i, joint in enumerate(model.joint_names):
        if not model.lower[i] <= q[i] <= model.upper[i]:
            expected = (f'{joint} within its limits [{model.lower[i]:.4f}, '
                        f'{model.upper[i]:.4f}] rad (joint limits exceeded)')
            f.fail(name, q.tolist(), expected)
    return q


def _lowest(model: RobotModel, postures: FloatArray) -> tuple[str, float]:
    """Return the lowest of the wrist and the TCP over ``postures`` (frame, z [m]).

    The wrist is :func:`~.arm.wrist_frame` (``link5`` on the xArm 6).
    """
    lowest = ('', np.inf)
    for frame, offset in ((wrist_frame(model), (0.0, 0.0, 0.0)),
                          (model.tip_frame, model.tcp_offset)):
        z = np.asarray(model.frame_pose(postures, frame, offset))[..., 2, 3].reshape(-1)
        k = int(np.argmin(z))
        if z[k] < lowest[1]:
            lowest = (frame, float(z[k]))
    return lowest


def _check_height(f: Fields, name: str, model: RobotModel, postures: FloatArray) -> None:
    """Check that the wrist and the TCP stay above the base plane by :data:`MIN_HEIGHT`."""
    frame, z = _lowest(model, postures)
    if z < MIN_HEIGHT:
        expected = (f'postures that keep {frame} at least {MIN_HEIGHT} m above the base plane '
                    f'(it reaches z = {z:.3f} m)')
        f.fail(name, np.round(postures[-1], 4).tolist(), expected)


def _move_samples(q0: FloatArray, q1: FloatArray, count: int = 6) -> FloatArray:
    """Return ``count`` postures along the joint-space move from ``q0`` to ``q1``."""
    return q0 + np.linspace(0.0, 1.0, count)[:, None] * (q1 - q0)


def _solve(model: RobotModel, position: FloatArray, rotation: FloatArray,
           seed: FloatArray) -> FloatArray | None:
    target = np.eye(4)
    target[:3, :3] = rotation
    target[:3, 3] = position
    try:
        q = model.inverse_kinematics(target, seed, tolerance=1e-12)
    except InvalidValue:
        return None
    return q


def _plan_cartesian(f: Fields, model: RobotModel) -> tuple[tuple[Segment, ...],
                                                           dict[int, FloatArray]]:
    rpy = f.vector('orientation_rpy', 3, low=-2 * math.pi, high=2 * math.pi, unit='rad')
    rotation = pin.rpy.rpyToMatrix(*rpy)
    speed = f.number('speed', low=0.0, high=1.0, unit='m/s', low_open=True)
    accel = f.number('acceleration', low=0.0, high=10.0, unit='m/s^2', low_open=True)
    smoothing = _smoothing(f, 'jerk', accel, 'm/s^3')
    raw = f.raw('waypoints')
    if not isinstance(raw, Mapping) or not raw:
        f.fail('waypoints', raw, 'a mapping from command number to [x, y, z] [m]')
    waypoints: dict[int, FloatArray] = {}
    bound = reach(model)
    for key, value in raw.items():
        if not is_number(key, integer=True) or key < 1:
            f.fail(f'waypoints.{key}', key, 'a command number (integer >= 1) as the key')
        point = f.check_vector(f'waypoints.{key}', value, 3, low=-bound, high=bound,
                                unit='m')
        waypoints[int(key)] = point
    sequence = f.items('sequence')
    if len(sequence) < 2:
        f.fail('sequence', sequence, 'at least two command numbers')
    for i, cmd in enumerate(sequence):
        if not is_number(cmd, integer=True) or cmd not in waypoints:
            f.fail(f'sequence[{i}]', cmd, f'a waypoint number ({", ".join(map(str, waypoints))})')
    seed = _joint_vector(f, 'q_seed', f.raw('q_seed'), model)
    start_cmd = sequence[-1]
    q = _solve(model, waypoints[start_cmd], rotation, seed)
    if q is None:
        f.fail(f'waypoints.{start_cmd}', waypoints[start_cmd].tolist(),
               'a TCP position reachable with orientation_rpy within the joint limits (from '
               'q_seed); the target is unreachable')
    q_first = q
    program: list[Segment] = []
    previous = waypoints[start_cmd]
    for i, cmd in enumerate(sequence):
        target = waypoints[cmd]
        length = float(np.linalg.norm(target - previous))
        if length == 0.0:
            f.fail(f'sequence[{i}]', cmd, 'a waypoint different from the previous one')
        steps = max(2, math.ceil(length / PATH_CHECK_STEP))
        q_line = q
        q_seg_start = q
        for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
            point = previous + s * (target - previous)
            q_next = _solve(model, point, rotation, q_line)
            key = f'waypoints.{cmd}'
            if q_next is None:
                f.fail(key, target.tolist(), f'a target reachable along the line from '
                       f'{np.round(previous, 4).tolist()} within the joint limits; '
                       f'{np.round(point, 4).tolist()} is unreachable')
            if np.max(np.abs(q_next - q_line)) > 0.2:
                f.fail(key, target.tolist(), f'a line the arm follows without a posture flip '
                       f'(near {np.round(point, 4).tolist()})')
            sigma = float(np.linalg.svd(model.jacobian(q_next), compute_uv=False)[-1])
            if sigma < SINGULARITY_MARGIN:
                f.fail(key, target.tolist(), f'a line away from singularities (smallest '
                       f'singular value {sigma:.4f} < {SINGULARITY_MARGIN} near '
                       f'{np.round(point, 4).tolist()})')
            q_line = q_next
        q_seg_start.setflags(write=False)
        program.append(CartesianLine(
            command=int(cmd), start=previous, end=target, rotation=rotation,
            profile=TrapezoidProfile(length, speed, accel, smoothing), q_start=q_seg_start))
        q = q_line
        previous = target
    if np.max(np.abs(q - q_first)) > 1e-6:
        f.fail('sequence', sequence, 'a cycle that returns to its starting joint posture')
    rotation.setflags(write=False)
    return tuple(program), waypoints


def _smoothing(f: Fields, name: str, accel: float, unit: str) -> float:
    """Return the acceleration ramp time of an optional jerk limit ``name`` (0: none) [s]."""
    if not f.has(name):
        return 0.0
    jerk = f.number(name, low=0.0, high=1.0e5, unit=unit, low_open=True)
    return accel / jerk


def _joint_profile(delta: FloatArray, speed: float, accel: float,
                   smoothing: float = 0.0) -> TrapezoidProfile:
    return TrapezoidProfile(float(np.max(np.abs(delta))), speed, accel, smoothing)


def _plan_joint_sine(f: Fields, model: RobotModel) -> tuple[Segment, ...]:
    home = _joint_vector(f, 'home', f.raw('home'), model)
    speed = f.number('joint_speed', low=0.0, high=3.14, unit='rad/s', low_open=True)
    accel = f.number('joint_acceleration', low=0.0, high=20.0, unit='rad/s^2', low_open=True)
    smoothing = _smoothing(f, 'joint_jerk', accel, 'rad/s^3')
    entries = f.items('segments')
    if not entries:
        f.fail('segments', entries, 'at least one segment')
    program: list[Segment] = []
    q = home
    for i, entry in enumerate(entries):
        g = Fields(entry, f.source, f.key(f'segments[{i}]'),
                   ('joint', 'amplitude', 'period', 'periods', 'centre'))
        joint = g.string('joint', choices=model.joint_names)
        j = model.joint_names.index(joint)
        amp = g.number('amplitude', low=0.0, high=math.pi, unit='rad', low_open=True)
        period = g.number('period', low=0.1, high=600.0, unit='s')
        periods = g.integer('periods', low=1, high=1000)
        centre = _joint_vector(g, 'centre', g.raw('centre', home.tolist()), model)
        if not (model.lower[j] <= centre[j] - amp and centre[j] + amp <= model.upper[j]):
            g.fail('amplitude', amp, f'{joint} within [{model.lower[j]:.4f}, '
                   f'{model.upper[j]:.4f}] rad over centre +- amplitude (joint limits '
                   f'exceeded)')
        peak = amp * 2.0 * math.pi / period
        if peak > model.velocity_limit[j]:
            g.fail('period', period, f'a peak speed 2 pi A / T within {joint} velocity limit '
                   f'{model.velocity_limit[j]} rad/s (it is {peak:.3f})')
        sine = JointSine(command=i + 1, centre=centre, joint=j, amplitude=amp, period=period,
                         periods=periods)
        start = sine.q_start
        _check_height(g, 'centre', model, _move_samples(start, centre + (centre - start), 11))
        if np.any(start != q):
            _check_height(g, 'centre', model, _move_samples(q, start))
            program.append(JointMove(i + 1, q, start,
                                     _joint_profile(start - q, speed, accel, smoothing)))
        program.append(sine)
        q = start
    if np.any(q != home):
        _check_height(f, 'home', model, _move_samples(q, home))
        program.append(JointMove(len(entries), q, home, _joint_profile(home - q, speed, accel,
                                                                  smoothing)))
    return tuple(program)


def _near(g: Fields, model: RobotModel) -> list[tuple[int, float, float, float]]:
    """Return the ``random.near`` entries as (joint index, value, spread, fraction)."""
    out = []
    for i, entry in enumerate(g.items('near', [])):
        h = Fields(entry, g.source, g.key(f'near[{i}]'), ('joint', 'value', 'spread',
                                                          'fraction'))
        j = model.joint_names.index(h.string('joint', choices=model.joint_names))
        value = h.number('value', low=model.lower[j], high=model.upper[j], unit='rad')
        out.append((j, value, h.number('spread', low=0.0, high=math.pi, unit='rad'),
                    h.number('fraction', low=0.0, high=1.0)))
    return out


def _plan_postures(f: Fields, model: RobotModel) -> tuple[Segment, ...]:
    speed = f.number('joint_speed', low=0.0, high=3.14, unit='rad/s', low_open=True)
    accel = f.number('joint_acceleration', low=0.0, high=20.0, unit='rad/s^2', low_open=True)
    smoothing = _smoothing(f, 'joint_jerk', accel, 'rad/s^3')
    dwell = f.number('dwell', 1.0, low=0.0, high=600.0, unit='s')
    stops: list[tuple[FloatArray, float, Payload]] = []
    for i, entry in enumerate(f.items('postures')):
        name = f'postures[{i}]'
        if isinstance(entry, Mapping):
            g = Fields(entry, f.source, f.key(name), ('q', 'dwell', 'payload_mass',
                                                      'payload_com'))
            q = _joint_vector(g, 'q', g.raw('q'), model)
            rest = g.number('dwell', dwell, low=0.0, high=600.0, unit='s')
            mass = g.number('payload_mass', 0.0, low=0.0, high=5.0, unit='kg')
            com = g.vector('payload_com', 3, [0.0, 0.0, 0.0], low=-0.5, high=0.5, unit='m')
            payload = Payload(mass, (float(com[0]), float(com[1]), float(com[2])))
        else:
            q = _joint_vector(f, name, entry, model)
            rest, payload = dwell, Payload()
        stops.append((q, rest, payload))
    for i, (q, _, _) in enumerate(stops):
        previous = stops[i - 1][0] if i else q
        _check_height(f, f'postures[{i}]', model, _move_samples(previous, q))
    if f.has('random'):
        g = f.sub('random', ('count', 'seed', 'centre', 'spread', 'near'))
        count = g.integer('count', low=1, high=10000)
        rng = np.random.default_rng(g.integer('seed', low=0))
        centre = _joint_vector(g, 'centre', g.raw('centre'), model)
        _check_height(g, 'centre', model, centre[None])
        spread = g.vector('spread', model.n, low=0.0, high=math.pi, unit='rad')
        lower = np.maximum(centre - spread, model.lower)
        upper = np.minimum(centre + spread, model.upper)
        near = _near(g, model)
        previous = stops[-1][0] if stops else centre
        drawn = 0
        while drawn < count:  # keep the draws whose moves clear the base plane
            q = rng.uniform(lower, upper)
            for j, value, width, fraction in near:
                if rng.uniform() < fraction:
                    q[j] = np.clip(value + rng.uniform(-width, width), lower[j], upper[j])
            first = stops[0][0] if stops else q
            path = _move_samples(previous, q)
            if drawn == count - 1:
                path = np.concatenate([path, _move_samples(q, first)])
            if _lowest(model, path)[1] >= MIN_HEIGHT:
                stops.append((q, dwell, Payload()))
                previous = q
                drawn += 1
    if not stops:
        f.fail('postures', [], 'at least one posture (in postures or random)')
    program: list[Segment] = []
    previous = stops[0][0]
    for i, (q, rest, payload) in enumerate(stops):
        if i > 0:
            program.append(JointMove(i + 1, previous, q, _joint_profile(q - previous, speed,
                                                                        accel, smoothing)))
        if rest > 0.0:
            program.append(Dwell(i + 1, q, rest, payload))
        previous = q
    first = stops[0][0]
    _check_height(f, 'postures', model, _move_samples(previous, first))
    if len(stops) > 1:
        program.append(JointMove(1, previous, first, _joint_profile(first - previous, speed,
                                                                    accel, smoothing)))
    if not program:
        program.append(Dwell(1, first, dwell))
    return tuple(program)


def _plan_trajectory(f: Fields, model: RobotModel) -> tuple[Segment, ...]:
    """Read the ``file`` (relative paths: to the scenario file) as one periodic segment."""
    segment = read_trajectory(Path(f.string('file')), model)
    _check_height(f, 'file', model, segment.q)
    return (segment,)


def plan_motion(kind: str, f: Fields, model: RobotModel) -> tuple[tuple[Segment, ...],
                                                                dict[int, FloatArray]]:
    """Return the program of one cycle of a ``motion`` section of ``kind``, and its waypoints.

    The waypoints (Cartesian targets by command number [m]) are empty for joint motions.

    Raises:
        ConfigError: what the section asks for cannot be planned (names key and value).
    """
    if kind == 'cartesian':
        return _plan_cartesian(f, model)
    planner = {'joint_sine': _plan_joint_sine, 'postures': _plan_postures,
               'trajectory': _plan_trajectory}[kind]
    return planner(f, model), {}
