# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.analysis: reading bags, the batch engine, the findings.

Reading a bag with its ground truth, the batch engine against the live detector, and the
findings (events, delays, misses, false alarms) on known timelines.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from repo_files import BAGS, MOCK_IDENTIFIED, NOMINAL

from nullspace_collision.analysis import (
    GroundTruth,
    Recording,
    analyze,
    read_recording,
    run_engine,
)
from nullspace_collision.bag.writer import BagWriter
from nullspace_collision.config import (
    DetectorConfig,
    build_model,
    build_pipeline,
    load_detector_config,
)
from nullspace_collision.core.detector import BatchResult
from nullspace_collision.core.model import RobotModel
from nullspace_collision.core.runs import true_runs
from nullspace_collision.exceptions import BagFormatError, InvalidValue

NAMES = tuple(f'joint{i}' for i in range(1, 7))


@cache
def mock_config(**changes: object) -> DetectorConfig:
    """Return the nominal parameters with the mock's identified compensation and ``changes``."""
    cfg = load_detector_config(NOMINAL).with_changes({
        'gravity_compensation': 'identified', 'gravity_parameters': str(MOCK_IDENTIFIED),
        'friction_compensation': True, 'threshold': 1.85})
    return cfg.with_changes(dict(changes)) if changes else cfg


@cache
def model() -> RobotModel:
    return build_model(mock_config())


# -- the batch engine against the live detector -------------------------------------------------
@pytest.mark.parametrize('debounce, latch', [(3, False), (2, True)])
def test_batch_engine_equals_the_live_detector(debounce: int, latch: bool) -> None:
    """run_engine (chunks) and DetectionPipeline.step per sample agree to 1e-9 on a bag.

    Torques, norms, gains and thresholds to 1e-9; decisions exactly, debounce and latch
    included (the bag's collisions raise the flag several times).
    """
    cfg = mock_config(debounce_samples=debounce, latch=latch)
    recording = read_recording(BAGS / 'collision_only', model(), cfg.joint_names)
    batch = run_engine(build_pipeline(cfg, model()), recording, chunk=1000)
    live = build_pipeline(cfg, model())
    steps = [live.step(q, dq, e) for q, dq, e in zip(recording.q, recording.dq,
                                                      recording.effort, strict=True)]
    for name in ('tau_ext', 'tau_n'):
        np.testing.assert_allclose(getattr(batch, name), [getattr(s, name) for s in steps],
                                   rtol=0, atol=1e-9)
    for name in ('norm', 'gain', 'threshold'):
        np.testing.assert_allclose(getattr(batch, name), [getattr(s, name) for s in steps],
                                   rtol=0, atol=1e-9)
    decisions = np.array([s.collision for s in steps])
    assert np.array_equal(batch.collision, decisions)
    assert len(true_runs(decisions)) >= (1 if latch else 2)
    if latch:
        assert decisions[-1] and not decisions[0]


def test_run_engine_chunks_equal_one_call() -> None:
    """Chunks of 997 samples give the decisions of one call exactly and the numbers to 1e-12."""
    cfg = mock_config(debounce_samples=2)
    recording = read_recording(BAGS / 'paper_u_cycle_fast100', model(), cfg.joint_names)
    whole = run_engine(build_pipeline(cfg, model()), recording, chunk=len(recording))
    parts = run_engine(build_pipeline(cfg, model()), recording, chunk=997)
    assert np.array_equal(whole.collision, parts.collision)
    np.testing.assert_allclose(whole.norm, parts.norm, rtol=0, atol=1e-12)


def test_run_engine_refuses_a_bad_chunk() -> None:
    """A chunk of 0 samples is refused naming the field."""
    recording = read_recording(BAGS / 'paper_u_cycle_fast100', model())
    with pytest.raises(InvalidValue, match='chunk'):
        run_engine(build_pipeline(mock_config(), model()), recording, chunk=0)


# -- reading ---------------------------------------------------------------------------------
def _wrench(stamp: int, values: np.ndarray, frame: str = 'link_base') -> dict[str, object]:
    sec, nanosec = divmod(stamp, 1_000_000_000)
    return {'header': {'stamp': {'sec': sec, 'nanosec': nanosec}, 'frame_id': frame},
            'wrench': {'force': dict(zip('xyz', map(float, values[:3]), strict=True)),
                       'torque': dict(zip('xyz', map(float, values[3:]), strict=True))}}


def write_live_like_bag(path: Path, *, velocity: bool = True, frames: tuple[str, ...] =
                        ('link_base',)) -> dict[str, np.ndarray]:
    """Write a bag as a live recording of the mock in /xarm would be (log times after stamps).

    Joint states name the joints in reverse order with a gripper joint; the ground truth is
    logged 2 to 4 ms after its joint state; returns the arrays written (model order).
    """
    rng = np.random.default_rng(30)
    count = 60
    stamps = 1_700_000_000_000_000_000 + np.arange(count, dtype=np.int64) * 10_000_000
    q = rng.uniform(-1.0, 1.0, (count, 6))
    dq = rng.normal(0.0, 0.1, (count, 6))
    effort = rng.normal(0.0, 1.0, (count, 6))
    collision = np.zeros(count, dtype=bool)
    collision[20:31] = True
    command = np.repeat(np.arange(1, 7), 10)
    wrench = np.zeros((count, 6))
    wrench[20:31, 1] = np.linspace(1.0, 11.0, 11)
    manip = np.zeros((count, 6))
    manip[40:45, 1] = 5.0
    order = [5, 4, 3, 2, 1, 0]
    names = [NAMES[k] for k in order] + ['gripper']
    pad = np.zeros((count, 1))
    with BagWriter(path) as bag:
        bag.write_joint_states('/xarm/joint_states', stamps, names,
                               np.hstack([q[:, order], pad]),
                               np.hstack([dq[:, order], pad]) if velocity else None,
                               np.hstack([effort[:, order], pad]),
                               log_time_ns=stamps + 1_000_000)
        truth = {'/xarm/mock_xarm/ground_truth/collision': 'std_msgs/msg/Bool',
                 '/xarm/mock_xarm/command_number': 'std_msgs/msg/Int32',
                 '/xarm/mock_xarm/ground_truth/collision_wrench':
                     'geometry_msgs/msg/WrenchStamped',
                 '/xarm/mock_xarm/ground_truth/manipulation_wrench':
                     'geometry_msgs/msg/WrenchStamped'}
        for topic, msgtype in truth.items():
            bag.add_topic(topic, msgtype)
        for k, stamp in enumerate(stamps.tolist()):
            bag.write('/xarm/mock_xarm/command_number', stamp + 2_000_000,
                      {'data': int(command[k])})
            bag.write('/xarm/mock_xarm/ground_truth/collision', stamp + 2_500_000,
                      {'data': bool(collision[k])})
            frame = frames[k % len(frames)]
            bag.write('/xarm/mock_xarm/ground_truth/manipulation_wrench', stamp + 3_000_000,
                      _wrench(stamp, manip[k], frame))
            bag.write('/xarm/mock_xarm/ground_truth/collision_wrench', stamp + 4_000_000,
                      _wrench(stamp, wrench[k], frame))
    return {'stamps': stamps, 'q': q, 'dq': dq, 'effort': effort, 'collision': collision,
            'command': command, 'wrench': wrench, 'manip': manip}


@pytest.mark.parametrize('frames', [('link_base',), ('link_base', 'world')])
def test_read_recording_aligns_the_ground_truth(tmp_path: Path, frames: tuple[str, ...]) -> None:
    """Truth logged after its joint state lands on that sample; joints come in model order.

    With one frame_id length the wrenches take the numpy fast path, with two the generic
    decoder: both give the written values.
    """
    written = write_live_like_bag(tmp_path / 'bag', frames=frames)
    rec = read_recording(tmp_path / 'bag', model())
    assert rec.topic == '/xarm/joint_states' and rec.velocity_source == 'bag'
    assert rec.joint_names == NAMES
    np.testing.assert_array_equal(rec.q, written['q'])
    np.testing.assert_array_equal(rec.effort, written['effort'])
    truth = rec.truth
    assert truth.available and set(truth.topics) == {'collision', 'command', 'collision_wrench',
                                                     'manipulation_wrench'}
    np.testing.assert_array_equal(truth.collision, written['collision'])
    np.testing.assert_array_equal(truth.command, written['command'])
    np.testing.assert_array_equal(truth.collision_wrench, written['wrench'])
    np.testing.assert_array_equal(truth.manipulation, np.any(written['manip'] != 0, axis=1))
    assert rec.rate_hz == pytest.approx(100.0) and rec.duration == pytest.approx(0.6)


def test_missing_velocities_are_estimated(tmp_path: Path) -> None:
    """Joint states without velocities get the causal filter's estimate, and say so."""
    write_live_like_bag(tmp_path / 'bag', velocity=False)
    rec = read_recording(tmp_path / 'bag', model())
    assert rec.velocity_source == 'estimated'
    assert np.all(np.isfinite(rec.dq)) and np.array_equal(rec.dq[0], np.zeros(6))


def test_a_bag_without_ground_truth(tmp_path: Path) -> None:
    """Only joint states: no truth, and collision-free means outside the detection events."""
    rng = np.random.default_rng(31)
    stamps = np.arange(50, dtype=np.int64) * 10_000_000
    with BagWriter(tmp_path / 'bag') as bag:
        bag.write_joint_states('/joint_states', stamps, NAMES, rng.uniform(-1, 1, (50, 6)),
                               np.zeros((50, 6)), rng.normal(0, 1, (50, 6)))
    rec = read_recording(tmp_path / 'bag', model())
    assert not rec.truth.available and dict(rec.truth.topics) == {}
    found = analyze(rec, run_engine(build_pipeline(mock_config(), model()), rec))
    assert found.free_basis == 'outside detection events' and not found.ground_truth
    assert found.collisions == () and found.false_alarms == ()


@pytest.mark.parametrize('count, drop, words', [
    (1, None, 'expected a recording'),
    (20, 'effort', 'lacks effort'),
    (20, 'position', 'lacks position'),
])
def test_unusable_joint_states_raise_bag_format_error(tmp_path: Path, count: int,
                                                      drop: str | None, words: str) -> None:
    """One joint state, or joint states without efforts or positions, are refused naming it."""
    fields = {'position': np.zeros((count, 6)), 'velocity': np.zeros((count, 6)),
              'effort': np.zeros((count, 6))}
    if drop is not None:
        fields[drop] = None  # type: ignore[assignment]
    with BagWriter(tmp_path / 'bag') as bag:
        bag.write_joint_states('/joint_states', np.arange(count, dtype=np.int64) + 1, NAMES,
                               fields['position'], fields['velocity'], fields['effort'])
    with pytest.raises(BagFormatError, match=words):
        read_recording(tmp_path / 'bag', model())


# -- findings --------------------------------------------------------------------------------
def synthetic(norm: np.ndarray, flagged: np.ndarray, truth: GroundTruth) -> tuple[Recording,
                                                                                  BatchResult]:
    """Return a 100 Hz recording and a batch result with the given norms and decisions."""
    count = norm.size
    rng = np.random.default_rng(40)
    tau_n = rng.normal(size=(count, 6))
    tau_n *= (norm / np.linalg.norm(tau_n, axis=1))[:, None]
    stamps = 5_000_000_000 + np.arange(count, dtype=np.int64) * 10_000_000
    zeros = np.zeros((count, 6))
    recording = Recording(path='synthetic', topic='/joint_states', joint_names=NAMES,
                          stamp_ns=stamps, log_time_ns=stamps, q=zeros, dq=zeros,
                          effort=zeros, velocity_source='bag', truth=truth)
    result = BatchResult(tau_ext=2.0 * tau_n, tau_n=tau_n, norm=norm, gain=np.ones(count),
                         degraded=np.zeros(count, dtype=bool), threshold=np.full(count, 2.0),
                         collision=flagged, statistic=norm, task_force=np.zeros((count, 1)),
                         channels=np.where(flagged, 1, 0))
    return recording, result


def test_findings_on_a_known_timeline() -> None:
    """Delays, forces at detection, a miss, and false alarms (one in manipulation) as built."""
    count = 100
    collision = np.zeros(count, dtype=bool)
    collision[20:30] = collision[60:62] = True
    force = np.zeros((count, 6))
    force[20:30, 0] = np.arange(1.0, 11.0)
    force[60:62, 0] = 3.0
    manip = np.zeros((count, 6))
    manip[40:50, 2] = 7.0
    command = np.repeat(np.arange(1, 11), 10)
    truth = GroundTruth(topics={'collision': '/c'}, collision=collision,
                        collision_wrench=force, manipulation_wrench=manip, command=command)
    norm = np.full(count, 0.5)
    norm[15] = 1.9  # largest collision-free norm
    norm[23:28] = [2.5, 4.0, 3.0, 2.2, 2.1]
    norm[44:46] = 2.4
    norm[70:72] = [2.3, 2.6]
    flagged = norm > 2.0
    recording, result = synthetic(norm, flagged, truth)
    found = analyze(recording, result)
    assert [(e.start, e.stop) for e in found.events] == [(23, 28), (44, 46), (70, 72)]
    first = found.events[0]
    assert (first.peak_index, first.peak_norm, first.command, first.collision) == (24, 4.0, 3,
                                                                                  True)
    np.testing.assert_allclose(np.linalg.norm(first.tau_n), 4.0)
    hit, miss = found.collisions
    assert hit.detected and hit.detection_index == 23 and hit.delay_samples == 3
    assert hit.delay_ms == pytest.approx(30.0) and hit.force_at_detection == 4.0
    assert hit.peak_force == 10.0 and hit.event == 0 and hit.command == 3
    assert not miss.detected and miss.delay_ms is None and found.missed == (1,)
    assert found.false_alarms == (1, 2)
    assert found.events[1].manipulation and not found.events[2].manipulation
    assert found.free_basis == 'ground truth' and found.free_samples == count - 12
    assert (found.free_max_norm, found.free_max_command) == (2.6, 8)
    assert found.free_max_s == pytest.approx(0.71)
    assert found.suggested.paper_threshold == pytest.approx(1.2 * 2.6)
    assert found.max_norm == 4.0 and found.samples == count
    press, = found.manipulations
    assert (press.start, press.stop, press.command, press.flagged_samples) == (40, 50, 5, 2)
    assert press.peak_force == 7.0 and press.peak_norm == 2.4


def test_debounce_grace_counts_a_late_detection() -> None:
    """A flag up to debounce - 1 samples after a collision's end still detects it."""
    count = 40
    collision = np.zeros(count, dtype=bool)
    collision[10:13] = True
    truth = GroundTruth(topics={'collision': '/c'}, collision=collision)
    norm = np.full(count, 0.5)
    flagged = np.zeros(count, dtype=bool)
    flagged[14] = True  # two samples after the last collision sample (index 12)
    recording, result = synthetic(norm, flagged, truth)
    assert not analyze(recording, result, debounce_samples=2).collisions[0].detected
    late = analyze(recording, result, debounce_samples=3)
    assert late.collisions[0].detected and late.collisions[0].delay_samples == 4
    assert late.false_alarms == ()
    assert late.collisions[0].force_at_detection is None  # no wrench topic


def test_analyze_refuses_a_result_of_another_length() -> None:
    """A result that does not match the recording is refused naming it."""
    recording, result = synthetic(np.ones(10), np.zeros(10, dtype=bool), GroundTruth())
    short, _ = synthetic(np.ones(9), np.zeros(9, dtype=bool), GroundTruth())
    with pytest.raises(InvalidValue, match='result'):
        analyze(short, result)
    assert analyze(recording, result).events == ()
