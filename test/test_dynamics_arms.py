# SPDX-License-Identifier: BSD-3-Clause
"""The whole dynamic chain on arms other than the xArm 6, in simulation.

Excitation trajectory (``nullspace_collision.excitation``), its recording on the simulated arm
(generic truth: armature, inertia errors, friction, the drive's current delay), dynamic
identification, and the detector with the momentum observer on the identified model, for the
xArm 7 and the Panda of example-robot-data. Nothing here knows the xArm 6.
"""

from __future__ import annotations

from pathlib import Path

from conftest import example_robot_urdf
import numpy as np
import pytest

from nullspace_collision.calibration import settled
from nullspace_collision.core.compensation import FrictionParameters, TorqueEstimator
from nullspace_collision.core.detector import CollisionDetector, DetectionPipeline
from nullspace_collision.core.dynamics import MomentumObserver
from nullspace_collision.core.identification.dynamics import identify_dynamics
from nullspace_collision.core.model import RobotModel
from nullspace_collision.core.nullspace import NullSpaceProjector
from nullspace_collision.excitation import (
    ExcitationSettings,
    design_excitation,
    write_trajectory,
)
from nullspace_collision.sim import SimRun, Simulator, parse_scenario, step_collision

#: urdf, tip frame, start posture [rad], a link for the collision, fast held-out postures.
ARMS = {
    'xarm7': ('xarm7.urdf', 'link7', [0.0, -0.2, 0.0, 0.6, 0.0, 0.8, 0.0], 'link5',
              [[0.0, -0.3, 0.0, 0.6, 0.0, 0.9, 0.0], [0.8, 0.1, 0.3, 0.9, -0.2, 0.8, 0.6],
               [-0.7, -0.2, -0.3, 0.5, 0.3, 0.7, -0.5]]),
    'panda': ('panda.urdf', 'panda_link8', [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8],
              'panda_link5',
              [[0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8], [0.8, 0.1, 0.3, -1.9, -0.2, 2.1, 0.3],
               [-0.7, -0.2, -0.3, -2.4, 0.3, 2.2, 1.2]]),
}
V = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]]).T


def truth_keys(arm: str) -> dict[str, object]:
    urdf, tip, *_ = ARMS[arm]
    return {'urdf': str(example_robot_urdf(urdf)), 'tip_frame': tip}


def identified(arm: str, root: Path) -> tuple[RobotModel, RobotModel, float, Simulator]:
    """Return (URDF model, identified model, identified delay, the excitation's simulator)."""
    urdf, tip, start, *_ = ARMS[arm]
    model = RobotModel.from_urdf(example_robot_urdf(urdf), tip_frame=tip)
    settings = ExcitationSettings(start=np.array(start), period=8.0, harmonics=4,
                                  max_acceleration=6.0, min_height=0.1, max_iterations=25)
    design = design_excitation(model, settings, rate_hz=100.0)
    path = write_trajectory(root / f'{arm}_excitation.csv', design.trajectory)
    sim = Simulator(parse_scenario({
        'description': f'excitation of the {arm}', 'rate_hz': 100, 'cycles': 5,
        'truth': truth_keys(arm), 'motion': {'type': 'trajectory', 'file': str(path)}},
        name=f'{arm}_excitation'), seed=7)
    run = sim.run()
    truth = sim.truth
    prior = FrictionParameters.create(model.n, truth.friction_s * 0.8, truth.friction_alpha)
    fit = identify_dynamics(model, run.t, run.q, run.dq, run.effort, truth.torque_constants,
                            prior)
    return model, fit.model(model), fit.current_delay, sim


def held_out(arm: str, collision: bool) -> tuple[Simulator, SimRun]:
    """Return fast joint moves (1.5 rad/s, 6 rad/s², jerk-limited) on ``arm``.

    With ``collision``, a 30 N step on one link at 2.5 s.
    """
    *_, link, postures = ARMS[arm]
    data = {'description': f'fast moves of the {arm}', 'rate_hz': 100, 'cycles': 2,
            'truth': truth_keys(arm),
            'motion': {'type': 'postures', 'joint_speed': 1.5, 'joint_acceleration': 6.0,
                       'joint_jerk': 120.0, 'dwell': 0.3, 'postures': postures}}
    scenario = parse_scenario(data, name=f'{arm}_moves')
    if collision:
        scenario = step_collision(link, (0.0, 0.0, 0.0), (30.0, 0.0, 0.0), 2.5, 0.3,
                                  scenario=scenario)
    sim = Simulator(scenario, seed=11)
    return sim, sim.run()


def pipeline(sim: Simulator, model: RobotModel, dynamic: RobotModel | None,
             delay: float, threshold: float = 1.0) -> DetectionPipeline:
    """Return the detector with the true compensation, static or with the observer."""
    truth = sim.truth
    estimator = TorqueEstimator(model, effort_unit='current', gravity='identified',
                                gravity_model=dynamic if dynamic is not None else truth.model,
                                torque_constants=truth.torque_constants,
                                friction=truth.friction)
    observer = None if dynamic is None else MomentumObserver(dynamic, 50.0, delay=delay)
    return DetectionPipeline(model, estimator, NullSpaceProjector(6, model.n, V),
                             CollisionDetector(threshold), observer=observer)


@pytest.mark.parametrize('arm', sorted(ARMS))
def test_the_detector_with_identified_dynamics_works_on_another_arm(
        arm: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    """Identified on its excitation, the observer removes the inertial torque of fast moves.

    The static detector keeps that torque; with the observer a 30 N link step is flagged
    at once.
    """
    model, dynamic, delay, _ = identified(arm, tmp_path_factory.mktemp(arm))
    assert 0.001 < delay < 0.003  # the simulated drive's 2 ms
    sim, run = held_out(arm, collision=False)
    static = pipeline(sim, model, None, 0.0).process(run.q, run.dq, run.effort)
    observer = pipeline(sim, model, dynamic, delay)
    result = observer.process(run.q, run.dq, run.effort, run.stamp_ns)
    inertial = float(static.statistic.max())
    peak = float(result.statistic[settled(observer, run.collision, run.stamp_ns)].max())
    assert peak < 0.25 * inertial, (peak, inertial)
    threshold = 1.2 * peak
    sim_c, hit = held_out(arm, collision=True)
    flagged = pipeline(sim_c, model, dynamic, delay, threshold).process(
        hit.q, hit.dq, hit.effort, hit.stamp_ns).collision
    onset = np.flatnonzero(hit.collision)
    assert onset.size and not flagged[:onset[0]].any()
    assert flagged[onset[0]:onset[0] + 5].any()
