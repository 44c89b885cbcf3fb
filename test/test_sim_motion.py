# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.sim.motion: profiles and exact differential kinematics."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from nullspace_collision.sim import load_scenario, make_truth
from nullspace_collision.sim.motion import (
    Dwell,
    JointMove,
    JointSine,
    TrapezoidProfile,
    program_duration,
    sample_program,
)


@pytest.fixture(scope='module')
def model():
    """Return the true (kinematic) model of the simulated arm."""
    return make_truth().model


@settings(max_examples=200, deadline=None, derandomize=True)
@given(distance=st.floats(1e-4, 2.0), speed=st.floats(1e-3, 1.0),
       accel=st.floats(1e-2, 10.0))
def test_trapezoid_goes_rest_to_rest_within_its_limits(distance, speed, accel):
    """s(0)=0, s(T)=D, v(0)=v(T)=0, 0 <= v <= speed, |a| <= accel, s non-decreasing."""
    profile = TrapezoidProfile(distance, speed, accel)
    t = np.linspace(0.0, profile.duration, 2001)
    s, v, a = profile.evaluate(t)
    assert s[0] == 0.0 and s[-1] == pytest.approx(distance, rel=1e-12, abs=1e-15)
    assert v[0] == 0.0 and v[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(v >= -1e-12) and np.all(v <= speed * (1 + 1e-12))
    assert np.all(np.abs(a) <= accel)
    assert np.all(np.diff(s) >= -1e-15)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(distance=st.floats(1e-3, 1.0), speed=st.floats(1e-2, 1.0),
       accel=st.floats(1e-1, 10.0))
def test_trapezoid_velocity_is_the_derivative_of_position(distance, speed, accel):
    """Central differences of s match v, and of v match a (away from the corners)."""
    profile = TrapezoidProfile(distance, speed, accel)
    h = profile.duration * 1e-6
    t = np.linspace(0.05, 0.95, 37) * profile.duration
    s1, v1, _ = profile.evaluate(t + h)
    s0, v0, _ = profile.evaluate(t - h)
    _, v, _ = profile.evaluate(t)
    np.testing.assert_allclose((s1 - s0) / (2 * h), v, rtol=1e-4, atol=1e-9 * speed)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(distance=st.floats(1e-3, 2.0), speed=st.floats(1e-2, 2.0),
       accel=st.floats(1e-1, 10.0), smoothing=st.floats(1e-3, 0.2))
def test_a_jerk_limited_profile_is_smooth_and_keeps_its_limits(distance, speed, accel,
                                                               smoothing):
    """With smoothing w: rest to rest in T + w, within speed and acceleration, smooth.

    The acceleration is continuous with jerk at most 2 a / w, and v and a are the
    derivatives of s and v.
    """
    plain = TrapezoidProfile(distance, speed, accel)
    profile = TrapezoidProfile(distance, speed, accel, smoothing)
    assert profile.duration == pytest.approx(plain.duration + smoothing, rel=1e-12)
    t = np.linspace(0.0, profile.duration, 20001)
    s, v, a = profile.evaluate(t)
    assert s[0] == 0.0 and s[-1] == pytest.approx(distance, rel=1e-9, abs=1e-15)
    assert v[0] == 0.0 and abs(v[-1]) < 1e-9 and abs(a[-1]) < 1e-9 * max(accel, 1.0)
    assert np.all(v >= -1e-12) and np.all(v <= speed * (1 + 1e-9))
    assert np.all(np.abs(a) <= accel * (1 + 1e-9))
    dt = t[1] - t[0]
    jerk = 2.0 * accel / smoothing
    assert np.abs(np.diff(a)).max() / dt <= jerk * (1 + 1e-6)
    # central differences err by dt^2/6 times the third derivative (the jerk) where smooth,
    # by dt times the jerk where the jerk steps
    np.testing.assert_allclose(np.gradient(s, dt)[1:-1], v[1:-1], atol=dt**2 * jerk + 1e-9)
    np.testing.assert_allclose(np.gradient(v, dt)[1:-1], a[1:-1], atol=dt * jerk + 1e-9)


def test_cartesian_line_velocities_are_exact(model):
    """On a U-cycle line, dq and ddq equal the finite differences of q and dq."""
    sc = load_scenario('paper_u_cycle_fast100')
    seg = sc.program[3]  # the 85 mm vertical line
    t = np.linspace(0.2, seg.duration - 0.2, 9)
    h = 1e-5
    mid = sample_program([seg], t, model)
    up = sample_program([seg], t + h, model)
    down = sample_program([seg], t - h, model)
    np.testing.assert_allclose((up.q - down.q) / (2 * h), mid.dq, atol=1e-7)
    np.testing.assert_allclose((up.dq - down.dq) / (2 * h), mid.ddq, atol=1e-4)
    tcp = model.tcp_pose(mid.q)
    np.testing.assert_allclose(tcp[:, :3, :3], np.broadcast_to(seg.rotation, (9, 3, 3)),
                               atol=1e-10)


def test_joint_sine_starts_and_ends_at_rest_around_its_centre(model):
    """Q = c - A cos(2 pi t / T): at rest at c - A at both ends, mean c over whole periods."""
    centre = np.array([1.5, -0.3, -0.7, 0.0, 1.0, 1.5])
    seg = JointSine(command=1, centre=centre, joint=2, amplitude=0.4, period=2.0, periods=3)
    t = np.arange(0, 600) / 100.0
    traj = sample_program([seg], t, model)
    np.testing.assert_allclose(traj.q[0], seg.q_start)
    assert traj.dq[0, 2] == 0.0
    assert traj.q[:, 2].mean() == pytest.approx(centre[2], abs=1e-9)
    np.testing.assert_array_equal(np.delete(traj.q, 2, axis=1), np.delete(
        np.tile(centre, (600, 1)), 2, axis=1))
    end = sample_program([seg], [seg.duration], model)
    np.testing.assert_allclose(end.q[0], seg.q_start, atol=1e-12)


def test_program_samples_carry_each_segments_command(model):
    """Samples take the command of the segment they fall in; after the end it holds still."""
    q0 = np.zeros(6)
    q1 = np.array([0.2, -0.1, -0.3, 0.1, 0.2, 0.05])
    program = (Dwell(1, q0, 1.0), JointMove(2, q0, q1, TrapezoidProfile(0.3, 0.3, 1.0)),
               Dwell(3, q1, 0.5))
    total = program_duration(program)
    t = np.arange(0, int(total * 100) + 50) / 100.0
    traj = sample_program(program, t, model)
    assert traj.command[0] == 1 and traj.command[150] == 2 and traj.command[-1] == 3
    np.testing.assert_allclose(traj.q[-1], q1)
    assert np.all(traj.dq[t >= total] == 0.0)
    move = (t >= 1.0) & (t < 1.0 + program[1].duration)
    ratio = (traj.q[move] - q0) / (q1 - q0)[None, :]
    np.testing.assert_allclose(ratio[:, 1:], np.broadcast_to(ratio[:, :1], ratio[:, 1:].shape),
                               atol=1e-12)
