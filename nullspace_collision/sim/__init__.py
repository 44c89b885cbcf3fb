# SPDX-License-Identifier: BSD-3-Clause
"""The arm simulator behind the mock: scenarios, contacts, ground truth.

The xArm 6 by default; any URDF serial arm through a scenario's ``truth``.

``load_scenario(name)`` reads and checks ``config/scenarios/<name>.yaml``; a
:class:`Simulator` plays it on the true hardware (:mod:`.truth`) and reports what the
xarm_ros2 driver would (positions, velocities, motor currents with noise), with the ground
truth beside it, as one :class:`SimRun` of arrays or as a stream of :class:`SimSample`.
"""

from .contact import Contact, ContactForces, Gauge, Pulse, evaluate_contacts
from .motion import (
    CartesianLine,
    Dwell,
    JointMove,
    JointSine,
    Payload,
    TimedTrajectory,
    Trajectory,
    TrapezoidProfile,
    sample_program,
)
from .nominal import NominalParameters, load_nominal
from .scenario import Scenario, load_scenario, parse_scenario, scenario_names, step_collision
from .simulator import EPOCH_NS, SimRun, SimSample, Simulator
from .trajectory_file import read_trajectory
from .truth import DEFAULT_NOISE, DEFAULT_TRUTH_VALUES, NoiseLevels, Truth, make_truth

__all__ = [
    'DEFAULT_NOISE',
    'DEFAULT_TRUTH_VALUES',
    'EPOCH_NS',
    'CartesianLine',
    'Contact',
    'ContactForces',
    'Dwell',
    'Gauge',
    'JointMove',
    'JointSine',
    'NoiseLevels',
    'NominalParameters',
    'Payload',
    'Pulse',
    'Scenario',
    'SimRun',
    'SimSample',
    'Simulator',
    'TimedTrajectory',
    'Trajectory',
    'TrapezoidProfile',
    'Truth',
    'evaluate_contacts',
    'load_nominal',
    'load_scenario',
    'make_truth',
    'parse_scenario',
    'read_trajectory',
    'sample_program',
    'scenario_names',
    'step_collision',
]
