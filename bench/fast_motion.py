# SPDX-License-Identifier: BSD-3-Clause
r"""Fast motion: the detector with and without dynamics, from 10 mm/s to pick and place.

The speed sweep of the detection benchmark, kept beside ``detection_quality.py`` (which it
reuses for scenarios and scoring). Four methods, all on the same identified parameters of
``config/identified/xarm6_mock.yaml`` (torque constants, friction, and the dynamics that
``identify --dynamics`` found on the simulated ``ident_dynamics`` recording):

* ``static``: ours as in the paper, :math:`\|P\tau_{ext}\|` with the quasi-static
  :math:`\tau_{ext} = K_\tau i - g - \tau_f`;
* ``dynamic``: ours with ``dynamics: momentum_observer``, :math:`\|P r\|` with the
  momentum observer's residual ``r`` on the identified M (with armature), C, g;
* ``residual``: the direct residual per joint, :math:`|\tau_{ext,i}| > \sigma_i`;
* ``observer``: the momentum observer per joint, :math:`|r_i| > \sigma_i` (the same ``r``).

One threshold per method for every speed ("the speeds the robot really uses"): 1.2 x the
largest value over the collision-free calibration runs (seed 0) of all five motions: the
U cycle at 10, 100, 250 and 500 mm/s with the 42 N tool press (its link-6 press left out) and
``pick_and_place`` with its tool press. Samples within 5 observer time constants after a
contact are not collision-free (the residual forgets a contact with that lag). Evaluated on
seeds 1-5: the U cycles with the paper's 45.5 N link-6 press (detections, and false alarms
of the tool press), and 20 N steps of 0.2 s on link 6 and links 3-5 during the fast moves of
``pick_and_place`` (detection rate and delay). Writes ``bench/results/fast_motion.json`` and
``docs/img/fast_motion.png``.

Run: ``.venv/bin/python bench/fast_motion.py`` (``--quick`` for a smoke run).
"""

from __future__ import annotations

from collections.abc import Sequence
import copy
from dataclasses import dataclass
import functools
from pathlib import Path
import sys
import time
from typing import Any

from benchinfo import bench_parser, finish, print_table, save_figure
from detection_quality import (
    FACTOR,
    LOCATIONS,
    Case,
    _manipulation_variant,
    identified_config,
    load_average,
    reseeded,
    score_run,
)
import numpy as np

from nullspace_collision.arrays import BoolArray, FloatArray
from nullspace_collision.calibration import settled
from nullspace_collision.config import build_pipeline
from nullspace_collision.sim import Scenario, SimRun, Simulator, load_scenario, parse_scenario

NAME = 'fast_motion'
REPO = Path(__file__).resolve().parents[1]
PLOT = REPO / 'docs' / 'img' / 'fast_motion.png'

#: The motions of the sweep: label, scenario, TCP speed [m/s] (None: joint moves).
MOTIONS: tuple[tuple[str, str, float | None], ...] = (
    ('10 mm/s', 'paper_u_cycle', 0.010),
    ('100 mm/s', 'paper_u_cycle_fast100', 0.100),
    ('250 mm/s', 'paper_u_cycle_fast250', 0.250),
    ('500 mm/s', 'paper_u_cycle_fast500', 0.500),
    ('pick and place', 'pick_and_place', None),
)
METHODS = ('static', 'dynamic', 'residual', 'observer')
LABELS = {'static': 'ours, static (paper)', 'dynamic': 'ours, momentum observer',
          'residual': 'direct residual (per joint)',
          'observer': 'momentum observer (per joint)'}
#: Steps during the fast moves of pick_and_place: force [N], duration [s], spacing [s].
STEP_FORCE = 20.0
STEP_DURATION = 0.2
STEP_SPACING = 1.0
#: A step starts where the joint speed is at least this fraction of the cycle's peak.
FAST_FRACTION = 0.6
STEP_LOCATIONS = ('link6_x', 'link5_x', 'link4_x', 'link3_x')


@dataclass(frozen=True)
class Plan:
    """What to run (the full sweep, or a smoke run with ``--quick``)."""

    seeds: tuple[int, ...] = (1, 2, 3, 4, 5)
    calibration_seed: int = 0
    motions: tuple[str, ...] = tuple(m[1] for m in MOTIONS)
    locations: tuple[str, ...] = STEP_LOCATIONS
    steps_per_cycle: int = 8


QUICK = Plan(seeds=(1,), motions=('paper_u_cycle', 'paper_u_cycle_fast250', 'pick_and_place'),
             locations=('link6_x',), steps_per_cycle=3)


# -- the methods -------------------------------------------------------------------------------
class Methods:
    """The static and the dynamic pipeline, and the per-joint baselines on their torques."""

    def __init__(self) -> None:
        config = identified_config()
        self.static = build_pipeline(config.with_changes({'dynamics': 'static'}))
        self.dynamic = build_pipeline(config.with_changes({'dynamics': 'momentum_observer'}))

    def values(self, run: SimRun) -> dict[str, FloatArray]:
        """Return what each method thresholds: (T,) for ours, (T, n) for the baselines."""
        out: dict[str, FloatArray] = {}
        for name, pipeline, joint in (('static', self.static, 'residual'),
                                      ('dynamic', self.dynamic, 'observer')):
            pipeline.reset()
            batch = pipeline.process(run.q, run.dq, run.effort, run.stamp_ns)
            out[name] = batch.statistic / np.maximum(1.0, batch.gain / pipeline.gain_limit)
            out[joint] = np.abs(batch.tau_ext)
        return out


def flags(values: dict[str, FloatArray], thresholds: dict[str, Any]) -> dict[str, BoolArray]:
    """Return each method's flag per sample (debounce 1)."""
    out = {}
    for name, value in values.items():
        sigma = np.asarray(thresholds[name])
        out[name] = value > sigma if value.ndim == 1 else np.any(value > sigma, axis=-1)
    return out


# -- scenarios -----------------------------------------------------------------------------------
def calibration_scenario(name: str) -> Scenario:
    """Return the collision-free calibration motion of ``name`` (tool press kept)."""
    return _manipulation_variant(name) if name.startswith('paper_u_cycle') else \
        load_scenario(name)


def fast_times(run: SimRun, count: int) -> list[float]:
    """Return up to ``count`` step times [s] within the fast moves of one cycle.

    Times where the fastest joint runs at :data:`FAST_FRACTION` of its peak or more, at least
    :data:`STEP_SPACING` apart, away from contacts, the step ending before the cycle does.
    """
    speed = np.max(np.abs(run.dq_true), axis=-1)
    fast = speed >= FAST_FRACTION * float(speed.max())
    busy = run.collision | run.manipulation
    end = float(run.t[-1]) - STEP_DURATION - 0.5
    times: list[float] = []
    for k in np.flatnonzero(fast):
        t = float(run.t[k])
        window = (run.t >= t - 0.5) & (run.t <= t + STEP_DURATION + 0.5)
        if t > end or busy[window].any() or (times and t - times[-1] < STEP_SPACING):
            continue
        times.append(t)
        if len(times) == count:
            break
    return times


def with_steps(base: str, location: str, times: Sequence[float]) -> Scenario:
    """Return one cycle of ``base`` with a step of :data:`STEP_FORCE` at each time.

    Every contact of ``base`` is kept (the tool press of ``pick_and_place``).
    """
    link, point, direction = LOCATIONS[location]
    data = copy.deepcopy(dict(load_scenario(base).data))
    data['cycles'] = 1
    unit = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    steps = [{'name': f'step_{i}', 'kind': 'collision', 'link': link, 'point': list(point),
              'force': (STEP_FORCE * unit).tolist(), 'start': float(t),
              'duration': STEP_DURATION} for i, t in enumerate(times)]
    data['contacts'] = [*(data.get('contacts') or []), *steps]
    return parse_scenario(data, source=f'{base} (steps on {link})', name=f'{base}_{location}')


# -- the sweep -----------------------------------------------------------------------------------
def calibrate(methods: Methods, plan: Plan,
              log: Any) -> tuple[dict[str, Any], dict[str, dict[str, float]]]:
    """Return one threshold per method over all motions, and each motion's peaks."""
    peaks: dict[str, dict[str, float]] = {}
    pooled: dict[str, list[FloatArray]] = {m: [] for m in METHODS}
    for name in plan.motions:
        run = Simulator(calibration_scenario(name), seed=plan.calibration_seed).run()
        values = methods.values(run)
        free = settled(methods.dynamic, run.collision, run.stamp_ns)  # its observer's lag
        peaks[name] = {}
        for method, value in values.items():
            kept = value[free]
            pooled[method].append(kept)
            peaks[name][method] = float(kept.max())
        log(f'calibration {name}: ' + ', '.join(f'{m} {v:.3f}' for m, v in peaks[name].items()))
    thresholds: dict[str, Any] = {}
    for method, parts in pooled.items():
        stacked = np.concatenate(parts)
        top = stacked.max(axis=0)
        thresholds[method] = float(FACTOR * top) if stacked.ndim == 1 else \
            (FACTOR * top).tolist()
    return thresholds, peaks


def evaluate(methods: Methods, plan: Plan, thresholds: dict[str, Any], case: Case,
             scenario: Scenario) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Score every method on every evaluation seed of ``scenario``."""
    sim = Simulator(scenario, seed=plan.seeds[0])
    detections: list[dict[str, Any]] = []
    alarms: list[dict[str, Any]] = []
    for seed in plan.seeds:
        run = reseeded(sim, seed).run()
        det, alarm = score_run(run, flags(methods.values(run), thresholds), case, 'mixed', seed)
        detections += det
        alarms += alarm
    return detections, alarms


def summarize(detections: list[dict[str, Any]], alarms: list[dict[str, Any]],
              case: str) -> dict[str, dict[str, Any]]:
    """Return per method: events, detected, rate, median delay, false alarms of the case."""
    out: dict[str, dict[str, Any]] = {}
    for method in METHODS:
        rows = [d for d in detections if d['case'] == case and d['method'] == method]
        hits = [d for d in rows if d['detected']]
        delays = [d['delay_ms'] for d in hits]
        alarm = [a for a in alarms if a['case'] == case and a['method'] == method]
        out[method] = {
            'events': len(rows), 'detected': len(hits),
            'rate': len(hits) / len(rows) if rows else None,
            'median_delay_ms': float(np.median(delays)) if delays else None,
            'free_flagged': sum(a['free_flagged'] for a in alarm),
            'free_samples': sum(a['free_samples'] for a in alarm),
            'press_phases': sum(a['phases'] for a in alarm),
            'press_phases_flagged': sum(a['phases_flagged'] for a in alarm),
        }
    return out


def run_sweep(plan: Plan) -> dict[str, Any]:
    """Calibrate, evaluate every case of ``plan`` and return the results."""
    started = time.monotonic()

    def log(text: str) -> None:
        print(f'[{time.monotonic() - started:6.1f} s] {text}', flush=True)

    methods = Methods()
    thresholds, peaks = calibrate(methods, plan, log)
    cases: dict[str, dict[str, Any]] = {}
    for name in plan.motions:
        if not name.startswith('paper_u_cycle'):
            continue
        case = Case(f'U cycle {name}', 'fast', 'paper', 'link6_y', 'ramp')
        det, alarm = evaluate(methods, plan, thresholds, case, load_scenario(name))
        cases[case.name] = {'scenario': name, **{'methods': summarize(det, alarm, case.name)}}
        log(f'{case.name}: ' + ', '.join(
            f'{m} {v["detected"]}/{v["events"]}, FA {v["free_flagged"]}'
            for m, v in cases[case.name]['methods'].items()))
    if 'pick_and_place' in plan.motions:
        moves = Simulator('pick_and_place', seed=plan.seeds[0], noise=False)
        probe = moves.run(moves.cycle_samples / moves.rate_hz)  # one cycle
        times = fast_times(probe, plan.steps_per_cycle)
        for location in plan.locations:
            case = Case(f'pick and place, {STEP_FORCE:g} N step {location}', 'fast', 'steps',
                        location, 'step', STEP_FORCE)
            det, alarm = evaluate(methods, plan, thresholds, case,
                                  with_steps('pick_and_place', location, times))
            cases[case.name] = {'scenario': 'pick_and_place', 'times_s': times,
                                'methods': summarize(det, alarm, case.name)}
            log(f'{case.name}: ' + ', '.join(
                f'{m} {v["detected"]}/{v["events"]} ({v["median_delay_ms"]} ms)'
                for m, v in cases[case.name]['methods'].items()))
    slow = peaks.get('paper_u_cycle', {})
    ratios = {name: {m: (v / slow[m] if slow.get(m) else None) for m, v in p.items()}
              for name, p in peaks.items()}
    return {'thresholds': thresholds, 'calibration_peaks': peaks,
            'peak_ratio_to_10mm_s': ratios, 'cases': cases,
            'runtime_s': round(time.monotonic() - started, 1)}


# -- output --------------------------------------------------------------------------------------
def _pct(value: float | None) -> str:
    return '-' if value is None else f'{100.0 * value:.0f} %'


def print_tables(result: dict[str, Any]) -> None:
    """Print the peaks against speed, and every case per method."""
    print('\nCollision-free peak of what each method thresholds (ratio to 10 mm/s)')
    rows = []
    for name, peaks in result['calibration_peaks'].items():
        ratio = result['peak_ratio_to_10mm_s'][name]
        rows.append([name, *(f'{np.max(peaks[m]):.3f} ({ratio[m]:.2f}x)'
                             if ratio[m] is not None else f'{np.max(peaks[m]):.3f}'
                             for m in METHODS)])
    print_table(['motion', *METHODS], rows)
    print('\nDetections (rate, median delay) and false alarms (free samples flagged, tool-press '
          'phases flagged)')
    rows = []
    for name, case in result['cases'].items():
        for method, v in case['methods'].items():
            delay = '-' if v['median_delay_ms'] is None else f'{v["median_delay_ms"]:.0f} ms'
            rows.append([name, method, f'{v["detected"]}/{v["events"]}', _pct(v['rate']), delay,
                         f'{v["free_flagged"]}/{v["free_samples"]}',
                         f'{v["press_phases_flagged"]}/{v["press_phases"]}'])
    print_table(['case', 'method', 'detected', 'rate', 'median delay', 'free flagged',
                 'presses flagged'], rows)


def plot(result: dict[str, Any], path: Path) -> Path:
    """Draw each method's collision-free peak against the motion, relative to 10 mm/s."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    names = list(result['calibration_peaks'])
    labels = [next((m[0] for m in MOTIONS if m[1] == n), n) for n in names]
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    x = np.arange(len(names))
    for method, marker in zip(METHODS, 'osd^', strict=True):
        ratios = [result['peak_ratio_to_10mm_s'][n][method] for n in names]
        ax.plot(x, ratios, marker=marker, lw=1.5, label=LABELS[method])
    ax.axhline(1.5, color='k', lw=0.8, ls='--')
    ax.text(len(names) - 1, 1.55, 'target 1.5x', ha='right', va='bottom', fontsize=8)
    ax.set_xticks(x, labels)
    ax.set_yscale('log')
    ax.set_ylabel('collision-free peak / peak at 10 mm/s')
    ax.grid(True, lw=0.4, alpha=0.6, which='both')
    ax.legend(fontsize=8, loc='upper left')
    ax.set_title('What the inertial torque does to each method (simulated xArm 6)')
    ax.text(0.02, 0.05, 'per-joint methods: their peak at every speed is the 42 N tool press',
            transform=ax.transAxes, fontsize=8, color='0.3')
    fig.tight_layout()
    return save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the sweep; return 0."""
    parser = bench_parser(__doc__, NAME, PLOT,
                          'a smoke run: one seed, three motions, link 6 only')
    args = parser.parse_args(argv)
    plan = QUICK if args.quick else Plan()
    before = load_average()
    result = run_sweep(plan)
    payload = {
        'description': __doc__.split('\n\n')[1].replace('\n', ' '),
        'quick': args.quick,
        'plan': {k: list(v) if isinstance(v, tuple) else v for k, v in plan.__dict__.items()},
        'methods': LABELS,
        'factor': FACTOR,
        'step': {'force_n': STEP_FORCE, 'duration_s': STEP_DURATION},
        'load_average': {'before': before, 'after': load_average()},
        **result,
    }
    print_tables(payload)
    return finish(payload, args, functools.partial(plot, payload))


if __name__ == '__main__':
    sys.exit(main())
