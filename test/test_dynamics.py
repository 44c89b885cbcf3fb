# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the detector with dynamics: the momentum observer's residual under the projection."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from nullspace_collision.calibration import settled
from nullspace_collision.config import DetectorConfig, build_pipeline
from nullspace_collision.core.compensation import TorqueEstimator
from nullspace_collision.core.detector import CollisionDetector, DetectionPipeline
from nullspace_collision.core.dynamics import MomentumObserver
from nullspace_collision.core.nullspace import NullSpaceProjector
from nullspace_collision.exceptions import InvalidValue, NullspaceCollisionError
from nullspace_collision.sim import SimRun, Simulator
from nullspace_collision.sim.scenario import step_collision

PAPER_V = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]]).T


def true_pipeline(sim: Simulator, *, observer: bool, threshold: float = 1.0,
                  gain: float = 50.0) -> DetectionPipeline:
    """Return a pipeline that compensates with the simulated arm's own true parameters."""
    truth = sim.truth
    model = truth.model
    estimator = TorqueEstimator(model, effort_unit='current',
                                torque_constants=truth.torque_constants,
                                friction=truth.friction)
    return DetectionPipeline(model, estimator, NullSpaceProjector(6, model.n, PAPER_V),
                             CollisionDetector(threshold),
                             observer=MomentumObserver(model, gain) if observer else None)


@cache
def fast_run() -> tuple[Simulator, SimRun]:
    """Return the U cycle at 250 mm/s (two cycles, with the driver's noise)."""
    sim = Simulator('paper_u_cycle_fast250', seed=3)
    return sim, sim.run(2 * sim.cycle_samples / sim.rate_hz)


def test_the_observer_removes_the_inertial_torque() -> None:
    """At 250 mm/s the observer's collision-free null-space torque is a fraction of the static.

    The quasi-static torque holds M q'' + C q'; both use the same (true) compensation.
    """
    sim, run = fast_run()
    static = true_pipeline(sim, observer=False).process(run.q, run.dq, run.effort)
    observer = true_pipeline(sim, observer=True, gain=20.0)
    dynamic = observer.process(run.q, run.dq, run.effort, run.stamp_ns)
    inertial = float(static.norm[~run.collision].max())
    # the residual forgets a contact within a few 1/K: those samples are not collision-free
    residual = float(dynamic.norm[settled(observer, run.collision, run.stamp_ns)].max())
    assert inertial > 4.0, inertial           # the inertial torque is there to remove
    assert residual < 0.25 * inertial, (residual, inertial)


def test_step_equals_process_with_the_observer() -> None:
    """Live steps give the batch numbers to 1e-9, also across two batches."""
    sim, run = fast_run()
    k = slice(0, 300)
    q, dq, effort, stamps = run.q[k], run.dq[k], run.effort[k], run.stamp_ns[k]
    live = true_pipeline(sim, observer=True)
    steps = [live.step(q[i], dq[i], effort[i], int(stamps[i])) for i in range(300)]
    batch = true_pipeline(sim, observer=True)
    parts = [batch.process(q[:123], dq[:123], effort[:123], stamps[:123]),
             batch.process(q[123:], dq[123:], effort[123:], stamps[123:])]
    for name in ('tau_ext', 'tau_n', 'norm', 'statistic'):
        together = np.concatenate([getattr(p, name) for p in parts])
        np.testing.assert_allclose([getattr(s, name) for s in steps], together, rtol=0,
                                   atol=1e-9, err_msg=name)
    assert [s.collision for s in steps] == [bool(c) for p in parts for c in p.collision]


def test_a_link6_step_is_followed_within_the_lag() -> None:
    """A 30 N step on link 6 while the arm moves: the residual reaches it within 5/K."""
    scenario = step_collision('link6', (0.0, 0.0, 0.0), (0.0, 0.0, -30.0), time=4.0,
                              duration=1.0)
    sim = Simulator(scenario, seed=1)
    run = sim.run()
    result = true_pipeline(sim, observer=True, threshold=2.0).process(
        run.q, run.dq, run.effort, run.stamp_ns)
    onset = int(np.argmax(run.collision))
    late = onset + int(0.1 * sim.rate_hz)     # 5 time constants at K = 50
    assert not result.collision[:onset].any()
    assert result.collision[late]
    first = int(np.argmax(result.collision))
    assert 0 <= first - onset <= int(0.05 * sim.rate_hz), first - onset


def test_the_observer_restarts_after_a_gap_and_on_reset() -> None:
    """A gap longer than max_gap restarts r at zero; reset() starts the observer again too."""
    sim, run = fast_run()
    pipeline = true_pipeline(sim, observer=True)
    assert pipeline.observer is not None
    pipeline.observer.max_gap = 0.5
    stamps = run.stamp_ns[:200].copy()
    stamps[100:] += 2_000_000_000
    result = pipeline.process(run.q[:200], run.dq[:200], run.effort[:200], stamps)
    np.testing.assert_array_equal(result.tau_ext[[0, 100]], 0.0)
    assert pipeline.observer.state.restarts == 2
    pipeline.reset()
    assert pipeline.observer.state.stamp_ns is None
    again = pipeline.process(run.q[:3], run.dq[:3], run.effort[:3], run.stamp_ns[:3])
    np.testing.assert_array_equal(again.tau_ext[0], 0.0)
    assert pipeline.observer.state.restarts == 3


def test_the_observer_needs_stamps() -> None:
    """Without stamps the observer cannot integrate: the error names the stamp."""
    sim, run = fast_run()
    pipeline = true_pipeline(sim, observer=True)
    with pytest.raises(InvalidValue, match='stamp'):
        pipeline.process(run.q[:5], run.dq[:5], run.effort[:5])
    with pytest.raises(InvalidValue, match='stamp'):
        pipeline.step(run.q[0], run.dq[0], run.effort[0])


def test_the_configuration_builds_the_observer() -> None:
    """dynamics/observer_gain make an observer restarted by gaps over stale_timeout."""
    config = DetectorConfig.from_mapping({'dynamics': 'momentum_observer',
                                          'observer_gain': 80.0, 'stale_timeout': 0.3})
    pipeline = build_pipeline(config)
    assert pipeline.dynamics == 'momentum_observer' and pipeline.observer is not None
    np.testing.assert_array_equal(pipeline.observer.gain, 80.0)
    assert pipeline.observer.max_gap == pytest.approx(0.3)
    assert build_pipeline(DetectorConfig.default()).observer is None
    for bad in ({'observer_gain': 0.0}, {'observer_gain': -5.0}, {'dynamics': 'quick'}):
        with pytest.raises(NullspaceCollisionError, match=next(iter(bad))):
            DetectorConfig.from_mapping(bad)


def test_aligning_with_the_currents_delay_removes_its_error() -> None:
    """Aligning the motion by the drive's current delay removes its error from r.

    The 2 ms delay leaves d * dtau/dt in r at speed (noise-free, true model); live steps
    still equal batches with the alignment.
    """
    sim = Simulator('pick_and_place_free', noise=False)
    run = sim.run(sim.cycle_samples / sim.rate_hz)
    truth = sim.truth
    assert truth.current_delay == pytest.approx(0.002)

    def peak(delay: float) -> tuple[float, DetectionPipeline]:
        pipeline = true_pipeline(sim, observer=True)
        assert pipeline.observer is not None
        pipeline.observer = MomentumObserver(truth.model, 50.0, delay=delay)
        result = pipeline.process(run.q, run.dq, run.effort, run.stamp_ns)
        return float(np.abs(result.tau_ext).max()), pipeline

    unaligned, _ = peak(0.0)
    aligned, _ = peak(truth.current_delay)
    assert aligned < 0.4 * unaligned, (aligned, unaligned)
    live = true_pipeline(sim, observer=True)
    live.observer = MomentumObserver(truth.model, 50.0, delay=truth.current_delay)
    steps = [live.step(run.q[k], run.dq[k], run.effort[k], int(run.stamp_ns[k]))
             for k in range(200)]
    batch = true_pipeline(sim, observer=True)
    batch.observer = MomentumObserver(truth.model, 50.0, delay=truth.current_delay)
    parts = [batch.process(run.q[:77], run.dq[:77], run.effort[:77], run.stamp_ns[:77]),
             batch.process(run.q[77:200], run.dq[77:200], run.effort[77:200],
                           run.stamp_ns[77:200])]
    np.testing.assert_allclose([s.tau_ext for s in steps],
                               np.concatenate([p.tau_ext for p in parts]), rtol=0, atol=1e-9)


def test_identify_finds_the_currents_delay() -> None:
    """The dynamic identification estimates the simulated drive's 2 ms delay to 0.2 ms."""
    from nullspace_collision.compensation_file import load_compensation
    from nullspace_collision.package_files import package_root

    shipped = load_compensation(package_root() / 'config' / 'identified' / 'xarm6_mock.yaml')
    assert shipped.dynamics is not None
    truth = Simulator('ident_dynamics').truth
    assert shipped.dynamics.current_delay == pytest.approx(truth.current_delay, abs=2e-4)
    config = DetectorConfig.from_mapping({
        'dynamics': 'momentum_observer', 'gravity_compensation': 'identified',
        'gravity_parameters': str(package_root() / 'config' / 'identified' / 'xarm6_mock.yaml'),
        'effort_unit': 'current'})
    observer = build_pipeline(config).observer
    assert observer is not None and observer.delay == shipped.dynamics.current_delay
    assert 'identified dynamics' in observer.model.source
