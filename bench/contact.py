# SPDX-License-Identifier: BSD-3-Clause
r"""Say more than a Bool: the tool force estimate, the blind-spot channel and the link hit.

On the simulated xArm 6 of ``bench/detection_quality.py`` (its scenarios, its identified
configuration, the paper's task direction ``v`` = base y):

* **Tool force.** The estimate :math:`\hat x` along ``v`` (what the projection removes)
  against the simulator's manipulation force along ``v``, during the 42 N gauge press of
  ``manipulation_only`` at 10 mm/s and during the presses of the fast U cycles: RMS error
  over the press samples, static and with ``dynamics: momentum_observer``.
* **Blind-spot channel.** Steps of 5–55 N at the §5 blind-spot point of link 6 (on the tool's
  line of action along ``v``), with ``max_task_force: 50`` and, separately,
  ``max_task_force_rate: 500``; and the 42 N press (must never be flagged).
* **Isolation.** 20 N steps at the benchmark's points of links 3–6; on the first sample the
  detector flags, :meth:`DetectionPipeline.isolate` names a link: the rate of the right link,
  and the force magnitude's error.
* **Identifiability.** Which links a point force could explain each isolation location's
  contact torque from (a grid of points around every link, noise-free torque): where more than
  one link does, the joint torques alone cannot tell them apart.

Thresholds: 1.2 x the largest statistic over ``free_motion`` (seed 0, no contact).
Writes ``bench/results/contact.json``. Run: ``.venv/bin/python bench/contact.py``
(``--quick`` for a smoke run).
"""

from __future__ import annotations

from collections.abc import Sequence
import sys
import time
from typing import Any

from benchinfo import bench_parser, finish
from detection_quality import (
    BLIND_DISTANCE,
    FACTOR,
    LOCATIONS,
    TCP_GAUGE_PEAK,
    blind_spot_force,
    blind_spot_point,
    gauge_variant,
    identified_config,
    load_average,
    segments,
    step_events,
)
import numpy as np

from nullspace_collision.arrays import FloatArray
from nullspace_collision.calibration import noise_covariance
from nullspace_collision.config import build_pipeline
from nullspace_collision.core.detector import DetectionPipeline
from nullspace_collision.core.isolation import (
    fit_point_forces,
    link_frames,
    residual_bound,
    segment_end,
)
from nullspace_collision.core.model import RobotModel
from nullspace_collision.sim import Scenario, SimRun, Simulator, load_scenario, sample_program

NAME = 'contact'
SEEDS = (1, 2, 3)
PRESS_PEAK = 42.0
#: The last is the largest the simulated arm takes there: 60 N drives joint 3 past its
#: 32 N·m effort limit (-32.4 N·m), which the simulator refuses.
BLIND_FORCES = (5.0, 10.0, 20.0, 40.0, 55.0)
MAX_TASK_FORCE = 50.0
MAX_TASK_FORCE_RATE = 500.0
ISOLATION_FORCE = 20.0
ISOLATION_LOCATIONS = ('link3_x', 'link4_x', 'link5_x', 'link6_x', 'link6_y')
FAST = ('paper_u_cycle_fast100', 'paper_u_cycle_fast250')


_RUNS: dict[tuple[str, str, int], SimRun] = {}


def simulate(scenario: Scenario, seed: int) -> SimRun:
    """Return the run of ``scenario`` with ``seed``, simulated once per benchmark."""
    key = (scenario.name, repr(scenario.contacts), seed)  # step scenarios share a name
    if key not in _RUNS:
        _RUNS[key] = Simulator(scenario, seed=seed).run()
    return _RUNS[key]


def pipelines(threshold: float, **changes: Any) -> dict[str, DetectionPipeline]:
    """Return the static and the dynamic pipeline at ``threshold`` with ``changes``."""
    config = identified_config(threshold).with_changes(changes)
    return {dyn: build_pipeline(config.with_changes({'dynamics': dyn}))
            for dyn in ('static', 'momentum_observer')}


def calibrate() -> float:
    """Return 1.2 x max of the static statistic over ``free_motion`` (seed 0)."""
    run = simulate(load_scenario('free_motion'), 0)
    pipe = build_pipeline(identified_config())
    batch = pipe.process(run.q, run.dq, run.effort, run.stamp_ns)
    return FACTOR * float(np.max(batch.statistic / np.maximum(1.0, batch.gain / pipe.gain_limit)))


def press_error(pipe: DetectionPipeline, run: SimRun) -> dict[str, Any]:
    """Return the tool force estimate's error along ``v`` over the press samples."""
    pipe.reset()
    batch = pipe.process(run.q, run.dq, run.effort, run.stamp_ns)
    v = np.asarray(pipe.projector.directions)[:, 0]
    unit = v / np.linalg.norm(v)
    estimate = batch.task_force[:, 0] * np.linalg.norm(v)
    truth = run.manipulation_wrench @ unit
    mask = run.manipulation
    err = estimate[mask] - truth[mask]
    return {'samples': int(mask.sum()), 'rms_n': float(np.sqrt(np.mean(err ** 2))),
            'bias_n': float(np.mean(err)), 'peak_truth_n': float(np.max(np.abs(truth))),
            'peak_estimate_n': float(np.max(np.abs(estimate[mask]))),
            'flagged': bool(np.any(batch.collision[mask]))}


def tool_force(threshold: float, seeds: Sequence[int], fast: Sequence[str]) -> dict[str, Any]:
    """Return the estimate's errors on the 42 N press and on the fast cycles' presses."""
    out: dict[str, Any] = {}
    cases = {'press_42N_10mm_s': gauge_variant('manipulation_only', PRESS_PEAK, TCP_GAUGE_PEAK)}
    cases.update({name: load_scenario(name) for name in fast})
    for name, scenario in cases.items():
        rows = {}
        for dyn, pipe in pipelines(threshold).items():
            per_seed = [press_error(pipe, simulate(scenario, s)) for s in seeds]
            rows[dyn] = {'rms_n': float(np.sqrt(np.mean([r['rms_n'] ** 2 for r in per_seed]))),
                         'bias_n': float(np.mean([r['bias_n'] for r in per_seed])),
                         'peak_truth_n': max(r['peak_truth_n'] for r in per_seed),
                         'runs': per_seed}
        out[name] = {'scenario': scenario.name, **rows}
    return out


def blind_spot(threshold: float, seeds: Sequence[int]) -> dict[str, Any]:
    """Return the blind-spot steps' detection by channel, and the 42 N press's flags."""
    base = build_pipeline(identified_config(threshold))
    model = base.model
    scenario = load_scenario('free_motion')
    q0 = np.asarray(sample_program(scenario.program, np.zeros(1), scenario.truth.model).q[0])
    directions = np.asarray(base.projector.directions)
    link = LOCATIONS['link6_y'][0]
    point = blind_spot_point(model, q0, directions[:3, 0], BLIND_DISTANCE, link)
    force, _, _ = blind_spot_force(model, q0, link, point, directions)
    steps = step_events(link, point, force, BLIND_FORCES)
    press = gauge_variant('manipulation_only', PRESS_PEAK, TCP_GAUGE_PEAK)
    variants = {'none': {}, 'max_task_force': {'max_task_force': [MAX_TASK_FORCE]},
                'max_task_force_rate': {'max_task_force_rate': [MAX_TASK_FORCE_RATE]}}
    out: dict[str, Any] = {'point_link6_m': point.round(5).tolist(),
                           'force_direction': force.round(5).tolist()}
    for name, changes in variants.items():
        pipe = pipelines(threshold, **changes)['static']
        detected = {f: 0 for f in BLIND_FORCES}
        channels: dict[str, int] = {}
        press_flagged = 0
        for seed in seeds:
            run = simulate(steps, seed)
            pipe.reset()
            batch = pipe.process(run.q, run.dq, run.effort, run.stamp_ns)
            for (a, b), f in zip(segments(run.collision), BLIND_FORCES, strict=True):
                hit = batch.collision[a:b + 20]
                detected[f] += int(hit.any())
                for c in np.unique(batch.channels[a:b + 20]):
                    channels[str(int(c))] = channels.get(str(int(c)), 0) + 1
            prun = simulate(press, seed)
            pipe.reset()
            pbatch = pipe.process(prun.q, prun.dq, prun.effort, prun.stamp_ns)
            press_flagged += int(pbatch.collision.any())
        out[name] = {'detected': {f'{f:g}': detected[f] for f in BLIND_FORCES},
                     'trials_per_force': len(seeds), 'press_42N_runs_flagged': press_flagged,
                     'press_runs': len(seeds), 'channel_bits_seen': channels,
                     **changes}
    return out


def _contact_noise(pipe: DetectionPipeline) -> FloatArray:
    """Return the noise covariance of the isolation's contact torque over free motion.

    That torque is a 50 ms difference, so the covariance is that of 50 ms differences of
    ``pipe``'s compensated torque (seed 0).
    """
    free = simulate(load_scenario('free_motion'), 0)
    tau_free = pipe.process(free.q, free.dq, free.effort).tau_ext
    pipe.reset()
    lag = int(round(0.05 * free.rate_hz))
    return noise_covariance(tau_free[lag:] - tau_free[:-lag])


def isolation(threshold: float, seeds: Sequence[int],
              locations: Sequence[str]) -> dict[str, Any]:
    """Return the isolation's link rate and force error on 20 N steps at ``locations``."""
    pipe = build_pipeline(identified_config(threshold))
    pipe.contact_noise = _contact_noise(pipe)
    out: dict[str, Any] = {}
    for name in locations:
        link, point, direction = LOCATIONS[name]
        steps = step_events(link, point, direction, [ISOLATION_FORCE] * 5)
        links: dict[str, list[str]] = {'first': [], 'after_50ms': []}
        errors: dict[str, list[float]] = {'first': [], 'after_50ms': []}
        late = 0
        missed = 0
        for seed in seeds:
            run = simulate(steps, seed)
            late = int(round(0.05 * run.rate_hz))
            pipe.reset()
            batch = pipe.process(run.q, run.dq, run.effort, run.stamp_ns)
            for a, b in segments(run.collision):
                fired = np.flatnonzero(batch.channels[a:b] != 0)
                if fired.size == 0:
                    missed += 1
                    continue
                k = a + int(fired[0])
                before = batch.tau_ext[k - 1 - int(fired[0])] if a > 0 else None
                for key, at in (('first', k), ('after_50ms', min(k + late, b - 1))):
                    contact = pipe.isolate(run.q[at], batch.tau_ext[at], before)
                    links[key].append(contact.link)
                    true_force = float(np.linalg.norm(run.collision_wrench[at, :3]))
                    errors[key].append(contact.magnitude - true_force)
        row: dict[str, Any] = {'link': link, 'steps': len(links['first']) + missed,
                               'detected': len(links['first'])}
        for key in links:
            found, err = links[key], np.abs(errors[key])
            row[key] = {'right_link': sum(1 for n in found if n == link),
                        'links': {n: found.count(n) for n in sorted(set(found))},
                        'force_error_n_median': float(np.median(err)) if err.size else None}
        out[name] = row
    summary: dict[str, Any] = {'locations': out}
    total = sum(r['detected'] for r in out.values())
    for key in ('first', 'after_50ms'):
        right = sum(r[key]['right_link'] for r in out.values())
        summary[key] = {'detected': total, 'right_link': right,
                        'right_link_rate': right / total if total else None}
    return summary


#: half-width of the box of points tried around each link's segment [m] (the arm's radius
#: and some): the identifiability check asks whether *any* point there explains a torque.
LINK_BOX = 0.08
#: points per axis of that box.
LINK_GRID = 9


def _link_points(model: RobotModel) -> dict[str, FloatArray]:
    """Return, per link (the isolation's), a grid of points around its segment, its frame [m]."""
    pm = model.model
    out: dict[str, FloatArray] = {}
    for j, fid in link_frames(pm).items():
        if j == 0:
            continue
        frame = pm.frames[fid]
        ends = np.array([frame.placement.actInv(np.zeros(3)),
                         frame.placement.actInv(segment_end(model, j))])
        axes = [np.linspace(lo - LINK_BOX, hi + LINK_BOX, LINK_GRID)
                for lo, hi in zip(ends.min(axis=0), ends.max(axis=0), strict=True)]
        out[frame.name] = np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, 3)
    return out


def identifiability(locations: Sequence[str]) -> dict[str, Any]:
    """Return, per location, which links a point force could explain its contact torque from.

    The contact torque is computed without noise, J_p^T f at the true point and force (20 N)
    in the posture halfway through the first step (seed 0). For every link a grid of points
    around its segment (``LINK_BOX``, ``LINK_GRID``) is fitted as the isolation fits its
    candidates (whitened least squares, the isolation's noise covariance); a link *explains*
    the torque when one of its points leaves a squared whitened residual within the
    isolation's chi-square bound (the hit link's grid includes the true point, so it always
    does unless the check is wrong). More than one link explaining it means that no method
    working from the joint torques alone can tell those links apart in that posture.
    """
    pipe = build_pipeline(identified_config(1.0))
    sigma = _contact_noise(pipe)
    model = pipe.model
    bound = residual_bound(model.n)
    grids = _link_points(model)
    out: dict[str, Any] = {'chi2_bound': bound, 'box_m': LINK_BOX, 'grid': LINK_GRID,
                           'locations': {}}
    for name in locations:
        link, point, direction = LOCATIONS[name]
        run = simulate(step_events(link, point, direction, [ISOLATION_FORCE] * 5), 0)
        a, b = next(iter(segments(run.collision)))
        q, force = run.q[(a + b) // 2], run.collision_wrench[(a + b) // 2, :3]
        tau = model.point_jacobian(q, link, point)[:3].T @ force
        best: dict[str, float] = {}
        for other, grid in grids.items():
            if other == link:  # the true point explains it exactly: the check's sanity
                grid = np.vstack([grid, point])
            jac = np.stack([model.point_jacobian(q, other, g)[:3] for g in grid])
            _, residual = fit_point_forces(jac, tau, sigma)
            best[other] = float(np.min(residual ** 2))
        out['locations'][name] = {
            'link': link, 'force_n': force.tolist(), 'tau_nm': tau.tolist(),
            'min_residual2': best,
            'links_that_explain': [k for k, v in best.items() if v <= bound]}
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; return 0."""
    parser = bench_parser(__doc__, NAME, None, 'a smoke run: one seed, fewer cases')
    args = parser.parse_args(argv)
    seeds = SEEDS[:1] if args.quick else SEEDS
    start = time.monotonic()
    before = load_average()
    threshold = calibrate()
    print(f'threshold {threshold:.3f} N·m ({FACTOR:g} x max over free_motion)', flush=True)
    payload: dict[str, Any] = {
        'description': __doc__.split('\n\n')[0],
        'quick': args.quick, 'seeds': list(seeds), 'threshold': threshold,
        'tool_force': tool_force(threshold, seeds, () if args.quick else FAST),
        'blind_spot': blind_spot(threshold, seeds),
        'isolation': isolation(threshold, seeds,
                               ISOLATION_LOCATIONS[-2:-1] if args.quick else ISOLATION_LOCATIONS),
        'identifiability': identifiability(ISOLATION_LOCATIONS[-2:-1] if args.quick
                                           else ISOLATION_LOCATIONS),
    }
    payload['load_average'] = {'before': before, 'after': load_average()}
    payload['runtime_s'] = round(time.monotonic() - start, 1)
    for name, row in payload['tool_force'].items():
        print(f"tool force {name}: RMS static {row['static']['rms_n']:.2f} N, dynamic "
              f"{row['momentum_observer']['rms_n']:.2f} N "
              f"(peak {row['static']['peak_truth_n']:.1f} N)")
    for name, row in payload['blind_spot'].items():
        if isinstance(row, dict) and 'detected' in row:
            print(f"blind spot, {name}: detected {row['detected']} of {row['trials_per_force']} "
                  f"per force; 42 N press flagged in {row['press_42N_runs_flagged']} of "
                  f"{row['press_runs']} runs")
    iso = payload['isolation']
    for name, row in iso['locations'].items():
        for key in ('first', 'after_50ms'):
            r = row[key]
            print(f"isolation {name} ({key}): right link {r['right_link']}/{row['detected']} "
                  f"({r['links']}), |force| error median {r['force_error_n_median']}")
    for key in ('first', 'after_50ms'):
        print(f"isolation ({key}): {iso[key]['right_link']}/{iso[key]['detected']} right links")
    for name, row in payload['identifiability']['locations'].items():
        print(f"identifiability {name}: the torque is explained by a point on "
              f"{', '.join(row['links_that_explain']) or 'no link'}")
    return finish(payload, args)


if __name__ == '__main__':
    sys.exit(main())
