# SPDX-License-Identifier: BSD-3-Clause
r"""Contacts: a force gauge modelled as a stiff spring, and step or impulse forces.

Every force here is the force **the arm exerts** on the environment, as a force gauge reads
it (the environment pushes back with the opposite force). It enters the joint torque as
:math:`J_p^T [f; 0]` with :math:`J_p` the Jacobian of the contact point ``p``, rows
``[v; w]`` in base-aligned axes (Okabe and Honda 2026, eq. (4)).

A :class:`Gauge` is a spring whose tip face is a disc of ``radius`` centred at ``position``,
normal ``axis`` (the direction in which the arm compresses it). A contact point ``p`` whose
distance from the gauge's axis line is at most ``radius`` compresses it by

.. math:: d = \max(0, a \cdot (p - c)), \qquad f = k\, d\, a,

so pressing into it at speed ``v`` ramps the force up at ``k v`` and the peak is ``k`` times
the deepest penetration along the path. Only the contact points a scenario lists touch a
gauge; the arm's other surfaces pass through it.

A contact may instead carry :class:`Pulse` s: forces that rise and fall smoothly, each at a
point of its own on the contact's link (a hand pushing the arm here and there). A pulse of
peak force :math:`f` from :math:`t_0` for :math:`T` seconds with ramps of :math:`r` seconds is

.. math:: f(t) = w(t - t_0) f, \qquad
          w(s) = \tfrac12\left(1 - \cos\frac{\pi \min(s, T - s, r)}{r}\right)
          \text{ on } [0, T), \; 0 \text{ elsewhere},

a raised-cosine rise, a plateau and a raised-cosine fall.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..arrays import FloatArray
from ..core.model import RobotModel
from .motion import Trajectory

__all__ = ['Contact', 'ContactForces', 'Gauge', 'Pulse', 'evaluate_contacts', 'pulse_window']

ContactKind = Literal['manipulation', 'collision']


@dataclass(frozen=True)
class Gauge:
    """A force gauge fixed in the cell: a linear spring along ``axis``.

    Attributes:
        name: the gauge's name in the scenario.
        position: centre of its tip face at rest, base frame [m], (3,).
        axis: unit direction in which the arm compresses it, base frame, (3,).
        stiffness: spring rate [N/m].
        radius: radius of the tip face [m]; points farther from the axis line do not touch.
    """

    name: str
    position: FloatArray
    axis: FloatArray
    stiffness: float
    radius: float

    def penetration(self, points: ArrayLike) -> FloatArray:
        """Return the compression [m] caused by contact points (..., 3) [m] (0 if apart)."""
        rel = np.asarray(points, dtype=float) - self.position
        depth = rel @ self.axis
        lateral = np.linalg.norm(rel - depth[..., None] * self.axis, axis=-1)
        return np.where((depth > 0.0) & (lateral <= self.radius), depth, 0.0)

    def force(self, points: ArrayLike) -> FloatArray:
        """Return the force [N] the arm exerts on the gauge at each point (..., 3)."""
        return self.stiffness * self.penetration(points)[..., None] * self.axis


def pulse_window(s: ArrayLike, duration: float, ramp: float) -> FloatArray:
    """Return the pulse envelope ``w`` in [0, 1] at times ``s`` since its start [s].

    Args:
        s: time since the pulse began [s].
        duration: how long it lasts [s] (``> 0``).
        ramp: rise and fall time [s]; ``0`` gives a rectangle. Longer than half the
            duration, the pulse is a raised cosine that peaks at mid-pulse.
    """
    time = np.asarray(s, dtype=float)
    inside = (time >= 0.0) & (time < duration)
    if ramp <= 0.0:
        return inside.astype(float)
    edge = np.minimum(np.minimum(time, duration - time), ramp)
    return np.where(inside, 0.5 * (1.0 - np.cos(np.pi * np.clip(edge, 0.0, ramp) / ramp)), 0.0)


@dataclass(frozen=True)
class Pulse:
    """A force that rises, holds and falls at one point of a contact's link.

    Attributes:
        start: when it begins, time within the cycle [s].
        duration: how long it lasts [s].
        ramp: rise and fall time [s] (see :func:`pulse_window`).
        offset: the point in the link's axes [m], (3,).
        force: the peak force the arm exerts there, base frame [N], (3,).
    """

    start: float
    duration: float
    ramp: float
    offset: FloatArray
    force: FloatArray

    @property
    def end(self) -> float:
        """Return when the pulse is over [s]."""
        return self.start + self.duration

    def window(self, t: ArrayLike) -> FloatArray:
        """Return the envelope in [0, 1] at cycle times ``t`` [s]."""
        return pulse_window(np.asarray(t, dtype=float) - self.start, self.duration, self.ramp)


@dataclass(frozen=True)
class Contact:
    """A place on the arm where a force acts: on a gauge, or as a step/impulse.

    Attributes:
        name: the contact's name in the scenario.
        kind: ``'manipulation'`` (the tool's task force, at the TCP) or ``'collision'``.
        frame: the link (pinocchio frame) the point is fixed to.
        offset: the point in ``frame`` axes [m], (3,).
        gauge: the gauge this point presses, or None for a prescribed force.
        force: the prescribed force the arm exerts, base frame [N], (3,), or None.
        start: when the prescribed force begins, time within the cycle [s].
        duration: how long it lasts [s]; None: until the end of the cycle (a step).
        pulses: the pulses of a pulsed contact, in time order, each at a point of its own
            (then ``gauge`` and ``force`` are None and ``offset`` is the first pulse's).
    """

    name: str
    kind: ContactKind
    frame: str
    offset: FloatArray
    gauge: Gauge | None = None
    force: FloatArray | None = None
    start: float = 0.0
    duration: float | None = None
    pulses: tuple[Pulse, ...] = ()

    def offsets(self, t: ArrayLike) -> FloatArray:
        """Return the contact point in the link's axes at cycle times ``t`` [m], (N, 3).

        A pulsed contact's point is that of the pulse under way, or of the last one that
        began (the first before any began); any other contact's point is fixed.
        """
        time = np.asarray(t, dtype=float)
        if not self.pulses:
            return np.broadcast_to(self.offset, (time.size, 3)).copy()
        starts = np.array([p.start for p in self.pulses])
        index = np.maximum(np.searchsorted(starts, time, side='right') - 1, 0)
        return np.array([p.offset for p in self.pulses])[index]

    def forces(self, t: ArrayLike, points: ArrayLike) -> FloatArray:
        """Return the force the arm exerts at this contact [N], (N, 3).

        Args:
            t: time within the cycle [s], (N,).
            points: the contact point in the base frame [m], (N, 3).
        """
        if self.gauge is not None:
            return self.gauge.force(points)
        time = np.asarray(t, dtype=float)
        if self.pulses:
            out = np.zeros((time.size, 3))
            for pulse in self.pulses:
                window = pulse.window(time)
                out += window[:, None] * pulse.force
            return out
        end = np.inf if self.duration is None else self.start + self.duration
        active = (time >= self.start) & (time < end)
        assert self.force is not None
        return active[:, None] * self.force


@dataclass(frozen=True)
class ContactForces:
    """The contact forces along a trajectory (N samples, C contacts).

    Attributes:
        names: contact names, (C,).
        forces: force each contact's point exerts, base frame [N], (N, C, 3).
        points: each contact point's position, base frame [m], (N, C, 3).
        torque: joint torque the arm spends on all contacts, ``sum J_p^T f`` [N·m], (N, n).
        manipulation_wrench: sum of the manipulation forces at the TCP ``[f; 0]``, (N, 6).
        collision_wrench: the collision forces as one wrench ``[f; m]`` about
            :attr:`contact_point`, (N, 6). With one collision contact at a time (every
            shipped scenario) ``J_c^T`` of that point times it is the collision torque; for
            simultaneous contacts on different links it is only their resultant (the
            :attr:`torque` always sums each contact with its own Jacobian).
        contact_point: the first touching collision contact's point [m], NaN if none, (N, 3).
        contact_link: its link, ``''`` if none, (N,).
        manipulation, collision: whether any such force is non-zero, (N,).
    """

    names: tuple[str, ...]
    forces: FloatArray
    points: FloatArray
    torque: FloatArray
    manipulation_wrench: FloatArray
    collision_wrench: FloatArray
    contact_point: FloatArray
    contact_link: NDArray[np.str_]
    manipulation: NDArray[np.bool_]
    collision: NDArray[np.bool_]


def evaluate_contacts(contacts: Sequence[Contact], model: RobotModel, trajectory: Trajectory,
                      cycle_time: ArrayLike | None = None) -> ContactForces:
    """Return the forces of ``contacts`` along ``trajectory``, and the torque they cost.

    Args:
        contacts: the scenario's contacts.
        model: the kinematic model (point positions and Jacobians).
        trajectory: the sampled motion.
        cycle_time: time within the cycle for prescribed forces [s] (default: ``t``).
    """
    time = trajectory.t if cycle_time is None else np.asarray(cycle_time, dtype=float)
    size, n = trajectory.q.shape
    count = len(contacts)
    forces = np.zeros((size, count, 3))
    points = np.zeros((size, count, 3))
    torque = np.zeros((size, n))
    for c, contact in enumerate(contacts):
        if contact.pulses:
            pose = model.frame_pose(trajectory.q, contact.frame)
            offsets = contact.offsets(time)
            points[:, c] = pose[:, :3, 3] + np.einsum('kij,kj->ki', pose[:, :3, :3], offsets)
        else:
            points[:, c] = model.frame_pose(trajectory.q, contact.frame,
                                            contact.offset)[:, :3, 3]
        forces[:, c] = contact.forces(time, points[:, c])
        touching = np.any(forces[:, c] != 0.0, axis=-1)
        if contact.pulses:
            for pulse in contact.pulses:  # each pulse at a point of its own
                window = pulse.window(time)
                on = window > 0.0
                if np.any(on):
                    jac = model.point_jacobian(trajectory.q[on], contact.frame, pulse.offset)
                    torque[on] += window[on, None] * (pulse.force @ jac[:, :3])
        elif np.any(touching):
            jac = model.point_jacobian(trajectory.q[touching], contact.frame, contact.offset)
            torque[touching] += np.einsum('kij,ki->kj', jac[:, :3], forces[touching, c])
    kinds = np.array([contact.kind for contact in contacts])
    active = np.any(forces != 0.0, axis=-1)  # (N, C)
    manip_cols = kinds == 'manipulation'
    coll_cols = kinds == 'collision'
    manipulation_wrench = np.zeros((size, 6))
    manipulation_wrench[:, :3] = forces[:, manip_cols].sum(axis=1)
    collision = np.any(active[:, coll_cols], axis=1) if np.any(coll_cols) else np.zeros(
        size, dtype=bool)
    manipulation = (np.any(active[:, manip_cols], axis=1) if np.any(manip_cols)
                    else np.zeros(size, dtype=bool))
    contact_point = np.full((size, 3), np.nan)
    contact_link = np.full(size, '', dtype=object)
    collision_wrench = np.zeros((size, 6))
    coll_index = np.flatnonzero(coll_cols)
    for k in np.flatnonzero(collision):
        touching = [c for c in coll_index if active[k, c]]
        ref = points[k, touching[0]]
        contact_point[k] = ref
        contact_link[k] = contacts[touching[0]].frame
        for c in touching:
            collision_wrench[k, :3] += forces[k, c]
            collision_wrench[k, 3:] += np.cross(points[k, c] - ref, forces[k, c])
    return ContactForces(
        names=tuple(contact.name for contact in contacts),
        forces=forces,
        points=points,
        torque=torque,
        manipulation_wrench=manipulation_wrench,
        collision_wrench=collision_wrench,
        contact_point=contact_point,
        contact_link=contact_link.astype(str),
        manipulation=manipulation,
        collision=collision,
    )
