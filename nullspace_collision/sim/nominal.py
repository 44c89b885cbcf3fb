# SPDX-License-Identifier: BSD-3-Clause
"""The nominal parameters a user starts with (``config/xarm6_nominal.yaml``).

These are what a datasheet and the vendor's URDF give: the URDF's gravity (no tool), the
torque constants, no friction. The simulated hardware (:mod:`.truth`) differs from them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..arrays import FloatArray
from ..core.compensation import FrictionParameters, TorqueEstimator
from ..core.model import RobotModel
from .fields import Fields, read_yaml
from .share import config_path

__all__ = ['NominalParameters', 'load_nominal']


_KEYS = (
    'robot_description_file', 'tip_frame', 'tcp_offset', 'joint_names', 'task_directions',
    'task_frame', 'effort_unit', 'torque_constants', 'gravity_compensation',
    'friction_compensation', 'friction_s', 'friction_alpha',
)


@dataclass(frozen=True)
class NominalParameters:
    """The nominal xArm 6 parameters (names as the detector's parameters).

    Attributes:
        robot_description_file: the URDF (absolute path).
        tip_frame: frame carrying the TCP.
        tcp_offset: TCP in ``tip_frame`` [m], (3,).
        joint_names: joint order of every vector.
        directions: task directions ``V`` as columns (6, m), base frame.
        task_frame: ``'base'`` or ``'tool'``.
        effort_unit: ``'current'`` or ``'torque'``.
        torque_constants: ``K_tau`` [N·m/A], (n,).
        gravity_compensation: ``'urdf'`` or ``'none'`` (nominal values know no identified
            gravity parameters).
        friction_compensation: whether the sigmoid friction is compensated.
        friction_s: sigmoid plateau ``S_i`` [A], (n,).
        friction_alpha: sigmoid steepness ``alpha_i`` [s/rad], (n,).
        source: the file read.
    """

    robot_description_file: Path
    tip_frame: str
    tcp_offset: FloatArray
    joint_names: tuple[str, ...]
    directions: FloatArray
    task_frame: str
    effort_unit: str
    torque_constants: FloatArray
    gravity_compensation: str
    friction_compensation: bool
    friction_s: FloatArray
    friction_alpha: FloatArray
    source: Path

    def model(self) -> RobotModel:
        """Return the nominal :class:`RobotModel` (URDF, TCP offset)."""
        return RobotModel.from_urdf(self.robot_description_file, self.tip_frame,
                                    tuple(self.tcp_offset))

    def estimator(self, model: RobotModel | None = None) -> TorqueEstimator:
        """Return the :class:`TorqueEstimator` these parameters describe (URDF gravity).

        Args:
            model: the nominal model, if already built (else :meth:`model` is called).
        """
        model = self.model() if model is None else model
        friction = None
        if self.friction_compensation:
            friction = FrictionParameters.create(model.n, self.friction_s, self.friction_alpha)
        return TorqueEstimator(model, effort_unit=self.effort_unit,  # type: ignore[arg-type]
                               torque_constants=self.torque_constants,
                               gravity=self.gravity_compensation,  # type: ignore[arg-type]
                               friction=friction)


def load_nominal(path: str | Path | None = None) -> NominalParameters:
    """Load and check the nominal parameters (default: ``config/xarm6_nominal.yaml``).

    Args:
        path: a YAML file with the keys of ``config/xarm6_nominal.yaml``.

    Returns:
        The parameters; ``robot_description_file`` is resolved relative to the file.

    Raises:
        ConfigError: missing file, unknown key, wrong length or value (names key and value).
    """
    file = Path(path) if path is not None else config_path('xarm6_nominal.yaml')
    fields = Fields(read_yaml(file), str(file), '', _KEYS)
    urdf = Path(fields.string('robot_description_file'))
    if not urdf.is_absolute():
        urdf = file.parent / urdf
    if not urdf.is_file():
        fields.fail('robot_description_file', str(urdf), 'an existing URDF file')
    names = fields.items('joint_names')
    if not names or not all(isinstance(n, str) for n in names) or len(set(names)) != len(names):
        fields.fail('joint_names', names, 'a list of distinct joint names')
    n = len(names)
    flat = fields.items('task_directions')
    if not flat or len(flat) % 6:
        fields.fail('task_directions', flat, 'a flattened m x 6 list (a multiple of 6 numbers)')
    directions = fields.check_vector('task_directions', flat, len(flat)).reshape(-1, 6).T.copy()
    directions.setflags(write=False)
    return NominalParameters(
        robot_description_file=urdf,
        tip_frame=fields.string('tip_frame'),
        tcp_offset=fields.vector('tcp_offset', 3, low=-0.5, high=0.5, unit='m'),
        joint_names=tuple(names),
        directions=directions,
        task_frame=fields.string('task_frame', 'base', choices=('base', 'tool')),
        effort_unit=fields.string('effort_unit', choices=('current', 'torque')),
        torque_constants=fields.vector('torque_constants', n, low=1e-3, high=1e3,
                                       unit='N·m/A'),
        gravity_compensation=fields.string('gravity_compensation', choices=('urdf', 'none')),
        friction_compensation=fields.boolean('friction_compensation'),
        friction_s=fields.vector('friction_s', n, low=0.0, high=100.0, unit='A'),
        friction_alpha=fields.vector('friction_alpha', n, low=0.0, high=1e5, unit='s/rad'),
        source=file,
    )
