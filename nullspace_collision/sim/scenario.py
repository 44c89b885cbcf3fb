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
from pathlib import Path
from typing import Any, cast

import numpy as np

from ..arrays import FloatArray
from ..core.model import RobotModel
from ..exceptions import ConfigError, InvalidValue, UnknownName
from ..values import is_number
from .arm import moving_links, reach
from .contact import Contact, ContactKind, Gauge, Pulse
from .fields import Fields, read_yaml
from .motion import Segment, program_duration
from .planning import MOTION_KEYS, plan_motion
from .pushes import PUSH_KEYS, parse_pushes
from .share import config_path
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
#: Keys naming files, resolved relative to the scenario file that names them.
_FILE_KEYS = (('motion', 'file'), ('truth', 'urdf'))
_GAUGE = ('position', 'axis', 'stiffness', 'radius')
_CONTACT = ('name', 'kind', 'link', 'point', 'gauge', 'force', 'start', 'duration', 'ramp')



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
    m = f.sub('motion', ('type', *sorted({k for v in MOTION_KEYS.values() for k in v})))
    kind = m.string('type', choices=tuple(MOTION_KEYS))
    m = Fields(m.data, source, 'motion', MOTION_KEYS[kind])
    program, waypoints = plan_motion(kind, m, model)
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
