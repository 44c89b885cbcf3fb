# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the baseline detectors: direct residual and generalized momentum observer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nullspace_collision.core.baselines import (
    MomentumObserver,
    ResidualThresholdDetector,
    calibrate_joint_thresholds,
)
from nullspace_collision.core.model import RobotModel
from nullspace_collision.exceptions import DimensionMismatch, InvalidValue

URDF = Path(__file__).resolve().parents[1] / 'config' / 'xarm6.urdf'


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf(URDF)


def ns(t):
    """Return times [s] as integer stamps [ns] from an arbitrary epoch."""
    return 1_700_000_000_000_000_000 + np.round(np.asarray(t) * 1e9).astype(np.int64)


def trajectory(rate_hz: float, seconds: float, seed: int):
    """Return (t, q, dq, ddq) of a smooth multi-sine joint motion."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / rate_hz)
    amp = rng.uniform(0.1, 0.4, 6)
    freq = rng.uniform(0.2, 0.6, 6)
    phase = rng.uniform(0, np.pi, 6)
    q0 = np.array([0.0, -0.5, -0.8, 0.0, 1.3, 0.0])
    w = 2 * np.pi * freq
    q = q0 + amp * np.sin(w * t[:, None] + phase)
    dq = amp * w * np.cos(w * t[:, None] + phase)
    ddq = -amp * w**2 * np.sin(w * t[:, None] + phase)
    return t, q, dq, ddq


def test_observer_tracks_a_step_of_external_torque(model):
    """The residual converges to a step of counteracting torque with the lag 1/K, while moving."""
    rate, gain = 1000.0, 50.0
    t, q, dq, ddq = trajectory(rate, 2.0, seed=1)
    tau_c = np.where(t[:, None] >= 1.0, np.array([0.0, 3.0, -2.0, 0.5, 1.0, 0.2]), 0.0)
    tau_motor = model.inverse_dynamics(q, dq, ddq) + tau_c
    tau_s = tau_motor - model.gravity(q)
    r, _ = MomentumObserver(model, gain).run(ns(t), q, dq, tau_s)
    before = np.abs(r[(t > 0.5) & (t < 1.0)]).max()
    assert before < 0.05, before
    settled = r[t > 1.0 + 8.0 / gain]
    np.testing.assert_allclose(settled, tau_c[t > 1.0 + 8.0 / gain], atol=0.05)
    # first-order lag: after one time constant about 63 % of the step
    k = int(np.searchsorted(t, 1.0 + 1.0 / gain))
    ratio = r[k, 1] / 3.0
    assert 0.55 < ratio < 0.72, ratio


def test_step_equals_run(model):
    """Per-sample stepping gives the same residuals as the batch run."""
    t, q, dq, ddq = trajectory(250.0, 0.4, seed=2)
    tau_s = model.inverse_dynamics(q, dq, ddq) - model.gravity(q) + 0.3
    batch, _ = MomentumObserver(model, [20.0, 30, 40, 50, 60, 70]).run(ns(t), q, dq, tau_s)
    live = MomentumObserver(model, [20.0, 30, 40, 50, 60, 70])
    steps = np.array([live.step(tk, qk, dqk, tk_tau)
                      for tk, qk, dqk, tk_tau in zip(ns(t), q, dq, tau_s, strict=True)])
    np.testing.assert_allclose(steps, batch, rtol=0, atol=1e-12)


def test_a_batch_continues_from_a_state(model):
    """Two batches chained through the returned state equal one batch over both."""
    t, q, dq, ddq = trajectory(100.0, 1.0, seed=4)
    tau_s = model.inverse_dynamics(q, dq, ddq) - model.gravity(q) + 0.5
    observer = MomentumObserver(model, 40.0)
    whole, _ = observer.run(ns(t), q, dq, tau_s)
    first, state = observer.run(ns(t[:37]), q[:37], dq[:37], tau_s[:37])
    second, _ = observer.run(ns(t[37:]), q[37:], dq[37:], tau_s[37:], state=state)
    np.testing.assert_allclose(np.concatenate([first, second]), whole, rtol=0, atol=1e-12)
    assert np.all(observer.residual == 0.0), 'run() must not change the observer'


def test_gaps_and_restarts_start_again_from_zero(model):
    """A stamp leap beyond max_gap, or a stamp that does not increase, restarts at r = 0."""
    t, q, dq, ddq = trajectory(100.0, 2.0, seed=5)
    tau_s = model.inverse_dynamics(q, dq, ddq) - model.gravity(q) + 1.0  # a standing 1 N·m
    stamps = ns(t)
    stamps[100:] += 5_000_000_000          # the input stops for 5 s
    stamps[150:] -= 20_000_000_000         # then the source restarts with older stamps
    observer = MomentumObserver(model, 50.0, max_gap=0.5)
    r, state = observer.run(stamps, q, dq, tau_s)
    assert state.restarts == 3
    np.testing.assert_array_equal(r[[0, 100, 150]], 0.0)
    assert np.all(np.abs(r[95:100] - 1.0) < 0.05)       # settled before the gap
    assert np.all(np.abs(r[101:104]) < 1.0)             # following again, not a jump
    np.testing.assert_allclose(r[140:150], 1.0, atol=0.05)
    # without max_gap the motion hidden in the gap would appear as a residual
    leaped, _ = MomentumObserver(model, 50.0).run(stamps[:150], q[:150], dq[:150],
                                                  tau_s[:150])
    assert np.abs(leaped[100] - 1.0).max() > 0.2, leaped[100]


def test_the_exact_lag_is_stable_at_any_gain(model):
    """K dt > 2 (unstable for the rectangle rule) still converges to the external torque."""
    t, q, dq, ddq = trajectory(100.0, 1.0, seed=6)
    tau_c = np.array([0.0, 3.0, -2.0, 0.5, 1.0, 0.2])
    tau_s = model.inverse_dynamics(q, dq, ddq) - model.gravity(q) + tau_c
    r, _ = MomentumObserver(model, 500.0).run(ns(t), q, dq, tau_s)
    np.testing.assert_allclose(r[10:], np.broadcast_to(tau_c, r[10:].shape), atol=0.05)


def test_terminal_force_indistinguishable_for_residual_methods(model):
    """A tool force and a terminal-link hit both trip the per-joint residual: no way to tell."""
    q = np.array([0.0, -0.5, -0.8, 0.0, 1.3, 0.0])
    f = np.array([0.0, 42.0, 0.0, 0.0, 0.0, 0.0])
    tool = model.jacobian(q).T @ f
    hit = model.point_jacobian(q, 'link6', (0.0, 0.0, -0.05)).T @ f
    detector = ResidualThresholdDetector(np.full(6, 1.0))
    assert detector.decide(tool) and detector.decide(hit)


def test_calibrated_thresholds_are_factor_times_max():
    """Thresholds are factor times the per-joint maximum of |r| over the run."""
    rng = np.random.default_rng(3)
    r = rng.normal(size=(500, 6))
    sigma = calibrate_joint_thresholds(r, 1.5)
    np.testing.assert_allclose(sigma, 1.5 * np.abs(r).max(axis=0))
    assert not ResidualThresholdDetector(sigma).decide(r).any()
    assert ResidualThresholdDetector(sigma).decide(r * 1.6).any()


def test_bad_inputs_are_refused(model):
    """Bad gains, thresholds, shapes and time stamps raise errors that name the field."""
    with pytest.raises(InvalidValue, match='gain'):
        MomentumObserver(model, -1.0)
    with pytest.raises(InvalidValue, match='thresholds'):
        ResidualThresholdDetector([1.0, 0.0])
    with pytest.raises(InvalidValue, match='factor'):
        calibrate_joint_thresholds(np.ones((3, 6)), 0.0)
    with pytest.raises(DimensionMismatch, match='residual'):
        ResidualThresholdDetector(np.ones(6)).decide(np.ones(5))
    z = np.zeros((3, 6))
    with pytest.raises(DimensionMismatch, match='stamps'):
        MomentumObserver(model, 10.0).run(np.array([0.0, 0.01, 0.02]), z, z, z)
    with pytest.raises(InvalidValue, match='max_gap'):
        MomentumObserver(model, 10.0, max_gap=0.0)
