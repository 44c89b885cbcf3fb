# SPDX-License-Identifier: BSD-3-Clause
"""The identified compensation parameters on disk: one versioned YAML loader and saver.

A file (``config/identified/*.yaml``) holds what :mod:`nullspace_collision.core.identification`
found for one arm: torque constants, sigmoid friction, and the gravity base parameters with
what defines their basis (the regressor column indices, the combination matrix ``beta``, and
the kinematics of the URDF they were derived for). The detector node (through
:func:`nullspace_collision.config.build_estimator`) and the CLI both load it with
:func:`load_compensation`; :meth:`CompensationParameters.estimator` turns it into the
:class:`~nullspace_collision.core.compensation.TorqueEstimator` the detector uses.

Format, version 2 (SI units; unknown keys are refused; version 1 is version 2 without the
``dynamics`` section, and still loads)::

    format_version: 2
    robot:
      urdf: xarm6.urdf                  # file name of the URDF, informative
      kinematics_sha256: 3f2a...        # joint types, axes and placements (see below)
      joint_names: [joint1, ..., joint6]
    effort_unit: current                # unit of the efforts the parameters were fitted on
    torque_constants: [...]             # K_tau [N·m/A]
    torque_constants_identified: [...]  # false: kept at the prior (joint 1: vertical axis)
    friction:                           # optional
      s: [...]                          # S_i [A]
      alpha: [...]                      # alpha_i [s/rad]
      viscous: [...]                    # b_i [N·m·s/rad]
    gravity:                            # optional
      regressor: pinocchio-static-v1    # columns: 10 per body, [m, mc_x, mc_y, mc_z, I...]
      base_columns: [...]
      dependent_columns: [...]
      combination: [[...], ...]         # theta_b = pi_b + combination @ pi_d
      parameters: [...]                 # theta_b [kg·m]
      names: [...]                      # informative
    dynamics:                           # optional (version 2): identified M(q), C, g, armature
      regressor: pinocchio-dynamic-v1   # columns: 10 per body, then one armature per joint
      base_columns: [...]
      dependent_columns: [...]
      combination: [[...], ...]         # theta_b = pi_b + combination @ pi_d
      parameters: [...]                 # theta_b (kg, kg·m, kg·m²)
      std_error: [...]                  # informative
      names: [...]                      # informative
      armature: [...]                   # informative: the equivalent model's [kg·m²]
      condition_number: 130.8           # informative
      current_delay: 0.002              # the reported currents lag the positions by this [s]
      data: {...}                       # informative: bag, period, periods averaged
    statistics: {...}                   # optional, informative: standard errors, R², RMS
    provenance: {...}                   # optional, informative: command, inputs, version

The payload sidecar of the torque-constant step has its own module,
:mod:`nullspace_collision.payload_file`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import hashlib
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
import yaml

from .arrays import BoolArray, FloatArray
from .core.compensation import (
    FrictionParameters,
    GravityBasis,
    IdentifiedGravity,
    ParameterBasis,
    TorqueEstimator,
)
from .core.identification.dynamic_model import DYNAMIC_REGRESSOR, DynamicBasis, equivalent_model
from .core.model import RobotModel
from .exceptions import ConfigError, NullspaceCollisionError, YamlFileError
from .values import is_number, load_yaml

__all__ = [
    'FORMAT_VERSION',
    'REGRESSOR',
    'CompensationParameters',
    'DynamicsParameters',
    'kinematics_fingerprint',
    'load_compensation',
    'save_compensation',
]


#: Version of the compensation file format this module reads and writes.
FORMAT_VERSION = 2
#: Versions this module reads.
READABLE_VERSIONS = (1, 2)
#: Name of the regressor convention the gravity columns index.
REGRESSOR = 'pinocchio-static-v1'

_TOP_KEYS = ('format_version', 'robot', 'effort_unit', 'torque_constants',
             'torque_constants_identified', 'friction', 'gravity', 'dynamics', 'statistics',
             'provenance')
_ROBOT_KEYS = ('urdf', 'kinematics_sha256', 'joint_names')
_FRICTION_KEYS = ('s', 'alpha', 'viscous')
_GRAVITY_KEYS = ('regressor', 'base_columns', 'dependent_columns', 'combination',
                 'parameters', 'names')
_DYNAMICS_KEYS = (*_GRAVITY_KEYS, 'std_error', 'armature', 'condition_number', 'current_delay',
                  'data')


def kinematics_fingerprint(model: RobotModel) -> str:
    """Return a SHA-256 of the chain's kinematics: joint names, types, axes and placements.

    Inertias do not enter (identification replaces them); numbers are rounded to 1e-9 so
    the fingerprint survives a re-export of the same URDF.
    """
    digest = hashlib.sha256()
    pin_model = model.model
    for j in range(1, pin_model.njoints):
        placement = pin_model.jointPlacements[j]
        numbers = np.concatenate([placement.rotation.reshape(-1), placement.translation])
        rounded = np.round(numbers, 9) + 0.0  # + 0.0 turns -0.0 into 0.0
        digest.update(pin_model.names[j].encode())
        digest.update(pin_model.joints[j].shortname().encode())
        digest.update(' '.join(f'{x:.9f}' for x in rounded).encode())
    return digest.hexdigest()


# -- reading helpers --------------------------------------------------------------------------
def _fail(source: str, key: str, value: Any, expected: str) -> ConfigError:
    text = repr(value)
    if len(text) > 120:
        text = text[:117] + '...'
    return ConfigError(f'{source}: key {key!r}: {text} is invalid, expected {expected}')


def _mapping(source: str, key: str, value: Any, allowed: Sequence[str]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(source, key, value, 'a mapping')
    unknown = [k for k in value if k not in allowed]
    if unknown:
        prefix = f'{key}.' if key else ''
        raise _fail(source, f'{prefix}{unknown[0]}', value[unknown[0]],
                    f'one of the keys {", ".join(allowed)}')
    return value


def _required(source: str, data: Mapping[str, Any], key: str, full: str) -> Any:
    if key not in data:
        raise ConfigError(f'{source}: key {full!r} is missing')
    return data[key]


def _numbers(source: str, key: str, value: Any, length: int | None, *, low: float | None = None,
             low_open: bool = False, unit: str = '') -> FloatArray:
    what = f'{length} numbers' if length is not None else 'a list of numbers'
    if low is not None:
        what += f' {">" if low_open else ">="} {low:g}'
    if unit:
        what += f' [{unit}]'
    if not isinstance(value, list) or not all(is_number(v) for v in value):
        raise _fail(source, key, value, what)
    arr = np.array(value, dtype=float)
    if length is not None and arr.shape != (length,):
        raise _fail(source, key, value, what)
    if not np.all(np.isfinite(arr)):
        raise _fail(source, key, value, what)
    if low is not None and (np.any(arr <= low) if low_open else np.any(arr < low)):
        raise _fail(source, key, value, what)
    arr.setflags(write=False)
    return arr


def _integers(source: str, key: str, value: Any) -> NDArray[np.intp]:
    if not isinstance(value, list) or not all(is_number(v, integer=True) for v in value):
        raise _fail(source, key, value, 'a list of integer column indices')
    return np.array(value, dtype=np.intp)


# -- the parameters ----------------------------------------------------------------------------
@dataclass(frozen=True)
class DynamicsParameters:
    """The identified dynamics: base inertial parameters and armatures, with their basis.

    Attributes:
        basis: the base-parameter structure of the dynamic regressor.
        parameters: ``theta_b``, (r,) (kg, kg·m, kg·m² by column).
        std_error: their standard errors, (r,), or None (informative).
        names: readable names of the base parameters (informative).
        armature: the equivalent model's rotor inertias [kg·m²], (n,) (informative).
        condition_number: of the identification's regression (informative; NaN if unknown).
        data: what data the parameters came from (informative).
        current_delay: how much later than the positions the currents are measured [s]
            (the momentum observer aligns the motion with them; 0 if absent).
    """

    basis: DynamicBasis
    parameters: FloatArray
    std_error: FloatArray | None = None
    names: tuple[str, ...] = ()
    armature: FloatArray | None = None
    condition_number: float = math.nan
    data: Mapping[str, Any] = field(default_factory=dict)
    current_delay: float = 0.0

    def __post_init__(self) -> None:
        size = self.basis.size
        if self.parameters.shape != (size,):
            msg = f'dynamics.parameters: expected {size} values, got {self.parameters.shape}'
            raise ConfigError(msg)
        if self.std_error is not None and self.std_error.shape != (size,):
            msg = f'dynamics.std_error: expected {size} values, got {self.std_error.shape}'
            raise ConfigError(msg)


@dataclass(frozen=True)
class CompensationParameters:
    """Identified compensation parameters of one arm (validated, read-only arrays).

    Attributes:
        joint_names: joint order of every per-joint vector (the URDF's chain order).
        torque_constants: ``K_tau`` [N·m/A], (n,).
        torque_constants_identified: which constants were identified (the rest are priors).
        friction: sigmoid friction (S [A], alpha [s/rad], viscous [N·m·s/rad]) or None.
        gravity_basis: the base-parameter structure, or None (no identified gravity).
        gravity_parameters: ``theta_b``, (r,) [kg·m], or None.
        effort_unit: unit of the efforts the parameters were fitted on.
        urdf: file name of the URDF (informative).
        kinematics_sha256: :func:`kinematics_fingerprint` of the model they were fitted on.
        gravity_names: readable names of the base parameters (informative).
        statistics: standard errors and fit quality (informative).
        provenance: how the file was made (informative).
        dynamics: the identified dynamics, or None.
        source: the file the parameters were read from (for messages; empty if none).
    """

    joint_names: tuple[str, ...]
    torque_constants: FloatArray
    torque_constants_identified: BoolArray
    friction: FrictionParameters | None
    gravity_basis: GravityBasis | None
    gravity_parameters: FloatArray | None
    effort_unit: str = 'current'
    urdf: str = ''
    kinematics_sha256: str = ''
    gravity_names: tuple[str, ...] = ()
    statistics: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    dynamics: DynamicsParameters | None = None
    source: str = ''

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        if self.torque_constants.shape != (n,):
            msg = f'torque_constants: expected {n} values, got {self.torque_constants.shape}'
            raise ConfigError(msg)
        if (self.gravity_basis is None) != (self.gravity_parameters is None):
            raise ConfigError('gravity: base parameters and their basis go together')
        if self.gravity_basis is not None and self.gravity_parameters is not None:
            if self.gravity_parameters.shape != (self.gravity_basis.size,):
                msg = (f'gravity.parameters: expected {self.gravity_basis.size} values, got '
                       f'{self.gravity_parameters.shape}')
                raise ConfigError(msg)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    def check_model(self, model: RobotModel) -> None:
        """Check that ``model`` is the arm these parameters were identified on.

        Raises:
            ConfigError: other joints, other kinematics, or a basis that does not fit.
        """
        if model.joint_names != self.joint_names:
            msg = (f'robot.joint_names: {list(self.joint_names)} is invalid for the model '
                   f'{model.source}, expected its joints in order: {list(model.joint_names)}')
            raise ConfigError(msg)
        if self.kinematics_sha256:
            actual = kinematics_fingerprint(model)
            if actual != self.kinematics_sha256:
                msg = (f'robot.kinematics_sha256: {self.kinematics_sha256[:12]}... is invalid '
                       f'for the model {model.source} (its kinematics give {actual[:12]}...): '
                       f'the parameters were identified on {self.urdf or "another URDF"}')
                raise ConfigError(msg)
        if self.gravity_basis is not None:
            self.gravity_basis.validate(model)
        if self.dynamics is not None:
            self.dynamics.basis.validate(model)

    def gravity_model(self, model: RobotModel) -> IdentifiedGravity:
        """Return the identified gravity model on ``model``.

        Raises:
            ConfigError: no identified gravity in these parameters, or a model mismatch.
        """
        if self.gravity_basis is None or self.gravity_parameters is None:
            raise ConfigError('gravity: these parameters hold no identified gravity')
        self.check_model(model)
        return IdentifiedGravity(model, self.gravity_basis, self.gravity_parameters)

    def dynamic_model(self, model: RobotModel) -> RobotModel:
        """Return ``model`` with the identified dynamics: the *equivalent* pinocchio model.

        Its ``gravity``, ``mass_matrix`` (armature included), ``coriolis`` and
        ``inverse_dynamics`` are the identified ones (see
        :func:`~nullspace_collision.core.identification.dynamic_model.equivalent_model`);
        friction is not part of it (:attr:`friction`).

        Raises:
            ConfigError: the parameters hold no dynamics section (the message names the
                file), or they do not fit ``model``.
        """
        if self.dynamics is None:
            where = self.source or 'these parameters'
            raise ConfigError(f'{where}: key \'dynamics\' is missing: the file holds no '
                              'identified dynamics (run `nullspace-collision identify '
                              '--dynamics BAG`)')
        self.check_model(model)
        return equivalent_model(model, self.dynamics.basis, self.dynamics.parameters)

    def estimator(self, model: RobotModel, effort_unit: str = 'current', *,
                  gravity: str | None = None, friction: bool = True) -> TorqueEstimator:
        """Return the :class:`TorqueEstimator` these parameters describe on ``model``.

        Args:
            model: the robot model (must match joints and kinematics).
            effort_unit: what the live efforts are: ``'current'`` [A] or ``'torque'`` [N·m].
            gravity: ``'identified'``, ``'urdf'`` or ``'none'``; None: identified when the
                file has gravity parameters, else the URDF's.
            friction: compensate the identified friction (when the file has it).

        Returns:
            The estimator.

        Raises:
            ConfigError: the parameters do not fit ``model``, or identified gravity is asked
                for and the file has none.
        """
        self.check_model(model)
        choice = gravity or ('identified' if self.gravity_basis is not None else 'urdf')
        gravity_model = self.gravity_model(model) if choice == 'identified' else None
        try:
            return TorqueEstimator(
                model, effort_unit=effort_unit,  # type: ignore[arg-type]
                torque_constants=self.torque_constants, gravity=choice,  # type: ignore[arg-type]
                gravity_model=gravity_model, friction=self.friction if friction else None)
        except NullspaceCollisionError as err:
            raise ConfigError(f'compensation parameters: {err}') from err

    def replace(self, **changes: Any) -> CompensationParameters:
        """Return a copy with ``changes`` applied (validated again)."""
        values = {name: getattr(self, name) for name in self.__dataclass_fields__}
        values.update(changes)
        return CompensationParameters(**values)


def _friction(source: str, raw: Any, n: int) -> FrictionParameters:
    fr = _mapping(source, 'friction', raw, _FRICTION_KEYS)
    s = _numbers(source, 'friction.s', _required(source, fr, 's', 'friction.s'), n,
                 low=0.0, unit='A')
    alpha = _numbers(source, 'friction.alpha',
                     _required(source, fr, 'alpha', 'friction.alpha'), n, low=0.0,
                     unit='s/rad')
    visc = _numbers(source, 'friction.viscous', fr.get('viscous', [0.0] * n), n, low=0.0,
                    unit='N·m·s/rad')
    return FrictionParameters.create(n, s, alpha, visc)


def _basis(source: str, key: str, section: Mapping[str, Any], n: int,
           kind: type[ParameterBasis]) -> tuple[Any, FloatArray, tuple[str, ...]]:
    """Return the basis, parameters and names of a base-parameter section (``key``)."""
    regressor = section.get('regressor', kind.REGRESSOR)
    if regressor != kind.REGRESSOR:
        raise _fail(source, f'{key}.regressor', regressor, repr(kind.REGRESSOR))
    base = _integers(source, f'{key}.base_columns',
                     _required(source, section, 'base_columns', f'{key}.base_columns'))
    dep = _integers(source, f'{key}.dependent_columns', section.get('dependent_columns', []))
    combo_raw = section.get('combination', [])
    if not isinstance(combo_raw, list) or any(not isinstance(row, list) for row in combo_raw):
        raise _fail(source, f'{key}.combination', combo_raw,
                    f'a {base.size} x {dep.size} list of lists of numbers')
    rows = [_numbers(source, f'{key}.combination[{k}]', row, dep.size)
            for k, row in enumerate(combo_raw)]
    if len(rows) != base.size:
        raise _fail(source, f'{key}.combination', combo_raw,
                    f'{base.size} rows (one per base column) of {dep.size} numbers')
    combination = np.array(rows, dtype=float).reshape(base.size, dep.size)
    try:
        basis = kind.create(n, base, dep, combination)
    except NullspaceCollisionError as err:
        raise ConfigError(f'{source}: key {key!r}: {err}') from err
    unit = 'kg·m' if kind is GravityBasis else 'kg, kg·m, kg·m²'
    theta = _numbers(source, f'{key}.parameters',
                     _required(source, section, 'parameters', f'{key}.parameters'), base.size,
                     unit=unit)
    names = section.get('names', [])
    if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
        raise _fail(source, f'{key}.names', names, 'a list of strings')
    return basis, theta, tuple(names)


def _gravity(source: str, raw: Any, n: int
             ) -> tuple[GravityBasis | None, FloatArray | None, tuple[str, ...]]:
    """Return the gravity basis, parameters and names of the ``gravity`` key (or none)."""
    if raw is None:
        return None, None, ()
    return _basis(source, 'gravity', _mapping(source, 'gravity', raw, _GRAVITY_KEYS), n,
                  GravityBasis)


def _dynamics(source: str, raw: Any, n: int) -> DynamicsParameters | None:
    """Return the ``dynamics`` section (or None)."""
    if raw is None:
        return None
    section = _mapping(source, 'dynamics', raw, _DYNAMICS_KEYS)
    basis, theta, names = _basis(source, 'dynamics', section, n, DynamicBasis)
    std = None
    if section.get('std_error') is not None:
        std = _numbers(source, 'dynamics.std_error', section['std_error'], basis.size, low=0.0)
    armature = None
    if section.get('armature') is not None:
        armature = _numbers(source, 'dynamics.armature', section['armature'], n,
                            unit='kg·m²')
    cond = section.get('condition_number', math.nan)
    if cond is None:
        cond = math.nan
    if not is_number(cond):
        raise _fail(source, 'dynamics.condition_number', cond, 'a number')
    data = section.get('data') or {}
    if not isinstance(data, Mapping):
        raise _fail(source, 'dynamics.data', data, 'a mapping')
    delay = section.get('current_delay', 0.0)
    if not is_number(delay) or not 0.0 <= float(delay) <= 1.0:
        raise _fail(source, 'dynamics.current_delay', delay, 'a delay in [0, 1] s')
    return DynamicsParameters(basis, theta, std, names, armature, float(cond), dict(data),
                              float(delay))


def _parse(data: Any, source: str) -> CompensationParameters:
    top = _mapping(source, '', data, _TOP_KEYS)
    version = _required(source, top, 'format_version', 'format_version')
    if not is_number(version, integer=True) or version not in READABLE_VERSIONS:
        raise _fail(source, 'format_version', version, f'1 or {FORMAT_VERSION} (this reader\'s '
                    f'versions; a newer file needs a newer nullspace_collision)')
    if version < 2 and top.get('dynamics') is not None:
        raise _fail(source, 'dynamics', '...', 'no dynamics section in a version 1 file '
                    '(format_version: 2)')
    robot = _mapping(source, 'robot', _required(source, top, 'robot', 'robot'), _ROBOT_KEYS)
    names_raw = _required(source, robot, 'joint_names', 'robot.joint_names')
    if (not isinstance(names_raw, list) or not names_raw
            or not all(isinstance(x, str) and x for x in names_raw)
            or len(set(names_raw)) != len(names_raw)):
        raise _fail(source, 'robot.joint_names', names_raw, 'a list of distinct joint names')
    names = tuple(names_raw)
    n = len(names)
    urdf = robot.get('urdf', '')
    sha = robot.get('kinematics_sha256', '')
    for key, value in (('robot.urdf', urdf), ('robot.kinematics_sha256', sha)):
        if not isinstance(value, str):
            raise _fail(source, key, value, 'a string')
    unit = top.get('effort_unit', 'current')
    if unit not in ('current', 'torque'):
        raise _fail(source, 'effort_unit', unit, "'current' or 'torque'")
    constants = _numbers(source, 'torque_constants',
                         _required(source, top, 'torque_constants', 'torque_constants'), n,
                         low=0.0, low_open=True, unit='N·m/A')
    flags_raw = top.get('torque_constants_identified', [True] * n)
    if (not isinstance(flags_raw, list) or len(flags_raw) != n
            or not all(isinstance(x, bool) for x in flags_raw)):
        raise _fail(source, 'torque_constants_identified', flags_raw, f'{n} true/false values')
    flags = np.array(flags_raw, dtype=bool)
    flags.setflags(write=False)
    friction = _friction(source, top['friction'], n) if top.get('friction') is not None \
        else None
    basis, theta, gravity_names = _gravity(source, top.get('gravity'), n)
    dynamics = _dynamics(source, top.get('dynamics'), n)
    statistics = top.get('statistics') or {}
    provenance = top.get('provenance') or {}
    for key, value in (('statistics', statistics), ('provenance', provenance)):
        if not isinstance(value, Mapping):
            raise _fail(source, key, value, 'a mapping')
    return CompensationParameters(
        joint_names=names, torque_constants=constants, torque_constants_identified=flags,
        friction=friction, gravity_basis=basis, gravity_parameters=theta, effort_unit=unit,
        urdf=urdf, kinematics_sha256=sha, gravity_names=gravity_names,
        statistics=dict(statistics), provenance=dict(provenance), dynamics=dynamics,
        source=source)


def load_compensation(path: str | Path) -> CompensationParameters:
    """Read and validate an identified-parameters file.

    Args:
        path: the YAML file.

    Returns:
        The parameters.

    Raises:
        ConfigError: the file is missing, not YAML, of another format version, or a key is
            missing or holds a bad value (the message names the key and the value).
    """
    file = Path(path)
    source = str(file)
    return _parse(_load(file, 'the compensation parameters file'), source)


def _load(file: Path, what: str) -> Any:
    """Return the YAML content of ``file``; a missing one is ``<file>: <what> does not exist``."""
    try:
        return load_yaml(file)
    except YamlFileError as err:
        if err.missing:
            raise ConfigError(f'{file}: {what} does not exist') from err
        raise


def identified_overrides(path: str | Path, *, relative_to: str | Path | None = None
                         ) -> dict[str, Any]:
    """Return the detector parameters that switch a configuration to an identified file.

    The file supplies the gravity, the torque constants and (when it holds one) the friction
    model, so a threshold calibrated with it only holds with all three switched together.

    Args:
        path: the identified-parameters file.
        relative_to: write ``gravity_parameters`` relative to this folder (for a params file
            that travels with it); absolute when None.

    Raises:
        ConfigError: the file cannot be read or is invalid.
    """
    compensation = load_compensation(path)
    resolved = Path(path).resolve()
    where = (os.path.relpath(resolved, Path(relative_to).resolve()) if relative_to is not None
             else str(resolved))
    return {'gravity_compensation': 'identified', 'gravity_parameters': where,
            'effort_unit': compensation.effort_unit,
            'friction_compensation': compensation.friction is not None}


def _floats(values: ArrayLike) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=float).reshape(-1)]


def _plain(value: Any) -> Any:
    """Return ``value`` with numpy scalars and arrays turned into plain Python for YAML."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        number = float(value)
        return None if math.isnan(number) else number
    return value


class _Dumper(yaml.SafeDumper):
    """Block style for mappings, flow style for lists of scalars (one line per vector)."""


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flow = all(not isinstance(v, (list, dict)) for v in data)
    return dumper.represent_sequence('tag:yaml.org,2002:seq', data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


def to_mapping(params: CompensationParameters) -> dict[str, Any]:
    """Return the file content of ``params`` as plain Python (format version 2)."""
    out: dict[str, Any] = {
        'format_version': FORMAT_VERSION,
        'robot': {'urdf': params.urdf, 'kinematics_sha256': params.kinematics_sha256,
                  'joint_names': list(params.joint_names)},
        'effort_unit': params.effort_unit,
        'torque_constants': _floats(params.torque_constants),
        'torque_constants_identified': [bool(x) for x in params.torque_constants_identified],
    }
    if params.friction is not None:
        out['friction'] = {'s': _floats(params.friction.s),
                           'alpha': _floats(params.friction.alpha),
                           'viscous': _floats(params.friction.viscous)}
    if params.gravity_basis is not None and params.gravity_parameters is not None:
        basis = params.gravity_basis
        out['gravity'] = {
            'regressor': REGRESSOR,
            'base_columns': [int(c) for c in basis.base_columns],
            'dependent_columns': [int(c) for c in basis.dependent_columns],
            'combination': [_floats(row) for row in basis.combination],
            'parameters': _floats(params.gravity_parameters),
            'names': list(params.gravity_names),
        }
    if params.dynamics is not None:
        out['dynamics'] = _dynamics_mapping(params.dynamics)
    if params.statistics:
        out['statistics'] = _plain(params.statistics)
    if params.provenance:
        out['provenance'] = _plain(params.provenance)
    return out


def _dynamics_mapping(dyn: DynamicsParameters) -> dict[str, Any]:
    """Return the ``dynamics`` section of ``dyn`` as plain Python."""
    basis = dyn.basis
    out: dict[str, Any] = {
        'regressor': DYNAMIC_REGRESSOR,
        'base_columns': [int(c) for c in basis.base_columns],
        'dependent_columns': [int(c) for c in basis.dependent_columns],
        'combination': [_floats(row) for row in basis.combination],
        'parameters': _floats(dyn.parameters),
        'names': list(dyn.names),
    }
    if dyn.std_error is not None:
        out['std_error'] = _floats(dyn.std_error)
    if dyn.armature is not None:
        out['armature'] = _floats(dyn.armature)
    out['condition_number'] = _plain(float(dyn.condition_number))
    out['current_delay'] = float(dyn.current_delay)
    if dyn.data:
        out['data'] = _plain(dyn.data)
    return out


HEADER = (
    '# SPDX-License-Identifier: BSD-3-Clause\n'
    '# Identified compensation parameters (nullspace_collision, format version {version}).\n'
    '# Written by `nullspace-collision identify`; read with load_compensation(). SI units:\n'
    '# torque constants N·m/A, friction S A, alpha s/rad, viscous N·m·s/rad, gravity kg·m,\n'
    '# dynamics kg, kg·m, kg·m² (10 per body, then the armatures).\n'
)


def save_compensation(path: str | Path, params: CompensationParameters) -> Path:
    """Write ``params`` to ``path`` (format version 2); the directory must exist.

    Args:
        path: the YAML file to write (replaced if it exists).
        params: the parameters.

    Returns:
        The path written.

    Raises:
        ConfigError: the directory does not exist.
    """
    file = Path(path)
    if not file.parent.is_dir():
        raise ConfigError(f'{file}: the directory {file.parent} does not exist')
    body = yaml.dump(to_mapping(params), Dumper=_Dumper, sort_keys=False, allow_unicode=True,
                     width=99)
    file.write_text(HEADER.format(version=FORMAT_VERSION) + body, encoding='utf-8')
    return file
