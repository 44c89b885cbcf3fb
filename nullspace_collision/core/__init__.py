# SPDX-License-Identifier: BSD-3-Clause
"""Core maths: numpy and pinocchio only, one sample or a batch (leading time axis).

The public names of the core modules, for ``from nullspace_collision.core import ...``; each
module's own ``__all__`` lists the rest.
"""

from .baselines import ResidualThresholdDetector, calibrate_joint_thresholds
from .basis import GravityBasis, ParameterBasis
from .compensation import (
    FrictionParameters,
    IdentifiedGravity,
    TorqueEstimator,
    VelocityEstimator,
    sigmoid_friction,
)
from .detector import (
    PAPER_SAFETY_FACTOR,
    BatchResult,
    CollisionDetector,
    DetectionPipeline,
    StepResult,
)
from .dynamics import MomentumObserver
from .kinematics import Kinematics
from .model import RobotModel
from .nullspace import (
    Conditioning,
    NullSpaceProjector,
    conditioning,
    null_space_projector,
    null_space_torque,
)
from .planar import PlanarArm, blind_spot_force, paper_study
from .runs import true_runs

__all__ = [
    'PAPER_SAFETY_FACTOR',
    'BatchResult',
    'CollisionDetector',
    'Conditioning',
    'DetectionPipeline',
    'FrictionParameters',
    'GravityBasis',
    'IdentifiedGravity',
    'Kinematics',
    'MomentumObserver',
    'NullSpaceProjector',
    'ParameterBasis',
    'PlanarArm',
    'ResidualThresholdDetector',
    'RobotModel',
    'StepResult',
    'TorqueEstimator',
    'VelocityEstimator',
    'blind_spot_force',
    'calibrate_joint_thresholds',
    'conditioning',
    'null_space_projector',
    'null_space_torque',
    'paper_study',
    'sigmoid_friction',
    'true_runs',
]
