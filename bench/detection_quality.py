# SPDX-License-Identifier: BSD-3-Clause
r"""Detection quality: the null-space detector against today's methods on the simulated xArm 6.

Every method sees the SAME compensated torque :math:`\tau_{ext} = K_\tau i - g(q) -
\tau_f(\dot q)` with the identified parameters of ``config/identified/xarm6_mock.yaml``
(the batch engine :meth:`DetectionPipeline.process` computes it once per run):

* ``ours``: :math:`\|\tau_n\| > \sigma`, task direction ``v = [0, 1, 0, 0, 0, 0]`` (the
  paper's), :math:`\sigma = 1.2 \max \|\tau_n\|` over a calibration run;
* ``residual``: direct residual, :math:`|\tau_{ext,i}| > \sigma_i` on any joint,
  :math:`\sigma_i = 1.2 \max |\tau_{ext,i}|`;
* ``mo<K>``: generalized momentum observer of gain ``K`` [1/s] on the same torque,
  :math:`|r_i| > \sigma_i`, :math:`\sigma_i = 1.2 \max |r_i|`;
* ``ortho``: ours with the orthogonal projection (least squares, gain 1), norm statistic;
* ``whitened``: ours with the whitened statistic (generalised least squares with the noise
  covariance of ``tau_ext`` estimated on the 10 mm/s collision-free calibration run).

Thresholds are calibrated on seed 0 and never evaluated on it (evaluation seeds 1, 2, 3),
with two calibration runs per speed: ``free`` (the U cycle's motion with no contact,
``free_motion``) and ``u_cycle`` (the collision-free U cycle, ``manipulation_only``: the tool
presses the gauge with 42 N, as in the paper's own calibration). Cases: tool presses of 5 to
60 N (false alarms), step collisions of 5 to 60 N at the TCP (along x and z), at link6 (the
paper's point, along y and x) and on links 5, 4 and 3, gauge ramps on link6, the fast U
cycles, a collision during the tool press, and the paper's blind spot (§5) constructed on the
xArm 6. Writes ``bench/results/detection_quality.json`` and ``docs/img/bench_delay_vs_force.png``.

Run: ``.venv/bin/python bench/detection_quality.py`` (``--quick`` for a smoke run).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import copy
from dataclasses import dataclass, field
from functools import partial
import os
from pathlib import Path
import sys
import time
from typing import Any

from benchinfo import bench_parser, finish, print_table, save_figure
import numpy as np
from numpy.typing import ArrayLike

from nullspace_collision.arrays import BoolArray, FloatArray
from nullspace_collision.calibration import noise_covariance
from nullspace_collision.config import (
    DetectorConfig,
    build_pipeline,
    load_detector_config,
    package_root,
)
from nullspace_collision.core.baselines import (
    MomentumObserver,
    ResidualThresholdDetector,
    calibrate_joint_thresholds,
)
from nullspace_collision.core.detector import (
    PAPER_SAFETY_FACTOR,
    CollisionDetector,
    DetectionPipeline,
)
from nullspace_collision.core.model import RobotModel
from nullspace_collision.core.nullspace import NullSpaceProjector
from nullspace_collision.exceptions import ConfigError
from nullspace_collision.sim import (
    Scenario,
    SimRun,
    Simulator,
    load_scenario,
    parse_scenario,
    sample_program,
)

NAME = 'detection_quality'
REPO = Path(__file__).resolve().parents[1]
PLOT = REPO / 'docs' / 'img' / 'bench_delay_vs_force.png'

#: The paper's safety factor on the calibration maximum.
FACTOR = PAPER_SAFETY_FACTOR
#: Time after a contact ends during which flags are neither detections nor false alarms
#: (the momentum observer's residual decays with 1/K) [s].
TAIL = 0.5
#: A flag this long after a collision ends still counts as its (late) detection [s].
GRACE = 0.2
#: Prescribed collisions: start times within the 39.75 s U cycle and duration [s].
STEP_TIMES = (4.0, 11.0, 18.0, 25.0, 32.0)
STEP_DURATION = 1.0
#: Peak forces of the shipped gauge scenarios at 10 N/mm (paper §4) [N].
LINK6_GAUGE_PEAK = 45.5
TCP_GAUGE_PEAK = 42.0
GAUGE_STIFFNESS = 10000.0
#: Blind-spot point: on the TCP's line of action along the task direction, 40 mm from it.
BLIND_DISTANCE = 0.04
#: The paper's figures for other methods (§5) [ms].
POWER_INDEX_DELAY_MS = 40.0
LEARNING_DELAY_MS = 10.0

#: Step collision locations: link, point in the link frame [m], force direction (base).
LOCATIONS: dict[str, tuple[str, tuple[float, float, float], tuple[float, float, float]]] = {
    'tcp_x': ('link_eef', (0.0, 0.0, 0.07), (1.0, 0.0, 0.0)),
    'tcp_z': ('link_eef', (0.0, 0.0, 0.07), (0.0, 0.0, -1.0)),
    'link6_y': ('link6', (0.0, -0.040, -0.015), (0.0, 1.0, 0.0)),
    'link6_x': ('link6', (0.0, -0.040, -0.015), (1.0, 0.0, 0.0)),
    'link5_x': ('link5', (0.03, 0.05, 0.0), (1.0, 0.0, 0.0)),
    'link4_x': ('link4', (-0.04, 0.0, -0.17), (1.0, 0.0, 0.0)),
    'link3_x': ('link3', (0.04, 0.17, 0.0), (1.0, 0.0, 0.0)),
}
LOCATION_TEXT = {
    'tcp_x': 'TCP, along x (across the task direction)',
    'tcp_z': 'TCP, along z (along the tool axis)',
    'link6_y': "link6, the paper's point, along y (parallel to the tool force)",
    'link6_x': "link6, the paper's point, along x",
    'link5_x': 'link5 (wrist housing), along x',
    'link4_x': 'link4 (mid-forearm), along x',
    'link3_x': 'link3 (elbow), along x',
}


@dataclass(frozen=True)
class Plan:
    """What to run (the full benchmark, or a smoke run with ``--quick``)."""

    seeds: tuple[int, ...] = (1, 2, 3)
    calibration_seed: int = 0
    forces: tuple[float, ...] = (5.0, 10.0, 20.0, 40.0, 60.0)
    gains: tuple[float, ...] = (10.0, 50.0)
    locations: tuple[str, ...] = tuple(LOCATIONS)
    manipulation_forces: tuple[float, ...] = (5.0, 10.0, 20.0, 42.0, 55.0)
    ramp_forces: tuple[float, ...] = (5.0, 10.0, 20.0, 45.5, 60.0)
    during_forces: tuple[float, ...] = (10.0, 20.0, 40.0)
    fast: tuple[str, ...] = ('paper_u_cycle_fast100', 'paper_u_cycle_fast250')
    terminal_1khz: bool = True
    paper_cycle: bool = True


QUICK = Plan(seeds=(1,), forces=(10.0, 40.0), locations=('tcp_x', 'link6_y'),
             manipulation_forces=(42.0,), ramp_forces=(45.5,), during_forces=(), fast=(),
             terminal_1khz=False, paper_cycle=False)


# -- configuration shared by the benchmarks --------------------------------------------------
def identified_config(threshold: float | None = None) -> DetectorConfig:
    """Return the detector configuration every benchmark uses.

    ``config/xarm6_nominal.yaml`` (the xArm 6, the paper's cam-follower TCP and task
    direction) with the identified compensation of ``config/identified/xarm6_mock.yaml``
    (torque constants, sigmoid friction, gravity base parameters).

    Args:
        threshold: the collision threshold [N·m], or None for the file's.
    """
    root = package_root()
    nominal = load_detector_config(root / 'config' / 'xarm6_nominal.yaml')
    changes: dict[str, Any] = {
        'gravity_compensation': 'identified',
        'gravity_parameters': str(root / 'config' / 'identified' / 'xarm6_mock.yaml'),
        'friction_compensation': True,
    }
    if threshold is not None:
        changes['threshold'] = float(threshold)
    return nominal.with_changes(changes)


def load_average() -> list[float]:
    """Return the 1, 5 and 15 min load averages, rounded."""
    return [round(v, 2) for v in os.getloadavg()]


# -- scenarios -----------------------------------------------------------------------------
def _data(name: str) -> dict[str, Any]:
    return copy.deepcopy(dict(load_scenario(name).data))


def _free_variant(base: str) -> Scenario:
    """Return ``base`` (a U cycle) without gauge and contacts: its collision-free motion."""
    data = _data(base)
    data['gauges'] = {}
    data['contacts'] = []
    return parse_scenario(data, source=f'{base} (no contact)', name=f'{base}_free')


def _manipulation_variant(base: str) -> Scenario:
    """Return ``base`` (a U cycle) with the manipulation press only (link6 stops short)."""
    data = _data(base)
    data['motion']['waypoints'][1] = list(_data('manipulation_only')['motion']['waypoints'][1])
    return parse_scenario(data, source=f'{base} (manipulation only)',
                          name=f'{base}_manipulation')


def gauge_variant(base: str, peak: float, default_peak: float) -> Scenario:
    """Return a gauge scenario whose press peaks at ``peak`` [N] (stiffness scaled)."""
    data = _data(base)
    data['gauges']['gauge']['stiffness'] = GAUGE_STIFFNESS * peak / default_peak
    return parse_scenario(data, source=f'{base} (gauge peak {peak:g} N)',
                          name=f'{base}_{peak:g}N')


def step_events(link: str, point: ArrayLike, direction: ArrayLike,
                forces: Sequence[float], *, base: str = 'free_motion',
                times: Sequence[float] = STEP_TIMES,
                duration: float = STEP_DURATION, kind: str = 'collision') -> Scenario:
    """Return ``base`` (one cycle) with one step of each force [N] at ``times`` [s].

    The steps act at ``point`` of ``link`` (link frame [m]) along the unit ``direction``
    (base frame); gauge contacts of ``base`` are kept.
    """
    if len(forces) > len(times):
        raise ValueError(f'forces: {len(forces)} levels, expected at most {len(times)}')
    data = _data(base)
    data['cycles'] = 1
    unit = np.asarray(direction, dtype=float)
    unit = unit / np.linalg.norm(unit)
    kept = [c for c in data.get('contacts') or [] if 'gauge' in c]
    steps = []
    for i, (force, start) in enumerate(zip(forces, times, strict=False)):
        step: dict[str, Any] = {'name': f'{kind}_{i}_{force:g}N', 'kind': kind,
                                'force': [float(v) for v in force * unit],
                                'start': float(start), 'duration': float(duration)}
        if kind == 'collision':
            step['link'] = link
            step['point'] = np.asarray(point, dtype=float).tolist()
        steps.append(step)
    data['contacts'] = [*kept, *steps]
    return parse_scenario(data, source=f'{base} (steps at {link})', name=f'{base}_{link}')


def reseeded(sim: Simulator, seed: int) -> Simulator:
    """Return ``sim`` with another noise seed, without recomputing its noise-free cycle.

    The true cycle a :class:`Simulator` computes in its constructor does not depend on the
    seed; only :meth:`Simulator.run`'s noise does (``default_rng([seed, cycle])``), so a
    shallow copy with ``seed`` changed gives the arrays ``Simulator(scenario, seed=seed)``
    would.
    """
    clone = copy.copy(sim)
    clone.seed = int(seed)
    return clone


# -- the blind spot ----------------------------------------------------------------------
def blind_spot_force(model: RobotModel, q: FloatArray, frame: str, offset: ArrayLike,
                     directions: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    r"""Return the contact force at a point whose torque a tool force along ``V`` explains.

    Solves :math:`J_c^T f = J^T V x` for a unit force ``f`` at the point (3 unknowns) and
    ``x`` (m unknowns): the right singular vector of :math:`[J_c^T \; -J^T V]` (n × (3 + m))
    with the smallest singular value. A relative singular value of zero means that
    :math:`\mathrm{span}(J_c^T) \cap \mathrm{span}(J^T V) \ne \{0\}` at this point: the
    collision ``f`` gives :math:`\tau_n = 0` (paper §5). With n = 6 and a full-rank TCP
    Jacobian this happens only on the line through the TCP along a task force direction.

    Args:
        model: the robot model (its TCP Jacobian).
        q: joint positions [rad], (n,).
        frame: the link of the contact point.
        offset: the point in ``frame`` axes [m].
        directions: task directions ``V``, (6, m).

    Returns:
        ``(f, x, relative_singular_value)``: unit force (base frame), the tool-force
        coordinates giving the same torque, and :math:`s_{min} / s_{max}`.
    """
    jac_c = model.point_jacobian(q, frame, offset)[:3]
    task = model.jacobian(q).T @ directions
    system = np.hstack([jac_c.T, -task])
    _, singular, vt = np.linalg.svd(system)
    solution = vt[-1]
    force = solution[:3]
    scale = float(np.linalg.norm(force))
    sign = 1.0 if force[int(np.argmax(np.abs(force)))] >= 0.0 else -1.0
    return (sign * force / scale, sign * solution[3:] / scale,
            float(singular[-1] / singular[0]))


def blind_spot_point(model: RobotModel, q: FloatArray, direction: FloatArray,
                     distance: float, frame: str = 'link6') -> FloatArray:
    """Return the point of ``frame`` (its axes [m]) ``distance`` from the TCP along ``direction``.

    Args:
        model: the robot model.
        q: joint positions [rad], (n,).
        direction: the task force direction (3,), base frame.
        distance: from the TCP along ``direction`` [m].
        frame: the link the point is fixed to.
    """
    tcp = model.tcp_pose(q)[:3, 3]
    pose = model.frame_pose(q, frame)
    unit = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    point = tcp + distance * unit
    return np.asarray(pose[:3, :3].T @ (point - pose[:3, 3]), dtype=float)


# -- methods -----------------------------------------------------------------------------
@dataclass
class Signals:
    """What each method thresholds, for one run (all from the same compensated torque)."""

    norm: FloatArray
    scale: FloatArray
    tau_ext: FloatArray
    observers: dict[str, FloatArray]
    ours_flags: BoolArray
    statistics: dict[str, FloatArray] = field(default_factory=dict)


@dataclass
class Methods:
    """The null-space pipeline and the baselines, all fed the pipeline's ``tau_ext``."""

    pipeline: DetectionPipeline
    gains: tuple[float, ...]
    observers: dict[str, MomentumObserver] = field(default_factory=dict)
    projectors: dict[str, NullSpaceProjector] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.observers = {f'mo{g:g}': MomentumObserver(self.pipeline.model, g)
                          for g in self.gains}
        directions = self.pipeline.projector.directions
        self.projectors = {'ortho': NullSpaceProjector(6, self.pipeline.model.n, directions,
                                                       projection='orthogonal')}

    def set_noise_covariance(self, run: SimRun) -> None:
        """Add ``whitened``, with the noise covariance of ``tau_ext`` on ``run``'s free samples."""
        batch = self.pipeline.torques(run.q, run.dq, run.effort)
        sigma = noise_covariance(batch.tau_ext[~run.collision])
        self.projectors['whitened'] = NullSpaceProjector(
            6, self.pipeline.model.n, self.pipeline.projector.directions,
            projection='whitened', noise_covariance=sigma)

    @property
    def names(self) -> tuple[str, ...]:
        """Return the method keys: ``ours``, ``residual``, ``mo<K>``, ``ortho``..."""
        return ('ours', 'residual', *self.observers, *self.projectors)

    def _statistics(self, run: SimRun, tau_ext: FloatArray) -> dict[str, FloatArray]:
        jac = self.pipeline.task_jacobian(run.q)
        out = {}
        for name, proj in self.projectors.items():
            out[name] = proj.statistic(proj.torque(jac, tau_ext))
        return out

    def signals(self, run: SimRun, threshold: float) -> Signals:
        """Run the batch engine once (ours at ``threshold``) and the observers on its torque."""
        self.pipeline.detector.threshold = threshold
        self.pipeline.reset()
        batch = self.pipeline.process(run.q, run.dq, run.effort)
        scale = np.maximum(1.0, batch.gain / self.pipeline.gain_limit)
        observers = {name: obs.run(run.stamp_ns, run.q, run.dq, batch.tau_ext)[0]
                     for name, obs in self.observers.items()}
        return Signals(norm=batch.norm, scale=scale, tau_ext=batch.tau_ext,
                       observers=observers, ours_flags=batch.collision,
                       statistics=self._statistics(run, batch.tau_ext))

    def calibrate(self, signals: Signals, mask: BoolArray) -> dict[str, Any]:
        """Return the thresholds of every method over the samples of ``mask``."""
        out: dict[str, Any] = {'ours': FACTOR * float(signals.norm[mask].max())}
        out['residual'] = calibrate_joint_thresholds(signals.tau_ext[mask], FACTOR)
        for name, r in signals.observers.items():
            out[name] = calibrate_joint_thresholds(r[mask], FACTOR)
        for name, values in signals.statistics.items():
            out[name] = FACTOR * float(values[mask].max())
        return out

    def flags(self, signals: Signals, thresholds: dict[str, Any],
              reuse_ours: bool) -> dict[str, BoolArray]:
        """Return each method's decision per sample under ``thresholds``."""
        if reuse_ours:
            ours = signals.ours_flags
        else:
            ours = CollisionDetector(thresholds['ours']).run(signals.norm, signals.scale)
        out = {'ours': np.asarray(ours, dtype=bool),
               'residual': ResidualThresholdDetector(thresholds['residual']).decide(
                   signals.tau_ext)}
        for name, r in signals.observers.items():
            out[name] = ResidualThresholdDetector(thresholds[name]).decide(r)
        for name, values in signals.statistics.items():
            out[name] = np.asarray(CollisionDetector(thresholds[name]).run(values), dtype=bool)
        return out


# -- scoring -----------------------------------------------------------------------------
def segments(mask: ArrayLike) -> list[tuple[int, int]]:
    """Return the ``[start, end)`` index ranges where ``mask`` is true."""
    m = np.concatenate([[0], np.asarray(mask, dtype=np.int8), [0]])
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))



def _dilate(mask: BoolArray, after: int) -> BoolArray:
    """Return ``mask`` extended by ``after`` samples past the end of each true run."""
    out = mask.copy()
    for _, end in segments(mask):
        out[end:end + after] = True
    return out


@dataclass(frozen=True)
class Case:
    """One evaluation case: a scenario and how to label its records."""

    name: str
    family: str
    group: str
    location: str = ''
    shape: str = ''
    level: float | None = None
    calibrations: tuple[str, ...] = ('free', 'u_cycle')


def score_run(run: SimRun, flags: dict[str, BoolArray], case: Case, calibration: str,
              seed: int) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Return the detection records (one per collision event) and false-alarm records."""
    rate = run.rate_hz
    tail = int(round(TAIL * rate))
    grace = int(round(GRACE * rate))
    size = len(run)
    magnitude = np.linalg.norm(run.contact_forces, axis=-1) if run.contact_names else \
        np.zeros((size, 0))
    collision_cols = [c for c, kind in enumerate(run.contact_kinds) if kind == 'collision']
    contact = run.collision | run.manipulation
    quiet = ~_dilate(contact, tail)
    near_collision = _dilate(run.collision, tail)
    manipulation = run.manipulation & ~near_collision
    phases = [(s, e) for s, e in segments(run.manipulation)
              if not np.any(near_collision[s:e])]
    events: list[tuple[int, int, float, int]] = []
    for c in collision_cols:
        for start, end in segments(magnitude[:, c] > 0.0):
            events.append((start, end, float(magnitude[start:end, c].max()), c))
    events.sort()
    detections: list[dict[str, Any]] = []
    alarms: list[dict[str, Any]] = []
    for method, flag in flags.items():
        for i, (start, end, peak, column) in enumerate(events):
            stop = min(end + grace, events[i + 1][0] if i + 1 < len(events) else size)
            hits = np.flatnonzero(flag[start:stop])
            masked = bool(start > 0 and flag[start - 1])
            detected = hits.size > 0
            delay = int(hits[0]) if detected else None
            at = None if delay is None else float(magnitude[start + delay, column])
            detections.append({
                'case': case.name, 'family': case.family, 'group': case.group,
                'location': case.location, 'shape': case.shape, 'method': method,
                'calibration': calibration, 'seed': seed, 'rate_hz': rate,
                'force_n': round(peak, 1), 'detected': detected, 'masked': masked,
                'delay_samples': delay,
                'delay_ms': None if delay is None else delay * 1000.0 / rate,
                'force_at_detection_n': None if at is None else round(at, 2),
                'manipulation_at_onset': bool(run.manipulation[start]),
            })
        manip_peak = float(np.linalg.norm(run.manipulation_wrench[:, :3], axis=1).max())
        alarms.append({
            'case': case.name, 'family': case.family, 'group': case.group,
            'method': method, 'calibration': calibration, 'seed': seed,
            'manipulation_peak_n': round(manip_peak, 1),
            'manipulation_samples': int(manipulation.sum()),
            'manipulation_flagged': int((flag & manipulation).sum()),
            'phases': len(phases),
            'phases_flagged': sum(bool(flag[s:e][manipulation[s:e]].any()) for s, e in phases),
            'free_samples': int(quiet.sum()),
            'free_flagged': int((flag & quiet).sum()),
        })
    return detections, alarms


def _ratio(num: int, den: int) -> float | None:
    return None if den == 0 else num / den


def aggregate_detections(records: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Return detection rate and delays per case, force, method and calibration."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in records:
        key = (r['case'], r['family'], r['group'], r['location'], r['shape'], r['force_n'],
               r['method'], r['calibration'], r['rate_hz'])
        groups.setdefault(key, []).append(r)
    out = []
    for key, items in groups.items():
        case, family, group, location, shape, force, method, calibration, rate = key
        clean = [r for r in items if not r['masked']]
        delays = [r['delay_ms'] for r in clean if r['detected']]
        samples = [r['delay_samples'] for r in clean if r['detected']]
        at = [r['force_at_detection_n'] for r in clean if r['detected']]
        out.append({
            'case': case, 'family': family, 'group': group, 'location': location,
            'shape': shape, 'force_n': force, 'method': method, 'calibration': calibration,
            'rate_hz': rate, 'events': len(items),
            'masked': len(items) - len(clean),
            'detected': sum(r['detected'] for r in clean),
            'detection_rate': _ratio(sum(r['detected'] for r in clean), len(clean)),
            'delay_ms_median': float(np.median(delays)) if delays else None,
            'delay_ms_max': float(np.max(delays)) if delays else None,
            'delay_samples_median': float(np.median(samples)) if samples else None,
            'force_at_detection_n_median': float(np.median(at)) if at else None,
        })
    return out


def aggregate_alarms(records: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Return false-alarm fractions per case, method and calibration (summed over seeds)."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in records:
        key = (r['case'], r['family'], r['group'], r['method'], r['calibration'])
        groups.setdefault(key, []).append(r)
    out = []
    for key, items in groups.items():
        case, family, group, method, calibration = key
        total = {k: sum(r[k] for r in items) for k in (
            'manipulation_samples', 'manipulation_flagged', 'phases', 'phases_flagged',
            'free_samples', 'free_flagged')}
        out.append({
            'case': case, 'family': family, 'group': group, 'method': method,
            'calibration': calibration,
            'manipulation_peak_n': max(r['manipulation_peak_n'] for r in items),
            **total,
            'manipulation_flagged_fraction': _ratio(total['manipulation_flagged'],
                                                    total['manipulation_samples']),
            'phases_flagged_fraction': _ratio(total['phases_flagged'], total['phases']),
            'free_flagged_fraction': _ratio(total['free_flagged'], total['free_samples']),
        })
    return out


# -- the benchmark -----------------------------------------------------------------------
class Bench:
    """Simulates, calibrates and scores; keeps every record."""

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        self.methods = Methods(build_pipeline(identified_config()), plan.gains)
        self.directions = np.asarray(self.methods.pipeline.projector.directions, dtype=float)
        self.thresholds: dict[str, dict[str, dict[str, Any]]] = {}
        self.detections: list[dict[str, Any]] = []
        self.alarms: list[dict[str, Any]] = []
        self.calibration_peaks: dict[str, dict[str, float]] = {}
        self.calibration_runs: dict[str, dict[str, SimRun]] = {}
        self.skipped: list[dict[str, Any]] = []
        self.started = time.monotonic()

    def log(self, text: str) -> None:
        """Print a progress line with the elapsed time."""
        print(f'[{time.monotonic() - self.started:6.1f} s] {text}', flush=True)

    def calibrate(self, family: str, free: Scenario, u_cycle: Scenario,
                  rate_hz: float | None = None) -> None:
        """Calibrate every method on the seed-0 runs of ``free`` and ``u_cycle``."""
        self.thresholds[family] = {}
        self.calibration_peaks[family] = {}
        self.calibration_runs[family] = {}
        for name, scenario in (('free', free), ('u_cycle', u_cycle)):
            sim = Simulator(scenario, seed=self.plan.calibration_seed, rate_hz=rate_hz)
            run = sim.run()
            if 'whitened' not in self.methods.projectors:  # the first (10 mm/s) free run
                self.methods.set_noise_covariance(run)
            signals = self.methods.signals(run, 1.0)
            mask = ~run.collision
            self.thresholds[family][name] = self.methods.calibrate(signals, mask)
            self.calibration_peaks[family][name] = float(signals.norm[mask].max())
            self.calibration_runs[family][name] = run
            self.log(f'calibrated {family}/{name} on {scenario.name} seed '
                     f'{self.plan.calibration_seed}: ours sigma '
                     f'{self.thresholds[family][name]["ours"]:.3f} N·m')

    def step_simulator(self, case: Case, link: str, point: ArrayLike,
                       direction: ArrayLike, forces: Sequence[float],
                       rate_hz: float | None = None, **kwargs: Any) -> Simulator | None:
        """Return the simulator of :func:`step_events`, without the forces the arm cannot take.

        A force that drives a joint beyond its effort limit makes the scenario invalid; the
        largest force is dropped (and listed in :attr:`skipped`) until the rest is valid.
        """
        levels = list(forces)
        while levels:
            try:
                scenario = step_events(link, point, direction, levels, **kwargs)
                return Simulator(scenario, seed=self.plan.seeds[0], rate_hz=rate_hz)
            except ConfigError as err:
                dropped = levels.pop(int(np.argmax(levels)))
                self.skipped.append({'case': case.name, 'force_n': dropped,
                                     'reason': str(err)})
                self.log(f'{case.name}: {dropped:g} N dropped ({err})')
        return None

    def thresholds_of(self, case: Case, calibration: str) -> dict[str, Any]:
        """Return the thresholds of ``calibration`` (``name`` or ``family:name``) for ``case``."""
        family, _, name = calibration.rpartition(':')
        return self.thresholds[family or case.family][name]

    def evaluate(self, case: Case,
                 scenario: Scenario | Simulator | Callable[[], Scenario] | None,
                 rate_hz: float | None = None) -> None:
        """Run ``scenario`` on every evaluation seed and score every method."""
        if scenario is None:
            return
        if isinstance(scenario, Simulator):
            sim = scenario
        else:
            try:
                built = scenario() if callable(scenario) else scenario
                sim = Simulator(built, seed=self.plan.seeds[0], rate_hz=rate_hz)
            except ConfigError as err:  # beyond a joint's effort limit: say so, go on
                self.skipped.append({'case': case.name, 'reason': str(err)})
                self.log(f'{case.name}: skipped ({err})')
                return
        samples = 0
        for seed in self.plan.seeds:
            run = reseeded(sim, seed).run()
            samples += len(run)
            first = case.calibrations[0]
            signals = self.methods.signals(run, self.thresholds_of(case, first)['ours'])
            for calibration in case.calibrations:
                flags = self.methods.flags(signals, self.thresholds_of(case, calibration),
                                           reuse_ours=calibration == first)
                det, alarm = score_run(run, flags, case, calibration, seed)
                self.detections.extend(det)
                self.alarms.extend(alarm)
        self.log(f'{case.name}: {len(self.plan.seeds)} seed(s) of {sim.scenario.name}, '
                 f'{samples} samples at {sim.rate_hz:g} Hz')


def run_bench(plan: Plan) -> tuple[Bench, dict[str, Any]]:
    """Run every case of ``plan``; return the bench and the blind-spot analysis."""
    bench = Bench(plan)
    load_before = load_average()
    bench.calibrate('slow', load_scenario('free_motion'), load_scenario('manipulation_only'))

    # No contact at all: false alarms of the collision-free motion itself.
    bench.evaluate(Case('free motion', 'slow', 'free'), load_scenario('free_motion'))
    # Tool presses of several forces along the task direction: false alarms.
    for peak in plan.manipulation_forces:
        bench.evaluate(Case(f'manipulation {peak:g} N', 'slow', 'manipulation', 'tcp_y',
                            'ramp', peak),
                       partial(gauge_variant, 'manipulation_only', peak, TCP_GAUGE_PEAK))
    # Gauge ramps on link6 (the paper's collision) at several peaks.
    for peak in plan.ramp_forces:
        bench.evaluate(Case(f'ramp link6_y {peak:g} N', 'slow', 'collision', 'link6_y',
                            'ramp', peak),
                       partial(gauge_variant, 'collision_only', peak, LINK6_GAUGE_PEAK))
    if plan.paper_cycle:
        bench.evaluate(Case('paper U cycle', 'slow', 'paper', 'link6_y', 'ramp'),
                       load_scenario('paper_u_cycle'))
    # Steps at every location and force.
    for location in plan.locations:
        case = Case(f'step {location}', 'slow', 'collision', location, 'step')
        bench.evaluate(case, bench.step_simulator(case, *LOCATIONS[location], plan.forces))
    # A collision while the tool presses (link6 along x, in the middle of the press).
    if plan.during_forces:
        probe = bench.calibration_runs['slow']['u_cycle']
        first = segments(probe.manipulation & (probe.cycle == 0))[0]
        middle = 0.5 * (probe.t[first[0]] + probe.t[first[1] - 1])
        for force in plan.during_forces:
            case = Case(f'step link6_x during press {force:g} N', 'slow', 'during', 'link6_x',
                        'step', force)
            bench.evaluate(case, bench.step_simulator(
                case, *LOCATIONS['link6_x'], [force], base='manipulation_only',
                times=[middle - 0.1], duration=0.2))
    # The blind spot (paper §5) on the xArm 6.
    blind = blind_spot_case(bench, plan)
    # The fast U cycles: speed-matched calibrations, and the slow ones for comparison.
    for name in plan.fast:
        family = name.replace('paper_u_cycle_', '')
        bench.calibrate(family, _free_variant(name), _manipulation_variant(name))
        bench.evaluate(Case(f'{family} U cycle', family, 'paper', 'link6_y', 'ramp',
                            calibrations=('free', 'u_cycle', 'slow:free', 'slow:u_cycle')),
                       load_scenario(name))
    # The terminal link at 1 kHz, for the delay resolution of the plot.
    if plan.terminal_1khz:
        bench.calibrate('slow_1khz', load_scenario('free_motion'),
                        load_scenario('manipulation_only'), rate_hz=1000.0)
        case = Case('step link6_y (1 kHz)', 'slow_1khz', 'collision', 'link6_y', 'step')
        bench.evaluate(case, bench.step_simulator(case, *LOCATIONS['link6_y'], plan.forces,
                                                  rate_hz=1000.0))
    blind['load_before'] = load_before
    return bench, blind


def blind_spot_case(bench: Bench, plan: Plan) -> dict[str, Any]:
    """Construct the §5 blind spot on the xArm 6, check it, and evaluate it like a case."""
    model = bench.methods.pipeline.model
    scenario = load_scenario('free_motion')
    q0 = np.asarray(sample_program(scenario.program, np.zeros(1), scenario.truth.model).q[0])
    v = bench.directions[:, 0]
    link, paper_point, _ = LOCATIONS['link6_y']
    _, _, paper_sv = blind_spot_force(model, q0, link, paper_point, bench.directions)
    point = blind_spot_point(model, q0, v[:3], BLIND_DISTANCE, link)
    force, x, blind_sv = blind_spot_force(model, q0, link, point, bench.directions)
    case = Case('blind spot link6', 'slow', 'blind', 'link6_blind', 'step')
    sim = bench.step_simulator(case, link, point, force, plan.forces)
    assert sim is not None, 'no blind-spot force within the joint limits'
    # The noise-free contact torque of the whole cycle, projected: ||tau_n|| / |f| ~ 1e-15.
    contact = sim.true_torque_parts()['contacts']
    first_cycle = sim.run()
    q_true = first_cycle.q_true[:contact.shape[0]]
    forces = np.linalg.norm(first_cycle.contact_forces[:contact.shape[0]], axis=-1).sum(axis=-1)
    touching = forces > 0.0
    tau_n = bench.methods.pipeline.projector.torque(model.jacobian(q_true[touching]),
                                                    contact[touching])
    exact = float((np.linalg.norm(tau_n, axis=-1) / forces[touching]).max())
    bench.evaluate(case, sim)
    bench.log(f'blind spot: point {np.round(point, 4).tolist()} of {link}, force '
              f'{np.round(force, 4).tolist()}, relative singular value {blind_sv:.1e} '
              f"(paper's link6 point: {paper_sv:.3f})")
    return {
        'link': link,
        'point_link_frame_m': [round(float(p), 6) for p in point],
        'point_text': (f'on the line through the TCP along the task direction, '
                       f'{BLIND_DISTANCE * 1000:g} mm from it (a point of the tool bracket)'),
        'force_direction_base': [round(float(f), 6) for f in force],
        'task_force_equivalent_per_newton': [round(float(c), 6) for c in x],
        'relative_singular_value': blind_sv,
        'paper_point_relative_singular_value': paper_sv,
        'max_tau_n_per_newton_noise_free': exact,
        'explanation': (
            'With n = 6 and a full-rank TCP Jacobian, J_c^T f = J^T [f; r x f] (r from the '
            'TCP to the point), so J_c^T f lies in span(J^T V) only when f is along v and r '
            'is parallel to f: the point must lie on the line through the TCP along the task '
            'direction. Any other point of link6 (the paper\'s included) has no blind force.'),
    }


# -- reporting ---------------------------------------------------------------------------
METHOD_TEXT = {'ours': 'null space (ours)', 'residual': 'direct residual',
               'ortho': 'ours, orthogonal', 'whitened': 'ours, whitened'}
#: Methods with one threshold (the others have one per joint).
SCALAR_METHODS = ('ours', 'ortho', 'whitened')


def method_label(name: str) -> str:
    """Return a readable method name."""
    if name.startswith('mo'):
        return f'momentum obs. K={name[2:]}'
    return METHOD_TEXT.get(name, name)


def _pct(value: float | None) -> str:
    return '-' if value is None else f'{100.0 * value:.1f}%'


def _delay(row: dict[str, Any]) -> str:
    if row['detection_rate'] is None:
        return 'masked'
    text = f"{100.0 * row['detection_rate']:.0f}%"
    if row['delay_ms_median'] is not None:
        text += f" {row['delay_ms_median']:.0f}ms"
        if row['shape'] == 'ramp':
            text += f"@{row['force_at_detection_n_median']:.0f}N"
    if row['masked']:
        text += f" ({row['masked']} masked)"
    return text


def print_tables(payload: dict[str, Any], methods: Sequence[str]) -> None:
    """Print thresholds, false alarms, detections and the blind spot."""
    print(f'\nThresholds ({FACTOR:g} x calibration maximum; per-joint for the baselines) [N·m]')
    rows = []
    for family, cals in payload['thresholds'].items():
        for cal, values in cals.items():
            rows.append([family, cal] + [
                f'{values[m]:.3f}' if m in SCALAR_METHODS else
                '[' + ' '.join(f'{v:.2f}' for v in values[m]) + ']' for m in methods])
    print_table(['speed', 'calibration', *methods], rows)

    alarms = payload['false_alarms']
    for cal in ('free', 'u_cycle'):
        print(f'\nFalse alarms (calibration: {cal}): manipulation samples flagged '
              f'(presses flagged / presses); collision-free samples flagged')
        rows = []
        shown = [a for a in alarms if a['calibration'] == cal
                 and a['group'] in ('free', 'manipulation', 'paper', 'during')]
        for case in dict.fromkeys(a['case'] for a in shown):
            cells = {a['method']: a for a in shown if a['case'] == case}
            row = [case]
            for m in methods:
                a = cells[m]
                if a['manipulation_samples']:
                    row.append(f"{_pct(a['manipulation_flagged_fraction'])} "
                               f"({a['phases_flagged']}/{a['phases']}); "
                               f"{_pct(a['free_flagged_fraction'])}")
                else:
                    row.append(f"-; {_pct(a['free_flagged_fraction'])}")
            rows.append(row)
        others = [a for a in alarms if a['calibration'] == cal
                  and a['group'] in ('collision', 'blind')]
        row = ['collision runs, away from contacts']
        for m in methods:
            free = sum(a['free_samples'] for a in others if a['method'] == m)
            flagged = sum(a['free_flagged'] for a in others if a['method'] == m)
            row.append(f'-; {_pct(_ratio(flagged, free))}')
        rows.append(row)
        print_table(['case', *methods], rows)

    detections = payload['detections']
    for cal in ('free', 'u_cycle'):
        print(f'\nDetection rate and median delay (calibration: {cal})')
        rows = []
        keys = dict.fromkeys((d['case'], d['force_n']) for d in detections
                             if d['calibration'] == cal)
        for case, force in keys:
            cells = {d['method']: d for d in detections if d['case'] == case
                     and d['force_n'] == force and d['calibration'] == cal}
            rows.append([case, f'{force:g}'] + [_delay(cells[m]) for m in methods])
        print_table(['case', 'force [N]', *methods], rows)

    extra = sorted({d['calibration'] for d in detections} - {'free', 'u_cycle'})
    for cal in extra:
        print(f'\nFast U cycles with thresholds calibrated at 10 mm/s ({cal})')
        rows = []
        for case in dict.fromkeys(d['case'] for d in detections if d['calibration'] == cal):
            det = {d['method']: d for d in detections
                   if d['case'] == case and d['calibration'] == cal}
            fa = {a['method']: a for a in alarms if a['case'] == case and a['calibration'] == cal}
            rows.append([case] + [
                f"{_delay(det[m])}; FA {_pct(fa[m]['manipulation_flagged_fraction'])}/"
                f"{_pct(fa[m]['free_flagged_fraction'])}" for m in methods])
        print_table(['case', *methods], rows)

    blind = payload['blind_spot']
    print(f"\nBlind spot: {blind['link']} point {blind['point_link_frame_m']} (link frame), "
          f"force along {blind['force_direction_base']}; relative singular value "
          f"{blind['relative_singular_value']:.1e}, noise-free ||tau_n|| / |f| "
          f"{blind['max_tau_n_per_newton_noise_free']:.1e}")


def headline(payload: dict[str, Any]) -> dict[str, Any]:
    """Return the numbers quoted in the README and the report."""
    out: dict[str, Any] = {}
    press = [a for a in payload['false_alarms']
             if a['group'] == 'manipulation' and a['manipulation_peak_n'] >= 40.0
             and a['manipulation_peak_n'] < 50.0]
    for cal in ('free', 'u_cycle'):
        out[f'false_alarm_42N_press_{cal}'] = {
            a['method']: a['manipulation_flagged_fraction'] for a in press
            if a['calibration'] == cal}
    for case in ('step link6_y (1 kHz)', 'step link6_y'):
        rows = [d for d in payload['detections'] if d['case'] == case
                and d['calibration'] == 'free' and d['force_n'] == 40.0]
        if rows:
            out['terminal_link_40N_step'] = {
                'case': case,
                **{d['method']: {'rate': d['detection_rate'], 'delay_ms': d['delay_ms_median']}
                   for d in rows}}
            break
    return out


def plot(payload: dict[str, Any], methods: Sequence[str], path: Path) -> Path:
    """Plot detection delay against force at the terminal link, per method and calibration.

    Columns: steps at the paper's link6 point (1 kHz when run), gauge ramps at link6
    (100 Hz). Rows: thresholds from the contact-free run, and from the collision-free U
    cycle with the tool press. Points of one force are dodged by method; an ``x`` at the top
    marks a force that method never detected.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    detections = payload['detections']
    steps = 'step link6_y (1 kHz)'
    if not any(d['case'] == steps for d in detections):
        steps = 'step link6_y'
    columns = [(steps, 'step at link6 (paper point, along y)'),
               ('ramp', 'gauge ramp at link6 (10 mm/s into a spring)')]
    rows = [('free', 'thresholds: contact-free run'),
            ('u_cycle', 'thresholds: collision-free U cycle (42 N press)')]
    colours = dict(zip(methods, ['C3', 'C0', 'C1', 'C2', 'C4', 'C5'], strict=False))
    terminal = [d for d in detections if d['location'] == 'link6_y']
    top = max((d['delay_ms_median'] for d in terminal if d['delay_ms_median'] is not None),
              default=0.0)
    ceiling = 10.0 ** np.ceil(np.log10(max(100.0, top * 1.5)))
    ticks = [t for t in (0, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)
             if t <= ceiling]
    missed_at = ceiling * 0.7
    fig, axes = plt.subplots(2, 2, figsize=(11.5, 7.6), sharey=True, sharex=True)
    for r, (cal, row_title) in enumerate(rows):
        for c, (key, title) in enumerate(columns):
            ax = axes[r][c]
            cells = [d for d in terminal if d['calibration'] == cal
                     and (d['case'] == key if key != 'ramp'
                          else d['case'].startswith('ramp link6_y'))]
            rate = cells[0]['rate_hz'] if cells else 100.0
            for i, m in enumerate(methods):
                dodge = (i - (len(methods) - 1) / 2) * 0.9
                pts = sorted((d['force_n'], d) for d in cells if d['method'] == m)
                if not pts:
                    continue
                forces = [f + dodge for f, _ in pts]
                delays = [np.nan if d['delay_ms_median'] is None else d['delay_ms_median']
                          for _, d in pts]
                ax.plot(forces, delays, '-o', color=colours[m], label=method_label(m),
                        markersize=5, lw=1.2)
                missed = [f + dodge for f, d in pts if not d['detected']]
                if missed:
                    ax.plot(missed, [missed_at] * len(missed), 'x', color=colours[m],
                            markersize=8, mew=2)
            ax.axhline(POWER_INDEX_DELAY_MS, color='0.5', lw=0.8, ls='--')
            ax.text(0.8, POWER_INDEX_DELAY_MS + 1.5, 'power index ~40 ms (paper §5)',
                    color='0.35', fontsize=7)
            ax.axhline(LEARNING_DELAY_MS, color='0.5', lw=0.8, ls='-.')
            ax.text(0.8, LEARNING_DELAY_MS + 1.5, 'learning methods ~10 ms', color='0.35',
                    fontsize=7)
            ax.set_title(f'{title}, {rate:g} Hz\n{row_title}', fontsize=9)
            ax.set_yscale('symlog', linthresh=1.0, linscale=0.4)
            ax.set_ylim(0.0, ceiling)
            ax.set_yticks(ticks)
            ax.set_yticklabels([str(t) for t in ticks])
            ax.set_xlim(0.0, 66.0)
            ax.grid(alpha=0.3)
            if r == 1:
                ax.set_xlabel('collision force [N]')
        axes[r][0].set_ylabel('median delay after onset [ms] (symlog)\n'
                              '(x at the top: not detected)')
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='lower center', ncol=len(methods), fontsize=8,
               frameon=False)
    fig.suptitle('Terminal-link collisions on the simulated xArm 6: detection delay vs force',
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    return save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; return 0."""
    parser = bench_parser(__doc__, NAME, PLOT,
                          'a smoke run: one seed, few cases')
    args = parser.parse_args(argv)
    plan = QUICK if args.quick else Plan()
    start = time.monotonic()
    bench, blind = run_bench(plan)
    methods = bench.methods.names
    load_before = blind.pop('load_before')
    thresholds = {family: {cal: {m: (v if isinstance(v, float) else [float(x) for x in v])
                                 for m, v in values.items()}
                           for cal, values in cals.items()}
                  for family, cals in bench.thresholds.items()}
    payload: dict[str, Any] = {
        'description': (
            'Detection quality on the simulated xArm 6 (nullspace_collision.sim). All methods '
            'threshold the same compensated torque (identified parameters, '
            'config/identified/xarm6_mock.yaml); thresholds are 1.2 x the maximum over a '
            'calibration run of seed 0 (free: free_motion; u_cycle: manipulation_only, the '
            'collision-free U cycle with the 42 N tool press), evaluated on other seeds. '
            'Delays count samples from the first sample that carries the collision force; '
            'masked events began while the method was already flagging.'),
        'quick': args.quick,
        'plan': {k: list(v) if isinstance(v, tuple) else v
                 for k, v in plan.__dict__.items()},
        'methods': {m: method_label(m) for m in methods},
        'locations': {k: {'link': v[0], 'point_m': list(v[1]), 'direction': list(v[2]),
                          'text': LOCATION_TEXT[k]} for k, v in LOCATIONS.items()},
        'factor': FACTOR,
        'tail_s': TAIL,
        'grace_s': GRACE,
        'load_average': {'before': load_before, 'after': load_average()},
        'thresholds': thresholds,
        'calibration_max_norm': bench.calibration_peaks,
        'false_alarms': aggregate_alarms(bench.alarms),
        'detections': aggregate_detections(bench.detections),
        'blind_spot': blind,
        'skipped': bench.skipped,
        'runtime_s': round(time.monotonic() - start, 1),
    }
    payload['headline'] = headline(payload)
    print_tables(payload, methods)
    return finish(payload, args, partial(plot, payload, methods))


if __name__ == '__main__':
    sys.exit(main())
