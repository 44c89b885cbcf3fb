# SPDX-License-Identifier: BSD-3-Clause
"""Scenarios: the one loader that turns ``config/scenarios/*.yaml`` into checked dataclasses.

A scenario file says what the simulated arm (the xArm 6 unless ``truth`` names another)
does (``motion``), what it touches
(``gauges``, ``contacts``), how the hardware differs from the nominal model (``truth``,
optional overrides of :data:`~nullspace_collision.sim.truth.DEFAULT_TRUTH_VALUES`) and how
noisy the driver is (``noise``). Every value is in SI units (m, rad, s, N, kg, A). The loader
rejects unknown keys, wrong lengths, values out of range (which catches mm for m and degrees
for rad), targets the arm cannot reach with the tool's orientation, paths that leave the joint
limits or come near a singularity, with a :class:`~nullspace_collision.exceptions.ConfigError`
that names the file, the key and the value.

Top-level keys: ``base`` (a scenario this one extends: mappings merge key by key, other
values replace), ``description`` (required), ``rate_hz`` (100), ``cycles`` (1), ``loop``
(false), ``truth``, ``noise``, ``motion`` (required), ``gauges``, ``contacts``. The motion
``type`` is one of:

``cartesian``
    TCP lines at fixed orientation ``orientation_rpy`` [rad] through ``waypoints`` (number ->
    ``[x, y, z]`` [m]) in the order ``sequence`` at ``speed`` [m/s] with ``acceleration``
    [m/s²] (and, optionally, ``jerk`` [m/s³]: the acceleration then ramps over
    ``acceleration / jerk`` seconds instead of jumping, as robot controllers' S-curves do).
    Waypoint k is the target of command No. k; the cycle starts at the target of the
    sequence's last command, so it is closed. ``q_seed`` [rad] picks the IK branch.
``joint_sine``
    From ``home`` [rad], each entry of ``segments`` (``joint``, ``amplitude`` [rad], ``period``
    [s], ``periods``, optional ``centre`` [rad]) moves there and oscillates one joint; then
    back home. Moves run at ``joint_speed`` [rad/s] and ``joint_acceleration`` [rad/s²]
    (optionally jerk-limited by ``joint_jerk`` [rad/s³], as ``jerk`` above).
``postures``
    Joint-space moves through ``postures`` (a list of ``[q1..q6]`` [rad] or mappings with
    ``q``, ``dwell`` [s], ``payload_mass`` [kg], ``payload_com`` [m] in ``link_eef``), plus
    ``random`` postures (``count``, ``seed``, ``centre``, ``spread`` [rad], and optionally
    ``near``: a list of ``{joint, value, spread, fraction}``, each drawing that joint within
    ``value +- spread`` in that fraction of the postures, e.g. to visit singularities); the
    arm rests ``dwell`` seconds at each (a payload hangs on the flange only while it rests),
    then returns to the first.

``trajectory``
    Plays ``file``, a timed joint trajectory (:mod:`.trajectory_file`, format
    ``nullspace_collision-trajectory-v1``), as one periodic segment (command No.1); its
    samples are used as they are at the file's rate, and interpolated (quintic Hermite)
    at any other.

A relative ``motion.file`` or ``truth.urdf`` is relative to the scenario file that names it.
``truth`` may name another arm: ``urdf`` and ``tip_frame`` (the flange; default the xArm 6's
``link_eef``), with the generic defaults of :func:`~.truth.generic_defaults`.

``contacts`` entries: ``name``, ``kind`` (``manipulation``: at the TCP, or ``collision``:
``link`` and ``point`` [m] in its frame), and either ``gauge`` or a prescribed ``force`` [N]
from ``start`` [s] for ``duration`` [s] (none: to the end of the cycle), optionally with
raised-cosine rise and fall of ``ramp`` [s] (at most half the duration).

``pushes`` (optional) draws seeded hand pushes on the links and tool presses at the TCP from
a short description (:mod:`.pushes`); they are added to ``contacts``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import copy
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any, cast

import numpy as np
import pinocchio as pin

from ..arrays import FloatArray
from ..core.model import RobotModel
from ..exceptions import ConfigError, InvalidValue, UnknownName
from ..values import is_number
from .arm import moving_links, reach, wrist_frame
from .contact import Contact, ContactKind, Gauge, Pulse
from .fields import Fields, read_yaml
from .motion import (
    CartesianLine,
    Dwell,
    JointMove,
    JointSine,
    Payload,
    Segment,
    TrapezoidProfile,
    program_duration,
)
from .pushes import PUSH_KEYS, parse_pushes
from .share import config_path
from .trajectory_file import read_trajectory
from .truth import NoiseLevels, Truth, parse_truth

__all__ = [
    'Scenario',
    'load_scenario',
    'parse_scenario',
    'scenario_names',
    'step_collision',
]


_TOP = ('description', 'rate_hz', 'cycles', 'loop', 'truth', 'noise', 'motion', 'gauges',
        'contacts', 'pushes')
_MOTION = {
    'cartesian': ('type', 'orientation_rpy', 'speed', 'acceleration', 'jerk', 'waypoints',
                  'sequence',
                  'q_seed'),
    'joint_sine': ('type', 'home', 'joint_speed', 'joint_acceleration', 'joint_jerk',
                   'segments'),
    'postures': ('type', 'joint_speed', 'joint_acceleration', 'joint_jerk', 'dwell', 'postures',
                 'random'),
    'trajectory': ('type', 'file'),
}
#: Keys naming files, resolved relative to the scenario file that names them.
_FILE_KEYS = (('motion', 'file'), ('truth', 'urdf'))
_GAUGE = ('position', 'axis', 'stiffness', 'radius')
_CONTACT = ('name', 'kind', 'link', 'point', 'gauge', 'force', 'start', 'duration', 'ramp')

#: Cartesian paths are checked every this many metres.
PATH_CHECK_STEP = 0.002
#: Smallest singular value of the TCP Jacobian allowed along a path.
SINGULARITY_MARGIN = 0.02
#: Lowest height of the wrist and the TCP above the base plane [m] for joint-space motions.
MIN_HEIGHT = 0.05


@dataclass(frozen=True, eq=False)
class Scenario:
    """A checked scenario: the planned program, contacts, truth and driver settings.

    Attributes:
        name: the file stem.
        description: one paragraph from the file.
        source: the file (or ``<mapping>``).
        rate_hz: default sample rate [Hz].
        cycles: how many cycles a default run has.
        loop: whether the stream repeats the cycle forever.
        program: the motion segments of one cycle (closed: it ends where it starts).
        gauges: the force gauges.
        contacts: the contact points (gauge presses and prescribed forces).
        truth: the simulated hardware.
        waypoints: the Cartesian targets by command number [m] (empty for joint motions).
        data: the mapping the scenario was parsed from (for variants, see
            :func:`step_collision`).
    """

    name: str
    description: str
    source: str
    rate_hz: float
    cycles: int
    loop: bool
    program: tuple[Segment, ...]
    gauges: tuple[Gauge, ...]
    contacts: tuple[Contact, ...]
    truth: Truth
    waypoints: Mapping[int, FloatArray] = field(default_factory=dict)
    data: Mapping[str, Any] = field(default_factory=dict, repr=False)

    @property
    def cycle_duration(self) -> float:
        """Return the duration of one cycle [s]."""
        return program_duration(self.program)

    @property
    def noise(self) -> NoiseLevels:
        """Return the driver's noise levels."""
        return self.truth.noise

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Return the joint order."""
        return self.truth.joint_names


def check_rate(rate_hz: float, where: str = 'rate_hz') -> float:
    """Return ``rate_hz`` if it is in (0, 1000] Hz with a whole-nanosecond period.

    Raises:
        InvalidValue: otherwise.
    """
    expected = 'a rate in (0, 1000] Hz whose period is a whole number of nanoseconds'
    if not is_number(rate_hz):
        raise InvalidValue(where, rate_hz, expected)
    rate = float(rate_hz)
    if not np.isfinite(rate) or rate <= 0.0 or rate > 1000.0:
        raise InvalidValue(where, rate_hz, expected)
    period = 1e9 / rate
    if abs(period - round(period)) > 1e-6:
        raise InvalidValue(where, rate_hz, expected)
    return rate


# -- names and files ---------------------------------------------------------------------------
def scenario_dir() -> Path:
    """Return the directory of the shipped scenarios."""
    return config_path('scenarios')


def scenario_names() -> list[str]:
    """Return the names of the shipped scenarios (file stems), sorted."""
    return sorted(p.stem for p in scenario_dir().glob('*.yaml'))


def _scenario_file(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    path = Path(text)
    if path.suffix in ('.yaml', '.yml') or path.is_file():
        return path
    path = scenario_dir() / f'{text}.yaml'
    if not path.is_file():
        raise UnknownName('scenario', text, scenario_names())
    return path


def _merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``base`` updated by ``override``: mappings merge key by key, the rest replaces."""
    out = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _absolute_paths(data: dict[str, Any], folder: Path) -> dict[str, Any]:
    """Return ``data`` with the relative file names of :data:`_FILE_KEYS` made absolute."""
    for section, key in _FILE_KEYS:
        entry = data.get(section)
        if isinstance(entry, Mapping) and isinstance(entry.get(key), str):
            name = Path(entry[key])
            if not name.is_absolute():
                data[section] = {**entry, key: str((folder / name).resolve())}
    return data


def _resolve(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Read a scenario file, applying its ``base`` (a scenario it extends) first."""
    data = _absolute_paths(read_yaml(path), path.parent)
    if 'base' not in data:
        return data
    base = data.pop('base')
    if not isinstance(base, str):
        raise ConfigError(f'{path}: base: {base!r} is invalid, expected a scenario name or file')
    if base.endswith(('.yaml', '.yml')):
        base_path = path.parent / base  # a file, relative to the one that names it
    else:
        base_path = scenario_dir() / f'{base}.yaml'
    if not base_path.is_file():
        raise ConfigError(f'{path}: base: {base!r} is invalid, expected one of '
                          f'{", ".join(scenario_names())} or an existing file')
    if base_path.resolve() in seen or base_path.resolve() == path.resolve():
        raise ConfigError(f'{path}: base: {base!r} is invalid, it extends itself')
    return _merge(_resolve(base_path, (*seen, path.resolve())), data)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and check a scenario by name (a shipped file's stem) or by path.

    A file may start from another scenario with ``base: <name or file>``: its mappings are
    merged key by key into the base's, anything else replaces the base's value.

    Args:
        name_or_path: ``'paper_u_cycle'``, or a path to a YAML file.

    Returns:
        The checked :class:`Scenario`.

    Raises:
        UnknownName: no shipped scenario has that name (lists the valid ones).
        ConfigError: the file is malformed (names the key and the value).
    """
    path = _scenario_file(name_or_path)
    return parse_scenario(_resolve(path), source=str(path), name=path.stem)


# -- parsing -----------------------------------------------------------------------------------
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
        waypoints[key] = point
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


def _parse_gauges(f: Fields, model: RobotModel) -> dict[str, Gauge]:
    raw = f.raw('gauges', {})
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        f.fail('gauges', raw, 'a mapping from gauge name to its position, axis, stiffness '
               'and radius')
    gauges: dict[str, Gauge] = {}
    bound = reach(model)
    for name, entry in raw.items():
        g = Fields(entry, f.source, f'gauges.{name}', _GAUGE)
        position = g.vector('position', 3, low=-bound, high=bound, unit='m')
        axis = g.vector('axis', 3, low=-1.0, high=1.0)
        norm = float(np.linalg.norm(axis))
        if abs(norm - 1.0) > 1e-6:
            g.fail('axis', axis.tolist(), 'a unit vector (the direction the arm compresses '
                   'the gauge)')
        unit = axis / norm
        unit.setflags(write=False)
        gauges[str(name)] = Gauge(
            name=str(name), position=position, axis=unit,
            stiffness=g.number('stiffness', low=1e2, high=1e7, unit='N/m'),
            radius=g.number('radius', low=0.0, high=0.2, unit='m', low_open=True))
    return gauges


def _parse_contacts(f: Fields, model: RobotModel, gauges: Mapping[str, Gauge],
                    cycle: float) -> tuple[Contact, ...]:
    contacts: list[Contact] = []
    names: set[str] = set()
    moving = moving_links(model)
    for i, entry in enumerate(f.items('contacts', [])):
        g = Fields(entry, f.source, f'contacts[{i}]', _CONTACT)
        name = g.string('name')
        if name in names:
            g.fail('name', name, 'a name no other contact has')
        names.add(name)
        kind = cast(ContactKind, g.string('kind', choices=('manipulation', 'collision')))
        if kind == 'manipulation':
            for key in ('link', 'point'):
                if g.has(key):
                    g.fail(key, g.raw(key), 'no link or point: a manipulation force acts at '
                           'the TCP')
            frame, offset = model.tip_frame, model.tcp_offset
        else:
            frame = g.string('link')
            if frame not in moving:
                g.fail('link', frame, f'a link moved by a joint ({", ".join(moving)})')
            offset = g.vector('point', 3, low=-0.3, high=0.3, unit='m')
        has_gauge, has_force = g.has('gauge'), g.has('force')
        if has_gauge == has_force:
            g.fail(None, dict(entry), 'exactly one of gauge (a gauge name) or force [N]')
        if has_gauge:
            gauge_name = g.string('gauge', choices=tuple(gauges))
            for key in ('start', 'duration', 'ramp'):
                if g.has(key):
                    g.fail(key, g.raw(key), 'no start, duration or ramp: a gauge presses '
                           'whenever the point touches it')
            contacts.append(Contact(name, kind, frame, offset, gauge=gauges[gauge_name]))
            continue
        force = g.vector('force', 3, low=-500.0, high=500.0, unit='N')
        if not np.any(force):
            g.fail('force', force.tolist(), 'a non-zero force [N]')
        start = g.number('start', low=0.0, high=cycle, unit=f's, within the {cycle:.3f} s cycle')
        duration = g.raw('duration', None)
        if duration is not None:
            duration = g.number('duration', low=0.0, high=cycle, unit='s', low_open=True)
        if g.has('ramp'):  # a raised-cosine rise and fall: one pulse
            if duration is None:
                g.fail('ramp', g.raw('ramp'), 'a ramp only with a duration [s]')
            ramp = g.number('ramp', low=0.0, high=0.5 * duration, unit='s, at most half '
                            'the duration')
            pulse = Pulse(start=start, duration=duration, ramp=ramp, offset=offset, force=force)
            contacts.append(Contact(name, kind, frame, offset, pulses=(pulse,)))
            continue
        contacts.append(Contact(name, kind, frame, offset, force=force,
                                start=start, duration=duration))
    return tuple(contacts)


def parse_scenario(data: Mapping[str, Any], source: str = '<mapping>',
                   name: str = 'scenario') -> Scenario:
    """Check a scenario mapping (as read from YAML) and plan its motion.

    Args:
        data: the file's top-level mapping.
        source: where it came from (starts every error message).
        name: the scenario's name.

    Returns:
        The checked :class:`Scenario`.

    Raises:
        ConfigError: an unknown key, a wrong length, type or unit, an unreachable target,
            a path outside the joint limits or near a singularity (names key and value).
    """
    f = Fields(data, source, '', _TOP)
    description = f.string('description')
    try:
        rate = check_rate(f.raw('rate_hz', 100))
    except InvalidValue as err:
        raise ConfigError(f'{source}: {err}') from err
    cycles = f.integer('cycles', 1, low=1, high=10000)
    loop = f.boolean('loop', False)
    truth = parse_truth(f)
    model = truth.model
    m = f.sub('motion', ('type', *sorted({k for v in _MOTION.values() for k in v})))
    kind = m.string('type', choices=tuple(_MOTION))
    m = Fields(m.data, source, 'motion', _MOTION[kind])
    waypoints: dict[int, FloatArray] = {}
    if kind == 'cartesian':
        program, waypoints = _plan_cartesian(m, model)
    elif kind == 'joint_sine':
        program = _plan_joint_sine(m, model)
    elif kind == 'postures':
        program = _plan_postures(m, model)
    else:
        program = _plan_trajectory(m, model)
    if program_duration(program) <= 0.0:
        m.fail(None, dict(m.data), 'a motion that takes some time (all its segments are empty)')
    gauges = _parse_gauges(f, model)
    contacts = _parse_contacts(f, model, gauges, program_duration(program))
    if f.raw('pushes', None) is not None:  # null: none (a variant may drop its base's)
        pushed = parse_pushes(f.sub('pushes', PUSH_KEYS), truth, program)
        taken = {c.name for c in contacts} & {c.name for c in pushed}
        if taken:
            f.fail('contacts', sorted(taken), 'names that the pushes do not use (push_<link>, '
                   'tool_press)')
        contacts = (*contacts, *pushed)
    return Scenario(
        name=name, description=description.strip(), source=source, rate_hz=rate,
        cycles=cycles, loop=loop, program=program, gauges=tuple(gauges.values()),
        contacts=contacts, truth=truth, waypoints=waypoints,
        data=copy.deepcopy(dict(data)))


def step_collision(
    link: str,
    point: Sequence[float],
    force: Sequence[float],
    time: float,
    duration: float | None = None,
    *,
    scenario: str | Path | Scenario = 'step_collision',
    kind: str = 'collision',
) -> Scenario:
    """Return ``scenario`` with its prescribed forces replaced by one step (or impulse).

    Args:
        link: the link the force acts on (``link3``, ``link6`` ...).
        point: the point in the link's frame [m].
        force: the force the arm exerts there, base frame [N].
        time: when it begins, time within the cycle [s].
        duration: how long it lasts [s]; None for a step to the end of the cycle.
        scenario: the base scenario (name, path or loaded), default ``step_collision``.
        kind: ``'collision'``, or ``'manipulation'`` (then ``link`` and ``point`` must name the
            TCP: pass ``link='tcp'``).

    Returns:
        The new, checked scenario (gauge contacts of the base are kept).

    Raises:
        ConfigError: the step is not valid for the base scenario.
    """
    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    data = copy.deepcopy(dict(base.data))
    kept = [c for c in data.get('contacts') or [] if 'gauge' in c]
    step: dict[str, Any] = {'name': f'step_{link}', 'kind': kind,
                            'force': [float(v) for v in force], 'start': float(time)}
    if kind != 'manipulation':
        step['link'] = link
        step['point'] = [float(v) for v in point]
    if duration is not None:
        step['duration'] = float(duration)
    data['contacts'] = [*kept, step]
    return parse_scenario(data, source=f'{base.source} (step at {link})', name=base.name)
