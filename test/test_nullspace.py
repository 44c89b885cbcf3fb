# SPDX-License-Identifier: BSD-3-Clause
"""Tests of core/nullspace.py: the projector, tau_n, batching, errors and conditioning."""

from __future__ import annotations

from functools import cache

from conftest import example_robot_urdf
from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from repo_files import XARM6_URDF

from nullspace_collision.core.model import RobotModel
from nullspace_collision.core.nullspace import (
    NullSpaceProjector,
    conditioning,
    null_space_projector,
    null_space_torque,
    task_space_metric,
)
from nullspace_collision.exceptions import (
    DimensionMismatch,
    InvalidValue,
    NoStaticRedundancy,
    NullspaceCollisionError,
)

#: Configurations whose TCP Jacobian has a smaller singular value are rejected as near-singular.
SIGMA_FLOOR = 0.03


@cache
def robot(name: str) -> RobotModel:
    """Return the xArm 6 (shipped) or the xArm 7 (example-robot-data) model."""
    if name == 'xarm6':
        return RobotModel.from_urdf(XARM6_URDF, tcp_offset=(0, 0, 0.05))
    if name == 'xarm7':
        return RobotModel.from_urdf(example_robot_urdf('xarm7.urdf'), tip_frame='link7')
    raise KeyError(name)


def regular_configurations(model: RobotModel, rng: np.random.Generator, count: int) -> np.ndarray:
    """Return ``count`` configurations within the limits whose sigma_min(J) >= SIGMA_FLOOR."""
    lower = np.maximum(model.lower, -np.pi)
    upper = np.minimum(model.upper, np.pi)
    kept: list[np.ndarray] = []
    while sum(len(k) for k in kept) < count:
        q = rng.uniform(lower, upper, size=(4 * count, model.n))
        sigma = np.linalg.svd(model.jacobian(q), compute_uv=False)[:, -1]
        kept.append(q[sigma >= SIGMA_FLOOR])
    return np.concatenate(kept)[:count]


def oblique_directions(rng: np.random.Generator, m: int, task_dim: int = 6) -> np.ndarray:
    """Return m random, oblique, non-normalised task directions (task_dim, m)."""
    return rng.normal(size=(task_dim, m)) * rng.uniform(0.1, 10.0, size=m)


def random_case(name: str, seed: int, count: int, m: int) -> tuple[
        RobotModel, np.random.Generator, np.ndarray, np.ndarray, np.ndarray]:
    """Return (model, rng, q, J(q), V): ``count`` regular postures, ``m`` oblique directions."""
    model = robot(name)
    rng = np.random.default_rng(seed)
    q = regular_configurations(model, rng, count)
    return model, rng, q, model.jacobian(q), oblique_directions(rng, m)


def wrist_singularity(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """Return ``q`` with joint5 moved (bisection on det J) onto the wrist singularity nearby."""
    def det(q5: float) -> float:
        qq = q.copy()
        qq[4] = q5
        return float(np.linalg.det(model.jacobian(qq)))

    grid = np.linspace(-1.6, 1.6, 321)
    values = np.array([det(x) for x in grid])
    change = np.nonzero(np.sign(values[1:]) != np.sign(values[:-1]))[0]
    assert change.size, 'no sign change of det J along joint5'
    a, b = grid[change[0]], grid[change[0] + 1]
    fa = det(a)
    for _ in range(80):
        c = 0.5 * (a + b)
        fc = det(c)
        if np.sign(fc) == np.sign(fa):
            a, fa = c, fc
        else:
            b = c
    out = q.copy()
    out[4] = 0.5 * (a + b)
    return out


# -- the projection -----------------------------------------------------------------------

@pytest.mark.parametrize('name', ['xarm6', 'xarm7'])
@pytest.mark.parametrize('m', [1, 2, 3])
def test_projector_is_idempotent(name: str, m: int) -> None:
    """P @ P == P for oblique task spaces at random regular configurations."""
    _, _, _, jac, v = random_case(name, 100 + m, 40, m)
    p = null_space_projector(jac, v)
    scale = np.maximum(1.0, np.linalg.norm(p, axis=(-2, -1)) ** 2)
    err = np.linalg.norm(p @ p - p, axis=(-2, -1))
    assert np.all(err <= 1e-9 * scale)


@pytest.mark.parametrize('name', ['xarm6', 'xarm7'])
@pytest.mark.parametrize('m', [1, 2, 3])
def test_task_space_forces_give_zero_tau_n(name: str, m: int) -> None:
    """A TCP wrench f = V x in span(V) gives ||tau_n|| <= 1e-9 ||tau||, for oblique V."""
    _, rng, q, jac, v = random_case(name, 200 + m, 60, m)
    x = rng.normal(scale=20.0, size=(q.shape[0], m))
    tau = np.einsum('kij,kj->ki', np.swapaxes(jac, -1, -2), (v @ x.T).T)
    tau_n = null_space_torque(jac, tau, v)
    assert np.all(np.linalg.norm(tau_n, axis=-1) <= 1e-9 * np.linalg.norm(tau, axis=-1))


@pytest.mark.parametrize('name', ['xarm6', 'xarm7'])
@pytest.mark.parametrize('m', [1, 2, 3])
def test_tau_n_does_not_depend_on_the_tool_force(name: str, m: int) -> None:
    """tau_n of collision + tool force equals tau_n of the collision alone (eq. 14)."""
    model, rng, q, jac, v = random_case(name, 250 + m, 30, m)
    collision = np.einsum('kji,kj->ki', model.point_jacobian(q, 'link4', (0.02, 0.0, 0.01)),
                          rng.normal(size=(q.shape[0], 6)))
    tool = np.einsum('kji,kj->ki', jac, (v @ rng.normal(size=(m, q.shape[0]))).T)
    both = null_space_torque(jac, collision + tool, v)
    alone = null_space_torque(jac, collision, v)
    assert np.allclose(both, alone, rtol=0.0, atol=1e-9 * np.abs(tool).max())


@pytest.mark.parametrize('name,frames', [
    ('xarm6', ['link2', 'link3', 'link4', 'link5', 'link6']),
    ('xarm7', ['link3', 'link4', 'link5', 'link6', 'link7']),
])
@pytest.mark.parametrize('m', [1, 2, 3])
def test_generic_force_at_another_point_is_seen(name: str, frames: list[str], m: int) -> None:
    """A random wrench at a point of another link (or off the TCP) leaves ||tau_n|| > 0."""
    model, rng, q, jac, v = random_case(name, 300 + m, 40, m)
    for frame in frames:
        offset = rng.uniform(-0.05, 0.05, size=3)
        jac_c = model.point_jacobian(q, frame, offset)
        tau = np.einsum('kji,kj->ki', jac_c, rng.normal(size=(q.shape[0], 6)))
        ratio = np.linalg.norm(null_space_torque(jac, tau, v), axis=-1)
        ratio /= np.linalg.norm(tau, axis=-1)
        assert np.all(ratio > 1e-3), frame


def test_matches_the_paper_formula() -> None:
    """tau_n equals (E - J^T V G^-1 V^T (J^+)^T) tau written out with explicit inverses."""
    model = robot('xarm6')
    rng = np.random.default_rng(400)
    for qk in regular_configurations(model, rng, 20):
        jac = model.jacobian(qk)
        v = oblique_directions(rng, 2)
        tau = rng.normal(size=model.n)
        metric = v.T @ v
        reference = (np.eye(model.n)
                     - jac.T @ v @ np.linalg.inv(metric) @ v.T @ np.linalg.inv(jac).T) @ tau
        assert np.allclose(null_space_torque(jac, tau, v), reference, rtol=0.0, atol=1e-10)


def test_full_task_space_on_redundant_arm() -> None:
    """6x7 xArm 7, no V: P is the orthogonal projector onto null(J) of rank 1; wrenches vanish."""
    model = robot('xarm7')
    rng = np.random.default_rng(500)
    q = regular_configurations(model, rng, 30)
    jac = model.jacobian(q)
    p = null_space_projector(jac)
    assert np.allclose(p, np.swapaxes(p, -1, -2), atol=1e-10)
    assert np.allclose(jac @ p, 0.0, atol=1e-10)
    assert np.allclose(np.trace(p, axis1=-2, axis2=-1), 1.0, atol=1e-10)
    wrench = rng.normal(scale=30.0, size=(q.shape[0], 6))
    tau = np.einsum('kji,kj->ki', jac, wrench)
    tau_n = null_space_torque(jac, tau)
    assert np.all(np.linalg.norm(tau_n, axis=-1) <= 1e-9 * np.linalg.norm(tau, axis=-1))
    generic = rng.normal(size=(q.shape[0], model.n))
    assert np.all(np.linalg.norm(null_space_torque(jac, generic), axis=-1) > 1e-6)


@given(st.integers(0, 2**32 - 1), st.integers(1, 3))
@settings(max_examples=60, deadline=None)
def test_metric_depends_only_on_the_span(seed: int, m: int) -> None:
    """W = V G^-1 V^T is an oblique-free projector: W(V A) == W(V), W V == V, W W == W."""
    rng = np.random.default_rng(seed)
    v = oblique_directions(rng, m)
    mix = rng.normal(size=(m, m)) + 3.0 * np.eye(m)
    w = task_space_metric(v)
    assert np.allclose(task_space_metric(v @ mix), w, atol=1e-8)
    assert np.allclose(w @ v, v, atol=1e-8 * np.abs(v).max())
    assert np.allclose(w @ w, w, atol=1e-8)
    assert np.allclose(w, w.T, atol=1e-8)


# -- batching -----------------------------------------------------------------------------

def test_batch_equals_per_sample_exactly() -> None:
    """Batched torque, projector and conditioning equal per-sample results bit for bit."""
    model = robot('xarm6')
    rng = np.random.default_rng(600)
    q = regular_configurations(model, rng, 24)
    jac = model.jacobian(q)
    tau = rng.normal(size=(24, model.n))
    v = oblique_directions(rng, 2)
    shapes = ((jac, tau), (jac[::3], tau[::3]), (jac.reshape(4, 6, 6, 6), tau.reshape(4, 6, 6)))
    for jj, tt in shapes:
        flat_j, flat_t = jj.reshape(-1, 6, model.n), tt.reshape(-1, model.n)
        pairs = zip(flat_j, flat_t, strict=True)
        single_tau = np.array([null_space_torque(a, b, v) for a, b in pairs])
        single_p = np.array([null_space_projector(a, v) for a in flat_j])
        single_c = [conditioning(a, v) for a in flat_j]
        assert np.array_equal(null_space_torque(jj, tt, v).reshape(single_tau.shape), single_tau)
        assert np.array_equal(null_space_projector(jj, v).reshape(single_p.shape), single_p)
        batch_c = conditioning(jj, v)
        for field in ('sigma_min', 'condition_number', 'gain'):
            single = np.array([getattr(c, field) for c in single_c])
            assert np.array_equal(getattr(batch_c, field).reshape(-1), single), field


def test_the_one_sample_path_equals_the_batch() -> None:
    """One direction, square J: decompose() of one sample equals the batch's (1e-12).

    Near singularities too: there the one-sample path hands over to the batch's pseudo-inverse.
    """
    model = robot('xarm6')
    rng = np.random.default_rng(601)
    q = regular_configurations(model, rng, 30)
    q[:5, 4] = rng.uniform(-1e-9, 1e-9, 5)  # the wrist singularity
    jac = model.jacobian(q)
    v = oblique_directions(rng, 1)
    proj = NullSpaceProjector(6, model.n, v)
    batch = proj.decompose(jac)
    for k in range(len(q)):
        one = proj.decompose(jac[k])
        for field in ('projector', 'gain', 'task_torques', 'estimator'):
            np.testing.assert_allclose(getattr(one, field), getattr(batch, field)[k],
                                       rtol=1e-12, atol=1e-12, err_msg=field)


def test_split_one_is_the_decomposition_applied() -> None:
    """split_one gives decompose's P tau, Z tau and gain (1e-12), or None.

    None near a singularity and for a projection it does not cover.
    """
    model = robot('xarm6')
    rng = np.random.default_rng(602)
    q = regular_configurations(model, rng, 30)
    q[:5, 4] = rng.uniform(-1e-12, 1e-12, 5)  # the wrist singularity
    jac = model.jacobian(q)
    tau = rng.normal(0.0, 5.0, (30, model.n))
    v = oblique_directions(rng, 1)
    proj = NullSpaceProjector(6, model.n, v)
    quick = 0
    for k in range(len(q)):
        split, got = proj.decompose(jac[k]), proj.split_one(jac[k], tau[k])
        if got is None:
            continue
        quick += 1
        np.testing.assert_allclose(got[0], split.projector @ tau[k], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[1], split.estimator @ tau[k], rtol=0, atol=1e-12)
        assert got[2] == pytest.approx(float(split.gain), rel=1e-12)
    assert quick >= 25
    orthogonal = NullSpaceProjector(6, model.n, v, projection='orthogonal')
    assert orthogonal.split_one(jac[10], tau[10]) is None


def test_broadcasting_equals_per_sample_exactly() -> None:
    """One tau against a batch of J, and one J against a batch of tau, broadcast exactly."""
    model = robot('xarm7')
    rng = np.random.default_rng(700)
    q = regular_configurations(model, rng, 10)
    jac = model.jacobian(q)
    taus = rng.normal(size=(10, model.n))
    v = oblique_directions(rng, 3)
    out = null_space_torque(jac, taus[0], v)
    assert out.shape == (10, model.n)
    assert np.array_equal(out, np.array([null_space_torque(j, taus[0], v) for j in jac]))
    out = null_space_torque(jac[0], taus, v)
    assert np.array_equal(out, np.array([null_space_torque(jac[0], t, v) for t in taus]))


def test_projector_object_keeps_read_only_copies() -> None:
    """NullSpaceProjector copies V: editing the caller's array later changes nothing."""
    v = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]]).T
    proj = NullSpaceProjector(6, 6, v)
    assert proj.directions is not None and proj.metric is not None
    assert not proj.directions.flags.writeable and not proj.metric.flags.writeable
    jac = robot('xarm6').jacobian(np.array([0.1, -0.4, -0.9, 0.3, 0.8, 0.2]))
    tau = np.arange(1.0, 7.0)
    before = proj.torque(jac, tau)
    v[:] = 1.0
    assert np.array_equal(proj.torque(jac, tau), before)


# -- errors ---------------------------------------------------------------------------------

J6 = np.eye(6) + 0.1 * np.arange(36.0).reshape(6, 6) / 36.0
V1 = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]]).T


def _with(array: np.ndarray, index: tuple[int, ...], value: float) -> np.ndarray:
    out = array.copy()
    out[index] = value
    return out


ERROR_CASES = [
    # (id, call, exception, words the message must contain)
    ('jacobian 1-D', lambda: null_space_torque(np.ones(6), np.ones(6), V1),
     DimensionMismatch, ['jacobian', '(6,)']),
    ('tau wrong length', lambda: null_space_torque(J6, np.ones(5), V1),
     DimensionMismatch, ['tau', '(..., 6)', '(5,)']),
    ('tau scalar', lambda: null_space_torque(J6, 1.0, V1),
     DimensionMismatch, ['tau', '()']),
    ('batches do not broadcast',
     lambda: null_space_torque(np.stack([J6] * 3), np.ones((2, 6)), V1),
     DimensionMismatch, ['tau', 'broadcastable', '(2, 6)']),
    ('directions wrong rows', lambda: null_space_torque(J6, np.ones(6), np.ones((3, 1))),
     DimensionMismatch, ['directions', '(6, m)', '(3, 1)']),
    ('directions 3-D', lambda: null_space_torque(J6, np.ones(6), np.ones((6, 1, 1))),
     DimensionMismatch, ['directions', '(6, 1, 1)']),
    ('directions empty', lambda: null_space_torque(J6, np.ones(6), np.ones((6, 0))),
     DimensionMismatch, ['directions', 'm >= 1']),
    ('zero direction', lambda: null_space_torque(
        J6, np.ones(6), np.column_stack([V1[:, 0], np.zeros(6)])),
     InvalidValue, ['directions[:, 1]', 'zero vector']),
    ('dependent directions', lambda: null_space_torque(
        J6, np.ones(6), np.column_stack([V1[:, 0], -3.0 * V1[:, 0]])),
     InvalidValue, ['directions', 'rank 1', 'linearly independent']),
    ('more directions than rows', lambda: task_space_metric(np.random.default_rng(0).normal(
        size=(6, 7))), InvalidValue, ['directions', '7 columns', 'linearly independent']),
    ('NaN in jacobian', lambda: null_space_torque(_with(J6, (2, 3), np.nan), np.ones(6), V1),
     InvalidValue, ['jacobian', 'nan', '(2, 3)', 'finite']),
    ('inf in jacobian', lambda: null_space_projector(_with(J6, (0, 5), np.inf), V1),
     InvalidValue, ['jacobian', 'inf', '(0, 5)']),
    ('inf in tau', lambda: null_space_torque(J6, _with(np.ones(6), (4,), -np.inf), V1),
     InvalidValue, ['tau', '-inf', '(4,)', 'finite']),
    ('NaN in directions', lambda: null_space_torque(J6, np.ones(6), _with(V1, (1, 0), np.nan)),
     InvalidValue, ['directions', 'nan']),
    ('full task space, 6 joints', lambda: null_space_torque(J6, np.ones(6)),
     NoStaticRedundancy, ['6 task directions', '6 joints', 'm < n']),
    ('six directions, 6 joints', lambda: null_space_torque(J6, np.ones(6), np.eye(6)),
     NoStaticRedundancy, ['6 task directions', '6 joints']),
    ('planar full task space', lambda: null_space_torque(np.eye(2), np.ones(2)),
     NoStaticRedundancy, ['2 task directions', '2 joints']),
    ('empty jacobian', lambda: NullSpaceProjector(0, 6),
     InvalidValue, ['jacobian', '(0, 6)']),
]


@pytest.mark.parametrize('call,error,words', [c[1:] for c in ERROR_CASES],
                         ids=[c[0] for c in ERROR_CASES])
def test_errors_name_the_problem(call, error, words) -> None:
    """Every documented misuse raises its exception with a message naming field and value."""
    with pytest.raises(error) as info:
        call()
    message = str(info.value)
    for word in words:
        assert word in message, (word, message)


@given(
    st.lists(st.integers(0, 3), max_size=2),
    st.integers(0, 7), st.integers(0, 7),
    st.lists(st.integers(0, 3), max_size=2), st.integers(0, 8),
    st.one_of(st.none(), st.integers(0, 7)),
)
@settings(max_examples=150, deadline=None)
def test_any_shape_gives_a_result_or_a_package_error(lead_j, o, n, lead_t, nt, m) -> None:
    """Fuzzed shapes either give tau_n of the broadcast shape or raise a package error."""
    rng = np.random.default_rng(len(lead_j) * 1000 + o * 100 + n * 10 + nt)
    jac = rng.normal(size=(*lead_j, o, n))
    tau = rng.normal(size=(*lead_t, nt))
    directions = None if m is None else rng.normal(size=(o, m))
    try:
        out = null_space_torque(jac, tau, directions)
    except NullspaceCollisionError:
        return
    lead = np.broadcast_shapes(tuple(lead_j), tuple(lead_t))
    assert out.shape == (*lead, n)
    assert np.all(np.isfinite(out))


# -- conditioning ---------------------------------------------------------------------------

def test_conditioning_near_the_wrist_singularity() -> None:
    """At the xArm 6 wrist singularity sigma_min ~ 0; approaching it, the gain grows as 1/sigma."""
    model = robot('xarm6')
    v = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]]).T
    singular = wrist_singularity(model, np.array([0.3, -0.5, -1.0, 0.7, 0.4, 0.4]))
    at = conditioning(model.jacobian(singular), v)
    assert at.sigma_min < 1e-12
    assert at.condition_number > 1e12
    gains, sigmas = [], []
    for step in (1e-1, 1e-3, 1e-5):
        q = singular.copy()
        q[4] += step
        cond = conditioning(model.jacobian(q), v)
        gains.append(float(cond.gain))
        sigmas.append(float(cond.sigma_min))
    assert sigmas[0] > 1e-3 and sigmas[-1] < 1e-5
    assert gains[0] < 50.0 and gains[-1] > 1e4
    assert gains[0] < gains[1] < gains[2]


def test_joint5_zero_is_not_singular_on_this_urdf() -> None:
    """On config/xarm6.urdf joint5 = 0 is regular: joints 4 and 6 are parallel 0.076 m apart."""
    model = robot('xarm6')
    rng = np.random.default_rng(800)
    q = regular_configurations(model, rng, 50)
    q[:, 4] = 0.0
    sigma = np.linalg.svd(model.jacobian(q), compute_uv=False)[:, -1]
    singular = wrist_singularity(model, np.array([0.3, -0.5, -1.0, 0.7, 0.4, 0.4]))
    assert abs(singular[4]) > 0.1
    assert np.all(sigma > 1e-5)


def test_conditioning_of_an_orthogonal_projection_has_gain_one() -> None:
    """Full task space on the xArm 7 gives an orthogonal projector: gain 1, finite condition."""
    model = robot('xarm7')
    rng = np.random.default_rng(900)
    q = regular_configurations(model, rng, 10)
    cond = conditioning(model.jacobian(q))
    assert np.allclose(cond.gain, 1.0, atol=1e-9)
    assert np.all(cond.sigma_min >= SIGMA_FLOOR)
    assert np.all(np.isfinite(cond.condition_number))


# -- the orthogonal and whitened projections ----------------------------------------------------
def random_covariance(rng: np.random.Generator, n: int) -> np.ndarray:
    """Return a random symmetric positive definite n x n covariance with mixed scales."""
    a = rng.normal(size=(n, n)) * rng.uniform(0.05, 2.0, size=n)
    return a @ a.T + 1e-3 * np.eye(n)


@pytest.mark.parametrize('name', ['xarm6', 'xarm7'])
@pytest.mark.parametrize('m', [1, 2])
def test_orthogonal_projection_is_the_least_squares_residual(name: str, m: int) -> None:
    """'orthogonal': P = E - X X^+ (X = J^T V), symmetric, idempotent, gain 1, P X = 0."""
    model, _, _, jac, v = random_case(name, 1000 + m, 20, m)
    proj = NullSpaceProjector(6, model.n, v, projection='orthogonal')
    p, gain = proj.projector_with_gain(jac)
    x = np.swapaxes(jac, -1, -2) @ v
    expected = np.eye(model.n) - x @ np.linalg.pinv(x)
    np.testing.assert_allclose(p, expected, atol=1e-10)
    np.testing.assert_allclose(p, np.swapaxes(p, -1, -2), atol=1e-10)
    np.testing.assert_allclose(p @ p, p, atol=1e-10)
    np.testing.assert_allclose(p @ x, 0.0, atol=1e-9)
    assert np.all(gain == 1.0)
    np.testing.assert_allclose(np.linalg.svd(p, compute_uv=False)[:, 0], 1.0, atol=1e-9)


@pytest.mark.parametrize('m', [1, 2])
def test_the_three_projections_share_their_null_space(m: int) -> None:
    """Each removes exactly J^T V x: applied after any other, the orthogonal one is unchanged."""
    model, rng, q, jac, v = random_case('xarm6', 1100 + m, 10, m)
    sigma = random_covariance(rng, model.n)
    ortho = NullSpaceProjector(6, 6, v, projection='orthogonal').projector(jac)
    for other in (NullSpaceProjector(6, 6, v).projector(jac),
                  NullSpaceProjector(6, 6, v, projection='whitened',
                                     noise_covariance=sigma).projector(jac)):
        np.testing.assert_allclose(ortho @ other, ortho, atol=1e-8)
        np.testing.assert_allclose(other @ (np.swapaxes(jac, -1, -2) @ v), 0.0, atol=1e-8)
        np.testing.assert_allclose(other @ other, other, atol=1e-8)


def test_whitened_projection_is_the_generalised_least_squares_residual() -> None:
    """'whitened': tau_n = tau - X x_gls, x_gls = argmin (tau - X x)^T Sigma^-1 (tau - X x)."""
    model, rng, q, jac, v = random_case('xarm6', 1200, 15, 2)
    sigma = random_covariance(rng, 6)
    proj = NullSpaceProjector(6, 6, v, projection='whitened', noise_covariance=sigma)
    tau = rng.normal(size=(15, 6))
    tau_n = proj.torque(jac, tau)
    low = np.linalg.cholesky(sigma)
    for k in range(15):
        x = model.jacobian(q[k]).T @ v
        xw, tw = np.linalg.solve(low, x), np.linalg.solve(low, tau[k])
        x_gls = np.linalg.lstsq(xw, tw, rcond=None)[0]
        np.testing.assert_allclose(tau_n[k], tau[k] - x @ x_gls, atol=1e-9)
    np.testing.assert_allclose(proj.whitening @ low, np.eye(6), atol=1e-10)
    np.testing.assert_allclose(proj.noise_covariance, sigma, rtol=1e-12, atol=1e-12)
    assert np.all(proj.gain(jac) == 1.0)


def test_whitened_statistic_is_chi_square_under_its_noise_model() -> None:
    """Gaussian torques with covariance Sigma give E[||L^-1 tau_n||^2] = n - m (to 3 %)."""
    model, rng, q, jac, v = random_case('xarm6', 1300, 4000, 1)
    sigma = random_covariance(rng, 6)
    proj = NullSpaceProjector(6, 6, v, projection='whitened', noise_covariance=sigma)
    tau = rng.multivariate_normal(np.zeros(6), sigma, size=4000)
    tau_n = proj.torque(jac, tau)
    d2 = np.sum((tau_n @ proj.whitening.T) ** 2, axis=1)
    assert d2.mean() == pytest.approx(5.0, rel=0.03)
    assert np.var(d2) == pytest.approx(2 * 5.0, rel=0.15)  # chi-square: variance 2 (n - m)


def test_orthogonal_gain_stays_one_at_the_wrist_singularity() -> None:
    """Where the paper's projector's gain passes 1e4, the orthogonal one stays at exactly 1."""
    model = robot('xarm6')
    v = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]]).T
    q = wrist_singularity(model, np.array([0.3, -0.5, -1.0, 0.7, 0.4, 0.4]))
    q[4] += 1e-5
    jac = model.jacobian(q)
    assert float(NullSpaceProjector(6, 6, v).gain(jac)) > 1e4
    proj = NullSpaceProjector(6, 6, v, projection='orthogonal')
    p, gain = proj.projector_with_gain(jac)
    assert float(gain) == 1.0 and np.linalg.norm(p, 2) == pytest.approx(1.0, abs=1e-9)
    assert float(proj.conditioning(jac).gain) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize('kwargs, words', [
    ({'projection': 'oblique'}, "projection: 'oblique'"),
    ({'projection': 'whitened'}, 'noise_covariance: None'),
    ({'projection': 'whitened', 'noise_covariance': np.eye(5)},
     r'noise_covariance: expected shape \(6, 6\)'),
    ({'projection': 'whitened', 'noise_covariance': np.triu(np.ones((6, 6)))}, 'asymmetric'),
    ({'projection': 'whitened', 'noise_covariance': -np.eye(6)}, 'not positive definite'),
    ({'projection': 'whitened', 'noise_covariance': np.full((6, 6), np.nan)}, 'finite'),
    ({'projection': 'orthogonal', 'noise_covariance': np.eye(6)}, "unless the projection is"),
])
def test_bad_projection_settings_name_the_problem(kwargs, words) -> None:
    """Unknown projections and bad covariances are refused with the field named."""
    with pytest.raises(NullspaceCollisionError, match=words):
        NullSpaceProjector(6, 6, [0.0, 1.0, 0.0, 0.0, 0.0, 0.0], **kwargs)
