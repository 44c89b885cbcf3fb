# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.sim.contact: the gauge spring and prescribed forces."""

from __future__ import annotations

import numpy as np
import pytest

from nullspace_collision.sim import make_truth
from nullspace_collision.sim.contact import Contact, Gauge, Pulse, evaluate_contacts, pulse_window
from nullspace_collision.sim.motion import Trajectory


@pytest.fixture(scope='module')
def model():
    """Return the true model of the simulated arm."""
    return make_truth().model


def gauge(stiffness: float = 1e4, radius: float = 0.02) -> Gauge:
    return Gauge('g', np.array([0.1, 0.4, 0.2]), np.array([0.0, 1.0, 0.0]), stiffness, radius)


def test_gauge_force_is_stiffness_times_depth_inside_its_disc():
    """Seeded random points: f = k d a inside the tip radius, 0 outside or not pressed."""
    rng = np.random.default_rng(4)
    g = gauge()
    points = g.position + rng.uniform(-0.04, 0.04, (2000, 3))
    force = g.force(points)
    rel = points - g.position
    inside = (rel[:, 1] > 0.0) & (np.hypot(rel[:, 0], rel[:, 2]) <= g.radius)
    np.testing.assert_allclose(force[inside, 1], g.stiffness * rel[inside, 1])
    assert np.all(force[~inside] == 0.0)
    assert np.all(force[:, [0, 2]] == 0.0)
    assert inside.sum() > 100 and (~inside).sum() > 100


def test_gauge_on_an_oblique_axis_pushes_along_it():
    """With an oblique axis the force is k (a . (p - c)) a."""
    axis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    g = Gauge('g', np.zeros(3), axis, 2000.0, 0.05)
    point = 0.003 * axis + np.array([0.0, 0.0, 0.01])
    np.testing.assert_allclose(g.force(point), 2000.0 * 0.003 * axis)


def test_step_force_acts_from_start_for_its_duration():
    """A prescribed force is on exactly for start <= t < start + duration; None lasts."""
    t = np.arange(0, 100) / 10.0
    pulse = Contact('p', 'collision', 'link3', np.zeros(3), force=np.array([0.0, 0.0, 5.0]),
                    start=2.0, duration=0.5)
    on = pulse.forces(t, np.zeros((100, 3)))[:, 2] != 0.0
    assert np.array_equal(on, (t >= 2.0) & (t < 2.5))
    step = Contact('s', 'collision', 'link3', np.zeros(3), force=np.array([1.0, 0.0, 0.0]),
                   start=3.0)
    assert np.array_equal(step.forces(t, np.zeros((100, 3)))[:, 0] != 0.0, t >= 3.0)


def test_contact_torque_is_the_point_jacobian_transpose_times_force(model):
    """evaluate_contacts gives sum_c J_c^T f_c and the collision wrench about the first point."""
    rng = np.random.default_rng(9)
    q = np.array([1.5708, -0.3, -0.7, 0.0, 1.0, 1.5708]) + rng.normal(0.0, 0.05, (5, 6))
    traj = Trajectory(t=np.arange(5) * 0.01, q=q, dq=np.zeros_like(q), ddq=np.zeros_like(q),
                      command=np.ones(5, dtype=np.int64), segment=np.zeros(5, dtype=np.int64))
    f1, f2 = np.array([0.0, 10.0, 0.0]), np.array([3.0, 0.0, -4.0])
    p1, p2 = np.array([0.0, -0.04, -0.015]), np.array([0.04, 0.17, 0.0])
    contacts = (Contact('a', 'collision', 'link6', p1, force=f1),
                Contact('b', 'collision', 'link3', p2, force=f2),
                Contact('m', 'manipulation', 'link_eef', model.tcp_offset,
                        force=np.array([0.0, 7.0, 0.0])))
    out = evaluate_contacts(contacts, model, traj)
    for k in range(5):
        j1 = model.point_jacobian(q[k], 'link6', p1)
        j2 = model.point_jacobian(q[k], 'link3', p2)
        jt = model.jacobian(q[k])
        expected = j1[:3].T @ f1 + j2[:3].T @ f2 + jt[:3].T @ np.array([0.0, 7.0, 0.0])
        np.testing.assert_allclose(out.torque[k], expected, atol=1e-12)
        pa = model.frame_pose(q[k], 'link6', p1)[:3, 3]
        pb = model.frame_pose(q[k], 'link3', p2)[:3, 3]
        np.testing.assert_allclose(out.contact_point[k], pa)
        np.testing.assert_allclose(out.collision_wrench[k], np.concatenate(
            [f1 + f2, np.cross(pb - pa, f2)]), atol=1e-12)
    assert np.all(out.collision) and np.all(out.manipulation)
    assert list(out.contact_link) == ['link6'] * 5
    np.testing.assert_allclose(out.manipulation_wrench, np.tile([0, 7.0, 0, 0, 0, 0], (5, 1)))


def test_no_contact_gives_nan_point_and_empty_link(model):
    """Without any touching contact the point is NaN, the link '' and the wrenches zero."""
    q = np.tile([1.5708, -0.3, -0.7, 0.0, 1.0, 1.5708], (3, 1))
    traj = Trajectory(t=np.zeros(3), q=q, dq=np.zeros_like(q), ddq=np.zeros_like(q),
                      command=np.ones(3, dtype=np.int64), segment=np.zeros(3, dtype=np.int64))
    far = Contact('far', 'collision', 'link6', np.zeros(3), gauge=gauge())
    out = evaluate_contacts((far,), model, traj)
    assert not out.collision.any() and np.all(np.isnan(out.contact_point))
    assert list(out.contact_link) == [''] * 3 and not out.collision_wrench.any()
    assert not out.torque.any()


def test_pulse_window_rises_holds_and_falls_smoothly():
    """The envelope is 0 outside [0, T), 1 on the plateau, and continuous with ramps."""
    s = np.linspace(-0.5, 1.5, 20001)
    w = pulse_window(s, 1.0, 0.2)
    assert np.all(w[(s < 0.0) | (s >= 1.0)] == 0.0)
    np.testing.assert_allclose(w[(s >= 0.2) & (s <= 0.8)], 1.0)
    assert np.max(np.abs(np.diff(w))) < 1e-3
    assert pulse_window([0.1], 1.0, 0.2)[0] == pytest.approx(0.5)
    np.testing.assert_array_equal(pulse_window(s, 1.0, 0.0), ((s >= 0) & (s < 1)).astype(float))


def test_pulsed_contact_torque_is_each_pulse_at_its_own_point(model):
    """Two pulses at different points: torque = w J_p^T f with each pulse's own point."""
    rng = np.random.default_rng(3)
    t = np.arange(300) / 100.0
    q = np.array([0.0, -0.3, -0.9, 0.0, 1.0, 0.0]) + 0.1 * np.sin(t)[:, None]
    traj = Trajectory(t=t, q=q, dq=np.zeros_like(q), ddq=np.zeros_like(q),
                      command=np.ones(t.size, dtype=np.int64),
                      segment=np.zeros(t.size, dtype=np.int64))
    pulses = (Pulse(0.2, 0.8, 0.2, np.array([0.0, -0.1, 0.05]), rng.normal(size=3) * 20),
              Pulse(1.5, 1.0, 0.3, np.array([0.03, -0.2, -0.05]), rng.normal(size=3) * 20))
    contact = Contact('push', 'collision', 'link2', pulses[0].offset, pulses=pulses)
    out = evaluate_contacts([contact], model, traj)
    expected = np.zeros_like(q)
    for p in pulses:
        w = p.window(t)
        for k in np.flatnonzero(w):
            jac = model.point_jacobian(q[k], 'link2', p.offset)[:3]
            expected[k] += w[k] * jac.T @ p.force
            point = model.frame_pose(q[k], 'link2', p.offset)[:3, 3]
            np.testing.assert_allclose(out.points[k, 0], point, atol=1e-12)
    np.testing.assert_allclose(out.torque, expected, atol=1e-9)
    assert np.array_equal(out.collision, np.any(expected != 0.0, axis=1))
    assert 0.0 < np.abs(expected).max()
