# SPDX-License-Identifier: BSD-3-Clause
r"""The paper's identification (Okabe and Honda 2026, §4): friction, torque constants, gravity.

Everything here works on arrays of a recording (leading time axis, model joint order, SI
units); reading bags and files is done elsewhere. The three steps, in the order that works
when all three are unknown:

1. **Friction** (:func:`identify_friction`), in current units, from per-joint sinusoids. The
   paper subtracts the mean current as the gravity offset; that is exact only where gravity
   does not change along the motion (joint 1), so the offset here is *per posture*: the rows of
   the base gravity regressor :math:`Y_{b,i}(q)` with free coefficients (or, with
   ``offset='mean'``, the paper's mean per motion segment). Then the paper's two steps: the
   plateau :math:`S_i` by least squares on high-velocity samples, and :math:`\alpha_i` by
   linear least squares on the logit of the normalised current,
   :math:`\mathrm{logit}(i_f/S_i + 1/2) = \alpha_i \dot q_i`; finally both are refined
   together (variable projection: for a given :math:`\alpha_i` everything else is linear).
   It needs no torque constant and no gravity parameters.
2. **Torque constants** (:func:`identify_torque_constants`) from static postures with known
   payloads: the torque a payload of mass :math:`m` at :math:`c` adds is
   :math:`\Delta\tau = J_c^T [0, 0, m g_0]^T` (kinematics only), so
   :math:`K_{\tau i} = \Delta\tau_i / \Delta i_i`, by least squares over postures with a
   per-posture offset (the arm's own gravity and the static friction cancel). It needs neither
   friction nor gravity parameters.
3. **Gravity** base parameters (:func:`identify_gravity`) by linear least squares,
   :math:`K_\tau (i - i_f(\dot q)) = Y_b(q)\theta_b`, from slow motion, excluding samples near a
   velocity reversal. It needs the torque constants: in current units the rows of
   :math:`Y_b\theta_b` are scaled by different unknown :math:`1/K_{\tau i}`, which a shared
   :math:`\theta_b` cannot absorb, and a global scale of :math:`K_\tau` and :math:`\theta_b`
   together is not observable from gravity at all. The paper's order (gravity before torque
   constants) therefore needs nominal constants and a second pass; this order needs none.

Each fit reports estimates with standard errors, the condition number of its regression
(columns scaled to unit norm), R² and the RMS residual. Data that cannot determine the
parameters (a joint that never moves, too few postures, a payload that loads no joint) raises
:class:`~nullspace_collision.exceptions.InvalidValue` saying what motion is missing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import DimensionMismatch, InvalidValue
from .compensation import FrictionParameters, GravityBasis, IdentifiedGravity, sigmoid_friction
from .model import GRAVITY, RobotModel
from .runs import true_runs

__all__ = [
    'FrictionFit',
    'GravityFit',
    'JointFrictionFit',
    'Regression',
    'TorqueConstantFit',
    'active_motion',
    'dynamic_torque',
    'identify_friction',
    'identify_gravity',
    'identify_torque_constants',
    'payload_torque',
    'posture_labels',
    'reversal_mask',
    'smoothed_derivative',
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]
OffsetModel = Literal['model', 'mean']

#: Regressions whose condition number (unit-norm columns) exceeds this are refused.
MAX_CONDITION = 1e4


# -- small helpers ---------------------------------------------------------------------------
def _series(name: str, value: ArrayLike, n: int, length: int | None = None) -> FloatArray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != n or (length is not None and arr.shape[0] != length):
        rows = 'T' if length is None else str(length)
        raise DimensionMismatch(name, f'({rows}, {n})', arr.shape)
    if not np.all(np.isfinite(arr)):
        raise InvalidValue(name, 'a non-finite value', 'finite numbers')
    return arr


def _times(t: ArrayLike, length: int) -> FloatArray:
    arr = np.asarray(t, dtype=float).reshape(-1)
    if arr.shape != (length,):
        raise DimensionMismatch('t', f'({length},)', arr.shape)
    if length > 1 and not np.all(np.diff(arr) > 0.0):
        raise InvalidValue('t', 'non-increasing time stamps', 'strictly increasing times [s]')
    return arr


def _lstsq(design: FloatArray, target: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Return (estimate, covariance, condition number) of a column-scaled least squares."""
    norms = np.linalg.norm(design, axis=0)
    norms[norms == 0.0] = 1.0
    scaled = design / norms
    u, s, vt = np.linalg.svd(scaled, full_matrices=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf
    keep = s > s[0] * 1e-12
    coef = (vt[keep].T @ ((u[:, keep].T @ target) / s[keep])) / norms
    resid = target - design @ coef
    dof = max(design.shape[0] - design.shape[1], 1)
    sigma2 = float(resid @ resid) / dof
    inv = (vt[keep].T / s[keep] ** 2) @ vt[keep]
    cov = sigma2 * inv / np.outer(norms, norms)
    return coef, cov, cond


def _r2(target: FloatArray, resid: FloatArray) -> float:
    spread = float(np.sum((target - target.mean()) ** 2))
    return 1.0 - float(resid @ resid) / spread if spread > 0.0 else math.nan


@dataclass(frozen=True)
class Regression:
    """One least-squares fit: estimates, their standard errors and the fit's quality.

    Attributes:
        names: parameter names.
        value: estimates, in ``unit``.
        std_error: standard errors (from the residual variance and ``(A^T A)^-1``).
        unit: unit of the estimates (one for all, or ``'mixed'``).
        condition_number: of the design matrix with unit-norm columns [-].
        r2: coefficient of determination of the target explained [-].
        rms: RMS residual, in ``residual_unit``.
        residual_unit: unit of the target.
        samples: number of equations used.
    """

    names: tuple[str, ...]
    value: FloatArray
    std_error: FloatArray
    unit: str
    condition_number: float
    r2: float
    rms: float
    residual_unit: str
    samples: int


# -- signals -----------------------------------------------------------------------------------
def smoothed_derivative(t: ArrayLike, x: ArrayLike, window: float = 0.05) -> FloatArray:
    """Return a centred, smoothed time derivative (offline; it looks ahead).

    A local straight-line fit over ``window`` seconds (the first-derivative Savitzky-Golay
    filter, which is the same for orders 1 and 2) with the median sample spacing; the first
    and last half-windows use :func:`numpy.gradient`.

    Args:
        t: sample times [s], (T,), increasing.
        x: signal, (T,) or (T, n).
        window: smoothing window [s]; below three samples the plain central difference.

    Returns:
        ``dx/dt``, the shape of ``x``.
    """
    arr = np.asarray(x, dtype=float)
    times = _times(t, arr.shape[0])
    flat = arr.reshape(arr.shape[0], -1)
    out = np.gradient(flat, times, axis=0) if arr.shape[0] > 1 else np.zeros_like(flat)
    dt = float(np.median(np.diff(times))) if arr.shape[0] > 1 else 1.0
    half = int(round(window / dt / 2.0))
    if half >= 1 and arr.shape[0] > 2 * half:
        k = np.arange(-half, half + 1, dtype=float)
        kernel = k / (dt * float(k @ k))
        for col in range(flat.shape[1]):
            out[half:-half, col] = np.convolve(flat[:, col], kernel[::-1], mode='valid')
    return out.reshape(arr.shape)


def active_motion(t: ArrayLike, dq: ArrayLike, min_speed: float, window: float) -> BoolArray:
    """Return where each joint is in motion: fast, or between fast samples ``window`` apart.

    A sample counts when ``|dq| >= min_speed`` there, or when ``|dq|`` reaches ``min_speed``
    both within ``window`` seconds before and within ``window`` seconds after it. A sinusoid's
    reversals are kept (they determine ``alpha``); the standstill before and after a motion is
    not (a real joint at rest holds an unknown static friction, and a noisy velocity around
    zero would flatten the fitted sigmoid).

    Args:
        t: times [s], (T,).
        dq: joint velocities [rad/s], (T, n).
        min_speed: speed that counts as motion [rad/s].
        window: half-width of the look-around [s].

    Returns:
        (T, n) bool.
    """
    v = np.abs(np.asarray(dq, dtype=float))
    times = _times(t, v.shape[0])
    fast = v >= min_speed
    out = np.zeros_like(fast)
    if not fast.any():
        return out
    for j in range(v.shape[1]):
        idx = np.flatnonzero(fast[:, j])
        if idx.size == 0:
            continue
        fast_t = times[idx]
        pos = np.searchsorted(fast_t, times)
        before = np.abs(times - fast_t[np.clip(pos - 1, 0, idx.size - 1)])
        after = np.abs(fast_t[np.clip(pos, 0, idx.size - 1)] - times)
        inside = (pos > 0) & (pos < idx.size)
        out[:, j] = fast[:, j] | (inside & (before <= window) & (after <= window))
    return out


def reversal_mask(t: ArrayLike, dq: ArrayLike, speed: float, margin: float) -> BoolArray:
    """Return where each joint is away from a velocity reversal (or a standstill).

    A sample of joint ``j`` is kept when ``|dq_j| >= speed`` at every sample within
    ``margin`` seconds of it: near a reversal the friction passes through its steep part
    (static friction on a real arm), which the sigmoid models worst.

    Args:
        t: times [s], (T,).
        dq: joint velocities [rad/s], (T, n).
        speed: slowest speed kept [rad/s].
        margin: time kept clear on each side of a slow sample [s].

    Returns:
        (T, n) bool, True where the sample is usable.
    """
    v = np.abs(np.asarray(dq, dtype=float))
    times = _times(t, v.shape[0])
    slow = v < speed
    out = ~slow
    for j in range(v.shape[1]):
        idx = np.flatnonzero(slow[:, j])
        if idx.size == 0:
            continue
        slow_t = times[idx]
        pos = np.searchsorted(slow_t, times)
        before = np.abs(times - slow_t[np.clip(pos - 1, 0, idx.size - 1)])
        after = np.abs(slow_t[np.clip(pos, 0, idx.size - 1)] - times)
        out[:, j] &= np.minimum(before, after) > margin
    return out


def dynamic_torque(model: RobotModel, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> FloatArray:
    """Return the model's inertial and Coriolis torque ``M(q) ddq + C(q, dq) dq`` [N·m].

    Args:
        model: the robot model (its URDF inertias).
        q: positions [rad], (..., n).
        dq: velocities [rad/s], (..., n).
        ddq: accelerations [rad/s²], (..., n).

    Returns:
        ``rnea(q, dq, ddq) - g(q)``, shape (..., n).
    """
    return model.inverse_dynamics(q, dq, ddq) - model.gravity(q)


# -- 1. friction -------------------------------------------------------------------------------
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
    """

    joint_names: tuple[str, ...]
    joints: tuple[JointFrictionFit, ...]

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


def _fit_joint_friction(
    name: str, y: FloatArray, dq: FloatArray, ddq: FloatArray, base: FloatArray,
    *, viscous: bool, plateau: float, alpha_bounds: tuple[float, float],
) -> JointFrictionFit:
    """Fit ``y = base a + S phi(dq; alpha) + b dq + c ddq`` for one joint [A]."""
    notes: list[str] = []
    extra = [ddq] + ([dq] if viscous else [])
    vmax = float(np.abs(dq).max())
    # Paper step 1: S from the high-velocity plateau, where phi = sign(dq)/2.
    high = np.abs(dq) >= plateau * vmax
    design = np.column_stack([base[high], 0.5 * np.sign(dq[high]), *(e[high] for e in extra)])
    coef, _, _ = _lstsq(design, y[high])
    s_plateau = float(coef[base.shape[1]])
    if s_plateau <= 0.0:
        msg = (f'{name}: the current does not rise with the velocity (plateau S = '
               f'{s_plateau:.3g} A)')
        raise InvalidValue(f'friction bag: {name}', msg,
                           'a sinusoid on the joint whose current shows friction')
    # Paper step 2: alpha from the logit of the normalised current, linear in dq.
    full = np.column_stack([base, *extra])
    other = np.concatenate([coef[:base.shape[1]], coef[base.shape[1] + 1:]])
    alpha_logit = _logit_alpha((y - full @ other) / s_plateau + 0.5, dq)
    if not math.isfinite(alpha_logit):
        notes.append('too few samples in the velocity transition for the logit step')
    lo, hi = alpha_bounds

    # Refinement: for fixed alpha the rest is linear (variable projection), so the residual
    # is a function of alpha alone: a log grid over the whole search range (the logit step
    # is too noise-sensitive to centre it), then a golden-section search around the best.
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
    alpha = math.exp(0.5 * (a_lo + a_hi))
    if best in (0, grid.size - 1) and (alpha <= lo * 1.01 or alpha >= hi * 0.99):
        notes.append(f'alpha at the search bound ({alpha:.4g} s/rad): the transition is not '
                     'resolved by the data')
    d = np.column_stack([full, _phi(dq, alpha)])
    c, *_ = np.linalg.lstsq(d, y, rcond=None)
    s = float(c[-1])
    jac = np.column_stack([d, s * _dphi(dq, alpha)])
    _, cov, cond = _lstsq(jac, y)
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
        condition_number=cond, r2=_r2(y, resid), rms=float(np.sqrt(np.mean(resid ** 2))),
        residual_unit='A', samples=int(y.size))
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
    return JointFrictionFit(
        joint=name, s=s, alpha=alpha, viscous=visc, s_std=float(std[-2]),
        alpha_std=float(std[-1]), viscous_std=visc_std, s_plateau=s_plateau,
        alpha_logit=alpha_logit, regression=reg, friction_r2=_r2(fric, resid),
        max_speed=vmax, notes=tuple(notes))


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
    qa = _series('q', q, n)
    length = qa.shape[0]
    va = _series('dq', dq, n, length)
    ia = _series('current', current, n, length)
    times = _times(t, length)
    if offset not in ('model', 'mean'):
        raise InvalidValue('offset', repr(offset), "'model' or 'mean'")
    if not 0.0 < plateau < 1.0:
        raise InvalidValue('plateau', plateau, 'a fraction in (0, 1)')
    names = list(model.joint_names if joints is None else joints)
    index = model.joint_index(names)
    b = GravityBasis.from_model(model) if basis is None else basis
    acc = smoothed_derivative(times, va, acceleration_window)
    y_all = ia.copy()
    if torque_constants is not None:
        k_tau = np.asarray(torque_constants, dtype=float)
        y_all = y_all - dynamic_torque(model, qa, va, acc) / k_tau
    active = active_motion(times, va, min_speed, active_window)
    missing = [names[m] for m, j in enumerate(index) if np.count_nonzero(active[:, j]) < 50]
    if missing:
        speeds = ', '.join(f'{model.joint_names[j]} {np.abs(va[:, j]).max():.3g} rad/s'
                           for j in model.joint_index(missing))
        raise InvalidValue('friction bag', f'fastest |dq|: {speeds}',
                           f'a sinusoidal motion of {", ".join(missing)} reaching at least '
                           f'{min_speed:g} rad/s (each joint in turn, the others still)')
    fits = []
    for name, j in zip(names, index, strict=True):
        use = active[:, j]
        seg = np.zeros(length, dtype=np.intp)
        for number, (start, stop) in enumerate(true_runs(use)):
            seg[start:stop] = number
        base = _offset_design(model, b, qa[use], int(j), offset, seg[use])
        fits.append(_fit_joint_friction(
            name, y_all[use, j], va[use, j], acc[use, j], base, viscous=viscous,
            plateau=plateau, alpha_bounds=alpha_bounds))
    return FrictionFit(joint_names=model.joint_names, joints=tuple(fits))


# -- 2. torque constants -----------------------------------------------------------------------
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
    qa = _series('q', q, n)
    length = qa.shape[0]
    va = _series('dq', dq, n, length)
    ia = _series('current', current, n, length)
    times = _times(t, length)
    masses = np.asarray(mass, dtype=float).reshape(-1)
    if masses.shape != (length,):
        raise DimensionMismatch('mass', f'({length},)', masses.shape)
    coms = np.broadcast_to(np.asarray(com, dtype=float), (length, 3)).copy()
    known = np.isfinite(masses)
    if np.any(masses[known] < 0.0):
        raise InvalidValue('mass', float(masses[known].min()), 'payload masses >= 0 [kg]')
    prior_k = None if prior is None else np.asarray(prior, dtype=float).reshape(n)
    keep_idx = set(model.joint_index(list(keep)).tolist())
    # Static samples away from motion and from payload changes.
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
    tau_p = payload_torque(model, qa[use], masses[use], coms[use], frame)
    labels = posture_labels(qa[use], posture_tolerance)
    # Keep postures seen with at least two different payloads.
    good = np.zeros(labels.size, dtype=bool)
    for p in np.unique(labels):
        rows = labels == p
        if np.unique(key[use][rows], axis=0).shape[0] >= 2:
            good |= rows
    postures = int(np.unique(labels[good]).size)
    if postures == 0:
        raise InvalidValue('torque-constant bag', 'every posture has a single payload',
                           'each posture held with at least two different payloads (e.g. '
                           'none and a known mass)')
    labels_g = np.unique(labels[good], return_inverse=True)[1].reshape(-1)
    cur = ia[use][good]
    tau_g = tau_p[good]
    # Demean per posture: the offsets drop out of the slope.
    counts = np.bincount(labels_g)

    def demean(x: FloatArray) -> FloatArray:
        means = np.stack([np.bincount(labels_g, weights=x[:, j]) for j in range(n)], 1)
        return x - (means / counts[:, None])[labels_g]

    d_cur, d_tau = demean(cur), demean(tau_g)
    excitation = np.sqrt(np.mean(d_tau ** 2, axis=0))
    indicators = np.zeros((labels_g.size, postures))
    indicators[np.arange(labels_g.size), labels_g] = 1.0
    values = np.full(n, math.nan) if prior_k is None else prior_k.copy()
    std = np.full(n, math.nan)
    identified = np.zeros(n, dtype=bool)
    regressions: dict[str, Regression] = {}
    notes: list[str] = []
    refused: list[str] = []
    # A joint whose axis is vertical at every posture is never loaded by gravity.
    axes = model.jacobian(qa[use][good][np.unique(labels_g, return_index=True)[1]])[:, 3:, :]
    vertical = np.all(np.abs(axes[:, 2, :]) > 1.0 - 1e-9, axis=0)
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
        design = np.column_stack([indicators, tau_g[:, j]])
        coef, cov, cond = _lstsq(design, cur[:, j])
        slope = float(coef[-1])
        slope_std = float(np.sqrt(max(cov[-1, -1], 0.0)))
        resid = d_cur[:, j] - slope * d_tau[:, j]
        regressions[name] = Regression(
            names=(f'1/K_{name}',), value=np.array([slope]), std_error=np.array([slope_std]),
            unit='A/(N·m)', condition_number=cond, r2=_r2(d_cur[:, j], resid),
            rms=float(np.sqrt(np.mean(resid ** 2))), residual_unit='A', samples=int(resid.size))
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
        postures=postures, notes=tuple(notes))


# -- 3. gravity --------------------------------------------------------------------------------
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
    qa = _series('q', q, n)
    length = qa.shape[0]
    va = _series('dq', dq, n, length)
    ia = _series('current', current, n, length)
    times = _times(t, length)
    k = np.asarray(torque_constants, dtype=float).reshape(n)
    b = GravityBasis.from_model(model) if basis is None else basis
    tau = ia * k
    if friction is not None:
        tau = tau - sigmoid_friction(va, k, friction.s, friction.alpha, friction.viscous)
    if dynamics:
        acc = smoothed_derivative(times, va, acceleration_window)
        tau = tau - dynamic_torque(model, qa, va, acc)
    keep = reversal_mask(times, va, reversal_speed, margin)
    regressor = b.regressor(model, qa)  # (T, n, r)
    row_size = np.abs(regressor).max(axis=(0, 2))
    live = row_size > 1e-9 * max(float(row_size.max()), 1e-300)
    keep &= live[None, :]
    rows_t, rows_j = np.nonzero(keep)
    if rows_t.size < 2 * b.size:
        raise InvalidValue('gravity bag', f'{rows_t.size} usable joint samples',
                           f'slow motion (|dq| >= {reversal_speed:g} rad/s) of every joint '
                           'through many postures')
    design = regressor[rows_t, rows_j, :]
    target = tau[rows_t, rows_j]
    coef, cov, cond = _lstsq(design, target)
    names = b.names(model)
    postures = int(np.unique(np.round(qa[np.unique(rows_t)] / 0.1), axis=0).shape[0])
    if cond > MAX_CONDITION:
        norms = np.linalg.norm(design, axis=0)
        norms[norms == 0.0] = 1.0
        _, _, vt = np.linalg.svd(design / norms, full_matrices=False)
        weak = [names[i].split(' ')[0] for i in np.argsort(-np.abs(vt[-1]))[:3]]
        used = np.unique(rows_t)
        spans = np.ptp(qa[used], axis=0) if used.size else np.zeros(n)
        still = [f'{model.joint_names[j]} (range {spans[j]:.2f} rad)' for j in range(1, n)
                 if spans[j] < min_range]
        motion = ('; joints that barely move: ' + ', '.join(still)) if still else ''
        msg = (f'condition number {cond:.3g} over {postures} postures; weakly excited: '
               f'{", ".join(weak)}{motion}')
        raise InvalidValue('gravity bag', msg,
                           f'below {MAX_CONDITION:g}: slow motion of joints 2 to {n} through '
                           f'at least ±{min_range:g} rad each, over many postures')
    resid = target - design @ coef
    joint_rms = np.full(n, math.nan)
    for j in range(n):
        sel = rows_j == j
        if np.any(sel):
            joint_rms[j] = float(np.sqrt(np.mean(resid[sel] ** 2)))
    reg = Regression(
        names=names, value=coef, std_error=np.sqrt(np.maximum(np.diag(cov), 0.0)),
        unit='kg·m', condition_number=cond, r2=_r2(target, resid),
        rms=float(np.sqrt(np.mean(resid ** 2))), residual_unit='N·m', samples=int(rows_t.size))
    total = int(np.count_nonzero(live)) * length
    excluded = 1.0 - rows_t.size / total if total else 0.0
    return GravityFit(basis=b, regression=reg, joint_rms=joint_rms, postures=postures,
                      excluded=excluded)
