# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the dynamic identification: regressor, equivalent model, fit, file and CLI.

Synthetic data made here: a "true" arm (the URDF with armatures, rotational inertias scaled
0.8-1.2 and some masses 0.85-1.15) along a periodic multi-sine at 100 Hz, torques from
``pin.rnea`` plus sigmoid and viscous friction, currents with 0.02 A noise and 1 mA
quantisation. Run with ``-s`` to see the figures.
"""

from __future__ import annotations

import json
from pathlib import Path

from conftest import example_robot_urdf
import numpy as np
import pinocchio as pin
import pytest
from repo_files import XARM6_URDF

from nullspace_collision import cli
from nullspace_collision.compensation_file import (
    CompensationParameters,
    kinematics_fingerprint,
    load_compensation,
    save_compensation,
    to_mapping,
)
from nullspace_collision.core.compensation import FrictionParameters, sigmoid_friction
from nullspace_collision.core.identification import (
    DynamicBasis,
    detect_period,
    dynamic_regressor,
    equivalent_model,
    identify_dynamics,
    validate_dynamics,
)
from nullspace_collision.core.model import RobotModel
from nullspace_collision.exceptions import ConfigError, InvalidValue

RATE = 100.0
K = np.array([10.4, 9.7, 6.72, 6.144, 6.592, 3.8])
S = np.array([0.404, 0.454, 0.476, 0.358, 0.303, 0.368])
ALPHA = np.array([100.0, 100.0, 120.0, 150.0, 150.0, 150.0])
B = np.array([0.8, 0.8, 0.5, 0.3, 0.3, 0.2])
ARMATURE = np.array([0.3, 0.3, 0.15, 0.04, 0.04, 0.02])


def true_arm(model: RobotModel, armature: np.ndarray, scaled_masses: tuple[int, ...],
             seed: int) -> RobotModel:
    """The URDF with armatures, COM inertias scaled 0.8-1.2, some masses 0.85-1.15."""
    rng = np.random.default_rng(seed)
    pm = pin.Model(model.model)
    for j in range(1, model.n + 1):
        inertia = pm.inertias[j]
        mass = inertia.mass * (rng.uniform(0.85, 1.15) if j in scaled_masses else 1.0)
        d = np.diag(np.sqrt(rng.uniform(0.8, 1.2, 3)))
        pm.inertias[j] = pin.Inertia(mass, inertia.lever, d @ inertia.inertia @ d)
    pm.armature = np.array(armature, dtype=float)
    return RobotModel(pm, model.tip_frame, source='synthetic truth')


def multisine(model: RobotModel, period: float, periods: int, seed: int, speed: float = 2.0,
              harmonics: int = 5, rest: float = 1.0) -> tuple[np.ndarray, ...]:
    """A periodic multi-sine per joint that starts and ends at rest: t, q, dq, ddq.

    The first harmonic's coefficients are chosen so that velocity and acceleration are zero
    at the start of every period; each joint is scaled to stay within 90 % of its range
    (clipped to ±pi) and below ``speed``; ``rest`` seconds of standstill before and after.
    """
    rng = np.random.default_rng(seed)
    n, w = model.n, 2 * np.pi / period
    k = np.arange(1, harmonics + 1)[:, None]
    a = rng.normal(size=(harmonics, n)) / k
    b = rng.normal(size=(harmonics, n)) / k
    a[0] = -(k[1:] * a[1:]).sum(axis=0)
    b[0] = -(k[1:] ** 2 * b[1:]).sum(axis=0)
    t = np.arange(0.0, periods * period, 1 / RATE)
    arg = w * k[None] * t[:, None, None]
    shape = (a * np.sin(arg) + b * np.cos(arg)).sum(axis=1)
    dshape = (w * k[None] * (a * np.cos(arg) - b * np.sin(arg))).sum(axis=1)
    ddshape = -((w * k[None]) ** 2 * (a * np.sin(arg) + b * np.cos(arg))).sum(axis=1)
    low, high = np.maximum(model.lower, -np.pi), np.minimum(model.upper, np.pi)
    scale = np.minimum(speed / np.abs(dshape).max(axis=0),
                       0.45 * (high - low) / np.abs(shape).max(axis=0))
    q = 0.5 * (low + high) + shape * scale
    dq, ddq = dshape * scale, ddshape * scale
    pad = int(rest * RATE)
    q = np.concatenate([np.repeat(q[:1], pad, 0), q, np.repeat(q[:1], pad, 0)])
    dq, ddq = (np.pad(x, ((pad, pad), (0, 0))) for x in (dq, ddq))
    return np.arange(q.shape[0]) / RATE, q, dq, ddq


def currents(truth: RobotModel, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, k: np.ndarray,
             seed: int, noise: float = 0.02) -> np.ndarray:
    """Motor currents: rnea plus friction, over K, with noise and 1 mA quantisation."""
    s, alpha, b = (np.resize(x, k.size) for x in (S, ALPHA, B))
    tau = truth.inverse_dynamics(q, dq, ddq) + sigmoid_friction(dq, k, s, alpha, b)
    cur = tau / k + noise * np.random.default_rng(seed).standard_normal(q.shape)
    return np.round(cur / 1e-3) * 1e-3


@pytest.fixture(scope='module')
def model() -> RobotModel:
    return RobotModel.from_urdf(XARM6_URDF)


@pytest.fixture(scope='module')
def basis(model: RobotModel) -> DynamicBasis:
    return DynamicBasis.from_model(model)


@pytest.fixture(scope='module')
def truth(model: RobotModel) -> RobotModel:
    return true_arm(model, ARMATURE, (1, 4, 5, 6), seed=7)


@pytest.fixture(scope='module')
def prior() -> FrictionParameters:
    """A prior friction with the right steepness, a plateau 10 % off and no viscous term."""
    return FrictionParameters.create(6, S * 1.1, ALPHA)


@pytest.fixture(scope='module')
def recordings(model: RobotModel, truth: RobotModel) -> dict[str, tuple[np.ndarray, ...]]:
    """The excitation (10 periods of 8 s) and a held-out, faster one (3 periods of 6 s)."""
    out = {}
    for name, (period, periods, seed, speed) in {'fit': (8.0, 10, 1, 2.0),
                                                 'held_out': (6.0, 3, 99, 2.5)}.items():
        t, q, dq, ddq = multisine(model, period, periods, seed, speed)
        out[name] = (t, q, dq, currents(truth, q, dq, ddq, K, seed=seed), ddq)
    return out


@pytest.fixture(scope='module')
def fit(model: RobotModel, basis: DynamicBasis, prior: FrictionParameters,
        recordings: dict[str, tuple[np.ndarray, ...]]):  # type: ignore[no-untyped-def]
    t, q, dq, cur, _ = recordings['fit']
    return identify_dynamics(model, t, q, dq, cur, K, prior, basis=basis)


# -- the regressor and the equivalent model ----------------------------------------------------
def test_armatures_are_base_columns_and_absorb_link1_izz(model: RobotModel,
                                                         basis: DynamicBasis) -> None:
    """Every armature is a base column; link 1's I_zz is a dependent one (merged in joint 1's)."""
    n = model.n
    assert np.all(np.isin(10 * n + np.arange(n), basis.base_columns))
    izz1 = 9
    assert izz1 in basis.dependent_columns
    row = list(basis.base_columns).index(10 * n)
    assert basis.combination[row, list(basis.dependent_columns).index(izz1)] == pytest.approx(
        1.0, abs=1e-9)
    assert basis.names(model)[row].startswith('joint1.armature + 1*link1.I_zz')


def test_regressor_times_parameters_is_rnea_with_armature(model: RobotModel,
                                                          truth: RobotModel) -> None:
    """Y(q, dq, ddq) pi equals pinocchio's rnea of a model with armature (1e-12 relative)."""
    rng = np.random.default_rng(3)
    q, dq, ddq = rng.uniform(-1.5, 1.5, (3, 40, 6))
    pi = DynamicBasis.nominal_parameters(truth)
    tau = truth.inverse_dynamics(q, dq, ddq)
    np.testing.assert_allclose(dynamic_regressor(model, q, dq, ddq) @ pi, tau,
                               atol=1e-12 * np.abs(tau).max())


@pytest.mark.parametrize('robot', ['xarm6', 'panda'])
def test_equivalent_model_is_the_base_regressor_exactly(robot: str) -> None:
    """Rnea of the equivalent model = Y_b theta_b + offset (1e-9 relative); M, C, g agree."""
    m = (RobotModel.from_urdf(XARM6_URDF) if robot == 'xarm6'
         else RobotModel.from_urdf(example_robot_urdf('panda.urdf'), 'panda_link8'))
    b = DynamicBasis.from_model(m)
    rng = np.random.default_rng(11)
    theta = b.base_parameters(b.nominal_parameters(m)) * rng.uniform(0.7, 1.3, b.size)
    eq = equivalent_model(m, b, theta)
    q, dq, ddq = rng.uniform(-1.0, 1.0, (3, 30, m.n))
    tau = eq.inverse_dynamics(q, dq, ddq)
    y_b, offset = b.regressor_and_offset(m, q, dq, ddq)
    scale = np.abs(tau).max()
    np.testing.assert_allclose(tau, y_b @ theta + offset, atol=1e-9 * scale)
    # the offset is the URDF's angle rounding only (1.5708 for pi/2 in the xArm's file)
    assert np.abs(offset).max() < 1e-5 * scale
    assembled = (np.einsum('kij,kj->ki', eq.mass_matrix(q), ddq)
                 + np.einsum('kij,kj->ki', eq.coriolis(q, dq), dq) + eq.gravity(q))
    np.testing.assert_allclose(assembled, tau, atol=1e-9 * scale)
    np.testing.assert_allclose(np.asarray(eq.model.armature),
                               b.equivalent_parameters(b.nominal_parameters(m), theta)[10 * m.n:])


# -- signals -----------------------------------------------------------------------------------
def test_period_is_detected_to_a_fraction_of_a_sample(model: RobotModel) -> None:
    """The period of the multi-sine is found within 1 ms from positions alone."""
    t, q, _, _ = multisine(model, 7.3, 4, seed=5, rest=0.0)
    period = detect_period(t, q)
    assert period is not None and abs(period - 7.3) < 1e-3
    noise = np.random.default_rng(0).standard_normal((t.size, 6)).cumsum(axis=0) * 0.01
    assert detect_period(t, noise) is None


# -- the fit -----------------------------------------------------------------------------------
def test_dynamic_fit_meets_the_targets(fit, model: RobotModel, truth: RobotModel,  # type: ignore[no-untyped-def]
                                       prior: FrictionParameters, basis: DynamicBasis,
                                       recordings: dict[str, tuple[np.ndarray, ...]]) -> None:
    """Held-out torque RMS <= 0.3 N·m per joint, armature within 10 % on joints 1-3."""
    t, q, dq, cur, ddq = recordings['held_out']
    check = validate_dynamics(fit, model, t, q, dq, cur, K, prior)
    identified = fit.model(model)
    err = identified.inverse_dynamics(q, dq, ddq) - truth.inverse_dynamics(q, dq, ddq)
    true_rms = np.sqrt(np.mean(err ** 2, axis=0))
    # what the armature can be: joint 1's absorbs the inertias merged with it
    pi_true, pi0 = basis.nominal_parameters(truth), basis.nominal_parameters(model)
    reachable = basis.equivalent_parameters(pi0, basis.base_parameters(pi_true))[60:]
    print('\ndynamic identification, xArm 6, 10 periods of 8 s, 0.02 A noise:')
    print(f'  {fit.data}; condition number {fit.regression.condition_number:.1f}')
    print('  held-out torque RMS [N·m], identified:', np.round(check.identified_rms, 3))
    print('  held-out torque RMS [N·m], nominal URDF + prior friction:',
          np.round(check.nominal_rms, 3))
    print('  rigid-body torque RMS against the truth [N·m]:', np.round(true_rms, 4))
    print('  armature [kg·m²]:', np.round(fit.armature, 4), '±', np.round(fit.armature_std, 4))
    print('  armature error [%]:', np.round(100 * (fit.armature / ARMATURE - 1), 1),
          '(reachable:', np.round(100 * (reachable / ARMATURE - 1), 1), ')')
    print('  friction S error [%]:', np.round(100 * (fit.friction.s / S - 1), 2),
          ' viscous:', np.round(fit.friction.viscous, 3))
    assert check.data['method'] == 'period-averaged' and check.data['periods'] == 3
    assert fit.data['periods'] == 10
    assert np.all(check.identified_rms <= 0.3)
    assert np.all(check.identified_rms < check.nominal_rms)
    assert np.all(np.abs(fit.armature[:3] / ARMATURE[:3] - 1) <= 0.10)
    np.testing.assert_allclose(fit.friction.s, S, rtol=0.05)
    np.testing.assert_allclose(fit.friction.viscous, B, rtol=0.1)
    np.testing.assert_array_equal(fit.friction.alpha, prior.alpha)


def test_dynamic_fit_without_a_period_filters_instead(
        model: RobotModel, basis: DynamicBasis, prior: FrictionParameters, truth: RobotModel,
        recordings: dict[str, tuple[np.ndarray, ...]]) -> None:
    """Not periodic (detection off): filtered data still gives the dynamics to 0.1 N·m."""
    t, q, dq, cur, _ = recordings['fit']
    fit = identify_dynamics(model, t, q, dq, cur, K, prior, basis=basis, detect_period=False)
    assert fit.data['method'] == 'filtered'
    t2, q2, dq2, _, ddq2 = recordings['held_out']
    err = fit.model(model).inverse_dynamics(q2, dq2, ddq2) - truth.inverse_dynamics(q2, dq2,
                                                                                    ddq2)
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    print('\nfiltered (not period-averaged) fit, rigid-body RMS against the truth [N·m]:',
          np.round(rms, 3))
    assert np.all(rms < 0.1)


def test_panda_identification_recovers_its_truth() -> None:
    """On the Panda (7 joints), currents without noise give the true torque to 20 mN·m RMS."""
    panda = RobotModel.from_urdf(example_robot_urdf('panda.urdf'), 'panda_link8')
    truth = true_arm(panda, np.full(7, 0.1), (1, 4, 5, 6, 7), seed=3)
    k = np.ones(7)
    t, q, dq, ddq = multisine(panda, 6.0, 3, seed=2, speed=1.5)
    cur = currents(truth, q, dq, ddq, k, seed=0, noise=0.0)
    prior = FrictionParameters.create(7, np.full(7, 0.3), np.resize(ALPHA, 7))
    fit = identify_dynamics(panda, t, q, dq, cur, k, prior)
    t2, q2, dq2, ddq2 = multisine(panda, 5.0, 2, seed=8, speed=2.0)
    err = fit.model(panda).inverse_dynamics(q2, dq2, ddq2) - truth.inverse_dynamics(q2, dq2,
                                                                                    ddq2)
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    print('\nPanda, rigid-body torque RMS against the truth [N·m]:', np.round(rms, 5),
          'armature [kg·m²]:', np.round(fit.armature, 4))
    assert np.all(rms < 0.02)
    np.testing.assert_allclose(fit.armature[1:], 0.1, rtol=0.05)


def test_refuses_a_joint_that_never_accelerates(model: RobotModel, truth: RobotModel,
                                                prior: FrictionParameters) -> None:
    """A still wrist joint is refused by name, saying what motion is missing."""
    t, q, dq, ddq = multisine(model, 8.0, 3, seed=1)
    q[:, 4], dq[:, 4], ddq[:, 4] = 0.5, 0.0, 0.0
    cur = currents(truth, q, dq, ddq, K, seed=1)
    with pytest.raises(InvalidValue, match=r'joint5 never moves faster than 0 rad/s'):
        identify_dynamics(model, t, q, dq, cur, K, prior)


def test_refuses_an_excitation_that_does_not_separate_the_parameters(
        model: RobotModel, truth: RobotModel, prior: FrictionParameters) -> None:
    """One sine shared by every joint is ill-conditioned: refused, naming weak parameters."""
    t = np.arange(0.0, 24.0, 1 / RATE)
    shape = np.sin(2 * np.pi * t / 4.0)[:, None] * np.ones(6)
    w = 2 * np.pi / 4.0
    centre = np.array([0.0, 0.0, -1.8, 0.0, 0.7, 0.0])
    q, dq, ddq = centre + 0.6 * shape, 0.6 * w * np.cos(w * t)[:, None] * np.ones(6), \
        -0.6 * w * w * shape
    cur = currents(truth, q, dq, ddq, K, seed=2)
    with pytest.raises(InvalidValue, match='condition number .* weakly excited'):
        identify_dynamics(model, t, q, dq, cur, K, prior, period=4.0)


# -- the file ----------------------------------------------------------------------------------
def _params(model: RobotModel, fit) -> CompensationParameters:  # type: ignore[no-untyped-def]
    from nullspace_collision.compensation_file import DynamicsParameters

    dyn = DynamicsParameters(fit.basis, fit.parameters, fit.std_error, fit.basis.names(model),
                             fit.armature, fit.regression.condition_number, {'bag': 'x'})
    return CompensationParameters(
        joint_names=model.joint_names, torque_constants=K,
        torque_constants_identified=np.ones(6, dtype=bool), friction=fit.friction,
        gravity_basis=None, gravity_parameters=None, urdf='xarm6.urdf',
        kinematics_sha256=kinematics_fingerprint(model), dynamics=dyn)


def test_file_round_trip_gives_the_same_dynamic_model(tmp_path: Path, model: RobotModel,
                                                      fit) -> None:  # type: ignore[no-untyped-def]
    """Saved (version 2) and loaded, the dynamics give the same equivalent model exactly."""
    path = save_compensation(tmp_path / 'dyn.yaml', _params(model, fit))
    assert 'format_version: 2' in path.read_text(encoding='utf-8')
    loaded = load_compensation(path)
    assert loaded.dynamics is not None
    np.testing.assert_array_equal(loaded.dynamics.basis.base_columns, fit.basis.base_columns)
    np.testing.assert_allclose(loaded.dynamics.armature, fit.armature, rtol=1e-15)
    rng = np.random.default_rng(4)
    q, dq, ddq = rng.uniform(-1, 1, (3, 10, 6))
    np.testing.assert_allclose(loaded.dynamic_model(model).inverse_dynamics(q, dq, ddq),
                               fit.model(model).inverse_dynamics(q, dq, ddq), rtol=1e-12,
                               atol=1e-12)


def test_version_1_file_loads_without_dynamics(tmp_path: Path, model: RobotModel,
                                               fit) -> None:  # type: ignore[no-untyped-def]
    """A version-1 file loads; asking it for dynamics names the file; v1 with dynamics fails."""
    import yaml

    data = to_mapping(_params(model, fit))
    data['format_version'] = 1
    dynamics = data.pop('dynamics')
    path = tmp_path / 'v1.yaml'
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    loaded = load_compensation(path)
    assert loaded.dynamics is None and loaded.friction is not None
    with pytest.raises(ConfigError, match=r"v1\.yaml: key 'dynamics' is missing"):
        loaded.dynamic_model(model)
    data['dynamics'] = dynamics
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    with pytest.raises(ConfigError, match='dynamics'):
        load_compensation(path)


# -- the CLI -----------------------------------------------------------------------------------
def _bag(path: Path, model: RobotModel, t: np.ndarray, q: np.ndarray, cur: np.ndarray) -> Path:
    """Write joint states without velocities (as a driver that reports none would)."""
    from nullspace_collision.bag.writer import BagWriter

    stamps = (1_700_000_000_000_000_000 + np.round(t * 1e9)).astype(np.int64)
    with BagWriter(path) as bag:
        bag.write_joint_states('/joint_states', stamps, model.joint_names, q, None, cur)
    return path


def test_cli_identifies_dynamics_from_bags(tmp_path: Path, model: RobotModel,
                                           recordings: dict[str, tuple[np.ndarray, ...]],
                                           prior: FrictionParameters,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Identify --dynamics --validate --json writes a version-2 file and the validation."""
    t, q, _, cur, _ = recordings['fit']
    fit_bag = _bag(tmp_path / 'excitation', model, t, q, cur)
    t2, q2, _, cur2, _ = recordings['held_out']
    held_bag = _bag(tmp_path / 'held_out', model, t2, q2, cur2)
    prior_file = save_compensation(tmp_path / 'prior.yaml', CompensationParameters(
        joint_names=model.joint_names, torque_constants=K,
        torque_constants_identified=np.ones(6, dtype=bool), friction=prior,
        gravity_basis=None, gravity_parameters=None,
        kinematics_sha256=kinematics_fingerprint(model)))
    out = tmp_path / 'identified.yaml'
    code = cli.main(['identify', '--dynamics', str(fit_bag), '--validate', str(held_bag),
                     '--prior', str(prior_file), '-o', str(out), '--json'])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert max(data['validation']['identified_rms_Nm']) <= 0.3
    params = load_compensation(out)
    assert params.dynamics is not None and params.gravity_basis is not None
    assert params.statistics['dynamics']['velocity'] == 'differentiated'
    np.testing.assert_allclose(params.dynamics.armature[:3], ARMATURE[:3], rtol=0.1)
    # the gravity section the dynamics imply is the equivalent model's gravity
    q_test = np.random.default_rng(1).uniform(-1, 1, (20, 6))
    np.testing.assert_allclose(params.gravity_model(model).gravity(q_test),
                               params.dynamic_model(model).gravity(q_test), atol=1e-6)
    code = cli.main(['identify', '--dynamics', str(fit_bag), '--validate', str(held_bag),
                     '--prior', str(prior_file)])
    text = capsys.readouterr().out
    assert code == 0 and 'Step 4, dynamics' in text and 'nominal URDF' in text


def test_cli_refuses_dynamics_without_friction_steepness(
        tmp_path: Path, model: RobotModel, recordings: dict[str, tuple[np.ndarray, ...]],
        capsys: pytest.CaptureFixture[str]) -> None:
    """With the nominal prior (no friction) --dynamics ends with one readable line."""
    t, q, _, cur, _ = recordings['held_out']
    bag = _bag(tmp_path / 'b', model, t, q, cur)
    code = cli.main(['identify', '--dynamics', str(bag)])
    err = capsys.readouterr().err
    assert code == 2 and 'alpha' in err and 'Traceback' not in err
    assert len(err.strip().splitlines()) == 1
