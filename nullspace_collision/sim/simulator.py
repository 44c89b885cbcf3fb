# SPDX-License-Identifier: BSD-3-Clause
r"""The simulated arm: a scenario played on the true hardware, reported like the driver.

Per sample, with the arm under ideal joint position control (it follows the program and
does not yield to contact forces):

.. math::

    \tau = \mathrm{RNEA}_{true}(q, \dot q, \ddot q) + \tau_{f,true}(\dot q)
           + J_{tcp}^T f_{manip} + \textstyle\sum_c J_c^T f_c, \qquad
    i(t) = \tau(t - d) / K_{\tau,true}

with :math:`d` the truth's ``current_delay`` (the drive's current filter, modelled as a pure
delay: the torque is evaluated at ``t - d`` on the closed cycle, wrapping round to its end),
and the driver reports ``q + n_q``, ``dq + n_dq`` and ``i + n_i`` rounded to whole mA and
to float32 (:class:`~nullspace_collision.sim.truth.NoiseLevels`). Time stamps start at
:data:`EPOCH_NS`; sample ``k`` is at ``t = k / rate_hz``.

A run is a whole number of cycles of the scenario's program (closed: it ends where it
starts), each padded to a whole number of samples; the noise of cycle ``c`` comes from
``numpy.random.default_rng([seed, c])``, so :meth:`Simulator.run` and
:meth:`Simulator.stream` give the same values sample by sample, and the same seed gives the
same arrays.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, fields
from itertools import count
import math
from pathlib import Path
from typing import Any, get_type_hints

import numpy as np
from numpy.typing import NDArray

from ..arrays import FloatArray
from ..exceptions import ConfigError, InvalidValue
from ..values import is_number
from .contact import ContactForces, evaluate_contacts
from .motion import Trajectory, sample_program
from .scenario import Scenario, check_rate, load_scenario
from .truth import Truth

__all__ = ['EPOCH_NS', 'SimRun', 'SimSample', 'Simulator']


#: Stamp of the first sample [ns]: 2023-11-14T22:13:20Z, so bags show a plausible date.
EPOCH_NS = 1_700_000_000_000_000_000


@dataclass(frozen=True, eq=False)
class SimSample:
    """One sample of a run (the fields of :class:`SimRun` without the time axis).

    Attributes: see :class:`SimRun`.
    """

    stamp_ns: int
    t: float
    cycle: int
    joint_names: tuple[str, ...]
    q: FloatArray
    dq: FloatArray
    effort: FloatArray
    tau: FloatArray
    command: int
    manipulation_wrench: FloatArray
    collision_wrench: FloatArray
    contact_link: str
    contact_point: FloatArray
    collision: bool
    manipulation: bool
    q_true: FloatArray
    dq_true: FloatArray
    ddq_true: FloatArray
    payload_mass: float
    payload_com: FloatArray
    contact_names: tuple[str, ...]
    contact_kinds: tuple[str, ...]
    contact_forces: FloatArray


#: Fields of SimSample that are plain Python scalars, and their type.
_SCALARS: dict[str, type] = {name: kind for name, kind in get_type_hints(SimSample).items()
                             if kind in (bool, int, float, str)}

#: Fields of SimRun that are not per-sample arrays.
_META = ('scenario', 'seed', 'rate_hz', 'joint_names', 'contact_names', 'contact_kinds')


@dataclass(frozen=True, eq=False)
class SimRun:
    """A whole run as read-only arrays with a leading time axis (N samples, n joints).

    Attributes:
        scenario: the scenario's name.
        seed: the noise seed.
        rate_hz: sample rate [Hz].
        joint_names: joint order of every (N, n) array.
        contact_names: the scenario's contacts, order of :attr:`contact_forces`.
        contact_kinds: ``'manipulation'`` or ``'collision'`` per contact.
        stamp_ns: time stamps [ns] from :data:`EPOCH_NS`, int64, (N,).
        t: time since the start [s], (N,).
        cycle: cycle index per sample, (N,).
        q: reported joint positions [rad] (noisy), (N, n).
        dq: reported joint velocities [rad/s] (noisy), (N, n).
        effort: reported motor currents [A] (noisy, quantised), (N, n).
        tau: true joint torque at ``t`` [N·m] (noise-free), (N, n); the reported current is
            ``tau(t - current_delay) / K_tau,true`` plus noise (:mod:`.truth`).
        command: command number, (N,).
        manipulation_wrench: ``[fx fy fz mx my mz]`` the tool exerts at the TCP, base frame
            [N, N·m], (N, 6).
        collision_wrench: the same for collision forces, about :attr:`contact_point`, (N, 6).
        contact_link: the collision's link per sample (``''`` when none), (N,).
        contact_point: the collision point, base frame [m] (NaN when none), (N, 3).
        collision: a collision force acts, (N,).
        manipulation: a manipulation force acts, (N,).
        q_true, dq_true, ddq_true: the true joint motion [rad, rad/s, rad/s²], (N, n).
        payload_mass: the payload on the flange [kg], (N,).
        payload_com: its centre of mass in ``link_eef`` [m], (N, 3).
        contact_forces: force the arm exerts at each contact, base frame [N], (N, C, 3).
    """

    scenario: str
    seed: int
    rate_hz: float
    joint_names: tuple[str, ...]
    contact_names: tuple[str, ...]
    contact_kinds: tuple[str, ...]
    stamp_ns: NDArray[np.int64]
    t: FloatArray
    cycle: NDArray[np.int64]
    q: FloatArray
    dq: FloatArray
    effort: FloatArray
    tau: FloatArray
    command: NDArray[np.int64]
    manipulation_wrench: FloatArray
    collision_wrench: FloatArray
    contact_link: NDArray[np.str_]
    contact_point: FloatArray
    collision: NDArray[np.bool_]
    manipulation: NDArray[np.bool_]
    q_true: FloatArray
    dq_true: FloatArray
    ddq_true: FloatArray
    payload_mass: FloatArray
    payload_com: FloatArray
    contact_forces: FloatArray

    def __post_init__(self) -> None:
        for name in self.array_fields():
            getattr(self, name).setflags(write=False)

    @classmethod
    def array_fields(cls) -> tuple[str, ...]:
        """Return the names of the per-sample array fields."""
        return tuple(f.name for f in fields(cls) if f.name not in _META)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Return the time span covered [s] (samples times the period)."""
        return len(self) / self.rate_hz

    def sample(self, k: int) -> SimSample:
        """Return sample ``k`` as a :class:`SimSample`."""
        values = {name: getattr(self, name)[k] for name in self.array_fields()}
        for name, kind in _SCALARS.items():
            values[name] = kind(values[name])
        return SimSample(joint_names=self.joint_names, contact_names=self.contact_names,
                         contact_kinds=self.contact_kinds, **values)

    def contact_peak(self) -> dict[str, float]:
        """Return the largest force magnitude of each contact over the run [N]."""
        if not self.contact_names:
            return {}
        peaks = np.linalg.norm(self.contact_forces, axis=-1).max(axis=0, initial=0.0)
        return {name: float(p) for name, p in zip(self.contact_names, peaks, strict=True)}


@dataclass(frozen=True, eq=False)
class _Cycle:
    """The noise-free truth of one cycle (N_c samples).

    Attributes:
        t: time within the cycle [s], (N_c,).
        truth: every per-sample field of :class:`SimRun` but those each cycle reports anew
            (``stamp_ns``, ``t``, ``cycle`` and the noisy ``q``, ``dq``, ``effort``), by field
            name: the same in every cycle.
        friction: the friction part of ``truth['tau']`` [N·m], (N_c, n).
        contact_torque: the contacts' part of it, ``sum J^T f`` [N·m], (N_c, n).
        current: the noise-free current the driver reports, ``tau(t - delay) / K_tau``
            [A], (N_c, n).
    """

    t: FloatArray
    truth: dict[str, NDArray[Any]]
    friction: FloatArray
    contact_torque: FloatArray
    current: FloatArray


class Simulator:
    """Plays a scenario on the simulated arm (the xArm 6 unless its truth names a URDF).

    Args:
        scenario: a :class:`Scenario`, or a name or path for :func:`load_scenario`.
        seed: noise seed (same seed, same arrays).
        rate_hz: sample rate [Hz] (default: the scenario's, 100 Hz unless it says otherwise).
        noise: False reports the exact signals (no noise, no quantisation, no float32).

    Attributes:
        scenario: the scenario.
        truth: the simulated hardware (:class:`~nullspace_collision.sim.truth.Truth`).
        joint_names: joint order of every vector.
        rate_hz: sample rate [Hz].
        period_ns: sample period [ns].
        cycle_samples: samples per cycle.

    Raises:
        InvalidValue: a rate that is not in (0, 1000] Hz with a whole-nanosecond period.
        ConfigError: the scenario drives a joint beyond its effort or velocity limit.
    """

    def __init__(self, scenario: Scenario | str | Path, *, seed: int = 0,
                 rate_hz: float | None = None, noise: bool = True) -> None:
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        if not is_number(seed, integer=True) or seed < 0:
            raise InvalidValue('seed', seed, 'a non-negative integer')
        self.seed = int(seed)
        self.rate_hz = check_rate(self.scenario.rate_hz if rate_hz is None else rate_hz)
        self.period_ns = round(1e9 / self.rate_hz)
        self.noise = bool(noise)
        self.truth: Truth = self.scenario.truth
        self.joint_names = self.truth.joint_names
        self.cycle_samples = max(1, math.ceil(self.scenario.cycle_duration * self.rate_hz
                                              - 1e-9))
        self._cycle = self._true_cycle()

    # -- the truth -----------------------------------------------------------------------
    def _payloads(self, segment: NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
        masses = np.array([s.payload.mass for s in self.scenario.program])
        coms = np.array([s.payload.com for s in self.scenario.program], dtype=float)
        return masses[segment], coms[segment].reshape(-1, 3)

    def _torque(self, t: FloatArray) -> tuple[Trajectory, ContactForces, FloatArray,
                                             FloatArray, FloatArray, FloatArray]:
        """Return the motion, contacts, payload, friction and joint torque at cycle times ``t``."""
        sc, truth = self.scenario, self.truth
        traj = sample_program(sc.program, t, truth.model)
        contacts = evaluate_contacts(sc.contacts, truth.model, traj)
        mass, com = self._payloads(traj.segment)
        friction = truth.friction_torque(traj.dq)
        tau = friction + contacts.torque
        keys = np.concatenate([mass[:, None], com], axis=1)
        for key in np.unique(keys, axis=0):
            rows = np.all(keys == key, axis=1)
            model = truth.with_payload(float(key[0]), tuple(key[1:]))
            tau[rows] += model.inverse_dynamics(traj.q[rows], traj.dq[rows], traj.ddq[rows])
        return traj, contacts, mass, com, friction, tau

    def _true_cycle(self) -> _Cycle:
        """Return the noise-free truth of one cycle (computed once, in the constructor).

        The current the driver reports at ``t`` is the torque at ``t - current_delay``,
        taken from the closed cycle (which repeats every ``cycle_samples / rate_hz``).
        """
        t = np.arange(self.cycle_samples) / self.rate_hz
        traj, contacts, mass, com, friction, tau = self._torque(t)
        self._check_limits(traj.dq, tau, t)
        delay = self.truth.current_delay
        if delay > 0.0:
            lagged = np.mod(t - delay, self.cycle_samples / self.rate_hz)
            order = np.argsort(lagged, kind='stable')  # ascending, as the IK path needs
            reported = np.empty_like(tau)
            reported[order] = self._torque(lagged[order])[-1]
        else:
            reported = tau
        run_fields = set(SimRun.array_fields())
        arrays = {'q_true': traj.q, 'dq_true': traj.dq, 'ddq_true': traj.ddq, 'tau': tau,
                  'command': traj.command, 'payload_mass': mass, 'payload_com': com,
                  'contact_forces': contacts.forces}
        arrays.update({f.name: getattr(contacts, f.name) for f in fields(contacts)
                       if f.name in run_fields})
        return _Cycle(t=t, truth=arrays, friction=friction, contact_torque=contacts.torque,
                      current=reported / self.truth.torque_constants)

    def _check_limits(self, dq: FloatArray, tau: FloatArray, t: FloatArray) -> None:
        model = self.truth.model
        for name, values, limit, unit in (('joint torque', tau, model.effort_limit, 'N·m'),
                                          ('joint velocity', dq, model.velocity_limit, 'rad/s')):
            over = np.abs(values) > limit
            if np.any(over):
                k, j = np.argwhere(over)[0]
                msg = (f'{self.scenario.source}: {name} of {self.joint_names[j]} reaches '
                       f'{values[k, j]:.3f} {unit} at t = {t[k]:.3f} s, beyond its limit '
                       f'{limit[j]:g} {unit}: lower the forces or the speed')
                raise ConfigError(msg)

    # -- reporting -----------------------------------------------------------------------
    def _chunk(self, cycle: int) -> SimRun:
        """Return cycle ``cycle`` of the endless run, reported with its own noise."""
        arrays = self._cycle.truth
        size = self.cycle_samples
        n = len(self.joint_names)
        current = self._cycle.current.copy()
        q, dq = arrays['q_true'].copy(), arrays['dq_true'].copy()
        if self.noise:
            levels = self.truth.noise
            rng = np.random.default_rng([self.seed, cycle])
            q += rng.normal(0.0, levels.position_std, (size, n))
            dq += rng.normal(0.0, levels.velocity_std, (size, n))
            current = current + rng.normal(0.0, levels.current_std, (size, n))
            if levels.current_quantum > 0.0:
                current = np.round(current / levels.current_quantum) * levels.current_quantum
            if levels.float32:
                q, dq, current = (a.astype(np.float32).astype(np.float64)
                                  for a in (q, dq, current))
        index = cycle * size + np.arange(size, dtype=np.int64)
        reported = {
            'stamp_ns': EPOCH_NS + index * self.period_ns, 't': index / self.rate_hz,
            'cycle': np.full(size, cycle, dtype=np.int64), 'q': q, 'dq': dq, 'effort': current}
        copied = {name: values.copy() for name, values in arrays.items()}
        return SimRun(
            scenario=self.scenario.name, seed=self.seed, rate_hz=self.rate_hz,
            joint_names=self.joint_names,
            contact_names=tuple(c.name for c in self.scenario.contacts),
            contact_kinds=tuple(c.kind for c in self.scenario.contacts),
            **reported, **copied)

    @property
    def default_duration(self) -> float:
        """Return the duration of a default run: ``cycles`` whole cycles [s]."""
        return self.scenario.cycles * self.cycle_samples / self.rate_hz

    def run(self, duration: float | None = None) -> SimRun:
        """Return the run as arrays.

        Args:
            duration: how long [s]; default :attr:`default_duration` (the scenario's
                ``cycles``). Longer runs repeat the cycle.

        Raises:
            InvalidValue: ``duration`` is not positive and finite.
        """
        if duration is None:
            samples = self.scenario.cycles * self.cycle_samples
        else:
            if not (is_number(duration) and math.isfinite(duration) and duration > 0.0):
                raise InvalidValue('duration', duration, 'a positive time [s]')
            samples = max(1, round(duration * self.rate_hz))
        cycles = math.ceil(samples / self.cycle_samples)
        chunks = [self._chunk(c) for c in range(cycles)]
        first = chunks[0]
        values: dict[str, Any] = {
            name: np.concatenate([getattr(c, name) for c in chunks])[:samples]
            for name in SimRun.array_fields()}
        meta: dict[str, Any] = {name: getattr(first, name) for name in _META}
        return SimRun(**meta, **values)

    def stream(self, loop: bool | None = None) -> Iterator[SimSample]:
        """Yield the run sample by sample (the same values as :meth:`run`).

        Args:
            loop: repeat the cycle forever; default: the scenario's ``loop`` (else it stops
                after the scenario's ``cycles``).
        """
        forever = self.scenario.loop if loop is None else bool(loop)
        for cycle in count():
            if not forever and cycle >= self.scenario.cycles:
                return
            chunk = self._chunk(cycle)
            for k in range(len(chunk)):
                yield chunk.sample(k)

    def true_torque_parts(self) -> dict[str, FloatArray]:
        """Return the noise-free parts of the joint torque over one cycle [N·m], (N_c, n).

        Keys: ``rigid_body`` (RNEA of the true model with payload), ``friction``,
        ``contacts`` (``sum J^T f``), ``total``.
        """
        cyc = self._cycle
        tau = cyc.truth['tau']
        rigid = tau - cyc.friction - cyc.contact_torque
        return {'rigid_body': rigid, 'friction': cyc.friction.copy(),
                'contacts': cyc.contact_torque.copy(), 'total': tau.copy()}
