# SPDX-License-Identifier: BSD-3-Clause
r"""Throughput of the offline path: bag decoding and the batch engine, against the live loop.

On a generated one-hour recording of the simulated xArm 6 at 250 Hz (``paper_u_cycle`` at
the mock's 250 Hz, every topic the mock publishes, written with
:func:`nullspace_collision.commands.simulate.write_bag` into a temporary directory, never the
repository), with the configuration ``nullspace-collision analyze`` uses by default
(identified compensation, the paper's task direction):

* ``decode``: :func:`~nullspace_collision.bag.reader.read_joint_states` (joint states only;
  with its numpy fast path, and with ``decoder='generic'``, rosbags decoding every message,
  to show what the fast path is worth, both results compared value for value) and
  :func:`~nullspace_collision.analysis.read_recording` (joint states and the four
  ground-truth topics, aligned), in samples per second;
* ``engine``: :func:`~nullspace_collision.analysis.run_engine`, the batch engine
  (:meth:`DetectionPipeline.process` in chunks), over the whole hour;
* ``loop``: :meth:`DetectionPipeline.step` per sample (what the live node does), over the
  first ``--loop-samples`` samples;
* per-stage costs of one engine chunk (kinematics, gravity, projection with its gain, and
  for comparison the SVD gain the engine used before the closed form).

The target: the engine at least 10 times the loop and at least 200,000 samples/s. Engine
figures are the best of ``--repeat`` runs (the machine is shared; the best run is the least
disturbed). Writes ``bench/results/throughput.json``.

Run: ``.venv/bin/python bench/throughput.py`` (``--quick``: a 2-minute bag).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

from benchinfo import print_table, write_result
import numpy as np

from nullspace_collision.analysis import read_recording, run_engine
from nullspace_collision.bag.reader import read_joint_states
from nullspace_collision.commands.analyze import detector_setup
from nullspace_collision.commands.simulate import write_bag
from nullspace_collision.config import build_model, build_pipeline
from nullspace_collision.core.detector import DetectionPipeline
from nullspace_collision.sim import Simulator

NAME = 'throughput'
RATE_HZ = 250.0
TARGET_SPEEDUP = 10.0
TARGET_RATE = 200_000.0


def best_of(repeat: int, call: Callable[[], Any]) -> tuple[float, Any]:
    """Return the shortest wall time [s] of ``repeat`` calls and the last result."""
    best, result = float('inf'), None
    for _ in range(repeat):
        start = time.perf_counter()
        result = call()
        best = min(best, time.perf_counter() - start)
    return best, result


def stage_costs(pipeline: DetectionPipeline, q: np.ndarray, dq: np.ndarray,
                effort: np.ndarray, repeat: int) -> dict[str, float]:
    """Return the per-sample cost [µs] of each stage of one engine chunk."""
    count = q.shape[0]
    jac = pipeline.task_jacobian(q)
    proj = pipeline.projector.projector(jac)
    stages: dict[str, Callable[[], Any]] = {
        'estimate (gravity, friction)': lambda: pipeline.estimator.estimate(q, dq, effort),
        'gravity (identified)': lambda: pipeline.estimator.gravity_torque(q),
        'jacobian': lambda: pipeline.task_jacobian(q),
        'projector': lambda: pipeline.projector.projector(jac),
        'projector + closed-form gain (the engine)': (
            lambda: pipeline.projector.projector_with_gain(jac)),
        'gain by SVD of P (for comparison)': lambda: np.linalg.svd(proj, compute_uv=False),
        'torques (whole)': lambda: pipeline.torques(q, dq, effort),
    }
    return {name: round(best_of(repeat, call)[0] / count * 1e6, 3)
            for name, call in stages.items()}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; return 0 (1 if the engine and the loop, or the decoders, disagree)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=3600.0,
                        help='length of the generated bag [s] (default: one hour)')
    parser.add_argument('--quick', action='store_true', help='a 120 s bag, fewer repeats')
    parser.add_argument('--repeat', type=int, default=3, help='engine runs (best is kept)')
    parser.add_argument('--loop-samples', type=int, default=20_000,
                        help='samples of the per-sample loop')
    parser.add_argument('--out', help='result file (default bench/results/throughput.json)')
    args = parser.parse_args(argv)
    duration = 120.0 if args.quick else args.duration
    repeat = 1 if args.quick else args.repeat
    loop_samples = min(args.loop_samples, 2000 if args.quick else args.loop_samples)
    load_before = [round(v, 2) for v in os.getloadavg()]

    setup = detector_setup()
    cfg = setup.config
    model = build_model(cfg)
    with tempfile.TemporaryDirectory(prefix='throughput-') as tmp:
        start = time.perf_counter()
        run = Simulator('paper_u_cycle', seed=7, rate_hz=RATE_HZ).run(duration)
        simulated = time.perf_counter() - start
        bag = Path(tmp) / 'hour'
        start = time.perf_counter()
        write_bag(run, bag)
        written = time.perf_counter() - start
        del run
        size = sum(p.stat().st_size for p in bag.iterdir())
        t_js, arrays = best_of(1, lambda: read_joint_states(bag, None, cfg.joint_names))
        samples = len(arrays)
        t_generic, generic = best_of(1, lambda: read_joint_states(bag, None, cfg.joint_names,
                                                                  decoder='generic'))
        fast_equals_generic = all(
            np.array_equal(getattr(arrays, f), getattr(generic, f), equal_nan=True)
            for f in ('stamp_ns', 'log_time_ns', 'position', 'velocity', 'effort'))
        del arrays, generic
        t_rec, recording = best_of(1, lambda: read_recording(bag, model, cfg.joint_names))
    t_engine, result = best_of(repeat, lambda: run_engine(build_pipeline(cfg, model),
                                                          recording))
    loop = build_pipeline(cfg, model)
    count = min(loop_samples, samples)
    start = time.perf_counter()
    steps = [loop.step(recording.q[k], recording.dq[k], recording.effort[k])
             for k in range(count)]
    t_loop = time.perf_counter() - start
    same_as_loop = bool(np.allclose(result.norm[:count], [s.norm for s in steps], rtol=0,
                                    atol=1e-9)
                        and np.array_equal(result.collision[:count],
                                           [s.collision for s in steps]))
    pipe = build_pipeline(cfg, model)
    chunk = slice(0, min(8192, samples))
    stages = stage_costs(pipe, recording.q[chunk], recording.dq[chunk],
                         recording.effort[chunk], max(repeat, 3))

    rates = {
        'decode_joint_states': samples / t_js,
        'decode_joint_states_generic': samples / t_generic,
        'decode_recording_with_truth': samples / t_rec,
        'engine': samples / t_engine,
        'loop': count / t_loop,
    }
    speedup = rates['engine'] / rates['loop']
    payload: dict[str, Any] = {
        'quick': bool(args.quick),
        'bag': {'scenario': 'paper_u_cycle', 'rate_hz': RATE_HZ, 'duration_s': duration,
                'samples': samples, 'messages': samples * 5, 'size_mb': round(size / 1e6, 1),
                'simulate_s': round(simulated, 2), 'write_s': round(written, 2)},
        'config': {'source': setup.source, 'gravity': cfg.gravity_compensation,
                   'task_directions': list(cfg.task_directions)},
        'samples_per_s': {k: round(v) for k, v in rates.items()},
        'seconds': {'decode_joint_states': round(t_js, 3),
                    'decode_joint_states_generic': round(t_generic, 3),
                    'decode_recording': round(t_rec, 3),
                    'engine': round(t_engine, 3),
                    'loop': round(t_loop, 3)},
        'loop_samples': count,
        'speedup_engine_over_loop': round(speedup, 1),
        'stage_us_per_sample': stages,
        'engine_equals_loop': same_as_loop,
        'fast_path_equals_generic': fast_equals_generic,
        'target': {'speedup': TARGET_SPEEDUP, 'samples_per_s': TARGET_RATE,
                   'engine_met': bool(speedup >= TARGET_SPEEDUP
                                      and rates['engine'] >= TARGET_RATE)},
        'load_average': {'before': load_before,
                         'after': [round(v, 2) for v in os.getloadavg()]},
    }
    path = write_result(NAME, payload, args.out)

    print(f'{samples} samples ({duration:g} s at {RATE_HZ:g} Hz, {size / 1e6:.0f} MB bag); '
          f'load average {load_before}')
    print_table(['what', 'samples/s', 'us/sample'],
                [[name, round(rate), round(1e6 / rate, 3)] for name, rate in rates.items()])
    print()
    print_table(['stage (one 8192-sample chunk)', 'us/sample'],
                [[name, value] for name, value in stages.items()])
    print(f'\nengine / loop = {speedup:.1f}x (target {TARGET_SPEEDUP:g}x); engine '
          f'{rates["engine"]:,.0f} samples/s (target {TARGET_RATE:,.0f})')
    print(f'engine equals the loop on the first {count} samples: {same_as_loop}')
    print(f'JointState fast path equals rosbags decoding every message: {fast_equals_generic}')
    print(f'wrote {path}')
    return 0 if same_as_loop and fast_equals_generic else 1


if __name__ == '__main__':
    sys.exit(main())
