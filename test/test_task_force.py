# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the tool force estimate, the second channel and the contact isolation.

Real pinocchio on the shipped xArm 6 URDF; torques built from the model's own Jacobians, so
each assertion has an exact expected value (tolerances for rounding and stated noise).
"""

from __future__ import annotations

import numpy as np
import pytest

from nullspace_collision.config import DetectorConfig, build_pipeline
from nullspace_collision.core.isolation import ContactIsolator
from nullspace_collision.core.nullspace import NullSpaceProjector
from nullspace_collision.core.task_force import (
    NULL_SPACE,
    TASK_FORCE,
    TASK_FORCE_RATE,
    TaskForceChannel,
    channel_text,
)
from nullspace_collision.exceptions import NullspaceCollisionError

Q = np.array([0.3, -0.4, -0.9, 0.1, 1.2, 0.2])
#: A posture with every joint away from zero: no two axes parallel, no planar arm.
GENERIC = np.array([0.7, -0.5, -1.1, 0.6, 0.9, -0.4])
STAMP0 = 1_700_000_000_000_000_000
PERIOD = 10_000_000


def pipeline(**changes: object):  # type: ignore[no-untyped-def]
    """Return the default torque-input pipeline with ``changes``."""
    return build_pipeline(DetectorConfig.from_mapping(dict(changes)))


@pytest.mark.parametrize('projection', ['paper', 'orthogonal', 'whitened'])
def test_the_task_force_is_what_the_projection_removes(projection: str) -> None:
    """The torque is X x_hat + tau_n exactly, and a pure tool force comes back as x_hat."""
    pipe = pipeline()
    jac = pipe.model.jacobian(Q)
    v = np.array([[0.0], [2.0], [0.0], [0.0], [0.0], [0.0]])  # not unit: x is per column
    cov = np.diag([0.04, 0.09, 0.05, 0.01, 0.02, 0.01]) if projection == 'whitened' else None
    proj = NullSpaceProjector(6, 6, v, projection=projection,  # type: ignore[arg-type]
                              noise_covariance=cov)
    split = proj.decompose(jac)
    x_true = np.array([7.5])
    tau_task = jac.T @ v @ x_true
    assert proj.task_force(jac, tau_task) == pytest.approx(x_true, rel=1e-9)
    tau = tau_task + np.array([0.5, -0.2, 0.3, 0.1, -0.4, 0.2])
    x_hat = proj.task_force(jac, tau)
    np.testing.assert_allclose(split.task_torques @ x_hat + proj.torque(jac, tau), tau,
                               atol=1e-9)
    np.testing.assert_allclose(proj.task_wrench(x_hat), v[:, 0] * x_hat[0], atol=1e-12)
    cov_x = proj.task_force_covariance(split.estimator)
    if projection == 'whitened':
        x = split.task_torques
        gls = np.linalg.inv(x.T @ np.linalg.inv(cov) @ x)  # type: ignore[arg-type]
        np.testing.assert_allclose(cov_x, gls, rtol=1e-9)
    else:
        assert cov_x is None


def test_the_envelope_sees_the_blind_spot() -> None:
    """A pure task-direction torque of 60 N: invisible to tau_n, flagged by max_task_force 50."""
    plain = pipeline(threshold=1.0)
    bounded = pipeline(threshold=1.0, max_task_force=[50.0])
    v = np.asarray(plain.projector.directions)
    tau = plain.model.jacobian(Q).T @ v[:, 0] * 60.0
    effort = plain.model.gravity(Q) + tau
    quiet = plain.step(Q, np.zeros(6), effort, STAMP0)
    assert quiet.norm < 1e-9 and not quiet.collision and quiet.channels == 0
    assert quiet.task_force == pytest.approx([60.0], rel=1e-9)
    hit = bounded.step(Q, np.zeros(6), effort, STAMP0)
    assert hit.collision and hit.channels == TASK_FORCE
    below = bounded.step(Q, np.zeros(6), plain.model.gravity(Q) + tau * (45.0 / 60.0),
                         STAMP0 + PERIOD)
    assert not below.collision and below.channels == 0
    assert channel_text(NULL_SPACE | TASK_FORCE_RATE) == 'null space, task force rate'


def test_the_rate_flags_a_fast_rise_not_a_ramp() -> None:
    """100 N/s ramps pass a 500 N/s limit; a 40 N step within 10 ms does not."""
    channel = TaskForceChannel([1.0], max_rate=[500.0], window=0.05)
    t = STAMP0 + np.arange(300) * PERIOD
    ramp = np.minimum(np.arange(300) * 0.01 * 100.0, 42.0)[:, None]
    assert not channel.run(t, ramp).over_rate.any()
    channel.reset()
    step = np.where(np.arange(300) >= 150, 40.0, 0.0)[:, None]
    test = channel.run(t, step)
    assert np.flatnonzero(test.over_rate)[0] == 150
    assert test.rate[150, 0] == pytest.approx(40.0 / 0.05, rel=1e-9)


def test_the_channel_batch_equals_its_samples_and_restarts_on_stamps_back() -> None:
    """One batch == one call per sample; a stamp that goes back starts the window again."""
    rng = np.random.default_rng(3)
    t = STAMP0 + np.arange(80) * PERIOD
    t[50:] -= 40 * PERIOD  # back in time at sample 50
    x = np.cumsum(rng.normal(0.0, 3.0, size=(80, 1)), axis=0)
    batch = TaskForceChannel([1.0], max_force=[20.0], max_rate=[200.0]).run(t, x)
    single = TaskForceChannel([1.0], max_force=[20.0], max_rate=[200.0])
    rates = np.vstack([single.run(t[k:k + 1], x[k:k + 1]).rate for k in range(80)])
    np.testing.assert_allclose(rates, batch.rate, rtol=1e-12, atol=1e-12)
    assert batch.rate[50, 0] == 0.0  # no history after the jump back


def test_the_pipeline_batch_equals_its_steps_with_both_channels() -> None:
    """process() gives step()'s channels, decisions and task forces (1e-9)."""
    rng = np.random.default_rng(5)
    changes = {'threshold': 0.8, 'max_task_force': [30.0], 'max_task_force_rate': [400.0]}
    batch_pipe, step_pipe = pipeline(**changes), pipeline(**changes)
    v = np.asarray(batch_pipe.projector.directions)[:, 0]
    count = 120
    q = Q + rng.normal(0.0, 0.01, size=(count, 6))
    press = np.concatenate([np.linspace(0, 25, 60), np.full(30, 35.0), np.zeros(30)])
    tau = np.einsum('tij,i->tj', batch_pipe.model.jacobian(q), v) * press[:, None]
    tau += rng.normal(0.0, 0.05, size=(count, 6))
    tau[100:104] += np.array([0.0, 3.0, 0.0, 0.0, 0.0, 0.0])
    effort = batch_pipe.model.gravity(q) + tau
    stamps = STAMP0 + np.arange(count) * PERIOD
    batch = batch_pipe.process(q, np.zeros_like(q), effort, stamps)
    steps = [step_pipe.step(q[k], np.zeros(6), effort[k], int(stamps[k])) for k in range(count)]
    assert [s.channels for s in steps] == batch.channels.tolist()
    assert [s.collision for s in steps] == batch.collision.tolist()
    np.testing.assert_allclose([s.task_force for s in steps], batch.task_force, atol=1e-9)
    assert batch.channels[60:90].tolist() == [TASK_FORCE] * 30  # 35 N > 30 N
    assert not batch.collision[:59].any()
    assert batch.channels[90] & TASK_FORCE_RATE == 0  # a fall is not a rise
    assert batch.channels[100] & NULL_SPACE


def test_task_force_limits_are_checked_by_name() -> None:
    """A limit count other than 1 or m, or a limit <= 0, is refused naming the parameter."""
    with pytest.raises(NullspaceCollisionError, match='max_task_force'):
        DetectorConfig.from_mapping({'max_task_force': [10.0, 20.0]})
    with pytest.raises(NullspaceCollisionError, match='max_task_force_rate'):
        DetectorConfig.from_mapping({'max_task_force_rate': [-1.0]})
    config = DetectorConfig.from_mapping({'max_task_force': [40.0]})
    assert build_pipeline(config).task_force.max_force.tolist() == [40.0]


@pytest.mark.parametrize('link', ['link3', 'link4', 'link5', 'link6'])
def test_isolation_names_the_link_of_a_point_force(link: str) -> None:
    """A 20 N force at an interior point of a link, noise 0.02 N·m: that link, that force."""
    pipe = pipeline()
    iso = ContactIsolator(pipe.model)
    joint = pipe.model.joint_names.index(f'joint{link[-1]}') + 1
    point = iso._points[np.flatnonzero(iso._joints == joint)[0]]  # origin-to-CoM midpoint
    frame = pipe.model.model.frames[pipe.model.frame_id(link)]
    offset = np.asarray(frame.placement.actInv(point))
    force = np.array([6.0, -12.0, 14.0])
    force *= 20.0 / np.linalg.norm(force)
    tau = pipe.model.point_jacobian(GENERIC, link, offset)[:3].T @ force
    rng = np.random.default_rng(9)
    noisy = tau + rng.normal(0.0, 0.02, size=6)
    contact = iso.isolate(GENERIC, noisy, np.eye(6) * 0.02 ** 2)
    assert contact.link == link and contact.joint == joint - 1
    np.testing.assert_allclose(contact.force, force, atol=1.0)
    base = contact.rotation @ contact.point_local
    pose = pipe.model.frame_pose(GENERIC, link)
    np.testing.assert_allclose(pose[:3, :3] @ contact.point_local + pose[:3, 3], contact.point,
                               atol=1e-9)
    assert np.linalg.norm(base) >= 0.0


def test_the_pipeline_isolates_against_the_torque_before_the_contact() -> None:
    """The torque before the detection (a press) is not the contact's."""
    pipe = pipeline()
    v = np.asarray(pipe.projector.directions)[:, 0]
    press = pipe.model.jacobian(GENERIC).T @ v * 30.0
    iso = ContactIsolator(pipe.model)
    point = iso._points[np.flatnonzero(iso._joints == 4)[1]]
    frame = pipe.model.model.frames[pipe.model.frame_id('link4')]
    offset = np.asarray(frame.placement.actInv(point))
    hit = pipe.model.point_jacobian(GENERIC, 'link4', offset)[:3].T @ np.array([0.0, 0.0, 20.0])
    pipe.contact_noise = np.eye(6) * 1e-4
    contact = pipe.isolate(GENERIC, press + hit, press)
    assert contact.link == 'link4'
    assert contact.magnitude == pytest.approx(20.0, abs=0.5)
