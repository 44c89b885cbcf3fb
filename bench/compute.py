# SPDX-License-Identifier: BSD-3-Clause
r"""Per-sample cost of the detector's core, stage by stage, and of the batch engine.

Stages of one :meth:`DetectionPipeline.step` (identified compensation, the paper's task
direction, the simulated xArm 6's ``paper_u_cycle`` as input):

* ``estimate``: :meth:`TorqueEstimator.estimate` (identified gravity, sigmoid friction);
* ``jacobian``: :meth:`RobotModel.jacobian` (pinocchio, TCP, base-aligned axes);
* ``projection``: :meth:`NullSpaceProjector.torque` (pseudo-inverse and products);
* ``gain``: the conditioning guard's :math:`\|P\|_2` (an SVD of the projector), as the
  pipeline computes it;
* ``decision``: :meth:`CollisionDetector.update`;
* ``step``: the whole :meth:`DetectionPipeline.step`;
* ``step, orthogonal`` and ``step, whitened``: the same with ``projection: orthogonal`` and
  with the whitened statistic (noise covariance of ``tau_ext`` over the run);

beside the baselines' per-sample cost (direct residual decision, momentum observer step) and
the batch engine :meth:`DetectionPipeline.process` per sample, for a whole run and for
batches of 50 (the detector node's largest backlog). Every call is timed on its own with
``time.perf_counter_ns``; p50/p99 over ``--samples`` calls. Writes
``bench/results/compute.json``.

Run: ``.venv/bin/python bench/compute.py`` (``--quick``: 2000 samples).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import sys
import time
from typing import Any

from benchinfo import print_table, write_result
from detection_quality import identified_config, load_average
import numpy as np

from nullspace_collision.calibration import noise_covariance
from nullspace_collision.config import build_pipeline
from nullspace_collision.core.baselines import MomentumObserver, ResidualThresholdDetector
from nullspace_collision.sim import Simulator

NAME = 'compute'
WARMUP = 200
#: Batch size of the detector node's backlog (MAX_BATCH in nodes/detector_node.py).
NODE_BATCH = 50


def time_calls(call: Callable[[int], Any], count: int,
               reset: Callable[[], Any] | None = None) -> np.ndarray:
    """Return the duration [µs] of ``call(k)`` for ``k`` in ``range(count)``, after a warm-up.

    Args:
        call: the call to time, given the sample index.
        count: number of timed calls.
        reset: called between the warm-up and the timed calls (a stateful stage).
    """
    for k in range(min(WARMUP, count)):
        call(k)
    if reset is not None:
        reset()
    out = np.empty(count)
    clock = time.perf_counter_ns
    for k in range(count):
        start = clock()
        call(k)
        out[k] = clock() - start
    return out / 1000.0


def summary(values: np.ndarray) -> dict[str, float]:
    """Return p50, p99, mean and max [µs]."""
    p50, p99 = np.percentile(values, [50.0, 99.0])
    return {'p50_us': round(float(p50), 2), 'p99_us': round(float(p99), 2),
            'mean_us': round(float(values.mean()), 2), 'max_us': round(float(values.max()), 2)}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=20000, help='calls per stage')
    parser.add_argument('--quick', action='store_true', help='2000 calls per stage')
    parser.add_argument('--out', help='result file (default bench/results/compute.json)')
    args = parser.parse_args(argv)
    count = 2000 if args.quick else args.samples
    load_before = load_average()

    config = identified_config(threshold=2.0)
    pipeline = build_pipeline(config)
    model, estimator, projector = pipeline.model, pipeline.estimator, pipeline.projector
    detector = pipeline.detector
    run = Simulator('paper_u_cycle', seed=0).run()
    index = np.arange(count) % len(run)
    q, dq, effort = run.q[index], run.dq[index], run.effort[index]
    stamps = run.stamp_ns[0] + np.arange(count, dtype=np.int64) * round(1e9 / run.rate_hz)
    tau = estimator.estimate(q, dq, effort)
    jac = model.jacobian(q)
    norms = np.linalg.norm(projector.torque(jac, tau), axis=-1)
    projectors = projector.projector(jac)
    orthogonal = build_pipeline(config.with_changes({'projection': 'orthogonal'}), model)
    whitened = build_pipeline(config.with_changes({
        'statistic': 'whitened', 'projection': 'orthogonal',
        'noise_covariance': noise_covariance(tau).ravel().tolist(), 'threshold': 6.0}), model)
    residual = ResidualThresholdDetector(np.full(model.n, 1.0))
    dynamic = build_pipeline(config.with_changes({'dynamics': 'momentum_observer'}), model)
    observer = MomentumObserver(model, 50.0)

    stages: dict[str, Callable[[int], Any]] = {
        'estimate': lambda k: estimator.estimate(q[k], dq[k], effort[k]),
        'jacobian': lambda k: model.jacobian(q[k]),
        'projection': lambda k: projector.torque(jac[k], tau[k]),
        'gain': lambda k: np.linalg.svd(projectors[k], compute_uv=False)[0],
        'decision': lambda k: detector.update(float(norms[k])),
        'step': lambda k: pipeline.step(q[k], dq[k], effort[k]),
        'step, orthogonal': lambda k: orthogonal.step(q[k], dq[k], effort[k]),
        'step, whitened': lambda k: whitened.step(q[k], dq[k], effort[k]),
        'step, momentum observer': lambda k: dynamic.step(q[k], dq[k], effort[k],
                                                          int(stamps[k])),
        'baseline residual decision': lambda k: residual.decide(tau[k]),
        'baseline momentum observer step': lambda k: observer.step(
            int(stamps[k]), q[k], dq[k], tau[k]),
    }
    results: dict[str, dict[str, float]] = {}
    resets: dict[str, Callable[[], Any]] = {'baseline momentum observer step': observer.reset,
                                            'step': pipeline.reset, 'decision': detector.reset,
                                            'step, orthogonal': orthogonal.reset,
                                            'step, whitened': whitened.reset,
                                            'step, momentum observer': dynamic.reset}
    for name, call in stages.items():
        start = time.monotonic()
        results[name] = summary(time_calls(call, count, resets.get(name)))
        print(f'{name}: {results[name]["p50_us"]:.1f} µs p50 '
              f'({time.monotonic() - start:.1f} s)', flush=True)

    batches: dict[str, dict[str, float]] = {}
    repeats = 1 if args.quick else 3
    for label, size in (('whole run', count), (f'batches of {NODE_BATCH}', NODE_BATCH)):
        per_sample = []
        for _ in range(repeats):
            pipeline.reset()
            start = time.perf_counter_ns()
            for first in range(0, count, size):
                pipeline.process(q[first:first + size], dq[first:first + size],
                                 effort[first:first + size])
            per_sample.append((time.perf_counter_ns() - start) / 1000.0 / count)
        best = float(min(per_sample))
        batches[label] = {'us_per_sample': round(best, 3),
                          'samples_per_s': round(1e6 / best),
                          'repeats': repeats}

    stage_sum = sum(results[k]['p50_us'] for k in
                    ('estimate', 'jacobian', 'projection', 'gain', 'decision'))
    payload: dict[str, Any] = {
        'description': ('Per-sample cost of the core stages (one call at a time, '
                        'time.perf_counter_ns around each call) and of the batch engine, '
                        'identified compensation, task direction [0, 1, 0, 0, 0, 0], '
                        'paper_u_cycle input.'),
        'samples': count,
        'quick': args.quick,
        'stages': results,
        'sum_of_stage_p50_us': round(stage_sum, 2),
        'batch': batches,
        'load_average': {'before': load_before, 'after': load_average()},
    }
    rows = [[name, v['p50_us'], v['p99_us'], v['mean_us']] for name, v in results.items()]
    rows.append(['(sum of the five stage p50s)', round(stage_sum, 2), '', ''])
    for label, v in batches.items():
        rows.append([f'process, {label} (per sample)', v['us_per_sample'], '', ''])
    print()
    print_table(['stage', 'p50 [µs]', 'p99 [µs]', 'mean [µs]'], rows)
    for label, v in batches.items():
        print(f'batch engine, {label}: {v["samples_per_s"]:,} samples/s')
    print(f'\nwrote {write_result(NAME, payload, args.out)}')
    print(f'load {payload["load_average"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
