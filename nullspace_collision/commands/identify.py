# SPDX-License-Identifier: BSD-3-Clause
"""``nullspace-collision identify``: the paper's three-step identification from recorded bags.

::

    nullspace-collision identify --friction FRICTION_BAG --torque-constants STATIC_BAG
        --payloads PAYLOADS.yaml --gravity SLOW_BAG -o config/identified/my_arm.yaml

Each step may run alone; the values it does not identify come from ``--prior`` (an
identified-parameters file, or the nominal parameters, ``config/xarm6_nominal.yaml`` by
default). The steps run in the order that works when everything is unknown: friction (in
current units, needs nothing), torque constants (payload differences at fixed postures, need
nothing), gravity (needs both). See :mod:`nullspace_collision.core.identification`.

``--dynamics BAG`` adds the dynamic identification (base inertial parameters, armatures,
friction) from a fast excitation, periodic (``--period S`` or detected) or not, after the other
steps (it needs the torque constants and the friction steepness); ``--validate BAG`` reports
the torque RMS per joint of the identified and of the nominal model on a held-out recording.

Prints every estimate with its standard error and the condition number of each regression;
``--json`` prints the same as JSON. Data that cannot determine the parameters is refused with
a message that says which motion is missing.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
import json
import math
from pathlib import Path
import sys
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from .. import __version__
from ..arrays import FloatArray
from ..compensation_file import (
    CompensationParameters,
    DynamicsParameters,
    kinematics_fingerprint,
    load_compensation,
    save_compensation,
)
from ..config import HeldStderr
from ..core.basis import GravityBasis
from ..core.compensation import FrictionParameters
from ..core.identification import (
    DynamicFit,
    DynamicValidation,
    FrictionFit,
    GravityFit,
    TorqueConstantFit,
    finite_or_none,
    identify_dynamics,
    identify_friction,
    identify_gravity,
    identify_torque_constants,
    smoothed_derivative,
    validate_dynamics,
)
from ..core.model import RobotModel
from ..exceptions import BagFormatError, ConfigError, InvalidValue, YamlFileError
from ..payload_file import PayloadSegment, load_payloads, payload_arrays
from ..values import load_yaml
from . import options

__all__ = [
    'IdentifyResult',
    'Prior',
    'Recording',
    'add_arguments',
    'command',
    'format_report',
    'identify',
    'load_prior',
    'result_to_dict',
]


#: Window of the offline differentiation when a bag has no velocities [s].
VELOCITY_WINDOW = 0.05


@dataclass(frozen=True)
class Recording:
    """Joint states of one recording, in model joint order, SI units.

    Attributes:
        name: a short name for messages and provenance (the bag's file name).
        stamp_ns: time stamps [ns], (T,), strictly increasing.
        t: time since the first sample [s], (T,).
        q: positions [rad], (T, n).
        dq: velocities [rad/s], (T, n) (reported, or differentiated offline).
        effort: motor currents [A] (or torques), (T, n).
        velocity_source: ``'reported'`` or ``'differentiated'``.
    """

    name: str
    stamp_ns: NDArray[np.int64]
    t: FloatArray
    q: FloatArray
    dq: FloatArray
    effort: FloatArray
    velocity_source: str = 'reported'

    @classmethod
    def from_arrays(cls, name: str, stamp_ns: Any, q: Any, dq: Any | None,
                    effort: Any) -> Recording:
        """Return a recording from arrays; NaN or missing velocities are differentiated.

        Raises:
            BagFormatError: time stamps go back, or positions or efforts are missing.
        """
        stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        qa = np.asarray(q, dtype=float)
        ea = np.asarray(effort, dtype=float)
        if stamps.size < 2:
            raise BagFormatError(f'{name}: {stamps.size} joint states, expected a recording')
        keep = np.concatenate([[True], np.diff(stamps) > 0])
        if np.any(np.diff(stamps[keep]) <= 0):
            raise BagFormatError(f'{name}: joint state stamps go back in time')
        stamps, qa, ea = stamps[keep], qa[keep], ea[keep]
        for label, arr in (('position', qa), ('effort', ea)):
            if not np.all(np.isfinite(arr)):
                rows = int(np.count_nonzero(~np.all(np.isfinite(arr), axis=1)))
                raise BagFormatError(f'{name}: {rows} joint states lack {label} values for '
                                     f'some arm joint')
        t = (stamps - stamps[0]) * 1e-9
        source = 'reported'
        va = None if dq is None else np.asarray(dq, dtype=float)[keep]
        if va is None or not np.all(np.isfinite(va)):
            va = smoothed_derivative(t, qa, VELOCITY_WINDOW)
            source = 'differentiated'
        return cls(name, stamps, t, qa, va, ea, source)

    @classmethod
    def from_bag(cls, path: str | Path, joint_names: Sequence[str],
                 topic: str | None = None) -> Recording:
        """Read a bag's JointState topic (joints matched by name) with the bag library.

        Raises:
            BagFormatError: the bag cannot be read or lacks positions or efforts.
        """
        from ..bag.reader import read_joint_states

        arrays = read_joint_states(path, topic, joint_names)
        return cls.from_arrays(Path(path).name, arrays.stamp_ns, arrays.position,
                               arrays.velocity, arrays.effort)


@dataclass(frozen=True)
class Prior:
    """What is known before identification: the values a step does not identify.

    Attributes:
        torque_constants: ``K_tau`` [N·m/A], (n,).
        friction: friction parameters, or None.
        gravity_basis: identified gravity basis, or None (URDF gravity).
        gravity_parameters: its parameters, or None.
        source: where the values came from.
    """

    torque_constants: FloatArray
    friction: FrictionParameters | None = None
    gravity_basis: GravityBasis | None = None
    gravity_parameters: FloatArray | None = None
    source: str = 'nominal'


def load_prior(path: str | Path | None, model: RobotModel) -> Prior:
    """Load prior values: an identified-parameters file, or nominal parameters.

    Args:
        path: a file written by ``identify``, a nominal-parameters YAML (the keys of
            ``config/xarm6_nominal.yaml``), or None for the shipped nominal parameters.
        model: the robot model (joint order).

    Raises:
        ConfigError: the file cannot be read or does not fit the model.
    """
    if path is not None:
        file = Path(path)
        try:
            data = load_yaml(file)
        except YamlFileError as err:
            raise ConfigError(f'--prior: {err}') from err
        if isinstance(data, Mapping) and 'format_version' in data:
            params = load_compensation(file)
            params.check_model(model)
            return Prior(np.array(params.torque_constants), params.friction,
                         params.gravity_basis, params.gravity_parameters, source=file.name)
    from ..sim.nominal import load_nominal

    nominal = load_nominal(path)
    if tuple(nominal.joint_names) != model.joint_names:
        msg = (f'--prior: joint_names {list(nominal.joint_names)} of {nominal.source.name} '
               f'do not match the model\'s {list(model.joint_names)}')
        raise ConfigError(msg)
    friction = None
    if nominal.friction_compensation:
        friction = FrictionParameters.create(model.n, nominal.friction_s, nominal.friction_alpha)
    return Prior(np.array(nominal.torque_constants), friction, source=nominal.source.name)


@dataclass(frozen=True)
class IdentifyResult:
    """The outcome of :func:`identify`.

    Attributes:
        parameters: the merged parameters (identified where a step ran, prior elsewhere).
        friction: the friction fit, or None.
        torque_constants: the torque-constant fit, or None.
        gravity: the gravity fit, or None.
        prior: the prior used.
        notes: remarks for the user (joints kept at the prior, differentiated velocities).
        dynamics: the dynamic fit, or None.
        validation: its check on a held-out recording, or None.
    """

    parameters: CompensationParameters
    friction: FrictionFit | None
    torque_constants: TorqueConstantFit | None
    gravity: GravityFit | None
    prior: Prior
    notes: tuple[str, ...] = field(default=())
    dynamics: DynamicFit | None = None
    validation: DynamicValidation | None = None


def identify(
    model: RobotModel,
    *,
    friction: Recording | None = None,
    torque_constants: Recording | None = None,
    payloads: Sequence[PayloadSegment] | None = None,
    gravity: Recording | None = None,
    prior: Prior,
    offset: str = 'model',
    keep: Sequence[str] = (),
    reversal_speed: float = 0.05,
    margin: float = 0.1,
    urdf_name: str = '',
    dynamics: Recording | None = None,
    validation: Recording | None = None,
    period: float | None = None,
) -> IdentifyResult:
    """Run the steps given data for: friction, torque constants, gravity, dynamics.

    Args:
        model: the robot model (URDF).
        friction: per-joint sinusoids (currents).
        torque_constants: static postures with payloads (currents).
        payloads: which payload hung when, for ``torque_constants``.
        gravity: slow motion through many postures (currents).
        prior: values for what is not identified.
        offset: the friction step's gravity offset, ``'model'`` or ``'mean'``.
        keep: joints whose torque constant stays at the prior.
        reversal_speed: the gravity step's reversal exclusion speed [rad/s].
        margin: the gravity step's exclusion margin [s].
        urdf_name: the URDF's file name, for the parameters file.
        dynamics: a fast excitation of every joint (currents), for the dynamic fit.
        validation: a held-out recording to check the dynamic fit on.
        period: the period of the dynamic excitations [s] (None: detected).

    Returns:
        An :class:`IdentifyResult`.

    Raises:
        ConfigError: torque-constant data without payloads.
        InvalidValue: data that cannot determine the parameters (says what is missing).
    """
    recordings = {'friction': friction, 'torque_constants': torque_constants,
                  'gravity': gravity, 'dynamics': dynamics}
    notes = _check_recordings(recordings, validation)
    basis = GravityBasis.from_model(model)
    # 1. friction (current units; needs nothing else)
    fric_fit = None if friction is None else identify_friction(
        model, friction.t, friction.q, friction.dq, friction.effort,
        torque_constants=prior.torque_constants, basis=basis,
        offset=offset)  # type: ignore[arg-type]
    # 2. torque constants (payload differences; need nothing else)
    k_fit = _torque_constant_step(model, torque_constants, payloads, prior, keep)
    constants = np.array(prior.torque_constants if k_fit is None else k_fit.torque_constants,
                         dtype=float)
    notes.extend(() if k_fit is None else k_fit.notes)
    # friction in N·m·s/rad needs the final constants
    friction_params = prior.friction if fric_fit is None else fric_fit.parameters(constants)
    # 3. gravity (needs torque constants and friction)
    g_fit = None
    if gravity is not None:
        if friction_params is None:
            notes.append('gravity: no friction parameters (prior or identified): friction is '
                         'not subtracted')
        g_fit = identify_gravity(model, gravity.t, gravity.q, gravity.dq, gravity.effort,
                                 constants, friction_params, basis=basis,
                                 reversal_speed=reversal_speed, margin=margin)
    # 4. dynamics (needs torque constants and the friction steepness)
    d_fit, check = _dynamic_step(model, dynamics, validation, constants, friction_params,
                                 period)
    notes.extend(() if d_fit is None else d_fit.notes)
    friction_params = friction_params if d_fit is None else d_fit.friction
    statistics = _statistics(recordings, (fric_fit, k_fit, g_fit, d_fit), validation, check)
    identified = np.zeros(model.n, dtype=bool) if k_fit is None else k_fit.identified
    params = _parameters(model, constants, identified, friction_params, g_fit, prior,
                         statistics, recordings, urdf_name)
    if d_fit is not None:
        params = _with_dynamics(model, params, d_fit, g_fit is None)
    return IdentifyResult(params, fric_fit, k_fit, g_fit, prior, tuple(notes), d_fit, check)


def _check_recordings(recordings: Mapping[str, Recording | None],
                      validation: Recording | None) -> list[str]:
    """Refuse a run with nothing to do; return notes on recordings without velocities."""
    if all(rec is None for rec in recordings.values()):
        raise ConfigError('identify: nothing to do; give --friction, --torque-constants, '
                          '--gravity and/or --dynamics recordings')
    if validation is not None and recordings['dynamics'] is None:
        raise ConfigError('--validate: needs --dynamics (it checks the dynamic fit)')
    return [f'{rec.name}: no velocities in the bag; differentiated the positions (centred, '
            f'{VELOCITY_WINDOW * 1e3:.0f} ms window)' for rec in recordings.values()
            if rec is not None and rec.velocity_source == 'differentiated']


def _statistics(recordings: Mapping[str, Recording | None], fits: Sequence[Any],
                validation: Recording | None,
                check: DynamicValidation | None) -> dict[str, Any]:
    """Return the file's ``statistics``: each step's figures with its bag, and the check."""
    out = {key: {'bag': rec.name, **fit.to_dict()}
           for (key, rec), fit in zip(recordings.items(), fits, strict=True)
           if rec is not None and fit is not None}
    if check is not None and validation is not None:
        out['validation'] = {'bag': validation.name, **check.to_dict()}
    return out


def _dynamic_step(model: RobotModel, recording: Recording | None,
                  validation: Recording | None, constants: FloatArray,
                  friction: FrictionParameters | None, period: float | None
                  ) -> tuple[DynamicFit | None, DynamicValidation | None]:
    """Identify the dynamics from ``recording`` and check them on ``validation``, if given.

    Raises:
        ConfigError: no friction steepness to start from.
    """
    if recording is None:
        return None, None
    if friction is None:
        raise ConfigError('--dynamics: needs the friction steepness alpha: give --friction, '
                          'or a --prior with friction parameters')
    rec = recording
    fit = identify_dynamics(model, rec.t, rec.q, rec.dq, rec.effort, constants, friction,
                            period=period)
    fit = replace(fit, data={'bag': rec.name, 'velocity': rec.velocity_source, **fit.data})
    check = None
    if validation is not None:
        v = validation
        check = validate_dynamics(fit, model, v.t, v.q, v.dq, v.effort, constants, friction,
                                  period=period)
    return fit, check


def _with_dynamics(model: RobotModel, params: CompensationParameters, fit: DynamicFit,
                   fill_gravity: bool) -> CompensationParameters:
    """Return ``params`` with the dynamics section (and, if asked, the gravity it implies)."""
    section = DynamicsParameters(
        basis=fit.basis, parameters=_readonly(fit.parameters),
        std_error=_readonly(fit.std_error), names=fit.basis.names(model),
        armature=_readonly(fit.armature), condition_number=fit.regression.condition_number,
        data=dict(fit.data), current_delay=fit.current_delay)
    changes: dict[str, Any] = {'dynamics': section}
    if fill_gravity:
        # The equivalent model's gravity is the identified one; its static base parameters
        # let the static detector use it too.
        basis = GravityBasis.from_model(model)
        pi = fit.basis.equivalent_parameters(fit.basis.nominal_parameters(model),
                                             fit.parameters)
        changes.update(gravity_basis=basis,
                       gravity_parameters=_readonly(basis.base_parameters(pi[:10 * model.n])),
                       gravity_names=basis.names(model))
    return params.replace(**changes)


def _torque_constant_step(model: RobotModel, recording: Recording | None,
                          payloads: Sequence[PayloadSegment] | None, prior: Prior,
                          keep: Sequence[str]) -> TorqueConstantFit | None:
    """Identify the torque constants from ``recording`` and its payloads, if it is given.

    Raises:
        ConfigError: a recording without payloads.
    """
    if recording is None:
        return None
    if not payloads:
        raise ConfigError('--payloads: the torque-constant step needs the payload sidecar '
                          '(which mass hung on the flange when)')
    frames = {seg.frame for seg in payloads}
    mass, com = payload_arrays(payloads, recording.t)
    return identify_torque_constants(
        model, recording.t, recording.q, recording.dq, recording.effort, mass, com,
        prior=prior.torque_constants, keep=keep, frame=frames.pop())


def _parameters(model: RobotModel, constants: FloatArray, identified: Any,
                friction: FrictionParameters | None, gravity: GravityFit | None, prior: Prior,
                statistics: dict[str, Any], recordings: Mapping[str, Recording | None],
                urdf_name: str) -> CompensationParameters:
    """Return the merged parameters: identified where a step ran, the prior elsewhere."""
    basis, theta = prior.gravity_basis, prior.gravity_parameters
    if gravity is not None:
        basis, theta = gravity.basis, gravity.parameters
    provenance = {
        'tool': f'nullspace-collision identify {__version__}',
        'order': 'friction, torque constants, gravity, dynamics',
        'prior': prior.source,
        'inputs': {key: rec.name for key, rec in recordings.items() if rec is not None},
    }
    return CompensationParameters(
        joint_names=model.joint_names,
        torque_constants=_readonly(constants),
        torque_constants_identified=_readonly(np.array(identified, dtype=bool)),
        friction=friction,
        gravity_basis=basis,
        gravity_parameters=theta,
        effort_unit='current',
        urdf=urdf_name,
        kinematics_sha256=kinematics_fingerprint(model),
        gravity_names=basis.names(model) if basis is not None else (),
        statistics=statistics,
        provenance=provenance,
    )


def _readonly(arr: Any) -> Any:
    out = np.array(arr)
    out.setflags(write=False)
    return out


# -- output ------------------------------------------------------------------------------------
def _pm(value: float, std: float, digits: int = 4) -> str:
    if not math.isfinite(std):
        return f'{value:.{digits}g}'
    return f'{value:.{digits}g} ± {std:.2g}'


def format_report(result: IdentifyResult, model: RobotModel) -> str:
    """Return the human-readable report: estimates, standard errors, conditioning."""
    lines: list[str] = []
    fr, kt, gr = result.friction, result.torque_constants, result.gravity
    if fr is not None:
        k = result.parameters.torque_constants
        lines.append('Step 1, friction (current units; gravity offset per posture):'
                     if fr.offset == 'model' else
                     'Step 1, friction (current units; mean-current offset):')
        lines.append(f'  {"joint":<8} {"S [A]":<18} {"alpha [s/rad]":<18} '
                     f'{"b [N·m·s/rad]":<17} {"R²":>6} {"RMS [A]":>8} {"cond":>7}   '
                     f'paper steps: S_plateau, alpha_logit')
        for j, fit in enumerate(fr.joints):
            visc = _pm(fit.viscous * k[j], fit.viscous_std * k[j], 3)
            lines.append(
                f'  {fit.joint:<8} {_pm(fit.s, fit.s_std):<18} '
                f'{_pm(fit.alpha, fit.alpha_std, 4):<18} {visc:<17} {fit.friction_r2:>6.3f} '
                f'{fit.regression.rms:>8.4f} {fit.regression.condition_number:>7.1f}   '
                f'{fit.s_plateau:.4g} A, {fit.alpha_logit:.4g} s/rad')
            for note in fit.notes:
                lines.append(f'    note: {note}')
    if kt is not None:
        prior = result.prior.torque_constants
        lines.append(f'Step 2, torque constants ({kt.postures} postures with two or more '
                     f'payloads):')
        lines.append(f'  {"joint":<8} {"K [N·m/A]":<20} {"prior":>7} {"change":>8} '
                     f'{"cond":>6} {"R²":>6} {"RMS [A]":>8} {"excitation [N·m]":>17}')
        for j, name in enumerate(model.joint_names):
            reg = kt.regressions.get(name)
            value = kt.torque_constants[j]
            change = (value / prior[j] - 1.0) * 100.0
            if reg is None:
                lines.append(f'  {name:<8} {value:<20.4g} {prior[j]:>7.4g} {"kept":>8} '
                             f'{"-":>6} {"-":>6} {"-":>8} {kt.excitation[j]:>17.3g}')
            else:
                lines.append(f'  {name:<8} {_pm(value, kt.std_error[j]):<20} {prior[j]:>7.4g} '
                             f'{change:>+7.2f}% {reg.condition_number:>6.1f} {reg.r2:>6.3f} '
                             f'{reg.rms:>8.4f} {kt.excitation[j]:>17.3g}')
    if gr is not None:
        reg = gr.regression
        lines.append(f'Step 3, gravity: {gr.basis.size} base parameters, {reg.samples} joint '
                     f'samples over {gr.postures} postures ({gr.excluded:.0%} excluded near '
                     f'velocity reversals); condition number {reg.condition_number:.1f}, '
                     f'R² {reg.r2:.5f}, RMS {reg.rms:.4f} N·m')
        rms = ', '.join(f'{model.joint_names[j]} {gr.joint_rms[j]:.3f}'
                        for j in range(model.n) if math.isfinite(gr.joint_rms[j]))
        lines.append(f'  RMS per joint [N·m]: {rms}')
        for value, std, name in zip(reg.value, reg.std_error, reg.names, strict=True):
            lines.append(f'  {value:>+10.5f} ± {std:.1g} kg·m  {name}')
    if result.dynamics is not None:
        lines.extend(_dynamics_report(result.dynamics, result.validation, model))
    for note in result.notes:
        lines.append(f'note: {note}')
    return '\n'.join(lines)


def _dynamics_report(fit: DynamicFit, check: DynamicValidation | None,
                     model: RobotModel) -> list[str]:
    """Return the report lines of the dynamic fit and its validation."""
    reg, data = fit.regression, fit.data
    how = (f'averaged over {data["periods"]} periods of {data["period_s"]:.4g} s'
           if data.get('period_s') else 'not periodic: filtered')
    lines = [f'Step 4, dynamics: {fit.basis.size} base parameters + {2 * model.n} friction, '
             f'{reg.samples} joint samples ({how}); condition number '
             f'{reg.condition_number:.1f}, R² {reg.r2:.5f}; the currents lag the positions '
             f'by {fit.current_delay * 1e3:.2f} ms']
    lines.append(f'  {"joint":<8} {"armature [kg·m²]":<20} {"S [A]":<18} '
                 f'{"b [N·m·s/rad]":<18} {"RMS [N·m]":>9}')
    size, n = fit.basis.size, model.n
    std = reg.std_error
    for j, name in enumerate(model.joint_names):
        lines.append(f'  {name:<8} {_pm(fit.armature[j], fit.armature_std[j]):<20} '
                     f'{_pm(fit.friction.s[j], std[size + j]):<18} '
                     f'{_pm(fit.friction.viscous[j], std[size + n + j], 3):<18} '
                     f'{fit.joint_rms[j]:>9.4f}')
    for value, err, name in zip(reg.value[:size], std[:size], reg.names[:size], strict=True):
        lines.append(f'  {value:>+11.5f} ± {err:.1g}  {name}')
    if check is not None:
        lines.append('  validation on the held-out recording, torque RMS [N·m]:')
        lines.append(f'  {"joint":<8} {"identified":>10} {"nominal URDF":>13}')
        for j, name in enumerate(model.joint_names):
            lines.append(f'  {name:<8} {check.identified_rms[j]:>10.4f} '
                         f'{check.nominal_rms[j]:>13.4f}')
    return lines


def result_to_dict(result: IdentifyResult, model: RobotModel) -> dict[str, Any]:
    """Return the result as JSON-ready data (SI units)."""
    params = result.parameters
    out: dict[str, Any] = {
        'joint_names': list(model.joint_names),
        'torque_constants': finite_or_none(params.torque_constants),
        'torque_constants_identified': [bool(x) for x in params.torque_constants_identified],
        'statistics': params.statistics,
        'notes': list(result.notes),
    }
    if params.friction is not None:
        out['friction'] = {'s': finite_or_none(params.friction.s),
                           'alpha': finite_or_none(params.friction.alpha),
                           'viscous': finite_or_none(params.friction.viscous)}
    if params.gravity_parameters is not None:
        out['gravity'] = {'parameters': finite_or_none(params.gravity_parameters),
                          'names': list(params.gravity_names)}
    if result.dynamics is not None:
        fit = result.dynamics
        out['dynamics'] = {'parameters': finite_or_none(fit.parameters),
                           'std_error': finite_or_none(fit.std_error),
                           'names': list(fit.basis.names(model)),
                           'armature': finite_or_none(fit.armature),
                           'armature_std': finite_or_none(fit.armature_std),
                           'condition_number': float(fit.regression.condition_number),
                           'current_delay_s': float(fit.current_delay),
                           'joint_rms_Nm': finite_or_none(fit.joint_rms), 'data': fit.data}
    if result.validation is not None:
        out['validation'] = result.validation.to_dict()
    return out


# -- command line ------------------------------------------------------------------------------
def run(
    *,
    friction: str | None,
    torque_constants: str | None,
    payloads: str | None,
    gravity: str | None,
    output: str | None,
    prior: str | None,
    urdf: str | None,
    topic: str | None,
    offset: str,
    keep: Sequence[str],
    reversal_speed: float,
    margin: float,
    as_json: bool,
    out: TextIO | None = None,
    dynamics: str | None = None,
    validate: str | None = None,
    period: float | None = None,
) -> int:
    """Read the bags, identify, print, and write the parameters file; return the exit code."""
    stream = sys.stdout if out is None else out
    if urdf is None:
        from ..config import shipped_urdf

        urdf_path = shipped_urdf()
    else:
        urdf_path = Path(urdf)
    with HeldStderr():  # urdfdom prints its parse errors before pinocchio raises
        model = RobotModel.from_urdf(urdf_path)
    prior_values = load_prior(prior, model)
    if torque_constants is not None and payloads is None:
        raise ConfigError('--payloads: required with --torque-constants (a YAML file of '
                          'segments: start, end [s after the first joint state], mass [kg], '
                          'com [m])')
    segments = load_payloads(payloads) if payloads is not None else None
    names = model.joint_names
    recs = {key: (Recording.from_bag(path, names, topic) if path is not None else None)
            for key, path in (('friction', friction), ('torque_constants', torque_constants),
                              ('gravity', gravity), ('dynamics', dynamics),
                              ('validation', validate))}
    result = identify(model, friction=recs['friction'], torque_constants=recs['torque_constants'],
                      payloads=segments, gravity=recs['gravity'], prior=prior_values,
                      offset=offset, keep=keep, reversal_speed=reversal_speed, margin=margin,
                      urdf_name=urdf_path.name, dynamics=recs['dynamics'],
                      validation=recs['validation'], period=period)
    if output is not None:
        save_compensation(output, result.parameters)
    if as_json:
        data = result_to_dict(result, model)
        data['output'] = output
        stream.write(json.dumps(data, indent=2) + '\n')
    else:
        stream.write(format_report(result, model) + '\n')
        if output is not None:
            stream.write(f'wrote {output}\n')
    return 0


def command(args: argparse.Namespace) -> int:
    """Run ``identify`` from parsed arguments."""
    keep = [name.strip() for name in (args.keep_prior or '').split(',') if name.strip()]
    for name, value, low in (('--reversal-speed', args.reversal_speed, 0.0),
                             ('--margin', args.margin, 0.0)):
        if not (math.isfinite(value) and value >= low):
            raise InvalidValue(name, value, f'a number >= {low:g}')
    if args.period is not None and not (math.isfinite(args.period) and args.period > 0.0):
        raise InvalidValue('--period', args.period, 'a period > 0 [s]')
    return run(friction=args.friction, torque_constants=args.torque_constants,
               payloads=args.payloads, gravity=args.gravity, output=args.output,
               prior=args.prior, urdf=args.urdf, topic=args.topic, offset=args.offset,
               keep=keep, reversal_speed=args.reversal_speed, margin=args.margin,
               as_json=bool(args.json), dynamics=args.dynamics, validate=args.validate,
               period=args.period)


#: One line for ``nullspace-collision --help``.
HELP = 'identify friction, torque constants and gravity parameters from bags'

#: The text above the options in ``nullspace-collision identify --help``.
DESCRIPTION = """\
The paper's identification (Okabe and Honda 2026, §4) from rosbag2 recordings of joint_states
with motor currents. Steps run in the order friction, torque constants, gravity; each may run
alone, the rest comes from --prior.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``identify`` options to its parser."""
    parser.add_argument('--friction', metavar='BAG',
                        help='per-joint sinusoids (each joint in turn, the others still)')
    parser.add_argument('--torque-constants', metavar='BAG',
                        help='static postures with known payloads on the flange')
    parser.add_argument('--payloads', metavar='FILE',
                        help='payload sidecar YAML for --torque-constants: segments with '
                             'start, end [s after the first joint state], mass [kg], com [m]')
    parser.add_argument('--gravity', metavar='BAG',
                        help='slow motion of every joint through many postures')
    parser.add_argument('--dynamics', metavar='BAG',
                        help='a fast excitation of every joint (a periodic multi-sine is '
                             'best): identifies the base inertial parameters, armatures and '
                             'friction for the dynamic detector')
    parser.add_argument('--period', type=float, metavar='S',
                        help='period of the --dynamics excitation [s] (default: detected; '
                             'not periodic: filtered instead of averaged)')
    parser.add_argument('--validate', metavar='BAG',
                        help='a held-out recording: torque RMS per joint of the identified '
                             'dynamics beside the nominal URDF')
    parser.add_argument('-o', '--output', metavar='FILE',
                        help='write the identified parameters here (YAML)')
    parser.add_argument('--prior', metavar='FILE',
                        help='values for what is not identified: an identified-parameters '
                             'file or nominal parameters (default: the shipped '
                             'config/xarm6_nominal.yaml)')
    parser.add_argument('--urdf', metavar='FILE',
                        help='robot description (default: the shipped config/xarm6.urdf)')
    options.add_topic_option(parser)
    parser.add_argument('--offset', choices=('model', 'mean'), default='model',
                        help="friction step's gravity offset: 'model' per posture (default) or "
                             "'mean' (the paper's mean current per motion)")
    parser.add_argument('--keep-prior', metavar='JOINTS',
                        help='comma-separated joints whose torque constant stays at the prior')
    parser.add_argument('--reversal-speed', type=float, default=0.05, metavar='RAD_S',
                        help='gravity step: drop joint samples slower than this [rad/s] '
                             '(default 0.05)')
    parser.add_argument('--margin', type=float, default=0.1, metavar='S',
                        help='gravity step: and within this time of such a sample [s] '
                             '(default 0.1)')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')
