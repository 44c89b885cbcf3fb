# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.sim.truth: the true hardware against the nominal model."""

from __future__ import annotations

import numpy as np
import pytest

from nullspace_collision.core.model import GRAVITY, RobotModel
from nullspace_collision.exceptions import DimensionMismatch, InvalidValue
from nullspace_collision.sim import DEFAULT_TRUTH_VALUES, load_nominal, make_truth
from nullspace_collision.sim.share import config_path
from nullspace_collision.sim.truth import noise_levels

POSTURES = np.random.default_rng(2).uniform(-1.0, 1.0, (20, 6))


@pytest.fixture(scope='module')
def truth():
    """Return the default truth."""
    return make_truth()


def test_torque_constants_differ_from_nominal_by_a_few_percent(truth):
    """K_tau,true / K_tau,nominal is within 1-5 % of 1 for every joint."""
    ratio = truth.torque_constants / load_nominal().torque_constants
    assert np.all(np.abs(ratio - 1.0) >= 0.01) and np.all(np.abs(ratio - 1.0) <= 0.05)


def test_tool_gravity_is_what_the_urdf_misses(truth):
    """Without link errors, g_true - g_urdf = J_com^T [0, 0, m g] of the tool."""
    plain = make_truth(link_mass_scale={}, link_com_shift={})
    urdf = RobotModel.from_urdf(config_path('xarm6.urdf'), tcp_offset=(0.0, 0.0, 0.07))
    diff = plain.model.gravity(POSTURES) - urdf.gravity(POSTURES)
    jac = plain.model.point_jacobian(POSTURES, 'link_eef', plain.tool_com)
    expected = np.einsum('kij,i->kj', jac[:, :3], [0.0, 0.0, plain.tool_mass * GRAVITY])
    np.testing.assert_allclose(diff, expected, atol=1e-12)
    assert 0.3 <= truth.tool_mass <= 0.5


def test_link_errors_change_gravity_beyond_the_tool(truth):
    """The default truth's links are heavier than the URDF's: more than the tool differs."""
    plain = make_truth(link_mass_scale={}, link_com_shift={})
    diff = truth.model.gravity(POSTURES) - plain.model.gravity(POSTURES)
    assert np.abs(diff).max() > 0.2


def test_kinematics_are_the_nominal_ones(truth):
    """The tool and link errors change no frame: TCP poses and Jacobians equal the nominal."""
    nominal = load_nominal().model()
    np.testing.assert_allclose(truth.model.tcp_pose(POSTURES), nominal.tcp_pose(POSTURES),
                               atol=1e-12)
    np.testing.assert_allclose(truth.model.jacobian(POSTURES), nominal.jacobian(POSTURES),
                               atol=1e-12)


def test_payload_adds_its_gravity_torque(truth):
    """with_payload(m, c) adds J_c^T [0, 0, m g]; mass 0 gives the plain truth model."""
    assert truth.with_payload(0.0) is truth.model
    loaded = truth.with_payload(1.5, (0.05, 0.0, 0.06))
    assert truth.with_payload(1.5, (0.05, 0.0, 0.06)) is loaded
    jac = truth.model.point_jacobian(POSTURES, 'link_eef', (0.05, 0.0, 0.06))
    expected = np.einsum('kij,i->kj', jac[:, :3], [0.0, 0.0, 1.5 * GRAVITY])
    np.testing.assert_allclose(loaded.gravity(POSTURES) - truth.model.gravity(POSTURES),
                               expected, atol=1e-12)


def test_friction_is_the_papers_sigmoid_plus_viscous(truth):
    """tau_f = K S (1/(1+exp(-alpha dq)) - 1/2) + b dq, odd in dq."""
    dq = np.linspace(-1.0, 1.0, 41)[:, None] * np.ones(6)
    expected = (truth.torque_constants * truth.friction_s
                * (1.0 / (1.0 + np.exp(-truth.friction_alpha * dq)) - 0.5)
                + truth.friction_viscous * dq)
    np.testing.assert_allclose(truth.friction_torque(dq), expected, atol=1e-12)
    np.testing.assert_allclose(truth.friction_torque(-dq), -truth.friction_torque(dq))
    plateau = truth.torque_constants * truth.friction_s / 2
    assert np.all((plateau > 0.3) & (plateau < 1.5))


def test_truth_arrays_are_read_only(truth):
    """The truth's vectors cannot be changed in place."""
    for array in (truth.torque_constants, truth.friction_s, truth.tool_com, truth.tcp_offset):
        with pytest.raises(ValueError):
            array[0] = 0.0


@pytest.mark.parametrize(('values', 'error', 'field'), [
    ({'tool_mass': -0.1}, InvalidValue, 'tool_mass'),
    ({'tool_mass': 9.0}, InvalidValue, 'tool_mass'),
    ({'torque_constants': [1.0] * 5}, DimensionMismatch, 'torque_constants'),
    ({'torque_constants': [1.0, 1.0, 1.0, 1.0, 1.0, 0.0]}, InvalidValue, 'torque_constants'),
    ({'friction_s': [np.nan] * 6}, InvalidValue, 'friction_s'),
    ({'link_mass_scale': {'link9': 1.1}}, InvalidValue, 'link9'),
    ({'link_mass_scale': {'link2': 3.0}}, InvalidValue, 'link_mass_scale.link2'),
    ({'tool_colour': 'red'}, InvalidValue, 'tool_colour'),
    ({'armature': [0.1] * 5}, DimensionMismatch, 'armature'),
    ({'armature': [0.1, 0.1, 0.1, 0.1, 0.1, -0.01]}, InvalidValue, 'armature'),
    ({'armature': [0.1, 0.1, np.inf, 0.1, 0.1, 0.1]}, InvalidValue, 'armature'),
    ({'link_inertia_scale': {'link4': 0.1}}, InvalidValue, 'link_inertia_scale.link4'),
    ({'link_inertia_scale': {'link9': 1.1}}, InvalidValue, 'link9'),
    ({'current_delay': -0.001}, InvalidValue, 'current_delay'),
    ({'current_delay': 0.5}, InvalidValue, 'current_delay'),
    ({'current_delay': float('nan')}, InvalidValue, 'current_delay'),
])
def test_make_truth_rejects_bad_values_naming_them(values, error, field):
    """Bad overrides raise the package's errors, naming the field."""
    with pytest.raises(error, match=field):
        make_truth(**values)


def test_noise_levels_are_validated():
    """noise_levels() refuses unknown names and negative levels, keeps the defaults otherwise."""
    assert noise_levels(current_std=0.05).current_std == 0.05
    assert noise_levels().current_quantum == 1e-3
    with pytest.raises(InvalidValue, match='noise.current_std'):
        noise_levels(current_std=-1.0)
    with pytest.raises(InvalidValue, match='noise'):
        noise_levels(bias=1.0)


def test_defaults_name_every_override():
    """DEFAULT_TRUTH_VALUES has exactly the names make_truth accepts."""
    truth = make_truth(**DEFAULT_TRUTH_VALUES)
    assert truth.tool_mass == DEFAULT_TRUTH_VALUES['tool_mass']


def test_armature_adds_to_the_mass_matrix_diagonal_only(truth):
    """M_true(q) - M_without_armature(q) = diag(armature), and RNEA includes it (1e-12)."""
    bare = make_truth(armature=[0.0] * 6)
    np.testing.assert_allclose(truth.armature, (0.3, 0.3, 0.15, 0.04, 0.04, 0.02))
    for q in POSTURES[:5]:
        np.testing.assert_allclose(truth.model.mass_matrix(q) - bare.model.mass_matrix(q),
                                   np.diag(truth.armature), atol=1e-12)
    ddq = np.linspace(-2.0, 2.0, 6)
    zero = np.zeros(6)
    np.testing.assert_allclose(truth.model.inverse_dynamics(POSTURES[0], zero, ddq)
                               - bare.model.inverse_dynamics(POSTURES[0], zero, ddq),
                               truth.armature * ddq, atol=1e-12)
    np.testing.assert_allclose(truth.model.gravity(POSTURES), bare.model.gravity(POSTURES),
                               atol=1e-12)


def test_link_errors_reach_every_link(truth):
    """Masses of links 1-6 and the rotational inertias of all six differ from the URDF's."""
    urdf = RobotModel.from_urdf(config_path('xarm6.urdf'))
    plain = make_truth(tool_mass=0.0)
    for j, link in enumerate(('link1', 'link2', 'link3', 'link4', 'link5', 'link6'), start=1):
        true, nominal = plain.model.model.inertias[j], urdf.model.inertias[j]
        mass_ratio = true.mass / nominal.mass
        assert mass_ratio == pytest.approx(truth.link_mass_scale[link], rel=1e-12)
        assert 0.85 <= mass_ratio <= 1.15
        rotational = np.trace(true.inertia) / np.trace(nominal.inertia) / mass_ratio
        assert rotational == pytest.approx(truth.link_inertia_scale[link], rel=1e-12)
        assert 0.8 <= rotational <= 1.2 and rotational != 1.0


def test_inertia_scale_changes_the_dynamics_not_the_gravity(truth):
    """link_inertia_scale moves M(q) by tenths of kg·m² at most and leaves g(q) unchanged."""
    unit = make_truth(link_inertia_scale={})
    np.testing.assert_allclose(truth.model.gravity(POSTURES), unit.model.gravity(POSTURES),
                               atol=1e-12)
    diff = np.abs(truth.model.mass_matrix(POSTURES) - unit.model.mass_matrix(POSTURES))
    assert 1e-4 < diff.max() < 0.2
