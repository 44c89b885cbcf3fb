# SPDX-License-Identifier: BSD-3-Clause
r"""Step 1 of the identification: sigmoid friction in current units (paper §4)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...arrays import BoolArray, FloatArray
from ...exceptions import InvalidValue
from ..basis import GravityBasis
from ..compensation import FrictionParameters
from ..model import RobotModel
from ..runs import true_runs
from .regression import MAX_CONDITION, Regression, finite_or_none, least_squares, r_squared
from .signals import active_motion, check_recording, dynamic_torque, smoothed_derivative

__all__ = ['FrictionFit', 'JointFrictionFit', 'OffsetModel', 'identify_friction']

IntArray = NDArray[np.intp]
OffsetModel = Literal['model', 'mean']


@dataclass(frozen=True)
class JointFrictionFit:
    """The friction fit of one joint, in current units.

    Attributes:
        joint: joint name.
        s: plateau ``S_i`` [A] (final, refined).
        alpha: steepness ``alpha_i`` [s/rad] (final, refined).
        viscous: viscous coefficient [A·s/rad] (0 when not fitted).
        s_std, alpha_std, viscous_std: standard errors, same units.
        s_plateau: the paper's first step, ``S_i`` from the high-velocity plateau [A].
        alpha_logit: the paper's second step, ``alpha_i`` from the logit regression [s/rad].
        regression: the final fit (all parameters, offsets included).
        friction_r2: share of the offset-free current variance the friction explains [-].
        max_speed: fastest ``|dq_i|`` in the data [rad/s].
        notes: warnings about the data.
    """

    joint: str
    s: float
    alpha: float
    viscous: float
    s_std: float
    alpha_std: float
    viscous_std: float
    s_plateau: float
    alpha_logit: float
    regression: Regression
    friction_r2: float
    max_speed: float
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class FrictionFit:
    """Sigmoid friction of every joint, in current units (``K_tau`` not needed).

    Attributes:
        joint_names: model joint order.
        joints: one :class:`JointFrictionFit` per identified joint.
        offset: the gravity offset model of the fit (``'model'`` or ``'mean'``).
    """

    joint_names: tuple[str, ...]
    joints: tuple[JointFrictionFit, ...]
    offset: OffsetModel = 'model'

    def _values(self, attr: str) -> FloatArray:
        out = np.zeros(len(self.joint_names))
        for fit in self.joints:
            out[self.joint_names.index(fit.joint)] = getattr(fit, attr)
        return out

    @property
    def s(self) -> FloatArray:
        """``S_i`` [A], (n,) (0 for joints not identified)."""
        return self._values('s')

    @property
    def alpha(self) -> FloatArray:
        """``alpha_i`` [s/rad], (n,)."""
        return self._values('alpha')

    @property
    def viscous_current(self) -> FloatArray:
        """Viscous coefficients in current units [A·s/rad], (n,)."""
        return self._values('viscous')

    def parameters(self, torque_constants: ArrayLike) -> FrictionParameters:
        """Return :class:`FrictionParameters` (viscous converted to N·m·s/rad with ``K_tau``)."""
        k = np.asarray(torque_constants, dtype=float)
        n = len(self.joint_names)
        return FrictionParameters.create(n, self.s, self.alpha, self.viscous_current * k)

    def to_dict(self) -> dict[str, Any]:
        """Return the fit's quality, JSON-ready: the ``statistics`` of a parameters file.

        Returns:
            ``offset``, then per identified joint (in :attr:`joints` order, NaN as None):
            ``s_std`` [A], ``alpha_std`` [s/rad], the paper's steps ``s_plateau`` [A] and
            ``alpha_logit`` [s/rad], the friction's ``r2`` [-], ``rms_A`` [A] and the
            ``condition_number`` [-] of the final regression.
        """
        fits = self.joints
        return {
            'offset': self.offset,
            's_std': finite_or_none([f.s_std for f in fits]),
            'alpha_std': finite_or_none([f.alpha_std for f in fits]),
            's_plateau': finite_or_none([f.s_plateau for f in fits]),
            'alpha_logit': finite_or_none([f.alpha_logit for f in fits]),
            'r2': finite_or_none([f.friction_r2 for f in fits]),
            'rms_A': finite_or_none([f.regression.rms for f in fits]),
            'condition_number': finite_or_none([f.regression.condition_number for f in fits]),
        }


def _offset_design(model: RobotModel, basis: GravityBasis, q: FloatArray, joint: int,
                   offset: OffsetModel, segments: IntArray) -> FloatArray:
    """Return an orthonormal basis of the offset regressors of ``joint``'s current."""
    if offset == 'mean':
        count = int(segments.max()) + 1
        cols = np.zeros((q.shape[0], count))
        cols[np.arange(q.shape[0]), segments] = 1.0
    else:
        rows = basis.regressor(model, q)[:, joint, :]
        cols = np.column_stack([rows, np.ones(q.shape[0])])
    u, s, _ = np.linalg.svd(cols, full_matrices=False)
    return np.asarray(u[:, s > s[0] * 1e-8])


def _phi(dq: FloatArray, alpha: float) -> FloatArray:
    """Return ``sigma(alpha dq) - 1/2``."""
    return 0.5 * np.tanh(0.5 * alpha * dq)


def _dphi(dq: FloatArray, alpha: float) -> FloatArray:
    """Return ``d(sigma(alpha dq) - 1/2)/d alpha``."""
    return 0.25 * dq / np.cosh(0.5 * alpha * dq) ** 2


def _logit_alpha(u: FloatArray, dq: FloatArray, iterations: int = 8) -> float:
    r"""Return ``alpha`` from :math:`\mathrm{logit}(u) = \alpha \dot q` (the paper's step 2).

    ``u = i_f / S + 1/2`` is the normalised friction current. The logit only carries
    information in the velocity transition: on the plateau ``u`` is 0 or 1 up to noise and
    its logit is noise. So the fit is weighted by ``(u (1 - u))^2`` (the inverse variance of
    the logit for a noise on ``u``) and restricted to the transition ``|alpha dq| < 3``,
    starting from the slowest tenth of the samples (at least five) and updating the region
    with each new ``alpha``. Returns NaN when fewer than five samples lie in the transition.
    """
    speed = np.abs(dq)
    inside = (u > 0.02) & (u < 0.98) & (speed > 0.0)
    if np.count_nonzero(inside) < 5:
        return math.nan
    slowest = np.sort(speed[inside])
    region = speed <= max(float(np.quantile(slowest, 0.1)), float(slowest[4]))
    alpha = math.nan
    for _ in range(iterations):
        sel = inside & region
        if np.count_nonzero(sel) < 5:
            break
        uu, vv = u[sel], dq[sel]
        weight = (uu * (1.0 - uu)) ** 2
        logit = np.log(uu / (1.0 - uu))
        alpha = float(np.sum(weight * vv * logit) / np.sum(weight * vv * vv))
        if not alpha > 0.0:
            return math.nan
        region = speed * alpha < 3.0
    return alpha


def _plateau_step(name: str, y: FloatArray, dq: FloatArray, base: FloatArray,
                  extra: list[FloatArray], high: BoolArray) -> tuple[float, FloatArray]:
    """Return the paper's step 1: ``S`` on the high-velocity plateau, where phi = sign(dq)/2.

    Returns:
        ``S`` [A] and all coefficients of that fit (offsets, ``S``, then ``extra``'s).
    """
    design = np.column_stack([base[high], 0.5 * np.sign(dq[high]), *(e[high] for e in extra)])
    coef, _, _ = least_squares(design, y[high])
    s_plateau = float(coef[base.shape[1]])
    if s_plateau <= 0.0:
        msg = (f'{name}: the current does not rise with the velocity (plateau S = '
               f'{s_plateau:.3g} A)')
        raise InvalidValue(f'friction bag: {name}', msg,
                           'a sinusoid on the joint whose current shows friction')
    return s_plateau, coef


def _search_alpha(y: FloatArray, dq: FloatArray, full: FloatArray,
                  alpha_bounds: tuple[float, float]) -> tuple[float, bool]:
    """Return the ``alpha`` of least residual and whether the grid's best was at its end.

    For fixed alpha the rest is linear (variable projection), so the residual is a function of
    alpha alone: a log grid over the whole search range (the logit step is too noise-sensitive
    to centre it), then a golden-section search around the best.
    """
    lo, hi = alpha_bounds
    qf, rf = np.linalg.qr(full)
    qf = qf[:, np.abs(np.diag(rf)) > 1e-10 * np.abs(np.diag(rf)).max()]
    y_perp = y - qf @ (qf.T @ y)
    rss_offsets = float(y_perp @ y_perp)

    def rss(log_alpha: float) -> float:
        phi = _phi(dq, math.exp(log_alpha))
        phi_perp = phi - qf @ (qf.T @ phi)
        norm2 = float(phi_perp @ phi_perp)
        return rss_offsets - (float(phi_perp @ y_perp) ** 2 / norm2 if norm2 > 0.0 else 0.0)

    grid = np.linspace(math.log(lo), math.log(hi), int(math.log(hi / lo) / 0.1) + 2)
    values = [rss(g) for g in grid]
    best = int(np.argmin(values))
    a_lo, a_hi = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = a_hi - ratio * (a_hi - a_lo), a_lo + ratio * (a_hi - a_lo)
    f1, f2 = rss(x1), rss(x2)
    for _ in range(40):
        if f1 < f2:
            a_hi, x2, f2 = x2, x1, f1
            x1 = a_hi - ratio * (a_hi - a_lo)
            f1 = rss(x1)
        else:
            a_lo, x1, f1 = x1, x2, f2
            x2 = a_lo + ratio * (a_hi - a_lo)
            f2 = rss(x2)
    return math.exp(0.5 * (a_lo + a_hi)), best in (0, grid.size - 1)


def _check_joint_fit(name: str, alpha: float, vmax: float, cond: float) -> None:
    """Refuse a fit whose motion never reaches the plateau or whose regression is ill-posed."""
    if math.tanh(0.5 * alpha * vmax) < 0.95:
        msg = (f'alpha*max|dq| = {alpha * vmax:.2f} (< 3.7): the motion never reaches the '
               f'friction plateau')
        raise InvalidValue(f'friction bag: {name}', msg,
                           f'a faster sinusoid on {name}, reaching at least '
                           f'{3.7 / alpha:.3g} rad/s')
    if cond > MAX_CONDITION:
        msg = f'condition number {cond:.3g} of the friction regression'
        raise InvalidValue(f'friction bag: {name}', msg,
                           f'below {MAX_CONDITION:g}: a sinusoid on {name} with both '
                           'directions and a plateau')


def _fit_joint_friction(
    name: str, y: FloatArray, dq: FloatArray, ddq: FloatArray, base: FloatArray,
    *, viscous: bool, plateau: float, alpha_bounds: tuple[float, float],
) -> JointFrictionFit:
    """Fit ``y = base a + S phi(dq; alpha) + b dq + c ddq`` for one joint [A]."""
    notes: list[str] = []
    extra = [ddq] + ([dq] if viscous else [])
    vmax = float(np.abs(dq).max())
    s_plateau, coef = _plateau_step(name, y, dq, base, extra, np.abs(dq) >= plateau * vmax)
    # Paper step 2: alpha from the logit of the normalised current, linear in dq.
    full = np.column_stack([base, *extra])
    other = np.concatenate([coef[:base.shape[1]], coef[base.shape[1] + 1:]])
    alpha_logit = _logit_alpha((y - full @ other) / s_plateau + 0.5, dq)
    if not math.isfinite(alpha_logit):
        notes.append('too few samples in the velocity transition for the logit step')
    lo, hi = alpha_bounds
    alpha, grid_end = _search_alpha(y, dq, full, alpha_bounds)
    if grid_end and (alpha <= lo * 1.01 or alpha >= hi * 0.99):
        notes.append(f'alpha at the search bound ({alpha:.4g} s/rad): the transition is not '
                     'resolved by the data')
    d = np.column_stack([full, _phi(dq, alpha)])
    c, *_ = np.linalg.lstsq(d, y, rcond=None)
    s = float(c[-1])
    jac = np.column_stack([d, s * _dphi(dq, alpha)])
    _, cov, cond = least_squares(jac, y)
    resid = y - d @ c
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    k_visc = base.shape[1] + 1
    visc = float(c[k_visc]) if viscous else 0.0
    visc_std = float(std[k_visc]) if viscous else 0.0
    fric = y - base @ c[:base.shape[1]] - ddq * c[base.shape[1]]
    names = ([f'offset{k}' for k in range(base.shape[1])] + ['inertia']
             + (['viscous'] if viscous else []) + ['S', 'alpha'])
    reg = Regression(
        names=tuple(names), value=np.concatenate([c, [alpha]]), std_error=std, unit='mixed',
        condition_number=cond, r2=r_squared(y, resid), rms=float(np.sqrt(np.mean(resid ** 2))),
        residual_unit='A', samples=int(y.size))
    _check_joint_fit(name, alpha, vmax, cond)
    return JointFrictionFit(
        joint=name, s=s, alpha=alpha, viscous=visc, s_std=float(std[-2]),
        alpha_std=float(std[-1]), viscous_std=visc_std, s_plateau=s_plateau,
        alpha_logit=alpha_logit, regression=reg, friction_r2=r_squared(fric, resid),
        max_speed=vmax, notes=tuple(notes))


def _moving_joints(model: RobotModel, names: list[str], va: FloatArray, active: BoolArray,
                   min_speed: float) -> None:
    """Refuse data in which a joint to identify moves on fewer than 50 samples."""
    index = model.joint_index(names)
    missing = [names[m] for m, j in enumerate(index) if np.count_nonzero(active[:, j]) < 50]
    if missing:
        speeds = ', '.join(f'{model.joint_names[j]} {np.abs(va[:, j]).max():.3g} rad/s'
                           for j in model.joint_index(missing))
        raise InvalidValue('friction bag', f'fastest |dq|: {speeds}',
                           f'a sinusoidal motion of {", ".join(missing)} reaching at least '
                           f'{min_speed:g} rad/s (each joint in turn, the others still)')


def _friction_current(model: RobotModel, qa: FloatArray, va: FloatArray, ia: FloatArray,
                      acc: FloatArray, torque_constants: ArrayLike | None) -> FloatArray:
    """Return the currents less the model's inertial and Coriolis part (with ``K_tau``) [A]."""
    y_all = ia.copy()
    if torque_constants is not None:
        k_tau = np.asarray(torque_constants, dtype=float)
        y_all = y_all - dynamic_torque(model, qa, va, acc) / k_tau
    return y_all


def _segments(use: BoolArray) -> IntArray:
    """Return, per sample, the number of the run of ``use`` it belongs to (0 outside)."""
    seg = np.zeros(use.size, dtype=np.intp)
    for number, (start, stop) in enumerate(true_runs(use)):
        seg[start:stop] = number
    return seg


def identify_friction(
    model: RobotModel,
    t: ArrayLike,
    q: ArrayLike,
    dq: ArrayLike,
    current: ArrayLike,
    *,
    torque_constants: ArrayLike | None = None,
    basis: GravityBasis | None = None,
    offset: OffsetModel = 'model',
    joints: Sequence[str] | None = None,
    viscous: bool = True,
    min_speed: float = 0.1,
    active_window: float = 1.0,
    plateau: float = 0.5,
    alpha_bounds: tuple[float, float] = (1.0, 5000.0),
    acceleration_window: float = 0.1,
) -> FrictionFit:
    r"""Identify the sigmoid friction of each joint from sinusoidal motions (paper §4, step 1).

    For each joint :math:`i`, on the samples where it moves,

    .. math::

        i_i = o_i(q) + S_i\left(\sigma(\alpha_i\dot q_i) - \tfrac12\right) + b_i\dot q_i
              + c_i\ddot q_i + \varepsilon

    where :math:`o_i(q)` is the gravity offset: with ``offset='model'`` a free combination of
    the row :math:`Y_{b,i}(q)` of the base gravity regressor and a constant (the gravity
    current at each posture, whatever the other joints do), with ``offset='mean'`` one
    constant per motion segment (the paper's mean current). The model's inertial and Coriolis
    torque (URDF, with ``torque_constants`` if given) is subtracted first and ``c_i`` absorbs
    what remains of the joint's own inertia.

    Args:
        model: the robot model.
        t: sample times [s], (T,).
        q: joint positions [rad], (T, n).
        dq: joint velocities [rad/s], (T, n).
        current: motor currents [A], (T, n).
        torque_constants: ``K_tau`` [N·m/A] to convert the model's inertial torque, or None
            to leave it to ``c_i`` alone.
        basis: the gravity basis (default: derived from ``model``).
        offset: ``'model'`` (per posture) or ``'mean'`` (the paper's, per segment).
        joints: names of the joints to identify (default: all; each must move).
        viscous: fit the viscous term ``b_i``.
        min_speed: a joint counts as moving where ``|dq|`` reaches this [rad/s].
        active_window: how long a joint may stay slower and still count as moving [s].
        plateau: samples with ``|dq| >= plateau * max|dq|`` form the plateau [-].
        alpha_bounds: search range of ``alpha`` [s/rad].
        acceleration_window: smoothing window of the acceleration [s].

    Returns:
        A :class:`FrictionFit`.

    Raises:
        DimensionMismatch: shapes do not agree.
        InvalidValue: a joint never moves, never reaches the plateau, or the regression is
            ill-conditioned (the message says which joint and what motion is missing).
    """
    n = model.n
    times, qa, va, ia = check_recording(n, t, q, dq, current)
    if offset not in ('model', 'mean'):
        raise InvalidValue('offset', repr(offset), "'model' or 'mean'")
    if not 0.0 < plateau < 1.0:
        raise InvalidValue('plateau', plateau, 'a fraction in (0, 1)')
    names = list(model.joint_names if joints is None else joints)
    b = GravityBasis.from_model(model) if basis is None else basis
    acc = smoothed_derivative(times, va, acceleration_window)
    y_all = _friction_current(model, qa, va, ia, acc, torque_constants)
    active = active_motion(times, va, min_speed, active_window)
    _moving_joints(model, names, va, active, min_speed)
    fits = []
    for name, j in zip(names, model.joint_index(names), strict=True):
        use = active[:, j]
        base = _offset_design(model, b, qa[use], int(j), offset, _segments(use)[use])
        fits.append(_fit_joint_friction(
            name, y_all[use, j], va[use, j], acc[use, j], base, viscous=viscous,
            plateau=plateau, alpha_bounds=alpha_bounds))
    return FrictionFit(joint_names=model.joint_names, joints=tuple(fits), offset=offset)
