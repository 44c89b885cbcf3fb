# SPDX-License-Identifier: BSD-3-Clause
r"""Step 2 of the identification: torque constants from known payloads (paper §4)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...arrays import BoolArray, FloatArray
from ...exceptions import DimensionMismatch, InvalidValue
from ..model import GRAVITY, RobotModel
from .regression import Regression, finite_or_none, least_squares, r_squared
from .signals import check_recording

__all__ = ['TorqueConstantFit', 'identify_torque_constants', 'payload_torque', 'posture_labels']

IntArray = NDArray[np.intp]


def payload_torque(model: RobotModel, q: ArrayLike, mass: ArrayLike, com: ArrayLike,
                   frame: str = 'link_eef') -> FloatArray:
    r"""Return the joint torque that holds a point payload against gravity [N·m].

    .. math:: \Delta\tau = J_{c}(q)^T \begin{bmatrix} 0 & 0 & m g_0 & 0 & 0 & 0\end{bmatrix}^T

    with :math:`J_c` the Jacobian of the payload's centre of mass.

    Args:
        model: the robot model (kinematics only).
        q: positions [rad], (T, n) or (n,).
        mass: payload mass [kg], (T,) or a scalar.
        com: payload centre of mass in ``frame`` [m], (T, 3) or (3,).
        frame: the frame the payload hangs on.

    Returns:
        (T, n) (or (n,) for one sample).
    """
    qa = np.asarray(q, dtype=float)
    single = qa.ndim == 1
    qs = np.atleast_2d(qa)
    masses = np.broadcast_to(np.asarray(mass, dtype=float), (qs.shape[0],))
    coms = np.broadcast_to(np.asarray(com, dtype=float), (qs.shape[0], 3))
    out = np.zeros_like(qs)
    keys = np.column_stack([coms, masses])
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    for k, key in enumerate(unique):
        rows = np.flatnonzero(inverse.reshape(-1) == k)
        if key[3] == 0.0:
            continue
        jac = model.point_jacobian(qs[rows], frame, key[:3])
        out[rows] = key[3] * GRAVITY * jac[:, 2, :]
    return out[0] if single else out


def posture_labels(q: ArrayLike, tolerance: float = 2e-3) -> IntArray:
    """Return a label per sample: samples within ``tolerance`` [rad] (max norm) share one.

    Args:
        q: positions [rad], (T, n).
        tolerance: largest joint difference within one posture [rad].

    Returns:
        (T,) labels 0, 1, ... in order of first appearance.
    """
    qa = np.asarray(q, dtype=float)
    labels = np.full(qa.shape[0], -1, dtype=np.intp)
    centres: list[FloatArray] = []
    for k in range(qa.shape[0]):
        if labels[k] >= 0:
            continue
        centre = qa[k]
        near = (np.abs(qa - centre).max(axis=1) <= tolerance) & (labels < 0)
        labels[near] = len(centres)
        centres.append(centre)
    return labels


@dataclass(frozen=True)
class TorqueConstantFit:
    """Torque constants from known payloads.

    Attributes:
        joint_names: model joint order.
        torque_constants: ``K_tau`` [N·m/A], (n,) (the prior where not identified).
        std_error: standard errors [N·m/A], (n,) (NaN where not identified).
        identified: which joints were identified, (n,) bool.
        regressions: per identified joint, the fit of ``1/K`` [A/(N·m)] with its offsets.
        excitation: RMS payload torque change per joint [N·m], (n,).
        postures: number of postures with at least two payloads.
        notes: why a joint kept its prior.
    """

    joint_names: tuple[str, ...]
    torque_constants: FloatArray
    std_error: FloatArray
    identified: BoolArray
    regressions: dict[str, Regression]
    excitation: FloatArray
    postures: int
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Return the fit's quality, JSON-ready: the ``statistics`` of a parameters file.

        Returns:
            Per joint in model order (NaN, for a joint kept at the prior, as None): ``std``
            [N·m/A], ``excitation_Nm`` [N·m], the ``condition_number`` [-] of its regression;
            and the number of ``postures``.
        """
        conds = [self.regressions[name].condition_number if name in self.regressions
                 else math.nan for name in self.joint_names]
        return {
            'std': finite_or_none(self.std_error),
            'excitation_Nm': finite_or_none(self.excitation),
            'condition_number': finite_or_none(conds),
            'postures': self.postures,
        }


def identify_torque_constants(
    model: RobotModel,
    t: ArrayLike,
    q: ArrayLike,
    dq: ArrayLike,
    current: ArrayLike,
    mass: ArrayLike,
    com: ArrayLike,
    *,
    prior: ArrayLike | None = None,
    keep: Sequence[str] = (),
    frame: str = 'link_eef',
    static_speed: float = 0.01,
    settle: float = 0.2,
    min_excitation: float = 0.05,
    max_relative_error: float = 0.01,
    posture_tolerance: float = 2e-3,
) -> TorqueConstantFit:
    r"""Identify ``K_tau`` from static postures with known payloads (paper §4, last step).

    For joint :math:`i` at posture :math:`p` with payload :math:`k`,
    :math:`i_{i,p,k} = o_{i,p} + \Delta\tau_i(q_p; m_k, c_k) / K_{\tau i}`: the offset
    :math:`o_{i,p}` (the arm's gravity and whatever static friction holds) is free per
    posture, so only postures seen with at least two payloads count, and neither friction
    nor gravity parameters are needed.

    Args:
        model: the robot model (kinematics only).
        t: times [s], (T,).
        q: positions [rad], (T, n).
        dq: velocities [rad/s], (T, n) (samples faster than ``static_speed`` are skipped).
        current: motor currents [A], (T, n).
        mass: payload mass per sample [kg], (T,); NaN where the sample is not to be used
            (while a payload is being changed).
        com: payload centre of mass in ``frame`` per sample [m], (T, 3) or (3,).
        prior: torque constants kept for joints that cannot be identified [N·m/A].
        keep: joints to keep at the prior even if excited.
        frame: the frame the payloads hang on.
        static_speed: fastest joint speed of a static sample [rad/s].
        settle: time skipped after motion or a payload change [s].
        min_excitation: RMS payload torque change below which a joint is not identified
            [N·m].
        max_relative_error: largest relative standard error of an identified constant [-].
        posture_tolerance: joint difference within one posture [rad].

    Returns:
        A :class:`TorqueConstantFit`.

    Raises:
        DimensionMismatch: shapes do not agree.
        InvalidValue: no posture has two payloads, or a joint the payloads do not load has
            no prior (the message says what to hang where).
    """
    n = model.n
    times, qa, va, ia = check_recording(n, t, q, dq, current)
    masses, coms = _payload_series(mass, com, times.size)
    prior_k = None if prior is None else np.asarray(prior, dtype=float).reshape(n)
    keep_idx = set(model.joint_index(list(keep)).tolist())
    use, key = _static_samples(times, va, masses, coms, static_speed, settle)
    data = _Postures.build(model, qa[use], ia[use], masses[use], coms[use], key[use], frame,
                           posture_tolerance)
    return _fit_constants(model, data, prior_k, keep_idx, min_excitation, max_relative_error)


def _payload_series(mass: ArrayLike, com: ArrayLike,
                    length: int) -> tuple[FloatArray, FloatArray]:
    """Return the payload mass (T,) [kg] and centre of mass (T, 3) [m] per sample, checked."""
    masses = np.asarray(mass, dtype=float).reshape(-1)
    if masses.shape != (length,):
        raise DimensionMismatch('mass', f'({length},)', masses.shape)
    coms = np.broadcast_to(np.asarray(com, dtype=float), (length, 3)).copy()
    known = np.isfinite(masses)
    if np.any(masses[known] < 0.0):
        raise InvalidValue('mass', float(masses[known].min()), 'payload masses >= 0 [kg]')
    return masses, coms


def _static_samples(times: FloatArray, va: FloatArray, masses: FloatArray, coms: FloatArray,
                    static_speed: float, settle: float) -> tuple[BoolArray, FloatArray]:
    """Return the static samples away from motion and payload changes, and the payload key.

    Returns:
        The samples to use, (T,) bool, and per sample ``[mass (-1 if unknown), com]``, (T, 4).
    """
    length = times.size
    known = np.isfinite(masses)
    static = np.all(np.abs(va) < static_speed, axis=1) & known
    change = np.zeros(length, dtype=bool)
    key = np.column_stack([np.where(known, masses, -1.0), coms])
    change[1:] = np.any(key[1:] != key[:-1], axis=1) | (static[1:] != static[:-1])
    change[0] = True
    last_change = np.maximum.accumulate(np.where(change, times, -np.inf))
    use = static & (times - last_change >= settle)
    if np.count_nonzero(use) < 10:
        raise InvalidValue('torque-constant bag', f'{np.count_nonzero(use)} static samples',
                           'static postures held for longer than the settling time '
                           f'({settle:g} s) with known payloads')
    return use, key


@dataclass(frozen=True)
class _Postures:
    """The static samples of the postures seen with at least two payloads.

    Attributes:
        labels: posture of each sample, 0 .. count - 1, (m,).
        count: number of postures.
        current: motor currents [A], (m, n).
        tau: payload torques [N·m], (m, n).
        d_current, d_tau: the same less their posture means.
        excitation: RMS payload torque change per joint [N·m], (n,).
        vertical: joints whose axis is vertical at every posture, (n,).
    """

    labels: IntArray
    count: int
    current: FloatArray
    tau: FloatArray
    d_current: FloatArray
    d_tau: FloatArray
    excitation: FloatArray
    vertical: BoolArray

    @classmethod
    def build(cls, model: RobotModel, q: FloatArray, current: FloatArray, masses: FloatArray,
              coms: FloatArray, key: FloatArray, frame: str, tolerance: float) -> _Postures:
        """Group the static samples by posture and keep those with two payloads or more."""
        tau_p = payload_torque(model, q, masses, coms, frame)
        labels = posture_labels(q, tolerance)
        good = np.zeros(labels.size, dtype=bool)
        for p in np.unique(labels):
            rows = labels == p
            if np.unique(key[rows], axis=0).shape[0] >= 2:
                good |= rows
        count = int(np.unique(labels[good]).size)
        if count == 0:
            raise InvalidValue('torque-constant bag', 'every posture has a single payload',
                               'each posture held with at least two different payloads (e.g. '
                               'none and a known mass)')
        labels_g = np.unique(labels[good], return_inverse=True)[1].reshape(-1)
        cur, tau_g = current[good], tau_p[good]
        # Demean per posture: the offsets drop out of the slope.
        counts = np.bincount(labels_g)

        def demean(x: FloatArray) -> FloatArray:
            means = np.stack([np.bincount(labels_g, weights=x[:, j])
                              for j in range(model.n)], 1)
            return x - (means / counts[:, None])[labels_g]

        d_tau = demean(tau_g)
        # A joint whose axis is vertical at every posture is never loaded by gravity.
        axes = model.jacobian(q[good][np.unique(labels_g, return_index=True)[1]])[:, 3:, :]
        return cls(labels=labels_g, count=count, current=cur, tau=tau_g,
                   d_current=demean(cur), d_tau=d_tau,
                   excitation=np.sqrt(np.mean(d_tau ** 2, axis=0)),
                   vertical=np.all(np.abs(axes[:, 2, :]) > 1.0 - 1e-9, axis=0))

    def slope(self, name: str, j: int) -> Regression:
        """Return the fit of ``1/K`` [A/(N·m)] of joint ``j``, with a free offset per posture."""
        indicators = np.zeros((self.labels.size, self.count))
        indicators[np.arange(self.labels.size), self.labels] = 1.0
        design = np.column_stack([indicators, self.tau[:, j]])
        coef, cov, cond = least_squares(design, self.current[:, j])
        slope = float(coef[-1])
        slope_std = float(np.sqrt(max(cov[-1, -1], 0.0)))
        resid = self.d_current[:, j] - slope * self.d_tau[:, j]
        return Regression(
            names=(f'1/K_{name}',), value=np.array([slope]), std_error=np.array([slope_std]),
            unit='A/(N·m)', condition_number=cond, r2=r_squared(self.d_current[:, j], resid),
            rms=float(np.sqrt(np.mean(resid ** 2))), residual_unit='A', samples=int(resid.size))


def _fit_constants(model: RobotModel, data: _Postures, prior_k: FloatArray | None,
                   keep_idx: set[int], min_excitation: float,
                   max_relative_error: float) -> TorqueConstantFit:
    """Fit each joint's constant, keep the prior where asked or vertical, refuse the rest."""
    n = model.n
    excitation, vertical = data.excitation, data.vertical
    values = np.full(n, math.nan) if prior_k is None else prior_k.copy()
    std = np.full(n, math.nan)
    identified = np.zeros(n, dtype=bool)
    regressions: dict[str, Regression] = {}
    notes: list[str] = []
    refused: list[str] = []
    for j, name in enumerate(model.joint_names):
        if j in keep_idx:
            notes.append(f'{name}: kept at the prior (asked)')
            continue
        if vertical[j] or excitation[j] < min_excitation:
            why = ('its axis is vertical: no payload ever loads it' if vertical[j] else
                   f'the payloads change its torque by only {excitation[j]:.3g} N·m RMS')
            if vertical[j] and prior_k is not None and np.isfinite(prior_k[j]):
                notes.append(f'{name}: kept at the prior: {why}')
            else:
                refused.append(f'{name} ({why})')
            continue
        reg = regressions[name] = data.slope(name, j)
        slope, slope_std = float(reg.value[0]), float(reg.std_error[0])
        if slope <= 0.0:
            refused.append(f'{name} (the current falls as the payload torque rises)')
            continue
        relative = slope_std / slope
        if relative > max_relative_error:
            refused.append(f'{name} (K = {1.0 / slope:.4g} N·m/A with {relative:.1%} standard '
                           f'error: the payloads change its torque by only '
                           f'{excitation[j]:.3g} N·m RMS)')
            continue
        values[j] = 1.0 / slope
        std[j] = slope_std / slope ** 2
        identified[j] = True
    if refused:
        raise InvalidValue(
            'torque-constant bag', '; '.join(refused),
            f'payloads that determine each joint\'s constant to {max_relative_error:.1%} '
            f'(torque changes of at least {min_excitation:g} N·m): heavier payloads, or hung '
            'off the joint axes (a CoM offset from the flange axis loads joint 6), at postures '
            'with horizontal axes, held longer; or keep those joints at a prior value')
    return TorqueConstantFit(
        joint_names=model.joint_names, torque_constants=values, std_error=std,
        identified=identified, regressions=regressions, excitation=excitation,
        postures=data.count, notes=tuple(notes))
