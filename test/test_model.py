# SPDX-License-Identifier: BSD-3-Clause
"""Tests of core/model.py: FK against the reference numbers, Jacobians, gravity, errors, IK."""

from __future__ import annotations

from functools import cache
from pathlib import Path

from conftest import example_robot_urdf
import numpy as np
import pinocchio as pin
import pytest
from repo_files import XARM6_URDF

from nullspace_collision.core.model import GRAVITY, RobotModel, skew
from nullspace_collision.core.nullspace import null_space_torque
from nullspace_collision.exceptions import (
    ConfigError,
    DimensionMismatch,
    InvalidValue,
    UnknownName,
)

# xArm 6 joint origins (parent -> child at q = 0) and axes, copied from the reference numbers of
# UFACTORY xarm_description (jazzy, xarm6_default_kinematics.yaml): name, xyz [m], rpy [rad],
# axis. link_eef is fixed to link6 with the identity.
XARM6_JOINTS = (
    ('joint1', (0.0, 0.0, 0.267), (0.0, 0.0, 0.0), (0, 0, 1)),
    ('joint2', (0.0, 0.0, 0.0), (-1.5708, 0.0, 0.0), (0, 0, 1)),
    ('joint3', (0.0535, -0.2845, 0.0), (0.0, 0.0, 0.0), (0, 0, 1)),
    ('joint4', (0.0775, 0.3425, 0.0), (-1.5708, 0.0, 0.0), (0, 0, 1)),
    ('joint5', (0.0, 0.0, 0.0), (1.5708, 0.0, 0.0), (0, 0, 1)),
    ('joint6', (0.076, 0.097, 0.0), (-1.5708, 0.0, 0.0), (0, 0, 1)),
)
# Link masses [kg] and centres of mass in the link frame [m] (xarm6_type6_HT_BR2.yaml, the
# jazzy default inertials), link1..link6.
XARM6_MASSES = (
    (2.3814, (0.00022, 0.02951, -0.0124)),
    (2.2675, (0.03881, -0.22783, 0.03496)),
    (1.875, (0.07041, 0.11631, 0.0107)),
    (1.3192, (-0.00018, 0.01798, -0.02291)),
    (1.33854, (0.0651, 0.03096, 0.00315)),
    (0.17, (0.0, -0.00677, -0.01098)),
)
XARM6_LIMITS = (
    (-6.28319, 6.28319), (-2.059, 2.0944), (-3.927, 0.19198),
    (-6.28319, 6.28319), (-1.69297, 3.14159), (-6.28319, 6.28319),
)


@cache
def robot(name: str) -> RobotModel:
    """Return a model by name: the shipped xArm 6 or an example-robot-data arm."""
    if name == 'xarm6':
        return RobotModel.from_urdf(XARM6_URDF)
    if name == 'xarm6_tcp':
        return RobotModel.from_urdf(XARM6_URDF, tcp_offset=(0.01, -0.02, 0.12))
    if name == 'xarm7':
        return RobotModel.from_urdf(example_robot_urdf('xarm7.urdf'), tip_frame='link7')
    if name == 'panda_tcp':
        return RobotModel.from_urdf(example_robot_urdf('panda.urdf'), tip_frame='panda_hand_tcp')
    if name == 'panda_link8':
        return RobotModel.from_urdf(example_robot_urdf('panda.urdf'), tip_frame='panda_link8')
    raise KeyError(name)


def configurations(model: RobotModel, rng: np.random.Generator, count: int) -> np.ndarray:
    """Return random configurations within the joint limits (wide ranges cut to +-pi)."""
    lower = np.maximum(model.lower, -np.pi)
    upper = np.minimum(model.upper, np.pi)
    return rng.uniform(lower, upper, size=(count, model.n))


# -- an independent forward kinematics of the xArm 6 ----------------------------------------

def rotation_rpy(rpy: tuple[float, float, float]) -> np.ndarray:
    """Return the URDF rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def rotation_axis(axis: tuple[int, int, int], angle: float) -> np.ndarray:
    """Return the rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def reference_link_poses(q: np.ndarray) -> list[np.ndarray]:
    """Return the 4x4 base-frame poses of link1..link6 from the reference joint table."""
    pose = np.eye(4)
    out = []
    for (_, xyz, rpy, axis), angle in zip(XARM6_JOINTS, q, strict=True):
        origin = np.eye(4)
        origin[:3, :3] = rotation_rpy(rpy)
        origin[:3, 3] = xyz
        motion = np.eye(4)
        motion[:3, :3] = rotation_axis(axis, angle)
        pose = pose @ origin @ motion
        out.append(pose)
    return out


def reference_potential(q: np.ndarray) -> float:
    """Return the gravitational potential energy sum m g z_com [J] from the reference table."""
    energy = 0.0
    for pose, (mass, com) in zip(reference_link_poses(q), XARM6_MASSES, strict=True):
        z = (pose @ np.array([*com, 1.0]))[2]
        energy += mass * GRAVITY * z
    return energy


def test_joint_table_and_limits_match_the_urdf() -> None:
    """The model's joints and limits are the reference table's, in chain order."""
    model = robot('xarm6')
    assert model.joint_names == tuple(j[0] for j in XARM6_JOINTS)
    assert np.allclose(model.lower, [lo for lo, _ in XARM6_LIMITS])
    assert np.allclose(model.upper, [hi for _, hi in XARM6_LIMITS])


def test_forward_kinematics_matches_the_reference_table() -> None:
    """Every link frame and link_eef equal homogeneous transforms composed from the table."""
    model = robot('xarm6')
    rng = np.random.default_rng(1)
    for q in configurations(model, rng, 25):
        expected = reference_link_poses(q)
        for k, pose in enumerate(expected, start=1):
            assert np.allclose(model.frame_pose(q, f'link{k}'), pose, atol=1e-12)
        assert np.allclose(model.frame_pose(q, 'link_eef'), expected[-1], atol=1e-12)
        assert np.allclose(model.tcp_pose(q), expected[-1], atol=1e-12)


def test_tcp_offset_is_a_point_in_the_tip_frame() -> None:
    """With a TCP offset, tcp_pose = flange pose moved by R_flange @ offset."""
    model = robot('xarm6_tcp')
    rng = np.random.default_rng(2)
    q = configurations(model, rng, 10)
    for qk, pose in zip(q, model.tcp_pose(q), strict=True):
        flange = reference_link_poses(qk)[-1]
        assert np.allclose(pose[:3, :3], flange[:3, :3], atol=1e-12)
        assert np.allclose(pose[:3, 3], flange[:3, 3] + flange[:3, :3] @ model.tcp_offset,
                           atol=1e-12)


# -- Jacobians against finite differences -----------------------------------------------------

def numeric_jacobian(pose_of, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Return the 6xn Jacobian [v; w] (base axes) of a pose function by central differences."""
    n = q.size
    out = np.empty((6, n))
    for i in range(n):
        step = np.zeros(n)
        step[i] = h
        plus, minus = pose_of(q + step), pose_of(q - step)
        out[:3, i] = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
        delta = plus[:3, :3] @ minus[:3, :3].T  # = exp([w] 2h) in base axes
        out[3:, i] = 0.5 * np.array([delta[2, 1] - delta[1, 2], delta[0, 2] - delta[2, 0],
                                     delta[1, 0] - delta[0, 1]]) / (2 * h)
    return out


@pytest.mark.parametrize('name', ['xarm6', 'xarm6_tcp', 'xarm7', 'panda_tcp', 'panda_link8'])
def test_tcp_jacobian_matches_finite_differences(name: str) -> None:
    """Position and orientation rows of J equal central differences of the TCP pose."""
    model = robot(name)
    rng = np.random.default_rng(3)
    q = configurations(model, rng, 8)
    jac = model.jacobian(q)
    assert jac.shape == (8, 6, model.n)
    for qk, jk in zip(q, jac, strict=True):
        numeric = numeric_jacobian(model.tcp_pose, qk)
        assert np.allclose(jk, numeric, rtol=0.0, atol=1e-7)


@pytest.mark.parametrize('frame,offset', [
    ('link3', (0.05, -0.02, 0.03)),
    ('link5', (0.0, 0.1, 0.0)),
    ('link2', (0.0, 0.0, 0.0)),
])
def test_point_jacobian_with_offset(frame: str, offset: tuple[float, float, float]) -> None:
    """The Jacobian of a point on a link matches finite differences; later joints give 0."""
    model = robot('xarm6')
    rng = np.random.default_rng(4)
    link = int(frame[-1])
    for qk in configurations(model, rng, 8):
        jac = model.point_jacobian(qk, frame, offset)
        numeric = numeric_jacobian(lambda x: model.frame_pose(x, frame, offset), qk)
        assert np.allclose(jac, numeric, rtol=0.0, atol=1e-7)
        assert np.array_equal(jac[:, link:], np.zeros((6, model.n - link)))
        # v_point = v_frame + w x (R offset): the rigid-body transfer of the frame's Jacobian.
        frame_jac = model.point_jacobian(qk, frame)
        arm = model.frame_pose(qk, frame)[:3, :3] @ np.asarray(offset)
        assert np.allclose(jac[:3], frame_jac[:3] - skew(arm) @ frame_jac[3:], atol=1e-14)
        assert np.array_equal(jac[3:], frame_jac[3:])


def test_skew_is_the_cross_product() -> None:
    """skew(a) @ b == a x b, for one vector and a batch."""
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 20, 3))
    assert np.allclose(skew(a) @ b[..., None], np.cross(a, b)[..., None])
    assert np.allclose(skew(a[0]) @ b[0], np.cross(a[0], b[0]))


# -- dynamics ---------------------------------------------------------------------------------

def test_gravity_is_the_gradient_of_the_reference_potential() -> None:
    """g(q) equals central differences of sum m g z_com built from the reference table."""
    model = robot('xarm6')
    rng = np.random.default_rng(6)
    h = 1e-6
    for qk in configurations(model, rng, 10):
        numeric = np.empty(model.n)
        for i in range(model.n):
            step = np.zeros(model.n)
            step[i] = h
            up, down = reference_potential(qk + step), reference_potential(qk - step)
            numeric[i] = (up - down) / (2 * h)
        assert np.allclose(model.gravity(qk), numeric, rtol=0.0, atol=1e-6)


@pytest.mark.parametrize('name', ['xarm6', 'xarm7', 'panda_tcp'])
def test_gravity_equals_rnea_at_rest(name: str) -> None:
    """g(q) == inverse_dynamics(q, 0, 0) == gradient of pinocchio's potential energy."""
    model = robot(name)
    rng = np.random.default_rng(7)
    q = configurations(model, rng, 12)
    zero = np.zeros_like(q)
    grav = model.gravity(q)
    assert grav.shape == q.shape
    assert np.allclose(grav, model.inverse_dynamics(q, zero, zero), rtol=0.0, atol=1e-12)
    h = 1e-6
    data = model.model.createData()
    for qk, gk in zip(q[:3], grav[:3], strict=True):
        numeric = np.empty(model.n)
        for i in range(model.n):
            step = np.zeros(model.n)
            step[i] = h
            up = pin.computePotentialEnergy(model.model, data, qk + step)
            down = pin.computePotentialEnergy(model.model, data, qk - step)
            numeric[i] = (up - down) / (2 * h)
        assert np.allclose(gk, numeric, rtol=0.0, atol=1e-6)


def test_mass_matrix_coriolis_and_regressor() -> None:
    """M is symmetric positive definite, dM/dt = C + C^T, and Y(q) pi = g(q)."""
    model = robot('xarm6')
    rng = np.random.default_rng(8)
    q = configurations(model, rng, 5)
    dq = rng.normal(size=q.shape)
    mass = model.mass_matrix(q)
    assert np.array_equal(mass, np.swapaxes(mass, -1, -2))
    assert np.all(np.linalg.eigvalsh(mass) > 0.0)
    h = 1e-6
    dmass = (model.mass_matrix(q + h * dq) - model.mass_matrix(q - h * dq)) / (2 * h)
    cor = model.coriolis(q, dq)
    assert np.allclose(dmass, cor + np.swapaxes(cor, -1, -2), atol=1e-7)
    regressor = model.gravity_regressor(q)
    assert np.allclose(regressor @ model.dynamic_parameters(), model.gravity(q), atol=1e-10)


# -- other robots, same core code -------------------------------------------------------------

def test_panda_fingers_are_locked() -> None:
    """The Panda keeps its 7 arm joints; locking the fingers at 0 leaves the arm's g(q) as is."""
    model = robot('panda_tcp')
    assert model.n == 7
    assert model.joint_names == tuple(f'panda_joint{i}' for i in range(1, 8))
    full = pin.buildModelFromUrdf(str(example_robot_urdf('panda.urdf')))
    full.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    assert full.nv == 9
    rng = np.random.default_rng(9)
    data = full.createData()
    for qk in configurations(model, rng, 5):
        q_full = np.concatenate([qk, np.zeros(2)])
        expected = pin.computeGeneralizedGravity(full, data, q_full)[:7]
        assert np.allclose(model.gravity(qk), expected, atol=1e-12)


@pytest.mark.parametrize('name', ['xarm7', 'panda_tcp'])
def test_null_space_core_runs_on_other_arms(name: str) -> None:
    """On a 7-joint arm a tool force along V gives tau_n ~ 0 and a link-4 force does not."""
    model = robot(name)
    rng = np.random.default_rng(10)
    q = configurations(model, rng, 20)
    jac = model.jacobian(q)
    keep = np.linalg.svd(jac, compute_uv=False)[:, -1] > 0.03
    q, jac = q[keep], jac[keep]
    v = rng.normal(size=(6, 3))
    tau = np.einsum('kji,kj->ki', jac, (v @ rng.normal(size=(3, q.shape[0]))).T)
    assert np.all(np.linalg.norm(null_space_torque(jac, tau, v), axis=-1)
                  <= 1e-9 * np.linalg.norm(tau, axis=-1))
    link4 = 'panda_link4' if name.startswith('panda') else 'link4'
    tau_c = np.einsum('kji,kj->ki', model.point_jacobian(q, link4, (0.0, 0.05, 0.0)),
                      rng.normal(size=(q.shape[0], 6)))
    assert np.all(np.linalg.norm(null_space_torque(jac, tau_c, v), axis=-1)
                  > 1e-3 * np.linalg.norm(tau_c, axis=-1))


# -- errors -----------------------------------------------------------------------------------

def test_unknown_tip_frame_lists_the_valid_ones() -> None:
    """from_urdf with a wrong tip_frame raises UnknownName naming it and listing the frames."""
    with pytest.raises(UnknownName) as info:
        RobotModel.from_urdf(XARM6_URDF, tip_frame='link_tcp')
    message = str(info.value)
    assert "'link_tcp'" in message
    for name in ('link_base', 'link3', 'link_eef'):
        assert name in message
    assert isinstance(info.value, KeyError)
    assert info.value.valid == robot('xarm6').frame_names


def test_unknown_frame_and_joint_names() -> None:
    """point_jacobian, frame_pose and joint_index raise UnknownName with the valid names."""
    model = robot('xarm6')
    q = np.zeros(model.n)
    for call in (lambda: model.point_jacobian(q, 'link7'), lambda: model.frame_pose(q, 'hand')):
        with pytest.raises(UnknownName) as info:
            call()
        assert 'frame' in str(info.value) and 'link6' in str(info.value)
    with pytest.raises(UnknownName) as info:
        model.joint_index(['joint2', 'joint7'])
    message = str(info.value)
    assert "unknown joint 'joint7'" in message
    assert 'joint1, joint2, joint3, joint4, joint5, joint6' in message
    assert np.array_equal(model.joint_index(['joint6', 'joint1']), [5, 0])


@pytest.mark.parametrize('content,words', [
    (None, ['robot_description_file', 'does not exist']),
    ('<robot name="x"><link name=', ['robot_description_file', 'not a valid URDF']),
    ('<foo/>', ['not a valid URDF']),
    ('', ['not a valid URDF']),
    ('<robot name="c"><link name="a"/><link name="b"/><joint name="spin" type="continuous">'
     '<parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint></robot>',
     ["'spin'", 'revolute and prismatic']),
])
def test_bad_urdf_raises_config_error(tmp_path: Path, content: str | None, words) -> None:
    """A missing, malformed, non-URDF or unsupported file raises ConfigError naming the file."""
    path = tmp_path / 'robot.urdf'
    if content is not None:
        path.write_text(content)
    with pytest.raises(ConfigError) as info:
        RobotModel.from_urdf(path, tip_frame='b')
    message = str(info.value)
    assert 'robot.urdf' in message
    for word in words:
        assert word in message, message


def test_directory_and_static_tip_raise_config_error(tmp_path: Path) -> None:
    """A directory is not a URDF; a tip frame that no joint moves is refused."""
    with pytest.raises(ConfigError, match='is not a file'):
        RobotModel.from_urdf(tmp_path)
    with pytest.raises(ConfigError, match="tip_frame: 'link_base' is not moved"):
        RobotModel.from_urdf(XARM6_URDF, tip_frame='link_base')


def test_bad_arguments_raise_package_errors() -> None:
    """Wrong q length, NaN q, bad offsets raise DimensionMismatch or InvalidValue."""
    model = robot('xarm6')
    with pytest.raises(DimensionMismatch, match=r'q: expected shape \(\.\.\., 6\), got \(5,\)'):
        model.jacobian(np.zeros(5))
    with pytest.raises(InvalidValue, match='q: '):
        model.gravity(np.full(6, np.nan))
    with pytest.raises(DimensionMismatch, match='offset'):
        model.point_jacobian(np.zeros(6), 'link3', (0.0, 0.1))
    with pytest.raises(InvalidValue, match='offset'):
        model.frame_pose(np.zeros(6), 'link3', (0.0, np.inf, 0.0))
    with pytest.raises(InvalidValue, match='tcp_offset'):
        RobotModel.from_urdf(XARM6_URDF, tcp_offset=(0.0, 0.0))


def test_batches_keep_their_leading_shape() -> None:
    """Methods take (..., n) and return (..., 6, n), (..., 4, 4) or (..., n)."""
    model = robot('xarm6')
    q = configurations(model, np.random.default_rng(11), 6).reshape(2, 3, 6)
    assert model.jacobian(q).shape == (2, 3, 6, 6)
    assert model.tcp_pose(q).shape == (2, 3, 4, 4)
    assert model.gravity(q).shape == (2, 3, 6)
    # One sample is pinocchio's Jacobian at a TCP frame, a batch numpy's: equal to rounding.
    np.testing.assert_allclose(model.jacobian(q)[1, 2], model.jacobian(q[1, 2]), rtol=0,
                               atol=1e-12)
    assert np.array_equal(model.gravity(q)[0, 1], model.gravity(q[0, 1]))


@pytest.mark.parametrize('name', ['xarm6', 'xarm6_tcp', 'xarm7'])
def test_one_sample_jacobian_is_the_point_jacobian_at_the_tcp(name: str) -> None:
    """The live step's Jacobian (a TCP frame) equals the offset-corrected frame Jacobian."""
    model = robot(name)
    for q in configurations(model, np.random.default_rng(5), 20):
        np.testing.assert_allclose(
            model.jacobian(q), model.point_jacobian(q[None], model.tip_frame,
                                                    model.tcp_offset)[0], rtol=0, atol=1e-12)


def test_model_keeps_read_only_copies() -> None:
    """tcp_offset and limits are read-only; editing the caller's offset changes nothing."""
    offset = np.array([0.0, 0.0, 0.1])
    model = RobotModel.from_urdf(XARM6_URDF, tcp_offset=offset)
    offset[2] = 5.0
    assert model.tcp_offset[2] == 0.1
    for array in (model.tcp_offset, model.lower, model.upper, model.effort_limit):
        assert not array.flags.writeable


# -- inverse kinematics ---------------------------------------------------------------------

@pytest.mark.parametrize('name', ['xarm6_tcp', 'xarm7'])
def test_inverse_kinematics_round_trip(name: str) -> None:
    """IK from a perturbed guess reaches the pose of a random configuration, within limits."""
    model = robot(name)
    rng = np.random.default_rng(12)
    q = configurations(model, rng, 30)
    keep = np.linalg.svd(model.jacobian(q), compute_uv=False)[:, -1] > 0.05
    for qk in q[keep][:8]:
        target = model.tcp_pose(qk)
        guess = qk + rng.normal(scale=0.05, size=model.n)
        solution = model.inverse_kinematics(target, guess)
        assert np.allclose(model.tcp_pose(solution), target, atol=1e-9)
        assert np.all(solution >= model.lower - 1e-9) and np.all(solution <= model.upper + 1e-9)


def test_inverse_kinematics_unreachable_target() -> None:
    """A target 2 m away raises InvalidValue naming the target."""
    model = robot('xarm6')
    target = np.eye(4)
    target[:3, 3] = (2.0, 0.0, 0.5)
    with pytest.raises(InvalidValue, match=r'target: \[2\.0, 0\.0, 0\.5\]'):
        model.inverse_kinematics(target, np.zeros(model.n))
