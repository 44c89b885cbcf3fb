# SPDX-License-Identifier: BSD-3-Clause
"""The detector's configuration: every parameter declared once, one loader, one dataclass.

Each parameter of the ``detector`` node is declared once, in :data:`PARAMETERS` (name, type,
default, unit and range, whether it may change while running, description). Everything else
is derived from that declaration (:mod:`nullspace_collision.parameter_specs`): the fields of
the frozen :class:`DetectorConfig`, the checks of :func:`check_value`, the ROS parameter
descriptors (:mod:`nullspace_collision.nodes.parameters`) and the docs' table
(:func:`~nullspace_collision.parameter_specs.parameter_table`;
``python -m nullspace_collision.config`` prints it).

:meth:`DetectorConfig.from_mapping` validates a mapping of parameters in one place, whatever it
came from (a ROS parameter set, a ``--params-file`` YAML with ``/**: ros__parameters:``, or a
plain YAML mapping), and :func:`build_pipeline` turns the result into the core objects. Bad
values raise :class:`~nullspace_collision.exceptions.InvalidValue` or
:class:`~nullspace_collision.exceptions.ConfigError`, naming the parameter and the value.

File parameters (``robot_description_file``, ``gravity_parameters``) accept the forms of
:func:`~nullspace_collision.package_files.resolve_file`. An empty ``robot_description_file``
is the shipped ``config/xarm6.urdf``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .arrays import FloatArray
from .core.compensation import FrictionParameters, TorqueEstimator
from .core.detector import CollisionDetector, DetectionPipeline
from .core.dynamics import MomentumObserver
from .core.model import RobotModel
from .core.nullspace import NullSpaceProjector, task_space_metric
from .core.task_force import TaskForceChannel
from .exceptions import ConfigError, InvalidValue, NullspaceCollisionError, UnknownName
from .held_stderr import HeldStderr
from .package_files import existing_file, package_root, resolve_file, shipped_urdf
from .parameter_specs import (
    LIVE_PARAMETERS,
    PARAMETERS,
    ROS_STANDARD_PARAMETERS,
    SPECS,
    ParameterSpec,
    parameter_table,
)
from .values import load_yaml

__all__ = [
    'LIVE_PARAMETERS',
    'PARAMETERS',
    'SPECS',
    'DetectorConfig',
    'HeldStderr',
    'ParameterSpec',
    'build_estimator',
    'build_observer',
    'build_model',
    'build_pipeline',
    'check_value',
    'config_fields',
    'load_detector_config',
    'package_root',
    'parameter_table',
    'resolve_file',
    'shipped_urdf',
    'to_model_order',
    'unknown_parameters',
]



# -- value checks --------------------------------------------------------------------------
def check_value(name: str, value: Any) -> Any:
    """Return ``value`` of parameter ``name`` checked and normalised (tuples for lists).

    Only the value's own domain is checked here; checks that involve several parameters are
    in :meth:`DetectorConfig.from_mapping`.

    Args:
        name: a parameter of :data:`PARAMETERS`.
        value: the value as YAML or ROS gives it (ints are accepted for numbers, whole floats
            for integers).

    Returns:
        ``float``, ``int``, ``bool``, ``str``, or a tuple of floats or strings.

    Raises:
        ConfigError: ``name`` is not a parameter.
        InvalidValue: the value has the wrong type or is out of its domain.
    """
    spec = SPECS.get(name)
    if spec is None:
        valid = ', '.join(sorted(SPECS))
        raise ConfigError(f'unknown parameter {name!r}; valid: {valid}')
    kind = spec.kind
    if kind == 'float':
        return spec.number.check(name, value)
    if kind == 'int':
        return int(spec.number.check(name, value))
    if kind == 'bool':
        if not isinstance(value, (bool, np.bool_)):
            raise InvalidValue(name, repr(value), 'true or false')
        return bool(value)
    if kind == 'str':
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise InvalidValue(name, repr(value), spec.expected())
        return value
    if value is None:
        return ()
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise InvalidValue(name, repr(value), spec.expected())
    items = list(value)
    if kind == 'strs':
        if not all(isinstance(v, str) for v in items):
            raise InvalidValue(name, items, 'a list of strings')
        return tuple(items)
    return tuple(spec.number.check(f'{name}[{i}]', v) for i, v in enumerate(items))


# -- the configuration ---------------------------------------------------------------------
def _parameter_fields(cls: type) -> type:
    """Give ``cls`` one field per parameter of :data:`PARAMETERS`; make it a frozen dataclass.

    The fields, their types and the docstring's attribute list come from the declaration, so
    a parameter is written once. ``source`` (where the values came from) is the last field.
    """
    annotations = {spec.name: spec.python_type() for spec in PARAMETERS}
    annotations['source'] = str
    cls.__annotations__ = annotations
    cls.source = field(default='defaults', compare=False)  # type: ignore[attr-defined]
    lines = [f'        {spec.name}: {spec.ros_description()}.' for spec in PARAMETERS]
    lines.append('        source: where the values came from (a file, ``ROS parameters``...).')
    cls.__doc__ = f'{cls.__doc__}\n    Attributes:\n' + '\n'.join(lines) + '\n'
    return dataclass(frozen=True)(cls)


@_parameter_fields
class DetectorConfig:
    """The detector's validated configuration: one field per parameter of :data:`PARAMETERS`.

    Build it with :meth:`from_mapping` or :func:`load_detector_config`, never directly: those
    validate. Per-joint lists follow ``joint_names``; paths are absolute. Lists are tuples.
    """

    if TYPE_CHECKING:  # the fields are made from PARAMETERS at import time
        source: str

        def __init__(self, **values: Any) -> None: ...

        def __getattr__(self, name: str) -> Any: ...

    @classmethod
    def from_mapping(
        cls,
        values: Mapping[str, Any],
        *,
        source: str = 'parameters',
        base_dir: Path | None = None,
        strict: bool = True,
    ) -> DetectorConfig:
        """Return the validated configuration of ``values``; missing parameters take defaults.

        Args:
            values: parameter name to value (ROS or YAML types; ints pass for numbers).
            source: where the values came from, for messages.
            base_dir: directory relative file parameters are relative to (the YAML file's),
                or None (current directory, then the package's ``config``).
            strict: refuse unknown parameter names (else they are ignored; the caller may
                use :func:`unknown_parameters` to warn).

        Returns:
            The configuration.

        Raises:
            ConfigError: an unknown parameter (``strict``), a missing file, or parameters
                that contradict each other.
            InvalidValue: a value out of its domain (names the parameter and the value).
        """
        if strict:
            unknown = unknown_parameters(values)
            if unknown:
                valid = ', '.join(spec.name for spec in PARAMETERS)
                raise ConfigError(f'{source}: unknown parameter {unknown[0]!r}; valid: {valid}')
        out: dict[str, Any] = {}
        for spec in PARAMETERS:
            raw = values.get(spec.name, spec.default)
            out[spec.name] = check_value(spec.name, raw)
        _check_joint_names(out['joint_names'])
        n = len(out['joint_names'])
        if len(out['tcp_offset']) != 3:
            raise InvalidValue('tcp_offset', list(out['tcp_offset']), 'three numbers [m]')
        if not out['tip_frame']:
            raise InvalidValue('tip_frame', "''", 'a frame name of the URDF')
        _check_directions(out['task_directions'], n)
        _check_statistic(out, n)
        _check_task_force(out)
        _check_efforts(out, n)
        _check_files(out, base_dir)
        return cls(**out, source=source)

    @classmethod
    def default(cls) -> DetectorConfig:
        """Return the configuration with every parameter at its default."""
        return cls.from_mapping({}, source='defaults')

    def with_changes(self, changes: Mapping[str, Any]) -> DetectorConfig:
        """Return a new, fully re-validated configuration with ``changes`` applied.

        Raises:
            ConfigError, InvalidValue: as :meth:`from_mapping`; ``self`` is unchanged.
        """
        values = self.to_parameters()
        values.update(changes)
        return DetectorConfig.from_mapping(values, source=self.source)

    def to_parameters(self) -> dict[str, Any]:
        """Return the parameters as ROS holds them (lists of floats, plain types)."""
        out: dict[str, Any] = {}
        for spec in PARAMETERS:
            value = getattr(self, spec.name)
            out[spec.name] = list(value) if isinstance(value, tuple) else value
        return out

    def unused_parameters(self) -> list[str]:
        """Return the parameters that are set but play no part (for a warning).

        With ``gravity_compensation: identified`` the torque constants and the friction come
        from the ``gravity_parameters`` file; ``torque_constants``, ``friction_s`` and
        ``friction_alpha`` are then not used. Without friction compensation the friction
        lists are not used either.
        """
        out = []
        if self.gravity_compensation == 'identified':
            out += [name for name in ('torque_constants', 'friction_s', 'friction_alpha')
                    if getattr(self, name)]
        elif not self.friction_compensation:
            out += [name for name in ('friction_s', 'friction_alpha')
                    if any(getattr(self, name))]
        if self.gravity_compensation != 'identified' and self.gravity_parameters:
            out.append('gravity_parameters')
        return out

    @property
    def directions(self) -> FloatArray | None:
        """The task directions ``V`` as columns (6, m), or None for the full task space."""
        if not self.task_directions:
            return None
        v = np.array(self.task_directions, dtype=float).reshape(-1, 6).T
        v.setflags(write=False)
        return v


def unknown_parameters(values: Mapping[str, Any]) -> list[str]:
    """Return the names in ``values`` that are not detector parameters (ROS's own excepted)."""
    return [k for k in values if k not in SPECS and k not in ROS_STANDARD_PARAMETERS]


def _check_joint_names(names: tuple[str, ...]) -> None:
    if not names:
        raise InvalidValue('joint_names', '[]', 'the names of the arm joints')
    if any(not name for name in names):
        raise InvalidValue('joint_names', list(names), 'non-empty names')
    repeated = [name for i, name in enumerate(names) if name in names[:i]]
    if repeated:
        dup = repeated[0]
        raise InvalidValue('joint_names', list(names), f'distinct names ({dup!r} repeats)')


def _check_directions(flat: tuple[float, ...], joints: int) -> None:
    if not flat:
        if joints <= 6:
            raise InvalidValue('task_directions', '[] (the full 6-D task space)',
                               f'at most {joints - 1} directions: {joints} joints leave no '
                               f'static redundancy in the full task space')
        return
    if len(flat) % 6:
        raise InvalidValue('task_directions', list(flat),
                           f'a multiple of 6 numbers (m directions of 6), got {len(flat)}')
    v = np.array(flat, dtype=float).reshape(-1, 6)
    for i, row in enumerate(v):
        if not np.any(row):
            raise InvalidValue('task_directions', list(flat),
                               f'non-zero directions (direction {i} is all zeros)')
    try:
        task_space_metric(v.T, 6)
    except NullspaceCollisionError as err:
        detail = getattr(err, 'value', err)
        raise InvalidValue('task_directions', list(flat),
                           f'linearly independent directions (got {detail})') from err
    if v.shape[0] >= joints:
        raise InvalidValue('task_directions', list(flat),
                           f'fewer than {joints} directions (m < n): with {v.shape[0]} a tool '
                           f'force explains every torque and nothing can be detected')


def _check_task_force(out: dict[str, Any]) -> None:
    """Refuse task-force limits whose count is neither 1 nor the number of directions."""
    directions = len(out['task_directions']) // 6 or 6
    for name in ('max_task_force', 'max_task_force_rate'):
        count = len(out[name])
        if count not in (0, 1, directions):
            raise InvalidValue(name, list(out[name]),
                               f'1 value or {directions} (one per task direction), got {count}')


def _check_statistic(out: dict[str, Any], n: int) -> None:
    covariance = out['noise_covariance']
    if out['statistic'] != 'whitened':
        if covariance:
            raise InvalidValue('noise_covariance', f'{len(covariance)} numbers',
                               "nothing unless statistic is 'whitened' (set statistic: "
                               'whitened, or leave noise_covariance empty)')
        return
    if out['projection'] != 'orthogonal':
        raise InvalidValue('projection', repr(out['projection']),
                           "'orthogonal' with statistic 'whitened' (the generalised least "
                           'squares is the orthogonal projection in whitened coordinates)')
    if len(covariance) != n * n:
        raise InvalidValue('noise_covariance', f'{len(covariance)} numbers',
                           f"{n * n} numbers (n x n, joint_names order) for statistic "
                           "'whitened': calibrate --statistic whitened writes them")


def _check_efforts(out: dict[str, Any], n: int) -> None:
    constants = out['torque_constants']
    if out['gravity_compensation'] == 'identified':
        # The identified file holds torque constants and friction fitted together with the
        # gravity parameters; the per-joint parameters are not used (see unused_parameters).
        return
    if constants and len(constants) != n:
        raise InvalidValue('torque_constants', list(constants),
                           f'{n} numbers [N·m/A], one per joint of joint_names')
    if any(k == 0.0 for k in constants):
        raise InvalidValue('torque_constants', list(constants),
                           'non-zero numbers [N·m/A] (negative where current and torque have '
                           'opposite signs)')
    if out['effort_unit'] == 'current' and not constants:
        raise InvalidValue('torque_constants', '[]',
                           f"{n} torque constants [N·m/A] when effort_unit is 'current'")
    if out['friction_compensation']:
        if not constants:
            raise InvalidValue('torque_constants', '[]',
                               f'{n} torque constants [N·m/A] when friction_compensation is '
                               f'true (the friction model is K_tau S (...))')
        if out['friction_viscous'] and len(out['friction_viscous']) != n:
            raise InvalidValue('friction_viscous', list(out['friction_viscous']),
                               f'{n} numbers [N·m·s/rad], one per joint of joint_names, or none')
        for name in ('friction_s', 'friction_alpha'):
            if len(out[name]) != n:
                raise InvalidValue(name, list(out[name]),
                                   f'{n} numbers, one per joint of joint_names, when '
                                   f'friction_compensation is true')



def _check_files(out: dict[str, Any], base_dir: Path | None) -> None:
    out['robot_description_file'] = existing_file(
        out['robot_description_file'] or str(shipped_urdf()), 'robot_description_file',
        base_dir)
    if out['gravity_compensation'] == 'identified':
        if not out['gravity_parameters']:
            raise InvalidValue('gravity_parameters', "''",
                               "a parameters file when gravity_compensation is "
                               "'identified'")
        out['gravity_parameters'] = existing_file(out['gravity_parameters'],
                                                  'gravity_parameters', base_dir)


# -- YAML ------------------------------------------------------------------------------------
def _sections(data: Mapping[str, Any], node_name: str) -> list[str] | None:
    """Return the keys of the ``ros__parameters`` sections for ``node_name``, or None."""
    ros = [k for k, v in data.items() if isinstance(v, Mapping) and 'ros__parameters' in v]
    if not ros:
        return None
    wild = [k for k in ros if str(k).strip('/') in ('**', '*')]
    named = [k for k in ros if str(k).strip('/').split('/')[-1] == node_name]
    return wild + named


def load_detector_config(path: str | Path, node_name: str = 'detector') -> DetectorConfig:
    """Return the validated configuration in a YAML file.

    The file is either a ROS parameter file (``/**:`` or ``<node_name>:`` sections with
    ``ros__parameters:``; later sections override earlier ones, wildcards first) or a plain
    mapping of parameter names to values. Relative paths in it are relative to the file.

    Args:
        path: the YAML file.
        node_name: the node whose section to read in a ROS parameter file.

    Returns:
        The configuration.

    Raises:
        ConfigError: the file is missing, not YAML, has no section for the node, or names an
            unknown parameter.
        InvalidValue: a value out of its domain.
    """
    file = Path(path)
    data = load_yaml(file)
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f'{file}: expected a mapping of parameters, got {type(data).__name__}')
    keys = _sections(data, node_name)
    if keys is None:
        values: dict[str, Any] = dict(data)
    else:
        if not keys:
            found = ', '.join(map(str, data))
            raise ConfigError(f'{file}: no ros__parameters section for node {node_name!r} '
                              f'(sections: {found}; use /** or {node_name})')
        values = {}
        for key in keys:
            section = data[key]['ros__parameters']
            if not isinstance(section, Mapping):
                raise ConfigError(f'{file}: {key}.ros__parameters is not a mapping')
            values.update(section)
    return DetectorConfig.from_mapping(values, source=str(file), base_dir=file.parent)



# -- building the core objects ---------------------------------------------------------------
def build_model(config: DetectorConfig) -> RobotModel:
    """Return the robot model of ``config``, its joints checked against ``joint_names``.

    Raises:
        ConfigError: the URDF is unreadable, ``tip_frame`` is not one of its frames, or
            ``joint_names`` are not the joints that move ``tip_frame``.
    """
    try:
        with HeldStderr():
            model = RobotModel.from_urdf(config.robot_description_file, config.tip_frame,
                                         config.tcp_offset)
    except UnknownName as err:
        raise ConfigError(f'tip_frame: {config.tip_frame!r} is not a frame of '
                          f'{config.robot_description_file} ({err})') from err
    given, known = set(config.joint_names), set(model.joint_names)
    if given != known:
        strange = [name for name in config.joint_names if name not in known]
        if strange:
            detail = f'{strange[0]!r} is not a joint between the base and {config.tip_frame}'
        else:
            detail = f'missing {sorted(known - given)}'
        raise ConfigError(f'joint_names: {list(config.joint_names)} is invalid: {detail} of '
                          f'{config.robot_description_file} (joints: '
                          f'{", ".join(model.joint_names)})')
    return model


def to_model_order(config: DetectorConfig, model: RobotModel,
                   values: Sequence[float]) -> FloatArray:
    """Return a per-joint list given in ``joint_names`` order, in model joint order."""
    out = np.empty(model.n)
    out[model.joint_index(config.joint_names)] = np.asarray(values, dtype=float)
    return out


def build_estimator(config: DetectorConfig, model: RobotModel) -> TorqueEstimator:
    """Return the :class:`TorqueEstimator` of ``config`` on ``model``.

    With ``gravity_compensation: identified`` the torque constants, the friction (when
    ``friction_compensation`` is true) and the gravity come from the identified parameters
    file ``gravity_parameters`` (:mod:`nullspace_collision.compensation_file`), checked
    against the model's joints and kinematics.

    Raises:
        ConfigError: the identified parameters cannot be used with this model.
        InvalidValue: a per-joint value out of its domain.
    """
    if config.gravity_compensation == 'identified':
        from .compensation_file import load_compensation

        path = config.gravity_parameters
        try:
            parameters = load_compensation(path)
            if config.friction_compensation and parameters.friction is None:
                raise ConfigError('the file holds no friction parameters; set '
                                  'friction_compensation to false')
            if parameters.gravity_basis is None:
                raise ConfigError('the file holds no gravity parameters')
            return parameters.estimator(model, config.effort_unit, gravity='identified',
                                        friction=config.friction_compensation)
        except ConfigError as err:
            text = str(err)
            detail = text if text.startswith(path) else f'{path}: {text}'
            raise ConfigError(f'gravity_parameters: {detail}') from err
    constants = (to_model_order(config, model, config.torque_constants)
                 if config.torque_constants else None)
    friction = None
    if config.friction_compensation:
        friction = FrictionParameters.create(
            model.n, to_model_order(config, model, config.friction_s),
            to_model_order(config, model, config.friction_alpha),
            to_model_order(config, model, config.friction_viscous)
            if config.friction_viscous else None)
    return TorqueEstimator(model, effort_unit=config.effort_unit, torque_constants=constants,
                           gravity=config.gravity_compensation, friction=friction)


def build_pipeline(config: DetectorConfig, model: RobotModel | None = None) -> DetectionPipeline:
    """Return the :class:`DetectionPipeline` that ``config`` describes.

    Args:
        config: the validated configuration.
        model: the model, if already built with :func:`build_model`.

    Returns:
        The pipeline (fresh decision state).

    Raises:
        ConfigError, InvalidValue: the configuration does not fit the URDF.
    """
    model = build_model(config) if model is None else model
    estimator = build_estimator(config, model)
    covariance = None
    if config.statistic == 'whitened':
        order = model.joint_index(config.joint_names)
        n = len(order)
        given = np.asarray(config.noise_covariance, dtype=float).reshape(n, n)
        covariance = np.empty((n, n))
        covariance[np.ix_(order, order)] = given
    projection = 'whitened' if config.statistic == 'whitened' else config.projection
    try:
        projector = NullSpaceProjector(6, model.n, config.directions, projection=projection,
                                       noise_covariance=covariance)
    except NullspaceCollisionError as err:
        if getattr(err, 'field', '') == 'noise_covariance':
            raise InvalidValue('noise_covariance', f'{len(config.noise_covariance)} numbers',
                               str(err)) from err
        raise InvalidValue('task_directions', list(config.task_directions), str(err)) from err
    detector = CollisionDetector(config.threshold, config.debounce_samples, config.latch)
    norms = np.ones(6) if projector.directions is None else \
        np.linalg.norm(projector.directions, axis=0)
    channel = TaskForceChannel(norms, config.max_task_force, config.max_task_force_rate,
                               config.task_force_rate_window)
    return DetectionPipeline(model, estimator, projector, detector,
                             task_frame=config.task_frame, gain_limit=config.gain_limit,
                             observer=build_observer(config, model), task_force=channel)


def build_observer(config: DetectorConfig, model: RobotModel) -> MomentumObserver | None:
    """Return the momentum observer of ``dynamics: momentum_observer`` (else None).

    Its inertia and Coriolis matrices are the identified dynamics when
    ``gravity_parameters`` holds them (``identify --dynamics``), else the URDF's (which lack
    the motors' armature: the diagnostics say which, ``observer model``), and it aligns the
    motion with the currents by the delay identified with them. A gap in the input longer
    than ``stale_timeout`` restarts it.

    Raises:
        ConfigError: the identified dynamics do not fit the model.
    """
    if config.dynamics != 'momentum_observer':
        return None
    dynamic, delay = model, 0.0
    if config.gravity_compensation == 'identified':
        from .compensation_file import load_compensation

        parameters = load_compensation(config.gravity_parameters)
        if parameters.dynamics is not None:
            try:
                dynamic = parameters.dynamic_model(model)
            except ConfigError as err:
                raise ConfigError(f'gravity_parameters: {err}') from err
            delay = parameters.dynamics.current_delay
    return MomentumObserver(dynamic, config.observer_gain, max_gap=config.stale_timeout,
                            delay=delay)


def config_fields() -> tuple[str, ...]:
    """Return the names of :class:`DetectorConfig`'s parameter fields, in declaration order."""
    return tuple(f.name for f in fields(DetectorConfig) if f.name != 'source')


if __name__ == '__main__':
    print(parameter_table(), end='')
