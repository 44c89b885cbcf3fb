# SPDX-License-Identifier: BSD-3-Clause
r"""Hand pushes during random workspace motion: detection rate against false alarms (ROC).

The paper's setting keeps the arm in one well-conditioned posture. Here the simulated xArm 6
runs ``random_workspace``: point-to-point joint moves at up to 1 rad/s through seeded random
postures that pass near the wrist and elbow singularities, with 100 hand pushes of 10 to
60 N on links 2 to 6 and ten tool presses along the task direction ``v`` (base z) per
7-minute run. Every method thresholds a statistic of the SAME compensated torque
:math:`\tau_{ext}` (``DetectionPipeline.process(...).tau_ext`` with the identified
parameters of ``config/identified/xarm6_mock.yaml``, task direction base z):

* ``ours``: the shipped null-space projection with the pipeline's conditioning guard,
  :math:`\|\tau_n\| / \max(1, g / g_{limit})` (so ``ours > sigma`` is the pipeline's
  decision :math:`\|\tau_n\| > \sigma \max(1, g / g_{limit})`);
* ``ours_unguarded``: :math:`\|\tau_n\|` alone, the paper's decision;
* ``residual``: the per-joint direct residual, :math:`\max_i |\tau_{ext,i}| / \sigma_i`;
* ``mo20``: the momentum observer of gain 20/s on the same torque, per joint;
* ``*_dynamic``: the same statistics on the detector with ``dynamics: momentum_observer``
  (the momentum observer's residual ``r`` on the identified M, C, g at the shipped gain
  replaces :math:`\tau_{ext}`; ``observer_dynamic`` thresholds ``r`` per joint).

Each method's own rule is the paper's: thresholds of 1.2 times the largest value per channel
over ``random_workspace_free`` (the same motion distribution, another seed, no contact),
never evaluated. The ROC sweeps a multiplier of those thresholds (log-spaced). A push is
detected when the method flags between its start and its end + 0.2 s; a false alarm is a
flag event (runs closer than 0.5 s merged) outside every push and press and their 0.2 s
grace; a press is falsely flagged when a flag falls within it or its grace.

Methods live in :data:`METHODS`: a name -> callable ``(calibration, evaluation)`` returning
the evaluation run's statistic normalised by the calibrated thresholds (flag where > 1 at the
own rule). :func:`method` builds one (a :class:`Method`) from a *channel* function of
:class:`Signals` (``q``, ``dq``, ``tau_ext``, ``jacobian``, the pipeline and its batch result)
and a calibration rule (default :func:`paper_rule`); a new statistic is one entry, e.g. with
a function ``orthogonal_projector(jacobian)`` giving one (n, n) projector per sample::

    METHODS['orthogonal'] = method(lambda s: np.linalg.norm(
        orthogonal_projector(s.jacobian) @ s.tau_ext[..., None], axis=(-2, -1)))

Writes ``bench/results/workspace_roc.json`` and ``docs/img/workspace_roc.png``.
Run: ``.venv/bin/python bench/workspace_roc.py`` (``--quick`` for a smoke run).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import copy
from dataclasses import dataclass
import functools
from pathlib import Path
import sys
import time
from typing import Any

from benchinfo import bench_parser, finish, print_table, save_figure
from detection_quality import FACTOR, identified_config, load_average
import numpy as np
from numpy.typing import NDArray

from nullspace_collision.arrays import BoolArray, FloatArray
from nullspace_collision.calibration import noise_covariance
from nullspace_collision.config import build_pipeline
from nullspace_collision.core.baselines import MomentumObserver
from nullspace_collision.core.detector import BatchResult, DetectionPipeline, Dynamics
from nullspace_collision.core.nullspace import NullSpaceProjector
from nullspace_collision.sim import Scenario, SimRun, Simulator, load_scenario, parse_scenario

NAME = 'workspace_roc'
REPO = Path(__file__).resolve().parents[1]
PLOT = REPO / 'docs' / 'img' / 'workspace_roc.png'

#: The task direction: the tool's force along base z.
DIRECTION = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
#: A flag this long after a push or press ends still belongs to it [s].
GRACE = 0.2
#: Flag runs closer than this are one false-alarm event [s].
MERGE = 0.5
#: Threshold multipliers of the ROC (relative to each method's own rule): wide, because a
#: rule calibrated where the projector's gain is 1e5 sits orders of magnitude too high.
SCALES = np.logspace(-6.0, 2.0, 100)
#: False-alarm rates at which detection rates are compared [1/min].
EQUAL_FA = (0.4, 1.0)
#: Force bins of the report [N].
FORCE_BINS = (10.0, 20.0, 30.0, 45.0, 60.0)
#: Pushes at least this strong form the headline rate [N].
STRONG = 20.0


@dataclass(frozen=True)
class Plan:
    """What to run: evaluation seeds, the calibration seed and the run lengths."""

    seeds: tuple[int, ...] = (21, 41, 61)
    calibration_seed: int = 31
    postures: int | None = None  # None: the files' counts
    free_postures: int | None = None
    pushes: int | None = None
    presses: int | None = None


QUICK = Plan(seeds=(21,), postures=20, free_postures=20, pushes=12, presses=2)


# -- runs ------------------------------------------------------------------------------------
def workspace(name: str, seed: int, postures: int | None = None, pushes: int | None = None,
              presses: int | None = None) -> Scenario:
    """Return ``name`` with its random postures drawn from ``seed`` (pushes from ``seed + 1``).

    ``random_workspace`` with seed 21 (and ``random_workspace_free`` with 31) is the file as
    shipped; counts of None keep the file's.
    """
    data = copy.deepcopy(dict(load_scenario(name).data))
    data['motion']['random']['seed'] = int(seed)
    if postures is not None:
        data['motion']['random']['count'] = int(postures)
    if data.get('pushes') is not None:
        data['pushes']['seed'] = int(seed) + 1
        if pushes is not None:
            data['pushes']['count'] = int(pushes)
        if presses is not None:
            data['pushes']['press']['count'] = int(presses)
    return parse_scenario(data, source=f'{name} (seed {seed})', name=name)


@dataclass(frozen=True)
class Signals:
    """One run as every method sees it (N samples, n joints).

    Attributes:
        t: sample times [s], (N,).
        q, dq: reported joint positions [rad] and velocities [rad/s], (N, n).
        tau_ext: the pipeline's compensated torque [N·m], (N, n).
        jacobian: the TCP Jacobian in the task directions' axes, (N, 6, n).
        pipeline: the detection pipeline (model, estimator, projector, gain limit).
        batch: its :meth:`DetectionPipeline.process` result on the run (with dynamics,
            ``tau_ext`` is the momentum observer's residual).
    """

    t: FloatArray
    q: FloatArray
    dq: FloatArray
    tau_ext: FloatArray
    jacobian: FloatArray
    pipeline: DetectionPipeline
    batch: BatchResult


def signals(pipeline: DetectionPipeline, run: SimRun) -> Signals:
    """Run the batch engine once on ``run`` and keep what the methods need."""
    pipeline.reset()
    batch = pipeline.process(run.q, run.dq, run.effort, run.stamp_ns)
    return Signals(t=np.asarray(run.t), q=np.asarray(run.q), dq=np.asarray(run.dq),
                   tau_ext=batch.tau_ext, jacobian=pipeline.task_jacobian(run.q),
                   pipeline=pipeline, batch=batch)


# -- methods ---------------------------------------------------------------------------------
Channels = Callable[[Signals], FloatArray]
Rule = Callable[[FloatArray], FloatArray]


def paper_rule(channels: FloatArray) -> FloatArray:
    """Return per-channel thresholds ``1.2 max |x|`` over a collision-free run, (k,)."""
    return FACTOR * np.max(np.abs(channels), axis=0)


@dataclass(frozen=True)
class Method:
    """A statistic and its calibration: ``(calibration, evaluation) -> max_k |x_k| / sigma_k``.

    Attributes:
        channels: maps a run's :class:`Signals` to what is thresholded, (N,) or (N, k).
        rule: maps the calibration run's channels to one threshold per channel, (k,).
        fit: for a statistic with parameters estimated on the calibration run (a noise
            covariance): maps the calibration run's :class:`Signals` to ``channels``.
        dynamics: the pipeline's ``dynamics`` whose :class:`Signals` the method sees.
    """

    channels: Channels
    rule: Rule = paper_rule
    fit: Callable[[Signals], Channels] | None = None
    dynamics: Dynamics = 'static'

    def _channels(self, calibration: Signals, s: Signals) -> FloatArray:
        fn = self.channels if self.fit is None else self.fit(calibration)
        return np.atleast_2d(fn(s).T).T

    def thresholds(self, calibration: Signals) -> FloatArray:
        """Return the calibrated thresholds, one per channel."""
        return self.rule(self._channels(calibration, calibration))

    def __call__(self, calibration: Signals, evaluation: Signals) -> FloatArray:
        """Return the evaluation run's statistic; the own rule flags where it exceeds 1."""
        sigma = self.thresholds(calibration)
        return np.asarray(np.max(np.abs(self._channels(calibration, evaluation)) / sigma,
                                 axis=1))


def method(channels: Channels, rule: Rule = paper_rule,
           dynamics: Dynamics = 'static') -> Method:
    """Return the :class:`Method` of ``channels`` calibrated by ``rule``."""
    return Method(channels, rule, dynamics=dynamics)


def guarded_norm(s: Signals) -> FloatArray:
    """Return ``||tau_n|| / max(1, gain / gain_limit)``: the pipeline's decision statistic."""
    return s.batch.norm / np.maximum(1.0, s.batch.gain / s.pipeline.gain_limit)


def projected(projection: str) -> Callable[[Signals], Channels]:
    """Return the fit of the statistic of ``projection`` (the detector's, see core.nullspace).

    ``'orthogonal'``: ``||tau_n||`` of the least-squares projection; ``'whitened'``: the
    Mahalanobis norm of the generalised least-squares residual, with the noise covariance of
    ``tau_ext`` estimated on the calibration run (as ``calibrate --statistic whitened`` does).
    """
    def fit(calibration: Signals) -> Channels:
        pipe = calibration.pipeline
        sigma = noise_covariance(calibration.tau_ext) if projection == 'whitened' else None
        proj = NullSpaceProjector(6, pipe.model.n, pipe.projector.directions,
                                  projection=projection, noise_covariance=sigma)  # type: ignore[arg-type]

        def statistic(s: Signals) -> FloatArray:
            return proj.statistic(proj.torque(s.jacobian, s.tau_ext))

        return statistic

    return fit


def observer(gain: float) -> Channels:
    """Return the channels of a momentum observer of ``gain`` [1/s] on ``tau_ext``."""
    def residual(s: Signals) -> FloatArray:
        stamps_ns = np.round(s.t * 1e9).astype(np.int64)
        return MomentumObserver(s.pipeline.model, gain).run(stamps_ns, s.q, s.dq, s.tau_ext)[0]

    return residual


#: The methods compared: name -> function(calibration, evaluation) -> normalised statistic.
METHODS: dict[str, Method] = {
    'ours': method(guarded_norm),
    'ours_unguarded': method(lambda s: s.batch.norm),
    'orthogonal': Method(guarded_norm, fit=projected('orthogonal')),  # gain 1: no guard
    'whitened': Method(guarded_norm, fit=projected('whitened')),
    'residual': method(lambda s: s.tau_ext),
    'mo20': method(observer(20.0)),
    'ours_dynamic': method(guarded_norm, dynamics='momentum_observer'),
    'whitened_dynamic': Method(guarded_norm, fit=projected('whitened'),
                               dynamics='momentum_observer'),
    'observer_dynamic': method(lambda s: s.tau_ext, dynamics='momentum_observer'),
}
LABELS = {'ours': 'null space, guarded (ours, shipped)',
          'ours_unguarded': 'null space, no guard (paper)',
          'orthogonal': 'null space, orthogonal projection',
          'whitened': 'null space, whitened statistic',
          'residual': 'per-joint residual', 'mo20': 'momentum observer K=20',
          'ours_dynamic': 'null space, guarded, with dynamics',
          'whitened_dynamic': 'null space, whitened, with dynamics',
          'observer_dynamic': 'momentum observer per joint (identified dynamics)'}


# -- events and scoring ----------------------------------------------------------------------
@dataclass(frozen=True)
class Events:
    """The pushes and presses of one run as sample ranges ``[start, end)``.

    Attributes:
        pushes: (P, 2) sample ranges of the pushes.
        force: their peak force [N], (P,).
        link: their link, (P,).
        presses: (M, 2) sample ranges of the tool presses.
        quiet: samples outside every event and its grace (where flags are false alarms).
        rate_hz: sample rate [Hz].
    """

    pushes: NDArray[np.int64]
    force: FloatArray
    link: tuple[str, ...]
    presses: NDArray[np.int64]
    quiet: BoolArray
    rate_hz: float

    @property
    def quiet_minutes(self) -> float:
        """Return the time over which false alarms are counted [min]."""
        return float(self.quiet.sum()) / self.rate_hz / 60.0


def events(scenario: Scenario, run: SimRun) -> Events:
    """Return the events of ``run`` (one cycle of ``scenario``) from its pulses."""
    t = np.asarray(run.t)
    grace = int(round(GRACE * run.rate_hz))
    quiet = np.ones(len(run), dtype=bool)
    pushes, force, link, presses = [], [], [], []
    for contact in scenario.contacts:
        for pulse in contact.pulses:
            span = (int(np.searchsorted(t, pulse.start)), int(np.searchsorted(t, pulse.end)))
            quiet[span[0]:span[1] + grace] = False
            if contact.kind == 'collision':
                pushes.append(span)
                force.append(float(np.linalg.norm(pulse.force)))
                link.append(contact.frame)
            else:
                presses.append(span)
    order = np.argsort([p[0] for p in pushes])
    return Events(pushes=np.array(pushes, dtype=np.int64).reshape(-1, 2)[order],
                  force=np.array(force)[order], link=tuple(link[i] for i in order),
                  presses=np.array(presses, dtype=np.int64).reshape(-1, 2), quiet=quiet,
                  rate_hz=run.rate_hz)


def window_peaks(stat: FloatArray, spans: NDArray[np.int64], grace: int) -> FloatArray:
    """Return the largest statistic within each ``[start, end + grace)``."""
    return np.array([stat[a:b + grace].max() for a, b in spans]) if len(spans) else \
        np.zeros(0)


def false_alarm_events(flags: BoolArray, quiet: BoolArray, merge: int) -> int:
    """Return the number of flag runs within ``quiet``, runs closer than ``merge`` merged."""
    idx = np.flatnonzero(flags & quiet)
    if idx.size == 0:
        return 0
    return int(1 + np.sum(np.diff(idx) > merge))


def delays(stat: FloatArray, spans: NDArray[np.int64], grace: int, rate: float,
           scale: float) -> FloatArray:
    """Return each push's detection delay at ``scale`` [s] (NaN: missed)."""
    out = np.full(len(spans), np.nan)
    for i, (a, b) in enumerate(spans):
        hits = np.flatnonzero(stat[a:b + grace] > scale)
        if hits.size:
            out[i] = hits[0] / rate
    return out


@dataclass
class Scored:
    """One method's statistic over the evaluation runs, reduced to what the scores need."""

    peaks: list[FloatArray]
    press_peaks: list[FloatArray]
    stats: list[FloatArray]


def roc(scored: Scored, runs: Sequence[Events], scales: Sequence[float],
        strong: float = STRONG) -> list[dict[str, float]]:
    """Return detection rates and false alarms per minute at each threshold multiplier."""
    peaks = np.concatenate(scored.peaks)
    press = np.concatenate(scored.press_peaks)
    force = np.concatenate([ev.force for ev in runs])
    minutes = sum(ev.quiet_minutes for ev in runs)
    out = []
    for scale in scales:
        alarms = sum(false_alarm_events(stat > scale, ev.quiet, int(MERGE * ev.rate_hz))
                     for stat, ev in zip(scored.stats, runs, strict=True))
        out.append({
            'scale': float(scale),
            'detection_rate': float(np.mean(peaks > scale)),
            'detection_rate_strong': float(np.mean(peaks[force >= strong] > scale)),
            'false_alarms_per_min': alarms / minutes,
            'presses_flagged': float(np.mean(press > scale)) if press.size else None,
        })
    return out


def at_false_alarm_rate(scored: Scored, runs: Sequence[Events], limit: float,
                        strong: float = 0.0) -> dict[str, float]:
    """Return the best detection rate of pushes >= ``strong`` [N] with at most ``limit`` FA/min.

    Exact, not read off the sampled curve: the rate changes only where the multiplier
    crosses a push's peak statistic, so each such multiplier (just below the peak) is tried.
    """
    peaks = np.concatenate(scored.peaks)
    force = np.concatenate([ev.force for ev in runs])
    chosen = peaks[force >= strong]
    minutes = sum(ev.quiet_minutes for ev in runs)
    best = {'detection_rate': 0.0, 'scale': float('inf'), 'false_alarms_per_min': 0.0}
    for peak in np.unique(chosen)[::-1]:
        scale = float(np.nextafter(peak, 0.0))
        alarms = sum(false_alarm_events(stat > scale, ev.quiet, int(MERGE * ev.rate_hz))
                     for stat, ev in zip(scored.stats, runs, strict=True)) / minutes
        rate = float(np.mean(chosen > scale))
        if alarms <= limit and rate > best['detection_rate']:
            best = {'detection_rate': rate, 'scale': scale, 'false_alarms_per_min': alarms}
    return best


def operating_point(scored: Scored, runs: Sequence[Events]) -> dict[str, Any]:
    """Return the scores at the method's own rule (multiplier 1)."""
    point = roc(scored, runs, [1.0])[0]
    delay = np.concatenate([
        delays(stat, ev.pushes, int(GRACE * ev.rate_hz), ev.rate_hz, 1.0)
        for stat, ev in zip(scored.stats, runs, strict=True)])
    force = np.concatenate([ev.force for ev in runs])
    peaks = np.concatenate(scored.peaks)
    bins = []
    for low, high in zip(FORCE_BINS[:-1], FORCE_BINS[1:], strict=True):
        inside = (force >= low) & ((force < high) | (high == FORCE_BINS[-1]))
        hit = delay[inside & ~np.isnan(delay)]
        bins.append({'force_n': [low, high], 'pushes': int(inside.sum()),
                     'detected': int(np.sum(peaks[inside] > 1.0)),
                     'delay_ms_median': _ms(hit, 50), 'delay_ms_p90': _ms(hit, 90)})
    hit = delay[~np.isnan(delay)]
    links = sorted({link for ev in runs for link in ev.link})
    all_links = [link for ev in runs for link in ev.link]
    per_link = {link: {'pushes': all_links.count(link),
                       'detected': int(sum(1 for k, name in enumerate(all_links)
                                           if name == link and peaks[k] > 1.0))}
                for link in links}
    return {**point, 'pushes': int(peaks.size), 'detected': int(np.sum(peaks > 1.0)),
            'strong_pushes': int(np.sum(force >= STRONG)),
            'delay_ms_median': _ms(hit, 50), 'delay_ms_p90': _ms(hit, 90),
            'presses': int(np.concatenate(scored.press_peaks).size),
            'by_force': bins, 'by_link': per_link}


def _ms(values: FloatArray, percentile: float) -> float | None:
    return None if values.size == 0 else round(1000.0 * float(np.percentile(values,
                                                                            percentile)), 1)


# -- the run ---------------------------------------------------------------------------------
def run_bench(plan: Plan, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Calibrate on the free run, score every method on the evaluation runs; return figures."""
    config = identified_config().with_changes({'task_directions': list(DIRECTION)})
    pipelines = {dyn: build_pipeline(config.with_changes({'dynamics': dyn}))
                 for dyn in sorted({m.dynamics for m in METHODS.values()})}
    pipeline = pipelines['static']
    free_sc = workspace('random_workspace_free', plan.calibration_seed, plan.free_postures)
    free_run = Simulator(free_sc, seed=plan.calibration_seed).run()
    calibrations = {dyn: signals(pipe, free_run) for dyn, pipe in pipelines.items()}
    calibration = calibrations['static']
    log(f'calibration: random_workspace_free seed {plan.calibration_seed}, '
        f'{free_run.duration:.0f} s, max gain {calibration.batch.gain.max():.3g}')
    scored = {name: Scored([], [], []) for name in METHODS}
    runs: list[Events] = []
    gains: list[float] = []
    for seed in plan.seeds:
        sc = workspace('random_workspace', seed, plan.postures, plan.pushes, plan.presses)
        sim_run = Simulator(sc, seed=seed).run()
        ev = events(sc, sim_run)
        runs.append(ev)
        evaluations = {dyn: signals(pipe, sim_run) for dyn, pipe in pipelines.items()}
        gains.append(float(evaluations['static'].batch.gain.max()))
        grace = int(round(GRACE * ev.rate_hz))
        for name, fn in METHODS.items():
            stat = fn(calibrations[fn.dynamics], evaluations[fn.dynamics])
            scored[name].stats.append(stat)
            scored[name].peaks.append(window_peaks(stat, ev.pushes, grace))
            scored[name].press_peaks.append(window_peaks(stat, ev.presses, grace))
        log(f'evaluation seed {seed}: {sim_run.duration:.0f} s, {len(ev.pushes)} pushes, '
            f'{len(ev.presses)} presses, max gain {gains[-1]:.3g}')
    methods: dict[str, Any] = {}
    for name in METHODS:
        curve = roc(scored[name], runs, SCALES)
        own = operating_point(scored[name], runs)
        equal = {f'{limit:g}': {
            'all': at_false_alarm_rate(scored[name], runs, limit),
            'strong': at_false_alarm_rate(scored[name], runs, limit, STRONG)}
            for limit in EQUAL_FA}
        sigma = METHODS[name].thresholds(calibrations[METHODS[name].dynamics])
        methods[name] = {'label': LABELS.get(name, name),
                         'thresholds': [round(float(v), 6) for v in sigma],
                         'own_rule': own,
                         'at_false_alarm_rate': equal, 'roc': curve}
    return {
        'calibration': {'scenario': 'random_workspace_free', 'seed': plan.calibration_seed,
                        'duration_s': round(free_run.duration, 2),
                        'max_gain': float(calibration.batch.gain.max())},
        'evaluation': {'scenario': 'random_workspace', 'seeds': list(plan.seeds),
                       'duration_s': round(sum(len(ev.quiet) / ev.rate_hz for ev in runs), 2),
                       'quiet_minutes': round(sum(ev.quiet_minutes for ev in runs), 3),
                       'pushes': int(sum(len(ev.pushes) for ev in runs)),
                       'presses': int(sum(len(ev.presses) for ev in runs)),
                       'max_gain': max(gains)},
        'gain_limit': pipeline.gain_limit,
        'methods': methods,
    }


# -- reporting -------------------------------------------------------------------------------
def _pct(value: float | None) -> str:
    return '-' if value is None else f'{100.0 * value:.0f}%'


def print_report(payload: dict[str, Any]) -> None:
    """Print the table of the methods' own rules and of equal false-alarm rates."""
    ev = payload['evaluation']
    print(f"\n{ev['pushes']} pushes ({ev['presses']} presses) over {ev['duration_s']:.0f} s, "
          f"seeds {ev['seeds']}; calibration {payload['calibration']['duration_s']:.0f} s")
    rows = []
    for name, m in payload['methods'].items():
        own = m['own_rule']
        eq = m['at_false_alarm_rate']
        rows.append([name, f"{own['detected']}/{own['pushes']} ({_pct(own['detection_rate'])})",
                     _pct(own['detection_rate_strong']), f"{own['false_alarms_per_min']:.2f}",
                     _pct(own['presses_flagged']),
                     f"{own['delay_ms_median']}/{own['delay_ms_p90']}",
                     *[f"{_pct(eq[k]['all']['detection_rate'])} "
                       f"({_pct(eq[k]['strong']['detection_rate'])})" for k in eq]])
    heads = [f'rate @ {k} FA/min (>=20N)' for k in payload['methods']['ours']
             ['at_false_alarm_rate']]
    print_table(['method', 'own rule: detected', '>=20 N', 'FA/min', 'presses flagged',
                 'delay ms p50/p90', *heads], rows)
    print('\nDetected at the own rule (median delay), by peak force [N]')
    bins = payload['methods']['ours']['own_rule']['by_force']
    rows = [[name] + [f"{b['detected']}/{b['pushes']} ({b['delay_ms_median']} ms)"
                      for b in m['own_rule']['by_force']]
            for name, m in payload['methods'].items()]
    print_table(['method', *[f"{b['force_n'][0]:g}-{b['force_n'][1]:g}" for b in bins]], rows)


def plot(payload: dict[str, Any], path: Path) -> Path:
    """Plot each method's ROC (all pushes and pushes >= 20 N) with its own rule marked."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.8), sharey=True)
    colours = dict(zip(payload['methods'], [f'C{k}' for k in (3, 1, 0, 2, 4, 5, 6, 7, 8)],
                       strict=False))
    floor = 0.02  # FA/min plotted for zero false alarms on the log axis
    for ax, key, title in ((axes[0], 'detection_rate', 'all pushes (10-60 N)'),
                           (axes[1], 'detection_rate_strong', f'pushes >= {STRONG:g} N')):
        for name, m in payload['methods'].items():
            fa = [max(p['false_alarms_per_min'], floor) for p in m['roc']]
            rate = [100.0 * p[key] for p in m['roc']]
            ax.plot(fa, rate, '-', color=colours[name], lw=1.4, label=m['label'])
            own = m['own_rule']
            ax.plot(max(own['false_alarms_per_min'], floor), 100.0 * own[key], 'o',
                    color=colours[name], markersize=8, mec='k')
        for limit in EQUAL_FA:
            ax.axvline(limit, color='0.6', lw=0.8, ls='--')
        ax.set_xscale('log')
        ax.set_xlim(floor * 0.8, None)
        ax.set_ylim(-2, 102)
        ax.set_xlabel(f'false alarms per minute (left edge: none; dashed: '
                      f'{", ".join(f"{v:g}" for v in EQUAL_FA)})')
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, which='both')
    axes[0].set_ylabel('pushes detected [%]')
    axes[0].legend(fontsize=8, loc='lower right')
    ev = payload['evaluation']
    fig.suptitle(f"random_workspace: {ev['pushes']} hand pushes, {ev['duration_s'] / 60:.0f} "
                 f"min, threshold multiplier swept (dots: {FACTOR:g} x calibration max)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; return 0."""
    parser = bench_parser(__doc__, NAME, PLOT, 'a smoke run: one short seed')
    args = parser.parse_args(argv)
    plan = QUICK if args.quick else Plan()
    start = time.monotonic()
    before = load_average()
    figures = run_bench(plan)
    payload: dict[str, Any] = {
        'description': (
            'Hand pushes (collisions) on links 2-6 during random point-to-point motion near '
            'singularities (random_workspace, simulated xArm 6), task direction base z. Every '
            'method thresholds the same compensated torque (identified parameters); each '
            "method's own rule is 1.2 x its calibration maximum per channel on "
            'random_workspace_free (another seed, no contact); the ROC sweeps a multiplier of '
            'it. A push is detected if flagged from its start to its end + grace; false alarms '
            'are flag events (runs closer than merge_s joined) outside pushes, presses and '
            'their grace, per minute of that time.'),
        'quick': args.quick,
        'plan': {k: list(v) if isinstance(v, tuple) else v for k, v in plan.__dict__.items()},
        'task_direction': list(DIRECTION),
        'factor': FACTOR, 'grace_s': GRACE, 'merge_s': MERGE, 'strong_n': STRONG,
        'scales': [float(s) for s in SCALES],
        **figures,
    }
    payload['load_average'] = {'before': before, 'after': load_average()}
    payload['runtime_s'] = round(time.monotonic() - start, 1)
    print_report(payload)
    return finish(payload, args, functools.partial(plot, payload))


if __name__ == '__main__':
    sys.exit(main())
