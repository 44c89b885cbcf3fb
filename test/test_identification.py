# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.core.identification and the identify / calibrate commands.

The first part checks the maths on synthetic data made here from the URDF plus a known tool,
friction and torque constants. The second part runs the whole workflow on the simulator
(default noise and model mismatch), through bags and the CLI, and prints the figures the
acceptance criteria are about (run with ``-s`` to see them).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import shutil

import numpy as np
import pinocchio as pin
import pytest
from repo_files import MOCK_IDENTIFIED, NOMINAL, XARM6_URDF

from nullspace_collision import cli
from nullspace_collision.calibration import calibration_from_norms
from nullspace_collision.commands.calibrate import write_threshold
from nullspace_collision.commands.identify import load_prior
from nullspace_collision.compensation_file import (
    load_compensation,
)
from nullspace_collision.core.compensation import GravityBasis, sigmoid_friction
from nullspace_collision.core.identification import (
    active_motion,
    identify_friction,
    identify_gravity,
    identify_torque_constants,
    payload_torque,
    reversal_mask,
    smoothed_derivative,
)
from nullspace_collision.core.model import RobotModel
from nullspace_collision.exceptions import ConfigError, InvalidValue
from nullspace_collision.payload_file import PayloadSegment, save_payloads

K_TRUE = np.array([10.4, 9.7, 6.72, 6.144, 6.592, 3.8])
K_NOMINAL = np.array([10.0, 10.0, 6.4, 6.4, 6.4, 4.0])
S_TRUE = np.array([0.404, 0.454, 0.476, 0.358, 0.303, 0.368])
ALPHA_TRUE = np.array([100.0, 100.0, 120.0, 150.0, 150.0, 150.0])
B_TRUE = np.array([0.8, 0.8, 0.5, 0.3, 0.3, 0.2])
HOME = np.array([0.0, -0.3, -0.8, 0.0, 1.0, 0.0])
RATE = 100.0


# -- synthetic data ----------------------------------------------------------------------------
@pytest.fixture(scope='module')
def model() -> RobotModel:
    return RobotModel.from_urdf(XARM6_URDF)


@pytest.fixture(scope='module')
def truth(model: RobotModel) -> RobotModel:
    """The URDF with a 0.42 kg tool on the flange and a heavier, shifted link 3."""
    pm = pin.Model(model.model)
    flange = pm.frames[pm.getFrameId('link_eef')]
    pm.inertias[6] = pm.inertias[6] + flange.placement.act(
        pin.Inertia(0.42, np.array([0.004, -0.006, 0.038]), np.eye(3) * 1e-4))
    link3 = pm.inertias[3]
    pm.inertias[3] = pin.Inertia(link3.mass * 1.08,
                                 link3.lever + np.array([0.003, 0.008, -0.002]), link3.inertia)
    return RobotModel(pm, 'link_eef', source='synthetic truth')


def sines(joints: range, amplitude: float = 0.5, period: float = 4.0,
          periods: int = 2) -> tuple[np.ndarray, ...]:
    """Each joint in turn oscillates about HOME: q, dq, ddq, t."""
    parts = []
    w = 2 * np.pi / period
    tt = np.arange(0.0, periods * period, 1 / RATE)
    for j in joints:
        q = np.tile(HOME, (tt.size, 1))
        dq, ddq = np.zeros_like(q), np.zeros_like(q)
        q[:, j] += amplitude * (1 - np.cos(w * tt))
        dq[:, j] = amplitude * w * np.sin(w * tt)
        ddq[:, j] = amplitude * w * w * np.cos(w * tt)
        parts.append((q, dq, ddq))
    q, dq, ddq = (np.concatenate([p[k] for p in parts]) for k in range(3))
    return q, dq, ddq, np.arange(q.shape[0]) / RATE


def currents(truth: RobotModel, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray,
             noise: float = 0.0, seed: int = 0) -> np.ndarray:
    tau = truth.inverse_dynamics(q, dq, ddq) + sigmoid_friction(dq, K_TRUE, S_TRUE, ALPHA_TRUE,
                                                                B_TRUE)
    return tau / K_TRUE + noise * np.random.default_rng(seed).standard_normal(q.shape)


def slow_motion(seconds: float = 120.0, seed: int = 3) -> tuple[np.ndarray, ...]:
    """Every joint follows a sum of three slow sines: q, dq, ddq, t."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1 / RATE)
    centre = np.array([0.0, 0.0, -1.2, 0.0, 1.2, 0.0])
    amp = np.array([0.5, 0.8, 0.8, 1.5, 1.2, 1.5]) / 3
    q, dq, ddq = (np.tile(centre, (t.size, 1)) * (k == 0) for k in range(3))
    for _ in range(3):
        f = rng.uniform(0.01, 0.04, 6) * 2 * np.pi
        ph = rng.uniform(0, 2 * np.pi, 6)
        arg = f * t[:, None] + ph
        q = q + amp * np.sin(arg)
        dq = dq + amp * f * np.cos(arg)
        ddq = ddq - amp * f * f * np.sin(arg)
    return q, dq, ddq, t


# -- signals -----------------------------------------------------------------------------------
def test_smoothed_derivative_is_exact_for_a_parabola() -> None:
    """The local line fit differentiates a quadratic exactly away from the ends."""
    t = np.arange(0, 2, 0.01)
    x = 3 * t ** 2 - t
    d = smoothed_derivative(t, x, window=0.1)
    np.testing.assert_allclose(d[10:-10], 6 * t[10:-10] - 1, atol=1e-9)


def test_active_motion_keeps_reversals_and_drops_standstill() -> None:
    """Reversals inside an oscillation count as motion; the rest before and after does not."""
    t = np.arange(0, 12, 0.01)
    dq = np.zeros((t.size, 1))
    moving = (t >= 2) & (t < 10)
    dq[moving, 0] = 0.4 * np.sin(2 * np.pi * (t[moving] - 2) / 4)
    active = active_motion(t, dq, 0.1, 1.0)[:, 0]
    assert active[(t > 3.9) & (t < 4.1)].all()  # a reversal at t = 4 s
    assert not active[t < 1.9].any() and not active[t > 10.1].any()


def test_reversal_mask_clears_a_margin_around_slow_samples() -> None:
    """Samples within the margin of a speed below the threshold are excluded, others kept."""
    t = np.arange(0, 4, 0.01)
    dq = np.cos(2 * np.pi * t / 4)[:, None] * 0.3  # slow at t = 1 s and 3 s
    keep = reversal_mask(t, dq, 0.05, 0.1)[:, 0]
    slow_t = t[np.abs(dq[:, 0]) < 0.05]
    dist = np.min(np.abs(t[:, None] - slow_t[None, :]), axis=1)
    np.testing.assert_array_equal(keep, dist > 0.1)


# -- friction ----------------------------------------------------------------------------------
def test_friction_recovered_exactly_from_noise_free_sinusoids(
        model: RobotModel, truth: RobotModel) -> None:
    """Without noise the per-posture offset fit returns the true S, alpha and viscosity."""
    q, dq, ddq, t = sines(range(6))
    fit = identify_friction(model, t, q, dq, currents(truth, q, dq, ddq),
                            torque_constants=K_TRUE)
    np.testing.assert_allclose(fit.s, S_TRUE, rtol=1e-6)
    np.testing.assert_allclose(fit.alpha, ALPHA_TRUE, rtol=1e-4)
    np.testing.assert_allclose(fit.viscous_current * K_TRUE, B_TRUE, rtol=1e-5)
    np.testing.assert_allclose([j.alpha_logit for j in fit.joints], ALPHA_TRUE, rtol=1e-3)


def test_friction_with_noise_is_within_a_few_standard_errors(
        model: RobotModel, truth: RobotModel) -> None:
    """With current and velocity noise, S is within 4 standard errors and 3 % of the truth."""
    q, dq, ddq, t = sines(range(6))
    rng = np.random.default_rng(4)
    fit = identify_friction(model, t, q, dq + rng.normal(0, 2e-3, dq.shape),
                            currents(truth, q, dq, ddq, noise=0.03, seed=5),
                            torque_constants=K_NOMINAL)
    err = fit.s - S_TRUE
    std = np.array([j.s_std for j in fit.joints])
    print('friction S error [%]:', np.round(100 * err / S_TRUE, 2))
    assert np.all(np.abs(err) < 4 * std)
    assert np.all(np.abs(err) / S_TRUE < 0.03)


def test_posture_offset_beats_the_mean_current_where_gravity_changes(
        model: RobotModel, truth: RobotModel) -> None:
    """On joint 2 (gravity varies along the sinusoid) the paper's mean offset fits far worse."""
    q, dq, ddq, t = sines(range(1, 2))
    i = currents(truth, q, dq, ddq, noise=0.01, seed=6)
    per_posture = identify_friction(model, t, q, dq, i, joints=['joint2'], offset='model')
    mean = identify_friction(model, t, q, dq, i, joints=['joint2'], offset='mean')
    rms_model = per_posture.joints[0].regression.rms
    rms_mean = mean.joints[0].regression.rms
    print(f'joint2 residual: per-posture offset {rms_model:.4f} A, mean offset {rms_mean:.4f} A')
    assert rms_mean > 3 * rms_model


def test_friction_refuses_a_joint_that_never_moves(model: RobotModel, truth: RobotModel) -> None:
    """Data where joint 4 stands still is refused, naming joint 4 and the missing sinusoid."""
    q, dq, ddq, t = sines([0, 1, 2, 4, 5])
    with pytest.raises(InvalidValue, match=r'joint4.*sinusoid|sinusoid.*joint4'):
        identify_friction(model, t, q, dq, currents(truth, q, dq, ddq))


def test_friction_refuses_motion_that_never_reaches_the_plateau(
        model: RobotModel, truth: RobotModel) -> None:
    """A sinusoid too slow to saturate the sigmoid is refused with the speed it needs."""
    q, dq, ddq, t = sines(range(0, 1), amplitude=0.01, period=8.0)
    with pytest.raises(InvalidValue, match='plateau'):
        identify_friction(model, t, q, dq, currents(truth, q, dq, ddq), joints=['joint1'],
                          min_speed=0.001)


# -- torque constants --------------------------------------------------------------------------
def test_payload_torque_is_the_gravity_change_of_a_loaded_model(
        model: RobotModel) -> None:
    """J_c^T m g equals g(q) of the model with a point mass minus g(q) without, anywhere."""
    pm = pin.Model(model.model)
    flange = pm.frames[pm.getFrameId('link_eef')]
    com = np.array([0.05, -0.02, 0.06])
    pm.inertias[6] = pm.inertias[6] + flange.placement.act(pin.Inertia(1.7, com, np.zeros((3, 3))))
    loaded = RobotModel(pm, 'link_eef')
    q = np.random.default_rng(2).uniform(-2, 2, (25, 6))
    np.testing.assert_allclose(payload_torque(model, q, 1.7, com),
                               loaded.gravity(q) - model.gravity(q), atol=1e-10)


def static_payloads(truth: RobotModel, payloads: list[tuple[float, tuple[float, ...]]],
                    count: int = 8, seconds: float = 2.0,
                    seed: int = 3) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    poses = rng.uniform(-1.5, 1.5, (count, 6))
    rows = int(seconds * RATE)
    q = np.repeat(np.repeat(poses, len(payloads), axis=0), rows, axis=0)
    mass = np.tile(np.repeat([m for m, _ in payloads], rows), count)
    com = np.tile(np.repeat([c for _, c in payloads], rows, axis=0), (count, 1))
    t = np.arange(q.shape[0]) / RATE
    i = (truth.gravity(q) + payload_torque(truth, q, mass, com)) / K_TRUE
    i += 0.03 * rng.standard_normal(i.shape)
    return t, q, np.zeros_like(q), i, mass, com


def test_torque_constants_recovered_and_joint1_kept(model: RobotModel, truth: RobotModel) -> None:
    """Joints 2-6 within 0.5 %; joint 1 (vertical axis) keeps the prior, with a note."""
    t, q, dq, i, mass, com = static_payloads(
        truth, [(0.0, (0, 0, 0)), (1.0, (0.06, 0, 0.05)), (2.0, (0, 0.06, 0.05))])
    fit = identify_torque_constants(model, t, q, dq, i, mass, com, prior=K_NOMINAL)
    err = fit.torque_constants / K_TRUE - 1
    print('torque constant error [%]:', np.round(100 * err, 3))
    assert not fit.identified[0] and fit.identified[1:].all()
    assert fit.torque_constants[0] == K_NOMINAL[0]
    assert np.all(np.abs(err[1:]) < 0.005)
    assert any('joint1' in note and 'vertical' in note for note in fit.notes)


def test_torque_constants_refuse_postures_with_a_single_payload(
        model: RobotModel, truth: RobotModel) -> None:
    """If no posture is held with two payloads, the data is refused saying so."""
    t, q, dq, i, mass, com = static_payloads(truth, [(1.0, (0.05, 0, 0.05))])
    with pytest.raises(InvalidValue, match='two different payloads'):
        identify_torque_constants(model, t, q, dq, i, mass, com, prior=K_NOMINAL)


def test_torque_constants_refuse_joint1_without_prior(
        model: RobotModel, truth: RobotModel) -> None:
    """Without a prior, joint 1 (never loaded by a payload) makes the step fail, named."""
    t, q, dq, i, mass, com = static_payloads(truth, [(0.0, (0, 0, 0)), (2.0, (0.05, 0, 0.05))])
    with pytest.raises(InvalidValue, match='joint1'):
        identify_torque_constants(model, t, q, dq, i, mass, com)


def test_torque_constants_refuse_a_payload_on_the_joint6_axis(
        model: RobotModel, truth: RobotModel) -> None:
    """A payload centred on the flange axis cannot load joint 6: refused, naming joint 6."""
    t, q, dq, i, mass, com = static_payloads(truth, [(0.0, (0, 0, 0)), (2.0, (0, 0, 0.05))])
    with pytest.raises(InvalidValue, match='joint6'):
        identify_torque_constants(model, t, q, dq, i, mass, com, prior=K_NOMINAL)


# -- gravity -----------------------------------------------------------------------------------
def test_gravity_base_parameters_recovered_from_slow_motion(
        model: RobotModel, truth: RobotModel) -> None:
    """From noisy slow motion, held-out gravity is predicted to 0.05 N·m RMS (URDF: ~1 N·m)."""
    from nullspace_collision.core.compensation import FrictionParameters

    q, dq, ddq, t = slow_motion()
    i = currents(truth, q, dq, ddq, noise=0.03, seed=8)
    rng = np.random.default_rng(9)
    friction = FrictionParameters.create(6, S_TRUE, ALPHA_TRUE, B_TRUE)
    fit = identify_gravity(model, t, q + rng.normal(0, 2e-5, q.shape),
                           dq + rng.normal(0, 2e-3, dq.shape), i, K_TRUE, friction)
    theta_true = fit.basis.base_parameters(truth.dynamic_parameters())
    held_out = rng.uniform(np.maximum(model.lower, -2), np.minimum(model.upper, 2), (300, 6))
    err = fit.model(model).gravity(held_out) - truth.gravity(held_out)
    rms, urdf = np.sqrt(np.mean(err ** 2)), np.sqrt(np.mean((model.gravity(held_out)
                                                              - truth.gravity(held_out)) ** 2))
    print(f'gravity held-out RMS {rms:.4f} N·m (URDF {urdf:.3f}), '
          f'cond {fit.regression.condition_number:.1f}')
    assert fit.basis.size == 10
    assert np.all(np.abs(fit.parameters - theta_true) < 6 * fit.regression.std_error + 2e-3)
    assert rms < 0.05 < urdf
    assert fit.regression.condition_number < 100


def test_gravity_refuses_data_where_the_wrist_never_moves(
        model: RobotModel, truth: RobotModel) -> None:
    """With joint 5 fixed the wrist parameters merge: refused, naming joint 5."""
    q, dq, ddq, t = slow_motion(60.0)
    q[:, 4], dq[:, 4], ddq[:, 4] = 1.2, 0.0, 0.0
    i = currents(truth, q, dq, ddq, noise=0.03, seed=10)
    with pytest.raises(InvalidValue, match='joint5'):
        identify_gravity(model, t, q, dq, i, K_TRUE, None)


def test_gravity_refuses_too_little_motion(model: RobotModel, truth: RobotModel) -> None:
    """A recording where nothing moves fast enough is refused, saying what is needed."""
    q, dq, ddq, t = slow_motion(30.0)
    i = currents(truth, q, dq * 0.01, ddq)
    with pytest.raises(InvalidValue, match='slow motion'):
        identify_gravity(model, t, q, dq * 0.01, i, K_TRUE, None, reversal_speed=0.05)


# -- what the fits report ----------------------------------------------------------------------
def test_fit_statistics_are_json_ready_and_carry_the_fits_figures(
        model: RobotModel, truth: RobotModel) -> None:
    """Each fit's to_dict survives JSON and holds its own standard errors and fit quality."""
    from nullspace_collision.core.compensation import FrictionParameters

    q, dq, ddq, t = sines(range(6))
    fric = identify_friction(model, t, q, dq, currents(truth, q, dq, ddq, noise=0.01, seed=2),
                             torque_constants=K_TRUE, offset='mean')
    tq, qq, dqq, iq, mass, com = static_payloads(
        truth, [(0.0, (0, 0, 0)), (1.0, (0.06, 0, 0.05)), (2.0, (0, 0.06, 0.05))])
    k_fit = identify_torque_constants(model, tq, qq, dqq, iq, mass, com, prior=K_NOMINAL)
    q, dq, ddq, t = slow_motion(60.0)
    g_fit = identify_gravity(model, t, q, dq, currents(truth, q, dq, ddq, noise=0.03, seed=4),
                             K_TRUE, FrictionParameters.create(6, S_TRUE, ALPHA_TRUE, B_TRUE))
    data = {key: json.loads(json.dumps(fit.to_dict()))
            for key, fit in (('friction', fric), ('k', k_fit), ('gravity', g_fit))}
    assert data['friction']['offset'] == 'mean'
    assert data['friction']['alpha_std'] == [j.alpha_std for j in fric.joints]
    assert data['friction']['rms_A'] == [j.regression.rms for j in fric.joints]
    assert data['k']['std'][0] is None and data['k']['condition_number'][0] is None
    assert data['k']['std'][1:] == k_fit.std_error[1:].tolist()
    assert data['k']['postures'] == k_fit.postures > 0
    assert data['gravity']['std'] == g_fit.regression.std_error.tolist()
    assert data['gravity']['samples'] == g_fit.regression.samples
    assert data['gravity']['excluded_near_reversal'] == g_fit.excluded
    reg = json.loads(json.dumps(g_fit.regression.to_dict()))
    assert reg['names'] == list(g_fit.regression.names)
    assert reg['value'] == g_fit.parameters.tolist() and reg['unit'] == 'kg·m'


# -- calibration maths -------------------------------------------------------------------------
def test_calibration_rules_on_known_norms() -> None:
    """Paper rule is factor x max with nothing above; the quantile rule counts what exceeds."""
    t = np.arange(1000) * 0.01
    norms = np.linspace(0.0, 1.0, 1000)
    norms[500:503] = 5.0  # a three-sample outlier
    cal = calibration_from_norms(t, norms, factor=1.2, quantile=0.99)
    assert cal.paper_threshold == pytest.approx(6.0)
    assert cal.above_paper == 0
    assert cal.quantile_threshold == pytest.approx(1.2 * np.quantile(norms, 0.99))
    assert cal.above_quantile == 3 and cal.longest_run_quantile == 3
    flat = calibration_from_norms(t, np.ones(1000), factor=1.2, quantile=0.99)
    assert flat.above_quantile == 0 and flat.longest_run_quantile == 0
    with pytest.raises(InvalidValue, match='factor'):
        calibration_from_norms(t, norms, factor=0.9)


def test_write_threshold_keeps_comments_and_other_keys(tmp_path: Path) -> None:
    """The threshold line is replaced in place; comments and other parameters stay."""
    file = tmp_path / 'detector.yaml'
    file.write_text('# my detector\ndetector:\n  ros__parameters:\n    threshold: 7.2  # paper\n'
                    '    debounce_samples: 3\n')
    written = write_threshold(file, 1.23456)
    text = file.read_text()
    assert written == pytest.approx(1.235)
    assert 'threshold: 1.235  # paper' in text and '# my detector' in text
    assert 'debounce_samples: 3' in text


def test_write_threshold_adds_the_key_or_creates_the_file(tmp_path: Path) -> None:
    """Without a threshold line the key is added under ros__parameters; no file: created."""
    file = tmp_path / 'detector.yaml'
    file.write_text('/**:\n  ros__parameters:\n    debounce_samples: 2\n')
    write_threshold(file, 2.0)
    assert '    threshold: 2\n' in file.read_text()
    new = tmp_path / 'new.yaml'
    write_threshold(new, 3.5)
    from nullspace_collision.config import load_detector_config

    assert load_detector_config(new).threshold == 3.5


# -- the simulator, bags and the CLI -----------------------------------------------------------
SEEDS = {'ident_friction': 11, 'ident_torque_constants': 12, 'ident_gravity': 13,
         'ident_dynamics': 14}


def write_bag(run, path: Path, ground_truth: bool = False) -> Path:  # type: ignore[no-untyped-def]
    """Record a simulator run as the mock would publish it (joint states, ground truth)."""
    from nullspace_collision.bag.writer import BagWriter

    with BagWriter(path) as bag:
        bag.write_joint_states('/joint_states', run.stamp_ns, run.joint_names, run.q, run.dq,
                               run.effort)
        if ground_truth:
            topic = '/mock_xarm/ground_truth/collision'
            bag.add_topic(topic, 'std_msgs/msg/Bool')
            changes = np.flatnonzero(np.diff(run.collision.astype(np.int8))) + 1
            for k in np.concatenate([[0], changes]):
                bag.write(topic, int(run.stamp_ns[k]), {'data': bool(run.collision[k])})
    return path


def payload_sidecar(run, path: Path) -> Path:  # type: ignore[no-untyped-def]
    """Write the payload sidecar from the simulator's ground truth (what hung when)."""
    t = (run.stamp_ns - run.stamp_ns[0]) * 1e-9
    key = np.column_stack([run.payload_mass, run.payload_com])
    segments, start = [], 0
    for k in range(1, len(t) + 1):
        if k == len(t) or np.any(key[k] != key[start]):
            segments.append(PayloadSegment(float(t[start]), float(t[k - 1]), float(key[start, 0]),
                                           tuple(float(c) for c in key[start, 1:])))
            start = k
    return save_payloads(path, segments, description='from the simulator ground truth')


def identify_args(bags: dict[str, Path], out: Path) -> list[str]:
    return ['identify', '--friction', str(bags['ident_friction']),
            '--torque-constants', str(bags['ident_torque_constants']),
            '--payloads', str(bags['payloads']), '--gravity', str(bags['ident_gravity']),
            '--dynamics', str(bags['ident_dynamics']), '-o', str(out)]


@pytest.fixture(scope='module')
def simulated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """Simulated identification bags, the CLI's output file, and the simulator's truth."""
    from nullspace_collision.sim import Simulator

    root = tmp_path_factory.mktemp('ident')
    bags: dict[str, Path] = {}
    truth = None
    for name, seed in SEEDS.items():
        sim = Simulator(name, seed=seed)
        run = sim.run()
        truth = sim.truth
        bags[name] = write_bag(run, root / name)
        if name == 'ident_torque_constants':
            bags['payloads'] = payload_sidecar(run, root / 'payloads.yaml')
    out = root / 'xarm6_mock.yaml'
    assert cli.main(identify_args(bags, out)) == 0
    return {'bags': bags, 'out': out, 'truth': truth, 'root': root}


def test_cli_identification_meets_the_accuracy_targets(
        simulated: dict[str, object], model: RobotModel) -> None:
    """On simulated bags: K within 2 % (joints 2-6), S within 5 %, gravity < 0.2 N·m RMS."""
    truth = simulated['truth']
    params = load_compensation(simulated['out'])  # type: ignore[arg-type]
    k_err = params.torque_constants / truth.torque_constants - 1  # type: ignore[attr-defined]
    s_err = params.friction.s / truth.friction_s - 1  # type: ignore[union-attr, attr-defined]
    rng = np.random.default_rng(2026)
    centre = np.array([1.5708, -0.3, -0.9, 0.0, 1.0, 1.5708])
    spread = np.array([1.2, 0.7, 0.7, 1.5, 0.9, 1.5])
    held_out = centre + rng.uniform(-1, 1, (400, 6)) * spread
    err = params.gravity_model(model).gravity(held_out) - truth.model.gravity(held_out)  # type: ignore[attr-defined]
    rms = float(np.sqrt(np.mean(err ** 2)))
    urdf_rms = float(np.sqrt(np.mean((model.gravity(held_out)
                                      - truth.model.gravity(held_out)) ** 2)))  # type: ignore[attr-defined]
    print('\nacceptance, identification on simulated bags (default noise and mismatch):')
    print('  torque constant error [%]:', np.round(100 * k_err, 3),
          '(joint1 kept at the nominal value: vertical axis)')
    print('  friction S error [%]:      ', np.round(100 * s_err, 3))
    print(f'  gravity held-out RMS: {rms:.4f} N·m (URDF gravity: {urdf_rms:.3f} N·m)')
    assert not params.torque_constants_identified[0]
    assert np.all(np.abs(k_err[1:]) < 0.02)
    assert np.all(np.abs(s_err) < 0.05)
    assert rms < 0.2


@pytest.fixture(scope='module')
def u_cycles(simulated: dict[str, object]) -> dict[str, object]:
    """The paper's U cycle and the same motion without contact, as bags with ground truth."""
    from nullspace_collision.sim import Simulator

    root = simulated['root']
    u_run = Simulator('paper_u_cycle', seed=21).run()
    free_run = Simulator('free_motion', seed=22).run()
    return {'u': u_run, 'free': free_run,
            'u_bag': write_bag(u_run, root / 'paper_u_cycle', ground_truth=True),  # type: ignore[operator]
            'free_bag': write_bag(free_run, root / 'free_motion')}  # type: ignore[operator]


def _pipeline(params: Path | None):  # type: ignore[no-untyped-def]
    from nullspace_collision.compensation_file import identified_overrides
    from nullspace_collision.config import build_pipeline, load_detector_config

    cfg = load_detector_config(NOMINAL)
    if params is not None:
        cfg = cfg.with_changes(identified_overrides(params))
    return build_pipeline(cfg)


def test_identified_parameters_cut_the_collision_free_null_space_torque(
        simulated: dict[str, object], u_cycles: dict[str, object]) -> None:
    """On paper_u_cycle, collision-free max ||tau_n|| identified <= 1/3 of nominal."""
    run = u_cycles['u']
    free = ~run.collision  # type: ignore[attr-defined]
    figures = {}
    for label, params in (('nominal', None), ('identified', simulated['out'])):
        norms = _pipeline(params).torques(run.q, run.dq, run.effort).norm  # type: ignore[arg-type, attr-defined]
        figures[label] = float(norms[free].max())
    ratio = figures['identified'] / figures['nominal']
    print(f'\nacceptance, paper_u_cycle collision-free max ||tau_n||: nominal '
          f'{figures["nominal"]:.3f} N·m, identified {figures["identified"]:.3f} N·m '
          f'(ratio {ratio:.3f})')
    assert ratio <= 1 / 3


def test_calibrated_threshold_detects_the_collision_but_not_the_manipulation(
        simulated: dict[str, object], u_cycles: dict[str, object], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Calibrated on the contact-free run, the threshold flags 45.5 N on link 6, never 42 N."""
    params_file = tmp_path / 'detector.yaml'
    shutil.copy(NOMINAL, params_file)
    text = params_file.read_text().replace('robot_description_file: xarm6.urdf',
                                           f'robot_description_file: {XARM6_URDF}')
    params_file.write_text(text)
    code = cli.main(['calibrate', str(u_cycles['free_bag']), '--params', str(simulated['out']),
                     '--write', str(params_file)])
    output = capsys.readouterr().out
    assert code == 0
    from nullspace_collision.config import build_pipeline, load_detector_config

    cfg = load_detector_config(params_file)
    assert cfg.gravity_compensation == 'identified'
    threshold = cfg.threshold
    run = u_cycles['u']
    pipe = build_pipeline(cfg)
    result = pipe.process(run.q, run.dq, run.effort)  # type: ignore[attr-defined]
    peak = run.contact_peak()  # type: ignore[attr-defined]
    collision_max = float(result.norm[run.collision].max())  # type: ignore[attr-defined]
    manipulation_max = float(result.norm[run.manipulation].max())  # type: ignore[attr-defined]
    print('\n' + output.strip())
    print(f'acceptance, paper_u_cycle with threshold {threshold:.3f} N·m: collision '
          f'({peak["link6_on_gauge"]:.1f} N) max ||tau_n|| {collision_max:.3f} N·m, '
          f'manipulation ({peak["tcp_on_gauge"]:.1f} N) max {manipulation_max:.3f} N·m')
    assert 'paper rule' in output and 'quantile rule' in output
    assert result.collision[run.collision].any()  # type: ignore[attr-defined]
    assert not result.collision[run.manipulation & ~run.collision].any()  # type: ignore[attr-defined]
    assert manipulation_max < threshold < collision_max


def test_calibrate_leaves_out_ground_truth_collisions(
        simulated: dict[str, object], u_cycles: dict[str, object],
        capsys: pytest.CaptureFixture[str]) -> None:
    """On the U-cycle bag the ground-truth collision samples are not part of the statistic."""
    code = cli.main(['calibrate', str(u_cycles['u_bag']), '--params', str(simulated['out']),
                     '--config', str(NOMINAL), '--json'])
    import json

    data = json.loads(capsys.readouterr().out)
    assert code == 0
    assert data['excluded'] == int(np.count_nonzero(u_cycles['u'].collision))  # type: ignore[attr-defined]
    assert data['above_paper'] == 0 and data['quantile_threshold'] <= data['paper_threshold']


def test_cli_identify_steps_alone_fill_the_rest_from_the_prior(
        simulated: dict[str, object], tmp_path: Path, model: RobotModel) -> None:
    """Friction alone keeps nominal K and URDF gravity; gravity on nominal K is worse.

    This is the paper's order (gravity before torque constants) without a second pass: the
    gravity rows are scaled by the wrong K, so the held-out error is larger than with the
    order friction, torque constants, gravity.
    """
    out = tmp_path / 'friction_only.yaml'
    bags = simulated['bags']
    assert cli.main(['identify', '--friction', str(bags['ident_friction']), '-o', str(out)]) == 0  # type: ignore[index]
    params = load_compensation(out)
    np.testing.assert_array_equal(params.torque_constants, K_NOMINAL)
    assert params.friction is not None and params.gravity_basis is None
    again = tmp_path / 'gravity_after.yaml'
    assert cli.main(['identify', '--gravity', str(bags['ident_gravity']), '--prior', str(out),  # type: ignore[index]
                     '-o', str(again)]) == 0
    both = load_compensation(again)
    np.testing.assert_array_equal(both.friction.s, params.friction.s)  # type: ignore[union-attr]
    assert both.gravity_basis is not None
    truth = simulated['truth'].model  # type: ignore[attr-defined]
    held_out = np.random.default_rng(5).uniform(-1, 1, (300, 6)) * 0.7 + np.array(
        [1.5708, -0.3, -0.9, 0.0, 1.0, 1.5708])
    full = load_compensation(simulated['out'])  # type: ignore[arg-type]
    rms = {label: float(np.sqrt(np.mean((p.gravity_model(model).gravity(held_out)
                                         - truth.gravity(held_out)) ** 2)))
           for label, p in (('nominal K', both), ('identified K', full))}
    print(f'\ngravity held-out RMS: identified on nominal K {rms["nominal K"]:.4f} N·m, '
          f'after the torque-constant step {rms["identified K"]:.4f} N·m')
    assert rms['identified K'] < 0.5 * rms['nominal K']


def test_cli_identify_refuses_torque_constants_without_payloads(
        simulated: dict[str, object], capsys: pytest.CaptureFixture[str]) -> None:
    """--torque-constants without --payloads ends with one readable line and exit code 2."""
    bags = simulated['bags']
    code = cli.main(['identify', '--torque-constants', str(bags['ident_torque_constants'])])  # type: ignore[index]
    err = capsys.readouterr().err
    assert code == 2 and '--payloads' in err and 'Traceback' not in err


def test_cli_identify_refuses_a_friction_bag_without_motion(
        simulated: dict[str, object], capsys: pytest.CaptureFixture[str]) -> None:
    """The torque-constant bag given as friction data is refused saying which joints to move."""
    bags = simulated['bags']
    code = cli.main(['identify', '--friction', str(bags['ident_torque_constants'])])  # type: ignore[index]
    err = capsys.readouterr().err
    assert code == 2 and 'sinusoid' in err and 'joint1' in err


@pytest.mark.parametrize(('text', 'words'), [
    (None, ('cannot read', 'No such file')),
    ('torque_constants: [1, 2\n', ('not valid YAML at line',)),
])
def test_prior_that_cannot_be_read_is_one_line_naming_it(
        model: RobotModel, tmp_path: Path, text: str | None, words: tuple[str, ...]) -> None:
    """A --prior file that is missing or not YAML is a ConfigError naming --prior and the file."""
    path = tmp_path / 'prior.yaml'
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_prior(path, model)
    message = str(info.value)
    assert message.startswith(f'--prior: {path}: ') and '\n' not in message
    assert all(word in message for word in words), message


def test_shipped_mock_parameters_are_regenerated_by_the_cli(
        simulated: dict[str, object]) -> None:
    """config/identified/xarm6_mock.yaml is what the CLI makes from the simulated bags.

    Set NULLSPACE_COLLISION_REGENERATE=1 to rewrite the shipped file instead.
    """
    fresh = Path(simulated['out'])  # type: ignore[arg-type]
    if os.environ.get('NULLSPACE_COLLISION_REGENERATE') == '1':
        shutil.copy(fresh, MOCK_IDENTIFIED)
    shipped = load_compensation(MOCK_IDENTIFIED)
    again = load_compensation(fresh)
    # Tolerances allow for another BLAS; a change of method or data moves far more.
    np.testing.assert_allclose(again.torque_constants, shipped.torque_constants, rtol=1e-7)
    np.testing.assert_array_equal(again.torque_constants_identified,
                                  shipped.torque_constants_identified)
    for name in ('s', 'alpha', 'viscous'):
        np.testing.assert_allclose(getattr(again.friction, name), getattr(shipped.friction, name),
                                   rtol=1e-5)
    np.testing.assert_array_equal(again.gravity_basis.base_columns,  # type: ignore[union-attr]
                                  shipped.gravity_basis.base_columns)  # type: ignore[union-attr]
    np.testing.assert_allclose(again.gravity_parameters, shipped.gravity_parameters,  # type: ignore[arg-type]
                               rtol=1e-6, atol=1e-9)
    assert again.kinematics_sha256 == shipped.kinematics_sha256
    assert math.isclose(again.statistics['gravity']['rms_Nm'],
                        shipped.statistics['gravity']['rms_Nm'], rel_tol=1e-6)
    assert again.dynamics is not None and shipped.dynamics is not None
    np.testing.assert_array_equal(again.dynamics.basis.base_columns,
                                  shipped.dynamics.basis.base_columns)
    np.testing.assert_allclose(again.dynamics.parameters, shipped.dynamics.parameters,
                               rtol=1e-6, atol=1e-9)


def test_gravity_basis_of_the_simulated_hardware_is_the_urdfs(
        simulated: dict[str, object], model: RobotModel) -> None:
    """The true arm (tool, heavier links) has the same ten base columns as the URDF."""
    truth_model = simulated['truth'].model  # type: ignore[attr-defined]
    np.testing.assert_array_equal(GravityBasis.from_model(truth_model).base_columns,
                                  GravityBasis.from_model(model).base_columns)


def test_friction_from_a_recording_of_normal_operation(tmp_path: Path) -> None:
    """Friction needs no special motion: random point-to-point moves give S to 5 %."""
    from nullspace_collision.sim import load_scenario

    bag = tmp_path / 'free'
    assert cli.main(['simulate', 'random_workspace_free', '--seed', '31', '--bag', str(bag),
                     '--bag-truth', 'command,collision']) == 0
    out = tmp_path / 'friction.yaml'
    assert cli.main(['identify', '--friction', str(bag), '-o', str(out)]) == 0
    fitted = load_compensation(out).friction
    assert fitted is not None
    truth = load_scenario('random_workspace_free').truth
    np.testing.assert_allclose(fitted.s, truth.friction_s, rtol=0.05)
