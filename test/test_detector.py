# SPDX-License-Identifier: BSD-3-Clause
"""Tests of core/detector.py: the decision (debounce, latch, reset) and the pipeline."""

from __future__ import annotations

from functools import cache

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from repo_files import XARM6_URDF

from nullspace_collision.core.compensation import FrictionParameters, TorqueEstimator
from nullspace_collision.core.detector import (
    CollisionDetector,
    DetectionPipeline,
    NullSpaceTorques,
)
from nullspace_collision.core.model import RobotModel
from nullspace_collision.core.nullspace import NullSpaceProjector
from nullspace_collision.exceptions import (
    DimensionMismatch,
    InvalidValue,
    NoStaticRedundancy,
)

PAPER_V = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]]).T
K_TAU = np.array([10.0, 10.0, 6.4, 6.4, 6.4, 4.0])
#: A noise covariance with correlated joints and unequal scales [N²·m²].
NOISE_COVARIANCE = np.diag([0.4, 0.5, 0.3, 0.1, 0.1, 0.05]) ** 2 + 0.002


@cache
def model() -> RobotModel:
    """Return the shipped xArm 6 with a 7 cm TCP."""
    return RobotModel.from_urdf(XARM6_URDF, tcp_offset=(0.0, 0.0, 0.07))


def pipeline(*, frame: str = 'base', directions: np.ndarray | None = PAPER_V,
             threshold: float = 2.0, debounce: int = 1, latch: bool = False,
             current: bool = False, friction: bool = False,
             gain_limit: float = 5.0, projection: str = 'paper') -> DetectionPipeline:
    """Return a pipeline on the xArm 6 with the given settings."""
    m = model()
    fric = FrictionParameters.create(6, np.full(6, 0.3), np.full(6, 50.0)) if friction else None
    estimator = TorqueEstimator(
        m, effort_unit='current' if current else 'torque',
        torque_constants=K_TAU if (current or friction) else None, friction=fric)
    covariance = NOISE_COVARIANCE if projection == 'whitened' else None
    projector = NullSpaceProjector(6, 6, directions, projection=projection,  # type: ignore[arg-type]
                                   noise_covariance=covariance)
    return DetectionPipeline(m, estimator, projector,
                             CollisionDetector(threshold, debounce, latch),
                             task_frame=frame, gain_limit=gain_limit)  # type: ignore[arg-type]


def regular_postures(rng: np.random.Generator, count: int, max_gain: float = 4.0) -> np.ndarray:
    """Return ``count`` seeded postures inside the limits whose projector gain is modest."""
    m = model()
    pipe = pipeline()
    out: list[np.ndarray] = []
    while len(out) < count:
        q = rng.uniform(np.maximum(m.lower, -np.pi), np.minimum(m.upper, np.pi))
        gain = float(pipe.torques(q, np.zeros(6), np.zeros(6)).gain)
        if gain < max_gain:
            out.append(q)
    return np.array(out)


def reference_decisions(norms: list[float], threshold: float, debounce: int,
                        latch: bool) -> list[bool]:
    """Return the decision of the rule written out plainly (k in a row above; latch holds)."""
    out, run, held = [], 0, False
    for value in norms:
        run = run + 1 if value > threshold else 0
        flag = run >= debounce
        held = held or flag
        out.append(held if latch else flag)
    return out


# -- CollisionDetector -------------------------------------------------------------------------
def test_debounce_needs_consecutive_samples() -> None:
    """A collision is flagged on the k-th consecutive sample above; a dip restarts the count."""
    det = CollisionDetector(1.0, debounce_samples=3)
    norms = [2.0, 2.0, 0.5, 2.0, 2.0, 2.0, 2.0, 0.1]
    assert [det.update(v) for v in norms] == [False, False, False, False, False, True, True,
                                              False]


def test_threshold_is_strict() -> None:
    """A norm equal to the threshold is not a collision; anything above is."""
    det = CollisionDetector(7.2)
    assert det.update(7.2) is False
    assert det.update(np.nextafter(7.2, 8.0)) is True


def test_latch_holds_until_reset() -> None:
    """With latch a flagged collision stays true on quiet samples until reset()."""
    det = CollisionDetector(1.0, latch=True)
    assert det.update(5.0) is True
    assert [det.update(0.0) for _ in range(5)] == [True] * 5
    assert det.state.latched
    det.reset()
    assert det.state.count == 0 and not det.state.latched and not det.collision
    assert det.update(0.0) is False


def test_turning_latch_off_releases() -> None:
    """Switching latch off live releases a held collision: the next quiet sample is false."""
    det = CollisionDetector(1.0, latch=True)
    det.update(3.0)
    det.latch = False
    assert det.update(0.0) is False


def test_scale_raises_the_threshold() -> None:
    """A threshold scale multiplies sigma for that sample only."""
    det = CollisionDetector(1.0)
    assert det.update(1.5, scale=2.0) is False
    assert det.update(1.5) is True
    assert det.update(1e9, scale=np.inf) is False


@settings(max_examples=300, derandomize=True, deadline=None)
@given(
    norms=st.lists(st.floats(0.0, 4.0), max_size=60),
    threshold=st.floats(0.1, 3.0),
    debounce=st.integers(1, 6),
    latch=st.booleans(),
    cut=st.integers(0, 60),
    carry=st.lists(st.floats(0.0, 4.0), max_size=8),
)
def test_batch_equals_per_sample(norms: list[float], threshold: float, debounce: int,
                                 latch: bool, cut: int, carry: list[float]) -> None:
    """run() over a batch, split anywhere and after any history, equals update() per sample."""
    one = CollisionDetector(threshold, debounce, latch)
    two = CollisionDetector(threshold, debounce, latch)
    for value in carry:
        one.update(value)
        two.update(value)
    expected = [one.update(v) for v in norms]
    cut = min(cut, len(norms))
    got = list(two.run(norms[:cut])) + list(two.run(norms[cut:]))
    assert got == expected
    assert two.state == one.state
    assert expected == reference_decisions(carry + norms, threshold, debounce,
                                           latch)[len(carry):]


@settings(max_examples=100, derandomize=True, deadline=None)
@given(norms=st.lists(st.floats(0.0, 4.0), min_size=1, max_size=40),
       scales=st.lists(st.floats(1.0, 5.0), min_size=40, max_size=40),
       debounce=st.integers(1, 4), latch=st.booleans())
def test_batch_equals_per_sample_with_scales(norms: list[float], scales: list[float],
                                             debounce: int, latch: bool) -> None:
    """run() with per-sample threshold scales equals update() with the same scales."""
    scale = scales[:len(norms)]
    one = CollisionDetector(1.0, debounce, latch)
    two = CollisionDetector(1.0, debounce, latch)
    expected = [one.update(v, s) for v, s in zip(norms, scale, strict=True)]
    assert list(two.run(norms, scale)) == expected


@pytest.mark.parametrize(('kwargs', 'field'), [
    ({'threshold': 0.0}, 'threshold'),
    ({'threshold': -1.0}, 'threshold'),
    ({'threshold': float('nan')}, 'threshold'),
    ({'threshold': 1.0, 'debounce_samples': 0}, 'debounce_samples'),
    ({'threshold': 1.0, 'debounce_samples': 2.5}, 'debounce_samples'),
    ({'threshold': 1.0, 'latch': 'yes'}, 'latch'),
])
def test_detector_parameters_are_validated(kwargs: dict, field: str) -> None:
    """Out-of-domain detector parameters raise InvalidValue naming the parameter."""
    with pytest.raises(InvalidValue, match=field):
        CollisionDetector(**kwargs)


def test_bad_norms_raise_and_leave_state() -> None:
    """A NaN or negative norm raises InvalidValue and does not change the state."""
    det = CollisionDetector(1.0, debounce_samples=2)
    det.update(2.0)
    before = det.state
    for bad in (float('nan'), -1.0, float('inf')):
        with pytest.raises(InvalidValue, match='norm'):
            det.update(bad)
    with pytest.raises(InvalidValue, match=r'norms\[1\]'):
        det.run([2.0, float('nan')])
    with pytest.raises(DimensionMismatch, match='norms'):
        det.run(np.zeros((2, 2)))
    assert det.state == before


# -- DetectionPipeline ---------------------------------------------------------------------------
@pytest.mark.parametrize('frame', ['base', 'tool'])
@pytest.mark.parametrize(('current', 'friction', 'projection'), [
    (False, False, 'paper'), (True, True, 'paper'), (True, False, 'orthogonal'),
    (False, True, 'whitened')])
def test_step_equals_process(frame: str, current: bool, friction: bool,
                             projection: str) -> None:
    """step() over a sequence gives process()'s numbers to 1e-12 and the same decisions."""
    rng = np.random.default_rng(11)
    q = regular_postures(rng, 40)
    dq = rng.normal(0.0, 0.3, (40, 6))
    effort = rng.normal(0.0, 1.5, (40, 6))
    settings = {'frame': frame, 'current': current, 'friction': friction, 'debounce': 2,
                'latch': False, 'projection': projection,
                'threshold': 4.0 if projection == 'whitened' else 2.0}
    one = pipeline(**settings)  # type: ignore[arg-type]
    two = pipeline(**settings)  # type: ignore[arg-type]
    steps = [one.step(q[k], dq[k], effort[k]) for k in range(40)]
    batch = two.process(q, dq, effort)
    assert len(batch) == 40
    np.testing.assert_allclose([s.tau_ext for s in steps], batch.tau_ext, rtol=0, atol=1e-12)
    np.testing.assert_allclose([s.tau_n for s in steps], batch.tau_n, rtol=0, atol=1e-12)
    np.testing.assert_allclose([s.norm for s in steps], batch.norm, rtol=0, atol=1e-12)
    np.testing.assert_allclose([s.gain for s in steps], batch.gain, rtol=0, atol=1e-12)
    np.testing.assert_allclose([s.statistic for s in steps], batch.statistic, rtol=0,
                               atol=1e-12)
    if projection != 'whitened':
        np.testing.assert_array_equal(batch.statistic, batch.norm)
    np.testing.assert_allclose([s.threshold for s in steps], batch.threshold, rtol=0,
                               atol=1e-12)
    assert [s.collision for s in steps] == list(batch.collision)
    assert [s.degraded for s in steps] == list(batch.degraded)
    assert 0 < int(np.sum(batch.collision)) < 40  # the decisions were not all alike


def test_process_continues_the_state() -> None:
    """process(a) then process(b) decides like process(a + b) (debounce and latch carry over)."""
    rng = np.random.default_rng(5)
    q = regular_postures(rng, 30)
    effort = rng.normal(0.0, 1.2, (30, 6))
    dq = np.zeros((30, 6))
    whole = pipeline(debounce=3, latch=True).process(q, dq, effort)
    split = pipeline(debounce=3, latch=True)
    first = split.process(q[:13], dq[:13], effort[:13])
    second = split.process(q[13:], dq[13:], effort[13:])
    assert list(first.collision) + list(second.collision) == list(whole.collision)


def test_task_force_gives_zero_null_space_torque() -> None:
    """A tool force along V (base frame), any size, leaves tau_n = 0 and no collision."""
    rng = np.random.default_rng(2)
    m = model()
    pipe = pipeline(threshold=1e-6)
    for q in regular_postures(rng, 10):
        force = rng.uniform(-80.0, 80.0)
        effort = m.gravity(q) + m.jacobian(q).T @ (PAPER_V[:, 0] * force)
        result = pipe.step(q, np.zeros(6), effort)
        assert result.norm < 1e-9
        assert not result.collision
        np.testing.assert_allclose(result.tau_ext, m.jacobian(q).T @ (PAPER_V[:, 0] * force),
                                   atol=1e-9)


def test_tool_frame_directions_rotate_with_the_tool() -> None:
    """A force along the tool's y gives tau_n = 0 with task_frame=tool, not with base."""
    rng = np.random.default_rng(3)
    m = model()
    tool = pipeline(frame='tool', threshold=1e-6)
    base = pipeline(frame='base', threshold=1e-6)
    base_norms = []
    for q in regular_postures(rng, 10):
        rot = m.tcp_pose(q)[:3, :3]
        wrench = np.concatenate([rot @ np.array([0.0, 30.0, 0.0]), np.zeros(3)])
        effort = m.gravity(q) + m.jacobian(q).T @ wrench
        assert tool.step(q, np.zeros(6), effort).norm < 1e-9
        base_norms.append(base.step(q, np.zeros(6), effort).norm)
    assert min(base_norms) > 1e-3


def test_tool_frame_equals_rotated_directions() -> None:
    """task_frame=tool equals task_frame=base with V rotated by blockdiag(R, R) per sample."""
    rng = np.random.default_rng(4)
    m = model()
    v_tool = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]]).T
    tool = pipeline(frame='tool', directions=v_tool)
    for q in regular_postures(rng, 5):
        rot = m.tcp_pose(q)[:3, :3]
        block = np.zeros((6, 6))
        block[:3, :3] = block[3:, 3:] = rot
        base = pipeline(frame='base', directions=block @ v_tool)
        effort = rng.normal(0.0, 2.0, 6)
        np.testing.assert_allclose(tool.step(q, np.zeros(6), effort).tau_n,
                                   base.step(q, np.zeros(6), effort).tau_n, atol=1e-9)


def test_collision_off_the_task_is_detected() -> None:
    """A force on link 3 (not along V at the TCP) gives ||tau_n|| > 0 and a collision."""
    rng = np.random.default_rng(6)
    m = model()
    pipe = pipeline(threshold=0.5)
    q = regular_postures(rng, 1)[0]
    jc = m.point_jacobian(q, 'link3', (0.05, 0.0, 0.0))
    effort = m.gravity(q) + jc.T @ np.array([0.0, 40.0, 10.0, 0.0, 0.0, 0.0])
    result = pipe.step(q, np.zeros(6), effort)
    assert result.norm > 0.5
    assert result.collision


def test_degraded_posture_raises_the_threshold() -> None:
    """Where the gain exceeds gain_limit the sample is degraded and sigma scales by the gain."""
    rng = np.random.default_rng(7)
    m = model()
    pipe = pipeline(threshold=2.0, gain_limit=5.0)
    postures = rng.uniform(np.maximum(m.lower, -np.pi), np.minimum(m.upper, np.pi), (400, 6))
    gains = pipe.torques(postures, np.zeros((400, 6)), np.zeros((400, 6))).gain
    q = postures[int(np.argmax(gains))]
    gain = float(gains.max())
    assert gain > 20.0
    effective = 2.0 * gain / 5.0
    # A torque whose tau_n lies between sigma and the raised threshold: not a collision.
    proj = pipe.projector.projector(m.jacobian(q))
    direction = np.linalg.svd(proj)[0][:, 0]
    tau_n_target = direction * (2.0 + effective) / 2.0
    tau = np.linalg.lstsq(proj, tau_n_target, rcond=None)[0]
    result = pipe.step(q, np.zeros(6), m.gravity(q) + tau)
    assert result.degraded
    assert result.threshold == pytest.approx(effective)
    assert 2.0 < result.norm < effective
    assert not result.collision
    regular = pipe.step(regular_postures(rng, 1)[0], np.zeros(6), np.zeros(6))
    assert not regular.degraded and regular.threshold == 2.0


def test_torques_do_not_touch_the_decision() -> None:
    """torques() works on one sample or a batch and leaves the detector state alone."""
    pipe = pipeline(latch=True, threshold=0.1)
    rng = np.random.default_rng(8)
    q = regular_postures(rng, 4)
    out = pipe.torques(q, np.zeros((4, 6)), np.full((4, 6), 3.0))
    assert isinstance(out, NullSpaceTorques)
    assert out.tau_n.shape == (4, 6) and out.norm.shape == (4,) and out.gain.shape == (4,)
    single = pipe.torques(q[0], np.zeros(6), np.full(6, 3.0))
    assert single.norm.shape == ()
    assert pipe.detector.state.samples == 0 and not pipe.detector.collision


def test_bad_inputs_raise_and_leave_state() -> None:
    """Wrong shapes or non-finite inputs raise, naming the input, and change no state."""
    pipe = pipeline(debounce=2)
    q = np.zeros(6)
    pipe.step(q, q, np.full(6, 50.0))
    before = pipe.detector.state
    with pytest.raises(DimensionMismatch, match='effort'):
        pipe.step(q, q, np.zeros(5))
    with pytest.raises(InvalidValue, match='dq'):
        pipe.step(q, np.full(6, np.nan), q)
    with pytest.raises(DimensionMismatch, match='q'):
        pipe.step(np.zeros((2, 6)), np.zeros((2, 6)), np.zeros((2, 6)))
    with pytest.raises(DimensionMismatch):
        pipe.process(np.zeros((3, 6)), np.zeros((2, 6)), np.zeros((3, 6)))
    assert pipe.detector.state == before


def test_set_directions_validates_and_keeps_the_old_ones() -> None:
    """Bad new directions raise and leave the previous projector in use."""
    pipe = pipeline()
    old = pipe.projector
    with pytest.raises(InvalidValue):
        pipe.set_directions(np.zeros((6, 1)))
    with pytest.raises(NoStaticRedundancy):
        pipe.set_directions(np.eye(6))
    assert pipe.projector is old
    pipe.set_directions(np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]).T)
    assert pipe.projector is not old


def test_pipeline_parts_must_match() -> None:
    """A projector for another arm size, a bad frame or gain_limit < 1 is refused."""
    m = model()
    est = TorqueEstimator(m, effort_unit='torque')
    det = CollisionDetector(1.0)
    with pytest.raises(DimensionMismatch, match='projector'):
        DetectionPipeline(m, est, NullSpaceProjector(6, 7, PAPER_V), det)
    with pytest.raises(InvalidValue, match='task_frame'):
        DetectionPipeline(m, est, NullSpaceProjector(6, 6, PAPER_V), det,
                          task_frame='world')  # type: ignore[arg-type]
    with pytest.raises(InvalidValue, match='gain_limit'):
        DetectionPipeline(m, est, NullSpaceProjector(6, 6, PAPER_V), det, gain_limit=0.5)


def test_whitened_pipeline_decides_on_the_mahalanobis_norm() -> None:
    """With the whitened projection the threshold applies to ||L^-1 tau_n||, not ||tau_n||."""
    rng = np.random.default_rng(12)
    q = regular_postures(rng, 30)
    effort = model().gravity(q) + rng.normal(0.0, 0.5, (30, 6))  # tau_ext: the noise alone
    pipe = pipeline(projection='whitened', threshold=3.0)
    batch = pipe.process(q, np.zeros((30, 6)), effort)
    whitening = np.linalg.inv(np.linalg.cholesky(NOISE_COVARIANCE))
    expected = np.linalg.norm(batch.tau_n @ whitening.T, axis=1)
    np.testing.assert_allclose(batch.statistic, expected, rtol=1e-12)
    assert list(batch.collision) == list(expected > 3.0)
    assert np.any(batch.collision != (batch.norm > 3.0))  # a different decision than the norm's
    assert np.all(batch.gain == 1.0) and not np.any(batch.degraded)


def test_set_directions_keeps_the_projection_and_covariance() -> None:
    """A live change of the task directions keeps the whitened projection and its covariance."""
    pipe = pipeline(projection='whitened')
    pipe.set_directions(np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]).T)
    assert pipe.projector.projection == 'whitened'
    np.testing.assert_allclose(pipe.projector.noise_covariance, NOISE_COVARIANCE, atol=1e-15)
