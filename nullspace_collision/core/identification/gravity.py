# SPDX-License-Identifier: BSD-3-Clause
r"""Step 3 of the identification: gravity base parameters from slow motion (paper §4)."""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...arrays import BoolArray, FloatArray
from ...exceptions import InvalidValue
from ..basis import GravityBasis
from ..compensation import FrictionParameters, IdentifiedGravity, sigmoid_friction
from ..model import RobotModel
from .regression import MAX_CONDITION, Regression, finite_or_none, least_squares, r_squared
from .signals import check_recording, dynamic_torque, reversal_mask, smoothed_derivative

__all__ = ['GravityFit', 'identify_gravity']



@dataclass(frozen=True)
class GravityFit:
    """Gravity base parameters identified by least squares.

    Attributes:
        basis: the base-parameter structure.
        regression: estimates ``theta_b`` with standard errors and fit quality [N·m].
        joint_rms: RMS residual per joint [N·m], (n,) (NaN for joints with no rows).
        postures: number of distinct postures among the samples used (cells of a 0.1 rad
            grid).
        excluded: fraction of joint samples excluded near velocity reversals [-].
    """

    basis: GravityBasis
    regression: Regression
    joint_rms: FloatArray
    postures: int
    excluded: float = field(default=0.0)

    @property
    def parameters(self) -> FloatArray:
        """``theta_b``, (r,)."""
        return self.regression.value

    def model(self, robot: RobotModel) -> IdentifiedGravity:
        """Return the identified gravity model on ``robot``."""
        return IdentifiedGravity(robot, self.basis, self.parameters)

    def to_dict(self) -> dict[str, Any]:
        """Return the fit's quality, JSON-ready: the ``statistics`` of a parameters file.

        Returns:
            ``std`` per base parameter [kg·m], the regression's ``condition_number`` [-],
            ``r2`` [-] and ``rms_Nm`` [N·m], ``joint_rms_Nm`` per joint (None for a joint
            with no rows), ``postures``, ``samples`` and ``excluded_near_reversal`` [-].
        """
        reg = self.regression.to_dict()
        return {
            'std': reg['std_error'],
            'condition_number': reg['condition_number'],
            'r2': reg['r2'],
            'rms_Nm': reg['rms'],
            'joint_rms_Nm': finite_or_none(self.joint_rms),
            'postures': self.postures,
            'samples': reg['samples'],
            'excluded_near_reversal': float(self.excluded),
        }


def identify_gravity(
    model: RobotModel,
    t: ArrayLike,
    q: ArrayLike,
    dq: ArrayLike,
    current: ArrayLike,
    torque_constants: ArrayLike,
    friction: FrictionParameters | None,
    *,
    basis: GravityBasis | None = None,
    reversal_speed: float = 0.05,
    margin: float = 0.1,
    dynamics: bool = True,
    acceleration_window: float = 0.1,
    min_range: float = 0.3,
) -> GravityFit:
    r"""Identify the gravity base parameters from slow motion (paper §4, step 2).

    .. math:: K_\tau \odot i - \tau_f(\dot q) - (M\ddot q + C\dot q)_{URDF} = Y_b(q)\,\theta_b

    stacked over samples and joints, without the joint samples that are within ``margin`` of
    a speed below ``reversal_speed`` (:func:`reversal_mask`), nor the joints whose regressor
    row is always zero (joint 1 of an arm standing upright).

    Args:
        model: the robot model.
        t: times [s], (T,).
        q: positions [rad], (T, n).
        dq: velocities [rad/s], (T, n).
        current: motor currents [A], (T, n).
        torque_constants: ``K_tau`` [N·m/A], (n,).
        friction: identified friction (subtracted), or None.
        basis: the gravity basis (default: derived from ``model``).
        reversal_speed: joint samples slower than this are excluded [rad/s].
        margin: time excluded on each side of a slow sample [s].
        dynamics: subtract the model's inertial and Coriolis torque.
        acceleration_window: smoothing window of the acceleration [s].
        min_range: a joint whose position spans less than this over the samples used is
            reported as not moving when the regression is ill-conditioned [rad].

    Returns:
        A :class:`GravityFit`.

    Raises:
        DimensionMismatch: shapes do not agree.
        InvalidValue: the regression is rank-deficient or ill-conditioned (the message names
            the parameters that are not excited and the joints that do not move).
    """
    n = model.n
    times, qa, va, ia = check_recording(n, t, q, dq, current)
    k = np.asarray(torque_constants, dtype=float).reshape(n)
    b = GravityBasis.from_model(model) if basis is None else basis
    tau = _rigid_body_torque(model, times, qa, va, ia, k, friction, dynamics,
                             acceleration_window)
    regressor, live, keep = _usable_samples(model, b, times, qa, va, reversal_speed, margin)
    rows_t, rows_j = np.nonzero(keep)
    design = regressor[rows_t, rows_j, :]
    target = tau[rows_t, rows_j]
    coef, cov, cond = least_squares(design, target)
    names = b.names(model)
    postures = int(np.unique(np.round(qa[np.unique(rows_t)] / 0.1), axis=0).shape[0])
    if cond > MAX_CONDITION:
        _refuse_ill_conditioned(model, qa[np.unique(rows_t)], design, names, cond, postures,
                                min_range)
    resid = target - design @ coef
    reg = Regression(
        names=names, value=coef, std_error=np.sqrt(np.maximum(np.diag(cov), 0.0)),
        unit='kg·m', condition_number=cond, r2=r_squared(target, resid),
        rms=float(np.sqrt(np.mean(resid ** 2))), residual_unit='N·m', samples=int(rows_t.size))
    total = int(np.count_nonzero(live)) * times.size
    excluded = 1.0 - rows_t.size / total if total else 0.0
    return GravityFit(basis=b, regression=reg, joint_rms=_joint_rms(resid, rows_j, n),
                      postures=postures, excluded=excluded)


def _rigid_body_torque(model: RobotModel, times: FloatArray, qa: FloatArray, va: FloatArray,
                       ia: FloatArray, k: FloatArray, friction: FrictionParameters | None,
                       dynamics: bool, acceleration_window: float) -> FloatArray:
    """Return ``K_tau i`` less the friction and (with ``dynamics``) the URDF's M ddq + C dq."""
    tau = ia * k
    if friction is not None:
        tau = tau - sigmoid_friction(va, k, friction.s, friction.alpha, friction.viscous)
    if dynamics:
        acc = smoothed_derivative(times, va, acceleration_window)
        tau = tau - dynamic_torque(model, qa, va, acc)
    return tau


def _usable_samples(model: RobotModel, basis: GravityBasis, times: FloatArray, qa: FloatArray,
                    va: FloatArray, reversal_speed: float,
                    margin: float) -> tuple[FloatArray, BoolArray, BoolArray]:
    """Return the regressor (T, n, r), the joints it loads (n,) and the joint samples to use.

    Raises:
        InvalidValue: fewer than two usable joint samples per base parameter.
    """
    keep = reversal_mask(times, va, reversal_speed, margin)
    regressor = basis.regressor(model, qa)  # (T, n, r)
    row_size = np.abs(regressor).max(axis=(0, 2))
    live = row_size > 1e-9 * max(float(row_size.max()), 1e-300)
    keep &= live[None, :]
    usable = int(np.count_nonzero(keep))
    if usable < 2 * basis.size:
        raise InvalidValue('gravity bag', f'{usable} usable joint samples',
                           f'slow motion (|dq| >= {reversal_speed:g} rad/s) of every joint '
                           'through many postures')
    return regressor, live, keep


def _refuse_ill_conditioned(model: RobotModel, q_used: FloatArray, design: FloatArray,
                            names: tuple[str, ...], cond: float, postures: int,
                            min_range: float) -> None:
    """Raise, naming the weakly excited parameters and the joints that barely move."""
    n = model.n
    norms = np.linalg.norm(design, axis=0)
    norms[norms == 0.0] = 1.0
    _, _, vt = np.linalg.svd(design / norms, full_matrices=False)
    weak = [names[i].split(' ')[0] for i in np.argsort(-np.abs(vt[-1]))[:3]]
    spans = np.ptp(q_used, axis=0) if q_used.shape[0] else np.zeros(n)
    still = [f'{model.joint_names[j]} (range {spans[j]:.2f} rad)' for j in range(1, n)
             if spans[j] < min_range]
    motion = ('; joints that barely move: ' + ', '.join(still)) if still else ''
    msg = (f'condition number {cond:.3g} over {postures} postures; weakly excited: '
           f'{", ".join(weak)}{motion}')
    raise InvalidValue('gravity bag', msg,
                       f'below {MAX_CONDITION:g}: slow motion of joints 2 to {n} through '
                       f'at least ±{min_range:g} rad each, over many postures')


def _joint_rms(resid: FloatArray, rows_j: NDArray[np.intp], n: int) -> FloatArray:
    """Return the RMS residual per joint [N·m], (n,) (NaN for joints with no rows)."""
    joint_rms = np.full(n, math.nan)
    for j in range(n):
        sel = rows_j == j
        if np.any(sel):
            joint_rms[j] = float(np.sqrt(np.mean(resid[sel] ** 2)))
    return joint_rms
