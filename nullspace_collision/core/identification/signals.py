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
    'centred_mean',
    'check_recording',
    'check_series',
    'check_times',
    'detect_period',
    'dynamic_torque',
    'motion_span',
    'period_average',
    'reversal_mask',
    'smoothed_derivative',
    'spectral_derivatives',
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


def detect_period(t: ArrayLike, q: ArrayLike, *, min_period: float = 0.5,
                  tolerance: float = 1e-3) -> float | None:
    r"""Return the period [s] of a periodic motion, or None when the motion is not periodic.

    The mismatch :math:`e(L) = \|q_{k+L} - q_k\|^2 / \|q - \bar q\|^2` (over the samples
    where both exist) is computed for every lag ``L`` from ``min_period`` to half the
    recording; the period is the first local minimum below ``tolerance``, refined between
    samples by a parabola through its neighbours.

    Args:
        t: times [s], (T,), about uniformly spaced.
        q: positions [rad], (T, n) (the moving part of a recording).
        min_period: shortest period considered [s].
        tolerance: largest mismatch of a periodic motion [-].
    """
    qa = np.asarray(q, dtype=float).reshape(np.shape(q)[0], -1)
    times = check_times(t, qa.shape[0])
    if times.size < 8:
        return None
    dt = float(np.median(np.diff(times)))
    spread = float(np.sum((qa - qa.mean(axis=0)) ** 2))
    first, last = max(int(round(min_period / dt)), 2), qa.shape[0] // 2
    if spread <= 0.0 or last <= first + 1:
        return None
    lags = np.arange(first - 1, last + 1)
    err = np.array([np.sum((qa[lag:] - qa[:-lag]) ** 2) / spread * qa.shape[0]
                    / (qa.shape[0] - lag) for lag in lags])
    for k in range(1, err.size - 1):
        if err[k] < tolerance and err[k] <= err[k - 1] and err[k] <= err[k + 1]:
            curve = err[k - 1] - 2.0 * err[k] + err[k + 1]
            shift = 0.5 * (err[k - 1] - err[k + 1]) / curve if curve > 0.0 else 0.0
            return float((lags[k] + shift) * dt)
    return None


def motion_span(q: ArrayLike, tolerance: float = 1e-3) -> tuple[int, int]:
    """Return the first and last sample of the motion: outside, the arm rests where it starts/ends.

    Args:
        q: positions [rad], (T, n).
        tolerance: a sample within this of the first (last) posture counts as resting [rad].

    Returns:
        ``(start, stop)``: the last resting sample before the motion and the first resting one
        after it (the whole recording if it never rests).
    """
    qa = np.asarray(q, dtype=float)
    away_start = np.flatnonzero(np.abs(qa - qa[0]).max(axis=1) > tolerance)
    away_end = np.flatnonzero(np.abs(qa - qa[-1]).max(axis=1) > tolerance)
    if away_start.size == 0 or away_end.size == 0:
        return 0, qa.shape[0] - 1
    return max(int(away_start[0]) - 1, 0), min(int(away_end[-1]) + 1, qa.shape[0] - 1)


def period_average(t: ArrayLike, series: tuple[ArrayLike, ...], period: float, start: float,
                   periods: int, samples: int) -> tuple[FloatArray, ...]:
    """Return each series averaged over ``periods`` whole periods from ``start``.

    Every series is interpolated (linearly) to ``samples`` points per period, so the period
    need not be a whole number of sample intervals.

    Args:
        t: times [s], (T,), increasing.
        series: signals (T, n) sampled at ``t``.
        period: the period [s].
        start: the time the first period starts [s].
        periods: number of periods averaged.
        samples: points per period.

    Returns:
        One (samples, n) array per series: the mean period, starting at ``start``.
    """
    times = np.asarray(t, dtype=float)
    grid = start + np.arange(periods * samples) * (period / samples)
    out = []
    for x in series:
        arr = np.asarray(x, dtype=float)
        cols = [np.interp(grid, times, arr[:, j]) for j in range(arr.shape[1])]
        out.append(np.stack(cols, axis=1).reshape(periods, samples, -1).mean(axis=0))
    return tuple(out)


def spectral_derivatives(x: ArrayLike, period: float,
                         bandwidth: float | None = None) -> tuple[FloatArray, FloatArray]:
    r"""Return the first and second time derivatives of one period of a periodic signal.

    Exact for a band-limited periodic signal: with :math:`X_k` its discrete Fourier
    coefficients, :math:`\dot x \leftrightarrow i\omega_k X_k` and
    :math:`\ddot x \leftrightarrow -\omega_k^2 X_k`, :math:`\omega_k = 2\pi k / P`.
    Harmonics above ``bandwidth`` (and the Nyquist bin) are dropped.

    Args:
        x: one period, (N, n), uniformly sampled (the sample after the last is the first).
        period: ``P`` [s].
        bandwidth: highest frequency kept [Hz], or None for all.

    Returns:
        ``(dx, ddx)``, each (N, n).
    """
    arr = np.asarray(x, dtype=float)
    size = arr.shape[0]
    spectrum = np.fft.rfft(arr, axis=0)
    omega = 2.0 * np.pi * np.arange(spectrum.shape[0]) / period
    keep = np.ones(omega.size, dtype=bool)
    if size % 2 == 0:
        keep[-1] = False
    if bandwidth is not None:
        keep &= omega <= 2.0 * np.pi * bandwidth
    spectrum = spectrum * keep[:, None]
    dx = np.fft.irfft(1j * omega[:, None] * spectrum, n=size, axis=0)
    ddx = np.fft.irfft(-(omega ** 2)[:, None] * spectrum, n=size, axis=0)
    return dx, ddx


def centred_mean(t: ArrayLike, x: ArrayLike, window: float) -> FloatArray:
    """Return a zero-phase moving average over ``window`` seconds (the ends as they are)."""
    arr = np.asarray(x, dtype=float)
    times = check_times(t, arr.shape[0])
    out = arr.copy()
    dt = float(np.median(np.diff(times))) if arr.shape[0] > 1 else 1.0
    half = int(round(window / dt / 2.0))
    if half >= 1 and arr.shape[0] > 2 * half:
        kernel = np.full(2 * half + 1, 1.0 / (2 * half + 1))
        flat = arr.reshape(arr.shape[0], -1)
        out_flat = out.reshape(arr.shape[0], -1)
        for col in range(flat.shape[1]):
            out_flat[half:-half, col] = np.convolve(flat[:, col], kernel, mode='valid')
    return out
