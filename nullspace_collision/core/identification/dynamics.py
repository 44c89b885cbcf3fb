# SPDX-License-Identifier: BSD-3-Clause
r"""Dynamic identification: base inertial parameters, rotor inertias and friction in one fit.

.. math:: K_\tau i = Y_b(q, \dot q, \ddot q)\,\theta_b + F(\dot q)\,\phi + \varepsilon

(:mod:`.dynamic_model`) by weighted least squares over every joint sample, each joint's rows
weighted by the inverse of its residual standard deviation (iterated from equal weights).
When the excitation is periodic (a ``period`` given, or detected) the recording is averaged
over its whole periods first and the velocities and accelerations are the exact derivatives
of the mean period's Fourier series; otherwise the velocities (reported, or differentiated)
and the currents are smoothed with a zero-phase moving average and the accelerations are a
centred derivative. Friction steepness :math:`\alpha_i` is not fitted: it comes from the
prior (the friction step or the nominal parameters), since a fast excitation crosses zero
velocity too briefly to determine it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ...arrays import FloatArray
from ...exceptions import InvalidValue
from ..compensation import FrictionParameters, sigmoid_friction
from ..model import RobotModel
from .dynamic_model import DynamicBasis, equivalent_model, friction_regressor
from .regression import MAX_CONDITION, Regression, finite_or_none, least_squares, r_squared
from .signals import (
    centred_mean,
    check_recording,
    motion_span,
    period_average,
    smoothed_derivative,
    spectral_derivatives,
)
from .signals import detect_period as find_period

__all__ = [
    'DELAY_STEP',
    'MAX_DELAY',
    'VALIDATION_BANDWIDTH',
    'DynamicFit',
    'DynamicValidation',
    'Excitation',
    'best_delay',
    'excitation',
    'identify_dynamics',
    'validate_dynamics',
]

#: The largest delay of the reported currents behind the positions looked for [s].
MAX_DELAY = 0.02
#: The grid step of that search [s] (refined by a parabola through the best three).
DELAY_STEP = 0.0005
#: Highest harmonic kept in the derivatives of a periodic held-out recording [Hz].
VALIDATION_BANDWIDTH = 20.0


@dataclass(frozen=True)
class Excitation:
    """A recording made ready for the dynamic regression (SI units, model joint order).

    Attributes:
        q, dq, ddq: positions [rad], velocities [rad/s], accelerations [rad/s²], (N, n).
        tau: driving torque ``K_tau i`` [N·m], (N, n).
        period: the period [s] the recording was averaged over, or None (not periodic).
        periods: number of whole periods averaged (0 when not periodic).
        method: ``'period-averaged'`` or ``'filtered'``.
        dt: the time between two rows [s].
    """

    q: FloatArray
    dq: FloatArray
    ddq: FloatArray
    tau: FloatArray
    period: float | None
    periods: int
    method: str
    dt: float = math.nan

    def tau_later(self, delay: float) -> FloatArray:
        """Return the torque ``delay`` seconds later than each row: ``tau(t + delay)``.

        A periodic recording is shifted exactly (a phase shift of its harmonics); a filtered
        one is interpolated linearly (the last rows hold the last value).
        """
        if delay == 0.0:
            return self.tau
        if self.period is not None:
            rows = self.tau.shape[0]
            freq = np.fft.rfftfreq(rows, self.period / rows)
            spectrum = np.fft.rfft(self.tau, axis=0) * np.exp(2j * np.pi * freq * delay)[:, None]
            return np.asarray(np.fft.irfft(spectrum, n=rows, axis=0), dtype=float)
        index = np.arange(self.tau.shape[0], dtype=float)
        shifted = np.minimum(index + delay / self.dt, index[-1])
        return np.stack([np.interp(shifted, index, col) for col in self.tau.T], axis=1)

    def to_dict(self) -> dict[str, Any]:
        """Return how the data was prepared, JSON-ready."""
        return {'method': self.method, 'period_s': self.period, 'periods': self.periods,
                'samples': int(self.q.shape[0])}


def excitation(t: ArrayLike, q: ArrayLike, dq: ArrayLike, current: ArrayLike,
               torque_constants: ArrayLike, *, period: float | None = None,
               detect: bool = True, bandwidth: float | None = 10.0,
               window: float = 0.05) -> Excitation:
    """Return the recording prepared for the regression: period-averaged or filtered.

    Args:
        t: times [s], (T,).
        q: positions [rad], (T, n).
        dq: velocities [rad/s], (T, n) (not used for a periodic recording).
        current: motor currents [A], (T, n).
        torque_constants: ``K_tau`` [N·m/A], (n,).
        period: the excitation's period [s]; None to detect it (with ``detect``).
        detect: look for a period when none is given; without one the data is filtered.
        bandwidth: highest harmonic kept in the derivatives of a periodic motion [Hz].
        window: the zero-phase smoothing window of a non-periodic recording [s].

    Raises:
        InvalidValue: a period that is not positive, or longer than the motion.
    """
    n = np.shape(q)[-1]
    times, qa, va, ia = check_recording(n, t, q, dq, current)
    tau = ia * np.asarray(torque_constants, dtype=float).reshape(n)
    start, stop = motion_span(qa)
    if period is None and detect:
        period = find_period(times[start:stop + 1], qa[start:stop + 1])
    if period is None:
        v = centred_mean(times, va, window)
        return Excitation(qa, v, smoothed_derivative(times, v, window), centred_mean(
            times, tau, window), None, 0, 'filtered', float(np.median(np.diff(times))))
    if not (math.isfinite(period) and period > 0.0):
        raise InvalidValue('period', period, 'a positive period [s]')
    span = times[stop] - times[start]
    dt = float(np.median(np.diff(times)))
    samples = max(int(round(period / dt)), 4)
    periods = int(round(span / period))
    while periods > 0 and times[start] + periods * period - period / samples > times[-1]:
        periods -= 1
    if periods < 1:
        raise InvalidValue('period', f'{period:g} s', f'a period within the motion '
                           f'({span:.3g} s long)')
    q_mean, tau_mean = period_average(times, (qa, tau), period, float(times[start]), periods,
                                      samples)
    dq_mean, ddq_mean = spectral_derivatives(q_mean, period, bandwidth)
    return Excitation(q_mean, dq_mean, ddq_mean, tau_mean, float(period), periods,
                      'period-averaged', float(period) / samples)


@dataclass(frozen=True)
class DynamicFit:
    """The outcome of :func:`identify_dynamics`.

    Attributes:
        basis: the base-parameter structure.
        regression: estimates ``[theta_b, S, b]`` with standard errors (weighted fit).
        friction: the identified friction (``S`` and viscous fitted, ``alpha`` as given).
        armature: rotor inertias of the equivalent model [kg·m²], (n,).
        armature_std: their standard errors [kg·m²], (n,).
        joint_rms: RMS torque residual per joint [N·m], (n,).
        noise_std: the residual standard deviations the rows were weighted by [N·m], (n,).
        data: how the data was prepared (:meth:`Excitation.to_dict`) and where it came from.
        notes: remarks about the fit.
        current_delay: how much later than the positions the currents were measured [s]
            (the fit's best shift, :func:`best_delay`; 0 when not estimated).
    """

    basis: DynamicBasis
    regression: Regression
    friction: FrictionParameters
    armature: FloatArray
    armature_std: FloatArray
    joint_rms: FloatArray
    noise_std: FloatArray
    data: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    current_delay: float = 0.0

    @property
    def parameters(self) -> FloatArray:
        """``theta_b`` (r,)."""
        return self.regression.value[:self.basis.size]

    @property
    def std_error(self) -> FloatArray:
        """Standard errors of ``theta_b`` (r,)."""
        return self.regression.std_error[:self.basis.size]

    def model(self, robot: RobotModel) -> RobotModel:
        """Return the equivalent model with the identified dynamics on ``robot``."""
        return equivalent_model(robot, self.basis, self.parameters)

    def to_dict(self) -> dict[str, Any]:
        """Return the fit's quality, JSON-ready: the ``statistics`` of a parameters file."""
        reg = self.regression
        size = self.basis.size
        n = self.armature.size
        return {
            'std': finite_or_none(self.std_error),
            'friction_s_std': finite_or_none(reg.std_error[size:size + n]),
            'friction_viscous_std': finite_or_none(reg.std_error[size + n:]),
            'armature_std': finite_or_none(self.armature_std),
            'condition_number': float(reg.condition_number),
            'r2': float(reg.r2),
            'joint_rms_Nm': finite_or_none(self.joint_rms),
            'samples': reg.samples,
            'current_delay_s': float(self.current_delay),
            **self.data,
        }


def best_delay(data: Excitation, design: FloatArray, offset: FloatArray,
               max_delay: float = MAX_DELAY, step: float = DELAY_STEP) -> float:
    """Return the delay of the currents behind the positions that explains the data best [s].

    Drives filter the current they report, so it lags the reported positions (a few
    milliseconds): at speed the inertial torque then differs from the current by the delay
    times its rate of change, which no inertial parameter can absorb. The delay is the shift
    ``d`` in ``[0, max_delay]`` (a grid of ``step``, then a parabola through the best three)
    whose shifted torque ``tau(t + d)`` the regression fits with the smallest weighted
    residual; the design does not depend on ``d``, so each candidate costs one projection.
    """
    size, n, p = design.shape
    first = data.tau - offset
    coef, *_ = np.linalg.lstsq(design.reshape(-1, p), first.reshape(-1), rcond=None)
    sigma = np.maximum(np.sqrt(np.mean((first - design @ coef) ** 2, axis=0)), 1e-9)
    basis, _ = np.linalg.qr((design / sigma[None, :, None]).reshape(-1, p))
    delays = np.arange(0.0, max_delay + 0.5 * step, step)
    cost = np.empty(delays.size)
    for i, delay in enumerate(delays):
        target = ((data.tau_later(float(delay)) - offset) / sigma).reshape(-1)
        cost[i] = float(target @ target - np.sum((basis.T @ target) ** 2))
    k = int(np.argmin(cost))
    if 0 < k < delays.size - 1:
        left, mid, right = cost[k - 1:k + 2]
        curve = left - 2.0 * mid + right
        if curve > 0.0:
            return float(delays[k] + 0.5 * step * (left - right) / curve)
    return float(delays[k])


def _check_motion(model: RobotModel, data: Excitation, min_speed: float,
                  min_acceleration: float) -> None:
    """Refuse a recording in which a joint barely moves or accelerates, naming it."""
    speed = np.abs(data.dq).max(axis=0)
    accel = np.abs(data.ddq).max(axis=0)
    missing = []
    for j, name in enumerate(model.joint_names):
        if speed[j] < min_speed:
            missing.append(f'{name} never moves faster than {speed[j]:.3g} rad/s')
        elif accel[j] < min_acceleration:
            missing.append(f'{name} never accelerates above {accel[j]:.3g} rad/s^2')
    if missing:
        raise InvalidValue('dynamics bag', '; '.join(missing),
                           f'every joint moving faster than {min_speed:g} rad/s and '
                           f'accelerating above {min_acceleration:g} rad/s^2 (a multi-sine '
                           'excitation of all joints)')


def _weighted_fit(design: FloatArray, target: FloatArray,
                  iterations: int) -> tuple[FloatArray, FloatArray, float, FloatArray]:
    """Return (estimate, covariance, condition number, noise std per joint) of the WLS.

    ``design`` is (N, n, p) and ``target`` (N, n); each joint's rows are weighted by the
    inverse of its residual standard deviation, re-estimated ``iterations`` times.
    """
    size, n, p = design.shape
    sigma = np.ones(n)
    coef, cov, cond = np.zeros(p), np.zeros((p, p)), math.inf
    for _ in range(max(iterations, 1)):
        w = 1.0 / sigma
        coef, cov, cond = least_squares((design * w[None, :, None]).reshape(-1, p),
                                        (target * w).reshape(-1))
        resid = target - design @ coef
        new = np.sqrt(np.mean(resid ** 2, axis=0) * size / max(size - p / n, 1.0))
        new = np.maximum(new, 1e-9 * max(float(new.max()), 1e-300))
        done = np.allclose(new, sigma, rtol=1e-3)
        sigma = new
        if done:
            break
    return coef, cov, cond, sigma


def _refuse_ill_conditioned(model: RobotModel, design: FloatArray, names: tuple[str, ...],
                            cond: float, max_condition: float) -> None:
    """Raise, naming the parameters the motion does not tell apart."""
    flat = design.reshape(-1, design.shape[-1])
    norms = np.linalg.norm(flat, axis=0)
    norms[norms == 0.0] = 1.0
    _, _, vt = np.linalg.svd(flat / norms, full_matrices=False)
    weak = [names[i].split(' ')[0] for i in np.argsort(-np.abs(vt[-1]))[:3]]
    msg = f'condition number {cond:.3g}; weakly excited: {", ".join(weak)}'
    raise InvalidValue('dynamics bag', msg,
                       f'below {max_condition:g}: a richer excitation (several harmonics per '
                       f'joint, different on each joint, large speeds and accelerations '
                       f'on all {model.n} joints)')


def _check_errors(names: tuple[str, ...], design: FloatArray, coef: FloatArray,
                  std: FloatArray, max_relative_error: float, torque_floor: float) -> None:
    """Refuse parameters whose standard error is large against their value.

    A parameter's uncertainty is compared with its value in torque: ``std * rms(column)``
    against ``max_relative_error * max(|value| * rms(column), torque_floor)``, so that
    parameters whose whole effect is below ``torque_floor`` [N·m] are not held to it.
    """
    rms = np.sqrt(np.mean(design.reshape(-1, design.shape[-1]) ** 2, axis=0))
    bad = [f'{names[k].split(" ")[0]} = {coef[k]:.3g} ± {std[k]:.2g}'
           for k in range(coef.size)
           if std[k] * rms[k] > max_relative_error * max(abs(coef[k]) * rms[k], torque_floor)]
    if bad:
        raise InvalidValue('dynamics bag', 'standard errors too large: ' + '; '.join(bad[:5]),
                           f'each parameter to {max_relative_error:.0%} of its value (a '
                           'longer or richer excitation, more periods to average)')


def identify_dynamics(
    model: RobotModel,
    t: ArrayLike,
    q: ArrayLike,
    dq: ArrayLike,
    current: ArrayLike,
    torque_constants: ArrayLike,
    friction: FrictionParameters,
    *,
    basis: DynamicBasis | None = None,
    period: float | None = None,
    detect_period: bool = True,
    bandwidth: float | None = 10.0,
    window: float = 0.05,
    iterations: int = 5,
    min_speed: float = 0.2,
    min_acceleration: float = 0.5,
    max_condition: float = MAX_CONDITION,
    max_relative_error: float = 0.5,
    torque_floor: float = 0.05,
    max_delay: float = MAX_DELAY,
) -> DynamicFit:
    r"""Identify the base inertial parameters, armatures and friction from one recording.

    Args:
        model: the robot model (kinematics; its inertias anchor the dependent parameters).
        t: times [s], (T,).
        q: positions [rad], (T, n).
        dq: velocities [rad/s], (T, n).
        current: motor currents [A], (T, n).
        torque_constants: ``K_tau`` [N·m/A], (n,).
        friction: the prior friction: its ``alpha`` [s/rad] is kept, ``S`` and viscous
            are fitted.
        basis: the dynamic basis (default: derived from ``model``).
        period: the excitation's period [s]; None to detect it.
        detect_period: look for a period when none is given.
        bandwidth: highest harmonic in the derivatives of a periodic motion [Hz].
        window: zero-phase smoothing window of a non-periodic recording [s].
        iterations: reweighting passes of the weighted least squares.
        min_speed: every joint must move faster than this [rad/s].
        min_acceleration: and accelerate above this [rad/s²].
        max_condition: largest condition number of the (column-scaled) regression.
        max_relative_error: largest standard error of a parameter relative to its value.
        torque_floor: parameters whose torque is below this are not checked [N·m].
        max_delay: the largest delay of the currents behind the positions looked for
            (:func:`best_delay`) [s]; 0 assumes none.

    Returns:
        A :class:`DynamicFit`.

    Raises:
        DimensionMismatch: shapes do not agree.
        InvalidValue: a joint that barely moves or accelerates, an ill-conditioned
            regression or a parameter the data does not determine (the message says which).
    """
    n = model.n
    k = np.asarray(torque_constants, dtype=float).reshape(n)
    data = excitation(t, q, dq, current, k, period=period, detect=detect_period,
                      bandwidth=bandwidth, window=window)
    _check_motion(model, data, min_speed, min_acceleration)
    b = DynamicBasis.from_model(model) if basis is None else basis
    design, offset, names = _design(model, b, data, k, friction.alpha)
    delay = best_delay(data, design, offset, max_delay) if max_delay > 0.0 else 0.0
    target = data.tau_later(delay) - offset
    coef, cov, cond, sigma = _weighted_fit(design, target, iterations)
    if cond > max_condition:
        _refuse_ill_conditioned(model, design, names, cond, max_condition)
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    _check_errors(names, design, coef, std, max_relative_error, torque_floor)
    resid = target - design @ coef
    reg = Regression(names=names, value=coef, std_error=std, unit='mixed',
                     condition_number=cond, r2=r_squared(target.reshape(-1), resid.reshape(-1)),
                     rms=float(np.sqrt(np.mean(resid ** 2))), residual_unit='N·m',
                     samples=int(resid.size))
    fric, notes = _friction(model, coef[b.size:], std[b.size:], friction.alpha)
    armature, arm_std = _armature(model, b, coef[:b.size], std[:b.size])
    return DynamicFit(basis=b, regression=reg, friction=fric, armature=armature,
                      armature_std=arm_std, joint_rms=np.sqrt(np.mean(resid ** 2, axis=0)),
                      noise_std=sigma, data=data.to_dict(), notes=notes, current_delay=delay)


def _design(model: RobotModel, basis: DynamicBasis, data: Excitation, torque_constants: FloatArray,
            alpha: FloatArray) -> tuple[FloatArray, FloatArray, tuple[str, ...]]:
    """Return the regression's design (N, n, p), the rounding offset (N, n) and the names."""
    y_b, offset = basis.regressor_and_offset(model, data.q, data.dq, data.ddq)
    design = np.concatenate([y_b, friction_regressor(data.dq, torque_constants, alpha)], axis=2)
    names = (*basis.names(model), *(f'{j}.S' for j in model.joint_names),
             *(f'{j}.viscous' for j in model.joint_names))
    return design, offset, names


def _armature(model: RobotModel, basis: DynamicBasis, theta: FloatArray,
              std: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Return the equivalent model's rotor inertias and their standard errors [kg·m²], (n,).

    A joint's armature has a standard error only where its column is a base column (else
    NaN: it is the URDF's, merged into another parameter).
    """
    n = model.n
    pi = basis.equivalent_parameters(basis.nominal_parameters(model), theta)
    columns = 10 * n + np.arange(n)
    rows = np.minimum(np.searchsorted(basis.base_columns, columns), basis.size - 1)
    return (np.array(pi[10 * n:]),
            np.where(np.isin(columns, basis.base_columns), std[rows], math.nan))


def _friction(model: RobotModel, values: FloatArray, std: FloatArray,
              alpha: FloatArray) -> tuple[FrictionParameters, tuple[str, ...]]:
    """Return the fitted friction; a viscous term negative within 3 standard errors is 0."""
    n = model.n
    s, visc = values[:n].copy(), values[n:].copy()
    notes = []
    for name, arr, err, unit in (('S', s, std[:n], 'A'), ('viscous', visc, std[n:],
                                                          'N·m·s/rad')):
        for j in np.flatnonzero(arr < 0.0):
            joint = model.joint_names[j]
            if arr[j] < -3.0 * err[j]:
                raise InvalidValue(f'dynamics bag: {joint}.{name}', f'{arr[j]:.3g} {unit}',
                                   'a friction that opposes the motion (check the torque '
                                   'constant\'s sign and the current\'s unit)')
            notes.append(f'{joint}: {name} {arr[j]:.2g} {unit} is zero within its standard '
                         f'error; set to 0')
            arr[j] = 0.0
    return FrictionParameters.create(n, s, alpha, visc), tuple(notes)


@dataclass(frozen=True)
class DynamicValidation:
    """Torque prediction on a held-out recording: the identified model beside the nominal one.

    Attributes:
        joint_names: model joint order.
        identified_rms: RMS of ``K_tau i`` less the identified model's torque [N·m], (n,).
        nominal_rms: the same for the URDF's inverse dynamics plus the prior friction, (n,).
        data: how the held-out data was prepared.
    """

    joint_names: tuple[str, ...]
    identified_rms: FloatArray
    nominal_rms: FloatArray
    data: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Return the figures, JSON-ready."""
        return {'joint_names': list(self.joint_names),
                'identified_rms_Nm': finite_or_none(self.identified_rms),
                'nominal_rms_Nm': finite_or_none(self.nominal_rms), **self.data}


def validate_dynamics(
    fit: DynamicFit,
    model: RobotModel,
    t: ArrayLike,
    q: ArrayLike,
    dq: ArrayLike,
    current: ArrayLike,
    torque_constants: ArrayLike,
    nominal_friction: FrictionParameters | None,
    *,
    period: float | None = None,
    detect_period: bool = True,
    bandwidth: float | None = VALIDATION_BANDWIDTH,
    window: float = 0.05,
) -> DynamicValidation:
    """Return the torque RMS per joint on a held-out recording, identified and nominal.

    The held-out data is prepared as for the fit (period-averaged when periodic). The
    identified torque is the equivalent model's inverse dynamics plus the identified
    friction, compared with the currents shifted by the identified delay; the nominal one
    the URDF's plus ``nominal_friction`` (if any), with the currents as they are.

    Args:
        fit: the identification.
        model: the robot model (URDF).
        t: times of the held-out recording [s], (T,).
        q: its positions [rad], (T, n).
        dq: its velocities [rad/s], (T, n).
        current: its motor currents [A], (T, n).
        torque_constants: ``K_tau`` [N·m/A], (n,).
        nominal_friction: the friction the nominal model is compared with, or None.
        period: the recording's period [s]; None to detect it.
        detect_period: look for a period when none is given.
        bandwidth: highest harmonic in the derivatives of a periodic motion [Hz]; higher
            than the fit's (:data:`VALIDATION_BANDWIDTH`), for held-out motions are often
            point-to-point moves whose acceleration ramps carry harmonics the excitation has
            not (cut at 10 Hz, the accelerations of pick_and_place's 50 ms ramps err by
            0.3 N·m of joint 2 torque for the true model too).
        window: zero-phase smoothing window of a non-periodic recording [s].
    """
    k = np.asarray(torque_constants, dtype=float).reshape(model.n)
    data = excitation(t, q, dq, current, k, period=period, detect=detect_period,
                      bandwidth=bandwidth, window=window)
    f = fit.friction
    identified = (fit.model(model).inverse_dynamics(data.q, data.dq, data.ddq)
                  + sigmoid_friction(data.dq, k, f.s, f.alpha, f.viscous))
    nominal = model.inverse_dynamics(data.q, data.dq, data.ddq)
    if nominal_friction is not None:
        g = nominal_friction
        nominal = nominal + sigmoid_friction(data.dq, k, g.s, g.alpha, g.viscous)

    def rms(measured: FloatArray, pred: FloatArray) -> FloatArray:
        return np.asarray(np.sqrt(np.mean((measured - pred) ** 2, axis=0)))

    # the identified model knows the currents' delay: it predicts the torque they measure
    return DynamicValidation(model.joint_names, rms(data.tau_later(fit.current_delay),
                                                    identified),
                             rms(data.tau, nominal), data.to_dict())
