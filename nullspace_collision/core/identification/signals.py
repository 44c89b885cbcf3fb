# SPDX-License-Identifier: BSD-3-Clause
"""Recorded signals for the identification: checks, derivatives, where joints move."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ...arrays import BoolArray, FloatArray
from ...exceptions import DimensionMismatch, InvalidValue
from ..model import RobotModel

__all__ = [
    'active_motion',
    'check_recording',
    'check_series',
    'check_times',
    'dynamic_torque',
    'reversal_mask',
    'smoothed_derivative',
]



def check_series(name: str, value: ArrayLike, n: int, length: int | None = None) -> FloatArray:
    """Return a recorded series as a finite (T, n) float array.

    Raises:
        DimensionMismatch: not (T, n), or not ``length`` rows when given.
        InvalidValue: a non-finite value.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != n or (length is not None and arr.shape[0] != length):
        rows = 'T' if length is None else str(length)
        raise DimensionMismatch(name, f'({rows}, {n})', arr.shape)
    if not np.all(np.isfinite(arr)):
        raise InvalidValue(name, 'a non-finite value', 'finite numbers')
    return arr


def check_times(t: ArrayLike, length: int) -> FloatArray:
    """Return sample times as a strictly increasing (T,) float array [s].

    Raises:
        DimensionMismatch: not ``length`` times.
        InvalidValue: times that do not increase.
    """
    arr = np.asarray(t, dtype=float).reshape(-1)
    if arr.shape != (length,):
        raise DimensionMismatch('t', f'({length},)', arr.shape)
    if length > 1 and not np.all(np.diff(arr) > 0.0):
        raise InvalidValue('t', 'non-increasing time stamps', 'strictly increasing times [s]')
    return arr


def check_recording(n: int, t: ArrayLike, q: ArrayLike, dq: ArrayLike,
                    current: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Return a recording's times (T,) [s], positions, velocities and currents (T, n), checked.

    Raises:
        DimensionMismatch: shapes do not agree.
        InvalidValue: a non-finite value, or times that do not increase.
    """
    qa = check_series('q', q, n)
    length = qa.shape[0]
    va = check_series('dq', dq, n, length)
    ia = check_series('current', current, n, length)
    return check_times(t, length), qa, va, ia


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
    times = check_times(t, arr.shape[0])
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
    times = check_times(t, v.shape[0])
    fast = v >= min_speed
    out = np.zeros_like(fast)
    if not fast.any():
        return out
    for j in range(v.shape[1]):
        if not fast[:, j].any():
            continue
        before, after, inside = _gaps(times, fast[:, j])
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
    times = check_times(t, v.shape[0])
    slow = v < speed
    out = ~slow
    for j in range(v.shape[1]):
        if not slow[:, j].any():
            continue
        before, after, _ = _gaps(times, slow[:, j])
        out[:, j] &= np.minimum(before, after) > margin
    return out


def _gaps(times: FloatArray, marked: BoolArray) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Return, per sample, the time to the nearest marked sample before and at-or-after it.

    Args:
        times: sample times [s], (T,), increasing.
        marked: (T,) bool with at least one True.

    Returns:
        ``before`` and ``after`` [s], (T,) (where there is no marked sample on a side, the
        distance to the nearest one on the other side), and ``inside``: marked samples lie
        on both sides.
    """
    idx = np.flatnonzero(marked)
    marked_t = times[idx]
    pos = np.searchsorted(marked_t, times)
    before = np.abs(times - marked_t[np.clip(pos - 1, 0, idx.size - 1)])
    after = np.abs(marked_t[np.clip(pos, 0, idx.size - 1)] - times)
    return before, after, (pos > 0) & (pos < idx.size)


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
