# SPDX-License-Identifier: BSD-3-Clause
"""Every parameter of the ``detector`` node, declared once: :data:`PARAMETERS`.

A :class:`ParameterSpec` holds a parameter's name, type, default, description, whether it may
change while the node runs, the range and unit of a number and the accepted strings. The
configuration's dataclass and checks (:mod:`nullspace_collision.config`), the ROS descriptors
(:mod:`nullspace_collision.nodes.parameters`) and the docs' table (:func:`parameter_table`)
are all made from it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from .core.detector import DEBOUNCE_RANGE, DEFAULT_GAIN_LIMIT, GAIN_LIMIT_RANGE, THRESHOLD_RANGE
from .core.dynamics import DEFAULT_OBSERVER_GAIN
from .values import NumberRange

__all__ = [
    'DEFAULT_JOINT_NAMES',
    'LIVE_PARAMETERS',
    'PAPER_DIRECTIONS',
    'PAPER_THRESHOLD',
    'PARAMETERS',
    'ROS_STANDARD_PARAMETERS',
    'SPECS',
    'ParameterSpec',
    'parameter_table',
]

Kind = Literal['float', 'floats', 'int', 'bool', 'str', 'strs']

#: ROS parameters every node has; accepted and ignored by the loader.
ROS_STANDARD_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})

_KIND_WORDS = {'float': 'a number', 'floats': 'a list of numbers', 'int': 'an integer',
               'bool': 'true or false', 'str': 'a string', 'strs': 'a list of strings'}
_KIND_TYPES: dict[str, Any] = {'float': float, 'floats': tuple[float, ...], 'int': int,
                               'bool': bool, 'str': str, 'strs': tuple[str, ...]}


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of the detector, declared once: what the node declares and the loader checks.

    Attributes:
        name: the parameter name (fixed by DESIGN.md).
        kind: ``float``, ``floats`` (a list), ``int``, ``bool``, ``str`` or ``strs``.
        default: the default value, as ROS would hold it.
        description: one line for ``ros2 param describe`` and the README (without the
            unit: :meth:`ros_description` adds it).
        live: whether it may change while the node runs (else read-only).
        number: the range and unit of a number (of each item of a list), for numeric kinds.
        choices: accepted strings, if limited.
    """

    name: str
    kind: Kind
    default: Any
    description: str
    live: bool = False
    number: NumberRange = NumberRange()
    choices: tuple[str, ...] = ()

    @property
    def unit(self) -> str:
        """The unit of a number (``N·m``), or empty."""
        return self.number.unit

    def ros_description(self) -> str:
        """Return the description with the unit, for the ROS parameter descriptor."""
        return f'{self.description} [{self.unit}]' if self.unit else self.description

    def expected(self) -> str:
        """Return what a valid value looks like, for error messages."""
        if self.choices:
            return ' or '.join(repr(c) for c in self.choices)
        if self.kind in ('float', 'int'):
            return self.number.expected()
        if self.kind == 'floats':
            return 'a list of numbers' + self.number.expected()[len('a number'):]
        return _KIND_WORDS[self.kind]

    def python_type(self) -> Any:
        """Return the type of the :class:`DetectorConfig` field (a Literal for choices)."""
        if self.choices:
            return Literal[self.choices]  # type: ignore[valid-type]
        return _KIND_TYPES[self.kind]


#: Observer gains accepted [1/s]: above 10^4 the lag is below a 1 kHz sample.
OBSERVER_GAIN_RANGE = NumberRange(low=0.0, high=1.0e4, low_open=True, unit='1/s')

#: The paper's limited task space: the tool presses along base y.
PAPER_DIRECTIONS = (0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
#: The paper's threshold on the xArm 6: 1.2 x 6 N·m, the largest collision-free norm [N·m].
PAPER_THRESHOLD = 7.2
DEFAULT_JOINT_NAMES = tuple(f'joint{i}' for i in range(1, 7))

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec('robot_description_file', 'str', '',
                  'URDF of the arm (path, package:// URI, or empty for the shipped '
                  'config/xarm6.urdf)'),
    ParameterSpec('tip_frame', 'str', 'link_eef', 'frame carrying the TCP (xArm 6 flange: '
                  'link_eef)'),
    ParameterSpec('tcp_offset', 'floats', [0.0, 0.0, 0.0],
                  'TCP position in tip_frame, 3 numbers', number=NumberRange(unit='m')),
    ParameterSpec('joint_names', 'strs', list(DEFAULT_JOINT_NAMES),
                  'names of the arm joints in joint_states (matched by name; extra joints '
                  'are ignored); per-joint lists below follow this order'),
    ParameterSpec('task_directions', 'floats', list(PAPER_DIRECTIONS),
                  'task directions V, flattened m x 6, each [fx fy fz mx my mz]: tool forces '
                  'along them are ignored (empty: the full task space)', live=True),
    ParameterSpec('task_frame', 'str', 'base', 'axes of task_directions: base (base-aligned) '
                  'or tool (TCP axes, rotating with the tool)', choices=('base', 'tool')),
    ParameterSpec('projection', 'str', 'paper',
                  "how the tool force along V is removed: paper (the paper's oblique projector "
                  'E - J^T V G^-1 V^T (J^+)^T) or orthogonal (least squares: the same null '
                  'space, gain 1 in every posture)', choices=('paper', 'orthogonal')),
    ParameterSpec('statistic', 'str', 'norm',
                  'what the threshold applies to: norm (of tau_n, N*m) or whitened (the '
                  'Mahalanobis norm of the generalised least-squares residual with '
                  'noise_covariance; needs projection orthogonal)', choices=('norm', 'whitened')),
    ParameterSpec('noise_covariance', 'floats', [],
                  'covariance of tau_ext without contact, flattened n x n in joint_names order '
                  "(from calibrate); needed by statistic 'whitened'",
                  number=NumberRange(unit='N²·m²')),
    ParameterSpec('dynamics', 'str', 'static',
                  'what is projected: static (the paper: K_tau i - g - tau_f, quasi-static, '
                  'so inertial torques look like contact at speed) or momentum_observer (the '
                  'generalized momentum residual on M, C, g of the model, identified with '
                  'identify --dynamics: no inertial torque, a lag of 1/observer_gain)',
                  choices=('static', 'momentum_observer')),
    ParameterSpec('observer_gain', 'float', DEFAULT_OBSERVER_GAIN,
                  'momentum observer gain K (it follows contact with the time constant 1/K) '
                  'for dynamics momentum_observer', number=OBSERVER_GAIN_RANGE),
    ParameterSpec('threshold', 'float', PAPER_THRESHOLD,
                  'collision threshold sigma on the statistic (paper: 1.2 x the largest '
                  'collision-free norm of tau_n [N*m]; whitened: dimensionless)', live=True,
                  number=THRESHOLD_RANGE),
    ParameterSpec('max_task_force', 'floats', [],
                  'the envelope of the tool force along each task direction (1 value for all, '
                  'or one per direction; N for a force, N*m for a moment): a larger estimate '
                  'is a collision on the second channel, which sees the blind spot along V '
                  '(empty: no envelope)', live=True,
                  number=NumberRange(low=0.0, low_open=True, unit='N')),
    ParameterSpec('max_task_force_rate', 'floats', [],
                  'the fastest rise of the tool force along each task direction a tool press '
                  'can have (1 value or one per direction): a faster rise is a collision on '
                  'the second channel (empty: no limit)', live=True,
                  number=NumberRange(low=0.0, low_open=True, unit='N/s')),
    ParameterSpec('task_force_rate_window', 'float', 0.05,
                  'the window over which max_task_force_rate measures the rise',
                  number=NumberRange(low=0.0, high=10.0, low_open=True, unit='s')),
    ParameterSpec('effort_unit', 'str', 'torque', 'what joint_states.effort holds: current '
                  '[A] (times torque_constants) or torque [N*m]',
                  choices=('current', 'torque')),
    ParameterSpec('torque_constants', 'floats', [],
                  'K_tau per joint (needed for currents and for friction), non-zero; negative '
                  'where current and joint torque have opposite signs',
                  number=NumberRange(unit='N·m/A')),
    ParameterSpec('gravity_compensation', 'str', 'urdf', 'gravity model: urdf (the URDF '
                  'inertials), identified (gravity_parameters) or none',
                  choices=('urdf', 'identified', 'none')),
    ParameterSpec('gravity_parameters', 'str', '',
                  'identified parameters file (YAML) for gravity_compensation identified; it '
                  'also supplies the torque constants and the friction'),
    ParameterSpec('friction_compensation', 'bool', False,
                  'subtract the sigmoid friction K_tau S (1/(1+exp(-alpha dq)) - 1/2)'),
    ParameterSpec('friction_s', 'floats', [], 'friction plateau S per joint',
                  number=NumberRange(low=0.0, unit='A')),
    ParameterSpec('friction_alpha', 'floats', [], 'friction steepness alpha per joint',
                  number=NumberRange(low=0.0, unit='s/rad')),
    ParameterSpec('friction_viscous', 'floats', [],
                  'viscous friction b per joint, added to the sigmoid (empty: none)',
                  number=NumberRange(unit='N·m·s/rad')),
    ParameterSpec('debounce_samples', 'int', 1,
                  'flag a collision after this many consecutive samples above the threshold',
                  live=True, number=DEBOUNCE_RANGE),
    ParameterSpec('latch', 'bool', False,
                  'hold a flagged collision until the ~/reset service is called', live=True),
    ParameterSpec('stale_timeout', 'float', 0.2,
                  'no new valid input for longer than this is stale (a repeated stamp is not '
                  'new): ERROR diagnostic (and collision with fail_safe)', live=True,
                  number=NumberRange(low=0.0, high=3600.0, low_open=True, unit='s')),
    ParameterSpec('fail_safe', 'bool', True,
                  'publish collision true while the input is stale or invalid', live=True),
    ParameterSpec('gain_limit', 'float', DEFAULT_GAIN_LIMIT,
                  'projector gain above which a sample is degraded (near a singularity) and '
                  'the threshold is scaled by gain / gain_limit', live=True,
                  number=GAIN_LIMIT_RANGE),
    ParameterSpec('position_margin', 'float', 0.5,
                  'joint_states positions up to this far beyond the URDF joint limits are '
                  'plausible (farther: the message is refused as corrupt)',
                  number=NumberRange(low=0.0, unit='rad')),
    ParameterSpec('plausibility_factor', 'float', 4.0,
                  'joint_states velocities and efforts up to this multiple of the URDF '
                  'velocity and effort limits are plausible (more: refused as corrupt)',
                  number=NumberRange(low=1.0)),
    ParameterSpec('min_rate', 'float', 50.0,
                  'input rate below which diagnostics warn (0: never)', live=True,
                  number=NumberRange(low=0.0, high=1.0e5, unit='Hz')),
)

SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in PARAMETERS}

#: Parameters that may change while the node runs.
LIVE_PARAMETERS = frozenset(spec.name for spec in PARAMETERS if spec.live)


# -- the README's table ------------------------------------------------------------------------
def _markdown_default(spec: ParameterSpec) -> str:
    value = spec.default
    if isinstance(value, bool):
        text = str(value).lower()
    elif isinstance(value, float):
        text = f'{value:g}'
    elif isinstance(value, list):
        text = '[' + ', '.join(f'{v:g}' if isinstance(v, float) else str(v)
                               for v in value) + ']'
    else:
        text = str(value) if value != '' else "''"
    return f'`{text}`'


def parameter_table() -> str:
    """Return the Markdown table of the detector's parameters, made from :data:`PARAMETERS`.

    One row per parameter: name, default, unit, whether it may change live, the values
    accepted and the description. The README holds this table between the comments
    ``<!-- parameters:begin -->`` and ``<!-- parameters:end -->``; print it with
    ``python -m nullspace_collision.config``.
    """
    rows = ['| parameter | default | unit | live | accepted | meaning |',
            '| --- | --- | --- | --- | --- | --- |']
    for spec in PARAMETERS:
        accepted = spec.expected().replace(f' [{spec.unit}]', '') if spec.unit else \
            spec.expected()
        cells = [f'`{spec.name}`', _markdown_default(spec), spec.unit or '-',
                 'yes' if spec.live else 'no', accepted, spec.description]
        rows.append('| ' + ' | '.join(cell.replace('|', r'\|') for cell in cells) + ' |')
    return '\n'.join(rows) + '\n'
