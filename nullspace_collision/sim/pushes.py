# SPDX-License-Identifier: BSD-3-Clause
r"""Seeded hand pushes on the arm's links, and tool presses, drawn from a short description.

A scenario's ``pushes`` mapping describes how people push the moving arm instead of listing
every push::

    pushes:
      count: 100              # hand pushes per cycle (collisions)
      seed: 11                # the same seed draws the same pushes
      force: [10.0, 60.0]     # peak force [N], uniform
      duration: [0.3, 1.5]    # [s], uniform
      ramp: [0.1, 0.3]        # rise and fall time [s], uniform (at most half the duration)
      links:                  # where a hand may push: a capsule per link, link axes [m]
        link3: {from: [0.0, 0.0, 0.0], to: [0.0775, 0.17, 0.0], radius: 0.05}
      press:                  # optional tool presses at the TCP (manipulation forces)
        count: 10
        force: [10.0, 40.0]   # [N]
        duration: [1.0, 3.0]  # [s]
        direction: [0.0, 0.0, -1.0]   # the force the tool exerts, base frame (unit)

The cycle is cut into ``count + press.count`` equal slots, one event in each (which slots
hold presses is drawn too), starting at a uniform time that leaves :data:`GAP` seconds to the
slot's edges, so events never overlap and a detector has time to settle between them. A push
acts at a uniform point of the link's capsule surface (uniform along the axis, uniform
around it), and the arm exerts its force outward: along the surface normal at the push's
start, tilted by a random tangential part (a hand pushes the arm inward, not always square).
Its envelope is :func:`~nullspace_collision.sim.contact.pulse_window`.

A push or press that would drive a joint torque beyond :data:`LIMIT_MARGIN` of the URDF
effort limit (rigid-body and friction torque of the true arm plus the contact torque) is
drawn again, so the simulator's limit check holds; the pushes of a cycle are returned as one
pulsed :class:`~nullspace_collision.sim.contact.Contact` per link (``push_<link>``, kind
``collision``) and the presses as one at the TCP (``tool_press``, kind ``manipulation``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..arrays import FloatArray
from ..core.model import RobotModel
from .arm import moving_links
from .contact import Contact, Pulse, pulse_window
from .fields import Fields
from .motion import Segment, program_duration, sample_program
from .truth import Truth

__all__ = ['GAP', 'LIMIT_MARGIN', 'PUSH_KEYS', 'Capsule', 'parse_pushes']


#: The keys of a ``pushes`` mapping.
PUSH_KEYS = ('count', 'seed', 'force', 'duration', 'ramp', 'links', 'press')
_PRESS = ('count', 'force', 'duration', 'direction')
_CAPSULE = ('from', 'to', 'radius')

#: Least time between an event and its slot's edges [s].
GAP = 0.5
#: Fraction of the URDF effort limit a drawn event may use at most.
LIMIT_MARGIN = 0.95
#: Draws per event before the description is refused as impossible within the limits.
MAX_DRAWS = 200
#: Weight of the random tangential part of a push's direction (0: square to the surface).
TILT = 0.5
#: Rate at which the limits are checked along an event [Hz].
CHECK_RATE = 100.0


@dataclass(frozen=True)
class Capsule:
    """Where a hand may touch a link: a cylinder of ``radius`` about a segment, link axes.

    Attributes:
        link: the link (pinocchio frame).
        start, end: the segment's ends in the link's axes [m], (3,).
        radius: distance of the surface from the segment [m].
    """

    link: str
    start: FloatArray
    end: FloatArray
    radius: float

    def draw(self, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        """Return a point on the surface and its outward unit normal, link axes [m]."""
        axis = self.end - self.start
        length = float(np.linalg.norm(axis))
        normal = rng.normal(size=3)
        if length > 0.0:
            unit = axis / length
            normal -= (normal @ unit) * unit
        normal /= np.linalg.norm(normal)
        point = self.start + rng.uniform() * axis + self.radius * normal
        return point, normal


def _range(f: Fields, name: str, default: Sequence[float] | None, low: float, high: float,
           unit: str) -> tuple[float, float]:
    values = f.vector(name, 2, default if default is not None else f.raw(name), low=low,
                      high=high, unit=unit)
    if values[0] > values[1]:
        f.fail(name, values.tolist(), f'[lowest, highest] with lowest <= highest [{unit}]')
    return float(values[0]), float(values[1])


def _capsules(f: Fields, model: RobotModel) -> list[Capsule]:
    raw = f.raw('links')
    moving = moving_links(model)
    if not isinstance(raw, dict) or not raw:
        f.fail('links', raw, 'a mapping from link name to its capsule (from, to, radius)')
    out = []
    for link, entry in raw.items():
        if link not in moving:
            f.fail(f'links.{link}', link, f'a link moved by a joint ({", ".join(moving)})')
        g = Fields(entry, f.source, f.key(f'links.{link}'), _CAPSULE)
        out.append(Capsule(str(link), g.vector('from', 3, low=-0.3, high=0.3, unit='m'),
                           g.vector('to', 3, low=-0.3, high=0.3, unit='m'),
                           g.number('radius', low=0.0, high=0.2, unit='m')))
    return out


class _LimitCheck:
    """Whether a force pulse at a point keeps every joint torque within the margin."""

    def __init__(self, truth: Truth, program: Sequence[Segment]) -> None:
        self.truth = truth
        self.program = program
        self.limit = LIMIT_MARGIN * truth.model.effort_limit

    def motion(self, start: float, duration: float) -> tuple[FloatArray, FloatArray]:
        """Return the sample times and the torque of the motion alone over an event."""
        t = start + np.arange(max(2, int(np.ceil(duration * CHECK_RATE)))) / CHECK_RATE
        traj = sample_program(self.program, t, self.truth.model)
        tau = (self.truth.model.inverse_dynamics(traj.q, traj.dq, traj.ddq)
               + self.truth.friction_torque(traj.dq))
        return traj.q, tau

    def holds(self, q: FloatArray, tau: FloatArray, window: FloatArray, frame: str,
              offset: FloatArray, force: FloatArray) -> bool:
        """Return whether ``tau`` plus the pulse's torque stays within the limits."""
        jac = self.truth.model.point_jacobian(q, frame, offset)[:, :3]
        total = tau + window[:, None] * (force @ jac)
        return bool(np.all(np.abs(total) <= self.limit))


def _slots(f: Fields, cycle: float, count: int, longest: float) -> FloatArray:
    """Return the start of each of ``count`` equal slots of the cycle [s], checked."""
    slot = cycle / count
    if slot < longest + 2.0 * GAP:
        f.fail('count', count, f'at most {int(cycle // (longest + 2.0 * GAP))} events in the '
               f'{cycle:.1f} s cycle (each needs its duration plus {GAP:g} s on both sides)')
    return np.arange(count, dtype=float) * slot


def _start(rng: np.random.Generator, slot_start: float, slot: float, duration: float) -> float:
    return float(slot_start + GAP + rng.uniform() * (slot - duration - 2.0 * GAP))


@dataclass(frozen=True)
class _Events:
    """What the ``pushes`` mapping says: ranges, capsules, and the presses."""

    count: int
    force: tuple[float, float]
    duration: tuple[float, float]
    ramp: tuple[float, float]
    capsules: tuple[Capsule, ...]
    press_count: int = 0
    press_force: tuple[float, float] = (0.0, 0.0)
    press_duration: tuple[float, float] = (0.0, 0.0)
    direction: FloatArray = field(default_factory=lambda: np.zeros(3))


def _read(f: Fields, model: RobotModel) -> _Events:
    base = _Events(count=f.integer('count', low=0, high=10000),
                   force=_range(f, 'force', None, 0.0, 500.0, 'N'),
                   duration=_range(f, 'duration', None, 0.01, 60.0, 's'),
                   ramp=_range(f, 'ramp', (0.1, 0.3), 0.0, 30.0, 's'),
                   capsules=tuple(_capsules(f, model)))
    if not f.has('press'):
        return base
    g = f.sub('press', _PRESS)
    direction = g.vector('direction', 3, low=-1.0, high=1.0)
    if abs(float(np.linalg.norm(direction)) - 1.0) > 1e-6:
        g.fail('direction', direction.tolist(), 'a unit vector (base frame)')
    return replace(base, press_count=g.integer('count', low=0, high=10000),
                   press_force=_range(g, 'force', None, 0.0, 500.0, 'N'),
                   press_duration=_range(g, 'duration', None, 0.01, 60.0, 's'),
                   direction=direction)


def _draw(f: Fields, rng: np.random.Generator, spec: _Events, check: _LimitCheck,
          start: float, length: float, press: bool) -> tuple[str, Pulse]:
    """Draw one event's point and force until it fits the torque limits; return it."""
    model = check.truth.model
    q, tau = check.motion(start, length)
    for _ in range(MAX_DRAWS):
        rise = min(float(rng.uniform(*spec.ramp)), 0.5 * length)
        window = pulse_window(np.arange(q.shape[0]) / CHECK_RATE, length, rise)
        if press:
            frame, offset = model.tip_frame, np.array(model.tcp_offset, dtype=float)
            peak = float(rng.uniform(*spec.press_force)) * spec.direction
        else:
            capsule = spec.capsules[int(rng.integers(len(spec.capsules)))]
            frame = capsule.link
            offset, normal = capsule.draw(rng)
            outward = model.frame_pose(q[0], frame)[:3, :3] @ normal
            tilted = outward + TILT * rng.normal(size=3)
            peak = float(rng.uniform(*spec.force)) * tilted / np.linalg.norm(tilted)
        if check.holds(q, tau, window, frame, offset, peak):
            offset.setflags(write=False)
            peak.setflags(write=False)
            return frame, Pulse(start=start, duration=length, ramp=rise, offset=offset,
                                force=peak)
    f.fail('press.force' if press else 'force',
           list(spec.press_force if press else spec.force),
           f'forces the arm can take within {LIMIT_MARGIN:g} of its joint torque limits (no '
           f'draw fits the event at {start:.2f} s)')


def parse_pushes(f: Fields, truth: Truth, program: Sequence[Segment]) -> tuple[Contact, ...]:
    """Draw the pushes and presses that the ``pushes`` mapping describes.

    Args:
        f: the ``pushes`` mapping.
        truth: the simulated arm (kinematics, dynamics and limits).
        program: the planned motion of one cycle.

    Returns:
        One pulsed contact per link that got pushes (in the order of ``links``), then the
        tool presses' contact if any.

    Raises:
        ConfigError: a malformed description, more events than fit in the cycle, or an event
            that cannot be drawn within the joint torque limits.
    """
    rng = np.random.default_rng(f.integer('seed', low=0))
    spec = _read(f, truth.model)
    total = spec.count + spec.press_count
    if total == 0:
        return ()
    cycle = program_duration(program)
    starts = _slots(f, cycle, total, max(spec.duration[1], spec.press_duration[1]))
    slot = cycle / total
    is_press = rng.permutation(np.arange(total) < spec.press_count)
    check = _LimitCheck(truth, program)
    pulses: dict[str, list[Pulse]] = {c.link: [] for c in spec.capsules}
    presses: list[Pulse] = []
    for k in range(total):
        press = bool(is_press[k])
        length = float(rng.uniform(*(spec.press_duration if press else spec.duration)))
        start = _start(rng, float(starts[k]), slot, length)
        frame, pulse = _draw(f, rng, spec, check, start, length, press)
        (presses if press else pulses[frame]).append(pulse)
    contacts = [Contact(f'push_{link}', 'collision', link, items[0].offset, pulses=tuple(items))
                for link, items in pulses.items() if items]
    if presses:
        contacts.append(Contact('tool_press', 'manipulation', truth.model.tip_frame,
                                presses[0].offset, pulses=tuple(presses)))
    return tuple(contacts)
