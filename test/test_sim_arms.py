# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the simulator on arms other than the xArm 6 (example-robot-data URDFs)."""

from __future__ import annotations

from conftest import example_robot_urdf
import numpy as np
import pytest

from nullspace_collision.exceptions import ConfigError, InvalidValue
from nullspace_collision.sim import Simulator, make_truth, parse_scenario
from nullspace_collision.sim.arm import link_names, reach, wrist_frame
from nullspace_collision.sim.truth import (
    GENERIC_ARMATURE,
    GENERIC_PLATEAU,
    GENERIC_VISCOUS,
    INERTIA_SCALES,
    MASS_SCALES,
)

#: urdf file, tip frame, postures [rad] (tool roughly down, well above the base plane).
ARMS = {
    'xarm7': ('xarm7.urdf', 'link7', [[0.0, -0.3, 0.0, 0.6, 0.0, 0.9, 0.0],
                                      [0.8, 0.1, 0.3, 0.9, -0.2, 0.8, 0.6],
                                      [-0.7, -0.2, -0.3, 0.5, 0.3, 0.7, -0.5]]),
    'panda': ('panda.urdf', 'panda_link8', [[0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8],
                                            [0.8, 0.1, 0.3, -1.9, -0.2, 2.1, 0.3],
                                            [-0.7, -0.2, -0.3, -2.4, 0.3, 2.2, 1.2]]),
}


def scenario(arm: str, **truth: object):
    """Return a postures scenario on ``arm`` at 1 rad/s with 0.5 s rests."""
    urdf, tip, postures = ARMS[arm]
    data = {
        'description': f'joint moves on the {arm}', 'rate_hz': 100, 'cycles': 1,
        'truth': {'urdf': str(example_robot_urdf(urdf)), 'tip_frame': tip, **truth},
        'motion': {'type': 'postures', 'joint_speed': 1.0, 'joint_acceleration': 3.0,
                   'dwell': 0.5, 'postures': postures},
    }
    return parse_scenario(data, name=f'{arm}_postures')


@pytest.mark.parametrize('arm', sorted(ARMS))
def test_a_postures_scenario_simulates_rnea_plus_friction(arm):
    """The torque of a joint-space scenario is the true RNEA (armature included) + friction."""
    sim = Simulator(scenario(arm), noise=False)
    run = sim.run()
    truth = sim.truth
    assert run.joint_names == truth.model.joint_names and len(run.joint_names) == 7
    expected = (truth.model.inverse_dynamics(run.q_true, run.dq_true, run.ddq_true)
                + truth.friction_torque(run.dq_true))
    np.testing.assert_allclose(run.tau, expected, rtol=0, atol=1e-9)
    assert np.abs(run.dq_true).max() == pytest.approx(1.0)
    bare = make_truth(truth.urdf, tip_frame=truth.tip_frame, armature=[0.0] * 7)
    rigid = bare.model.inverse_dynamics(run.q_true, run.dq_true, run.ddq_true)
    np.testing.assert_allclose(expected - truth.friction_torque(run.dq_true) - rigid,
                               truth.armature * run.ddq_true, atol=1e-9)
    # and the driver reports it with the default delay and noise
    noisy = Simulator(scenario(arm), seed=3).run()
    assert 0.01 < np.std(noisy.effort - run.effort) < 0.05


@pytest.mark.parametrize('arm', sorted(ARMS))
def test_generic_defaults_scale_with_the_effort_limits(arm):
    """Torque constants 1, plateau, viscous and armature as fractions of the effort limits."""
    urdf, tip, _ = ARMS[arm]
    truth = make_truth(example_robot_urdf(urdf), tip_frame=tip)
    effort = truth.model.effort_limit
    np.testing.assert_array_equal(truth.torque_constants, np.ones(7))
    np.testing.assert_allclose(truth.torque_constants * truth.friction_s / 2,
                               GENERIC_PLATEAU * effort, rtol=1e-12)
    np.testing.assert_allclose(truth.friction_viscous, GENERIC_VISCOUS * effort, rtol=1e-12)
    np.testing.assert_allclose(truth.armature, GENERIC_ARMATURE * effort, rtol=1e-12)
    links = link_names(truth.model)
    assert truth.link_mass_scale == {link: MASS_SCALES[i % 6] for i, link in enumerate(links)}
    assert truth.link_inertia_scale[links[6]] == INERTIA_SCALES[0]
    assert wrist_frame(truth.model) == links[5] and truth.tip_frame == tip
    assert 1.0 <= reach(truth.model) <= 1.5


def test_the_xarm6_keeps_its_own_defaults():
    """The package's URDF gets the xArm 6 table, not the generic rule."""
    truth = make_truth()
    np.testing.assert_allclose(truth.armature, (0.3, 0.3, 0.15, 0.04, 0.04, 0.02))
    assert truth.torque_constants[0] == pytest.approx(10.3)
    assert link_names(truth.model) == tuple(f'link{i}' for i in range(1, 7))
    assert wrist_frame(truth.model) == 'link5'


def test_arm_errors_name_the_key():
    """A tip frame the URDF lacks, or a vector for the wrong arm, are refused by key."""
    with pytest.raises(InvalidValue, match='tip_frame'):
        make_truth(example_robot_urdf('panda.urdf'), tip_frame='link_eef')
    with pytest.raises(ConfigError, match='truth: .*tip_frame'):
        scenario('panda', tip_frame='flange')
    with pytest.raises(ConfigError, match='truth.armature.*list of 7'):
        scenario('xarm7', armature=[0.1] * 6)
    with pytest.raises(ConfigError, match='truth.urdf.*existing URDF'):
        parse_scenario({'description': 'x', 'truth': {'urdf': 'no_such.urdf'},
                        'motion': {'type': 'postures', 'joint_speed': 1.0,
                                   'joint_acceleration': 1.0, 'postures': [[0.0] * 6]}})
