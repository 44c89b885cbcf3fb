# SPDX-License-Identifier: BSD-3-Clause
"""Tests of core/kinematics.py and of the batch engine's fast paths built on it.

The vectorised kinematics is checked against pinocchio on random configurations of the
xArm 6, the xArm 7, the Panda (prismatic fingers) and a synthetic tree with every supported
joint type; then the batch paths of RobotModel and IdentifiedGravity that use it, and the LU
path of the null-space projection with its closed-form gain (core/nullspace.py).
"""

from __future__ import annotations

from functools import cache

from conftest import example_robot_urdf
import numpy as np
import pinocchio as pin
import pytest
from repo_files import XARM6_URDF

from nullspace_collision.core import kinematics
from nullspace_collision.core.compensation import IdentifiedGravity
from nullspace_collision.core.kinematics import Kinematics, unsupported_joints
from nullspace_collision.core.model import (
    GRAVITY,
    VECTORISED_MIN_BATCH,
    VECTORISED_MIN_BATCH_GRAVITY,
    RobotModel,
)
from nullspace_collision.core.nullspace import (
    FAST_INVERSE_MAX_CONDITION,
    NullSpaceProjector,
)
from nullspace_collision.exceptions import ConfigError, DimensionMismatch, InvalidValue

TOLERANCE = 1e-12


def _inertia(rng: np.random.Generator) -> pin.Inertia:
    return pin.Inertia(float(rng.uniform(0.2, 3.0)), rng.uniform(-0.1, 0.1, 3),
                       np.diag(rng.uniform(0.01, 0.05, 3)))


def synthetic_tree() -> pin.Model:
    """Return a branched model with RX, RY, RZ, unaligned revolute, PX, PZ, unaligned prismatic."""
    rng = np.random.default_rng(5)
    model = pin.Model()
    model.gravity.linear = np.array([0.3, -0.2, -GRAVITY])  # tilted, to test every component

    def placement() -> pin.SE3:
        return pin.SE3(pin.exp3(rng.normal(size=3)), rng.uniform(-0.2, 0.3, 3))

    def add(parent: int, joint: object, name: str) -> int:
        j = model.addJoint(parent, joint, placement(), name)
        model.appendBodyToJoint(j, _inertia(rng), pin.SE3.Identity())
        model.addBodyFrame(f'{name}_link', j, pin.SE3.Identity(), 0)
        return int(j)

    a = add(0, pin.JointModelRZ(), 'a')
    b = add(a, pin.JointModelRevoluteUnaligned(0.3, -0.5, 0.8), 'b')
    c = add(b, pin.JointModelPX(), 'c')
    d = add(c, pin.JointModelRY(), 'd')
    add(d, pin.JointModelPrismaticUnaligned(-0.6, 0.0, 0.8), 'e')
    f = add(b, pin.JointModelRX(), 'f')  # a second branch from b
    add(f, pin.JointModelPZ(), 'g')
    frame = model.getFrameId('g_link')
    model.addFrame(pin.Frame('g_tool', model.frames[frame].parentJoint, frame,
                             pin.SE3(pin.exp3(np.array([0.2, 0.1, 0.0])), np.array([0, 0, 0.1])),
                             pin.FrameType.OP_FRAME))
    return model


@cache
def pinocchio_model(name: str) -> pin.Model:
    """Return a pinocchio model by name (gravity along -z except the synthetic tree's)."""
    if name == 'tree':
        return synthetic_tree()
    paths = {'xarm6': XARM6_URDF, 'xarm7': example_robot_urdf('xarm7.urdf'),
             'panda': example_robot_urdf('panda.urdf')}
    model = pin.buildModelFromUrdf(str(paths[name]))
    model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    return model


def random_q(model: pin.Model, rng: np.random.Generator, count: int) -> np.ndarray:
    """Return configurations within the limits (wide limits cut to +-pi)."""
    low = np.maximum(np.nan_to_num(model.lowerPositionLimit, neginf=-np.pi), -np.pi)
    high = np.minimum(np.nan_to_num(model.upperPositionLimit, posinf=np.pi), np.pi)
    return rng.uniform(low, high, size=(count, model.nq))


def reference(model: pin.Model, q: np.ndarray, frame: int, offset: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return pinocchio's pose of the point, its LOCAL_WORLD_ALIGNED Jacobian and g(q)."""
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    placement = data.oMf[frame]
    arm = placement.rotation @ offset
    pose = placement.homogeneous.copy()
    pose[:3, 3] = placement.translation + arm
    jac = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED).copy()
    jac[:3] += np.cross(jac[3:].T, arm).T  # v of the point = v + w x arm
    return pose, jac, np.array(pin.computeGeneralizedGravity(model, data, q))


# -- against pinocchio --------------------------------------------------------------------------
@pytest.mark.parametrize('name', ['xarm6', 'xarm7', 'panda', 'tree'])
def test_matches_pinocchio_on_random_configurations(name: str) -> None:
    """Poses, point Jacobians (every frame, an offset) and gravity equal pinocchio's to 1e-12."""
    model = pinocchio_model(name)
    kin = Kinematics(model)
    rng = np.random.default_rng(100)
    q = random_q(model, rng, 40)
    offset = np.array([0.03, -0.02, 0.07])
    gravity = kin.gravity(q)
    for frame in range(len(model.frames)):
        poses = kin.frame_pose(q, frame, offset)
        jacs = kin.point_jacobian(q, frame, offset)
        for k in range(q.shape[0]):
            pose, jac, g = reference(model, q[k], frame, offset)
            np.testing.assert_allclose(poses[k], pose, rtol=0, atol=TOLERANCE)
            np.testing.assert_allclose(jacs[k], jac, rtol=0, atol=TOLERANCE)
            if frame == 0:
                np.testing.assert_allclose(gravity[k], g, rtol=0, atol=TOLERANCE)


def test_shapes_single_sample_and_leading_axes() -> None:
    """One sample gives (4, 4), (6, nv), (nv,); a (2, 3, nq) batch keeps its leading axes."""
    model = pinocchio_model('xarm6')
    kin = Kinematics(model)
    q = random_q(model, np.random.default_rng(1), 6).reshape(2, 3, 6)
    frame = model.getFrameId('link_eef')
    assert kin.frame_pose(q[0, 0], frame).shape == (4, 4)
    assert kin.point_jacobian(q[0, 0], frame).shape == (6, 6)
    assert kin.gravity(q[0, 0]).shape == (6,)
    assert kin.point_jacobian(q, frame).shape == (2, 3, 6, 6)
    np.testing.assert_allclose(kin.point_jacobian(q, frame)[1, 2],
                               kin.point_jacobian(q[1, 2], frame), rtol=0, atol=1e-15)


def test_chunked_batches_equal_one_piece(monkeypatch: pytest.MonkeyPatch) -> None:
    """A batch cut into chunks of 7 samples gives what one chunk gives, to rounding (1e-13)."""
    model = pinocchio_model('tree')
    kin = Kinematics(model)
    q = random_q(model, np.random.default_rng(2), 50)
    frame = model.getFrameId('g_tool')
    whole = (kin.frame_pose(q, frame), kin.point_jacobian(q, frame), kin.gravity(q))
    monkeypatch.setattr(kinematics, 'CHUNK', 7)
    parts = (kin.frame_pose(q, frame), kin.point_jacobian(q, frame), kin.gravity(q))
    for a, b in zip(whole, parts, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-14)


def test_frames_off_the_path_have_zero_columns() -> None:
    """A frame on one branch is not moved by the other branch's joints: zero columns."""
    model = pinocchio_model('tree')
    kin = Kinematics(model)
    q = random_q(model, np.random.default_rng(3), 5)
    jac = kin.point_jacobian(q, model.getFrameId('e_link'))
    other = [model.joints[model.getJointId(n)].idx_v for n in ('f', 'g')]
    assert np.array_equal(jac[:, :, other], np.zeros((5, 6, 2)))
    assert np.all(np.abs(jac[:, :, :5]).sum(axis=1) > 0.0)


def test_model_copied_at_construction() -> None:
    """Editing the pinocchio model afterwards does not change a built Kinematics."""
    model = pin.Model(pinocchio_model('xarm6'))
    kin = Kinematics(model)
    q = random_q(model, np.random.default_rng(4), 3)
    before = kin.gravity(q)
    model.inertias[3] = pin.Inertia.Random()
    model.gravity.linear = np.zeros(3)
    assert np.array_equal(kin.gravity(q), before)


def test_unsupported_joints_are_named() -> None:
    """A spherical or free-flyer joint is refused with a ConfigError naming it and its type."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), 'ok')
    model.addJoint(j, pin.JointModelSpherical(), pin.SE3.Identity(), 'ball')
    assert unsupported_joints(model) == ['ball (JointModelSpherical)']
    with pytest.raises(ConfigError, match=r'ball \(JointModelSpherical\)'):
        Kinematics(model)


def test_bad_inputs_raise_package_errors() -> None:
    """Wrong q shape, a NaN or an unknown frame index raise DimensionMismatch / InvalidValue."""
    kin = Kinematics(pinocchio_model('xarm6'))
    with pytest.raises(DimensionMismatch, match='q'):
        kin.gravity(np.zeros(5))
    with pytest.raises(InvalidValue, match='q'):
        kin.gravity(np.full(6, np.nan))
    with pytest.raises(InvalidValue, match='frame_id'):
        kin.point_jacobian(np.zeros(6), 10_000)


# -- RobotModel and IdentifiedGravity batches ------------------------------------------------
@pytest.mark.parametrize('tcp', [(0.0, 0.0, 0.0), (0.01, -0.02, 0.12)])
def test_robot_model_batches_equal_per_sample_pinocchio(tcp: tuple[float, float, float]) -> None:
    """RobotModel's vectorised batch paths agree with its per-sample pinocchio path to 1e-12."""
    model = RobotModel.from_urdf(XARM6_URDF, tcp_offset=tcp)
    rng = np.random.default_rng(6)
    count = max(VECTORISED_MIN_BATCH, VECTORISED_MIN_BATCH_GRAVITY) + 3
    q = random_q(model.model, rng, count)
    assert model._kinematics is not None
    jac, pose, g = model.jacobian(q), model.tcp_pose(q), model.gravity(q)
    point = model.point_jacobian(q, 'link3', (0.02, 0.1, 0.0))
    for k in range(0, count, 17):
        np.testing.assert_allclose(jac[k], model.jacobian(q[k]), rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(pose[k], model.tcp_pose(q[k]), rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(g[k], model.gravity(q[k]), rtol=0, atol=TOLERANCE)
        np.testing.assert_allclose(point[k], model.point_jacobian(q[k], 'link3', (0.02, 0.1, 0)),
                                   rtol=0, atol=TOLERANCE)


def test_identified_gravity_batch_equals_per_sample() -> None:
    """IdentifiedGravity's vectorised batch path agrees with its per-sample path to 1e-12."""
    model = RobotModel.from_urdf(XARM6_URDF)
    gravity = IdentifiedGravity.from_model(model)
    q = random_q(model.model, np.random.default_rng(7), VECTORISED_MIN_BATCH_GRAVITY + 5)
    batch = gravity.gravity(q)
    single = np.array([gravity.gravity(x) for x in q])
    np.testing.assert_allclose(batch, single, rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(batch, model.gravity(q), rtol=0, atol=1e-9)


# -- the projection's LU path and closed-form gain ----------------------------------------------
def _jacobians(count: int, seed: int) -> np.ndarray:
    model = RobotModel.from_urdf(XARM6_URDF, tcp_offset=(0.0, 0.0, 0.07))
    return model.jacobian(random_q(model.model, np.random.default_rng(seed), count))


def _pinv_projector(jac: np.ndarray, v: np.ndarray | None) -> np.ndarray:
    """Return E - J^T W (J^+)^T with numpy's SVD pseudo-inverse (the reference)."""
    jac_t = np.swapaxes(jac, -1, -2)
    pinv_t = np.linalg.pinv(jac_t)
    if v is not None:
        pinv_t = (v @ np.linalg.solve(v.T @ v, v.T)) @ pinv_t
    return np.eye(jac.shape[-1]) - jac_t @ pinv_t


@pytest.mark.parametrize('m', [1, 2, 3, 5])
def test_fast_projection_and_gain_agree_with_the_svd(m: int) -> None:
    """LU projector and closed-form gain equal the SVD ones to 1e-9 times the condition number."""
    jac = _jacobians(400, 8 + m)
    v = np.random.default_rng(m).normal(size=(6, m))
    proj, gain = NullSpaceProjector(6, 6, v).projector_with_gain(jac)
    reference_p = _pinv_projector(jac, v)
    reference_gain = np.linalg.svd(reference_p, compute_uv=False)[:, 0]
    cond = np.linalg.cond(jac)
    scale = np.abs(reference_p).max(axis=(1, 2))
    assert np.all(np.abs(proj - reference_p).max(axis=(1, 2)) <= 1e-14 * cond * scale + 1e-12)
    assert np.all(np.abs(gain - reference_gain) <= 1e-14 * cond * reference_gain)


def test_full_task_space_gain_is_one_on_a_redundant_arm() -> None:
    """The xArm 7's full task space is an orthogonal projection: gain 1, the SVD's to 1e-12."""
    model = RobotModel.from_urdf(example_robot_urdf('xarm7.urdf'), tip_frame='link7')
    jac = model.jacobian(random_q(model.model, np.random.default_rng(9), 50))
    proj, gain = NullSpaceProjector(6, 7).projector_with_gain(jac)
    np.testing.assert_allclose(gain, 1.0, rtol=0, atol=1e-12)
    assert np.array_equal(proj, NullSpaceProjector(6, 7).projector(jac))


def test_singular_samples_in_a_batch_take_the_pseudo_inverse_exactly() -> None:
    """An exactly singular and a near-singular J inside a batch give pinv's projector, bit for bit.

    The other samples are unchanged by their presence (each sample depends on itself only).
    """
    jac = _jacobians(6, 20)
    jac[2, :, 4] = 0.0  # joint 5 does nothing: exactly singular
    jac[4, :, 5] = jac[4, :, 3] * (1.0 + 1e-13)  # near-singular, condition ~1e13
    assert np.linalg.cond(jac[4]) > FAST_INVERSE_MAX_CONDITION
    v = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]]).T
    projector = NullSpaceProjector(6, 6, v)
    proj, gain = projector.projector_with_gain(jac)
    reference_p = _pinv_projector(jac, v)
    for k in (2, 4):
        assert np.array_equal(proj[k], reference_p[k])
        assert gain[k] == np.linalg.svd(reference_p[k], compute_uv=False)[0]
    for k in range(6):
        single_p, single_gain = projector.projector_with_gain(jac[k])
        assert np.array_equal(proj[k], single_p) and gain[k] == single_gain
    taus = np.random.default_rng(21).normal(size=(6, 6))
    batch = projector.torque(jac, taus)
    assert np.array_equal(batch, np.array([projector.torque(j, t) for j, t in zip(jac, taus,
                                                                                  strict=True)]))


def test_gain_method_equals_projector_with_gain() -> None:
    """gain() is projector_with_gain()'s second value, and its projector is projector()'s."""
    jac = _jacobians(20, 22)
    projector = NullSpaceProjector(6, 6, np.random.default_rng(3).normal(size=(6, 2)))
    proj, gain = projector.projector_with_gain(jac)
    assert np.array_equal(projector.gain(jac), gain)
    assert np.array_equal(projector.projector(jac), proj)
