# SPDX-License-Identifier: BSD-3-Clause
"""Timed joint trajectory files (``nullspace_collision-trajectory-v1``): read and check.

The format, shared by whatever writes an excitation and by the simulator's ``trajectory``
motion:

- a UTF-8 CSV file; leading comment lines start with ``# `` and carry ``key: value`` pairs,
  of which ``format: nullspace_collision-trajectory-v1``, ``joints: <name> ...``
  (space-separated, the model's joint order), ``rate_hz: <float>`` and ``period: <float
  seconds>`` are required (any other key is free);
- one header row ``t,q.<j1>,...,q.<jn>,dq.<j1>,...,dq.<jn>,ddq.<j1>,...,ddq.<jn>``;
- one row per sample at ``t = k / rate_hz``, k = 0 .. N-1, ``N = round(period * rate_hz)``,
  in s, rad, rad/s and rad/s²;
- one period: the trajectory is periodic (a row at ``t = period`` would be row 0) and starts,
  hence ends, at rest (``dq = ddq = 0`` in row 0).

:func:`read_trajectory` checks all of it against the arm and names the file, the row and
the column of the first problem.
"""

from __future__ import annotations

from collections.abc import Sequence
import csv
import math
from pathlib import Path

import numpy as np

from ..arrays import FloatArray
from ..core.model import RobotModel
from ..exceptions import ConfigError
from .motion import TimedTrajectory

__all__ = ['FORMAT', 'REQUIRED_KEYS', 'header', 'read_trajectory']

#: The value of the ``format`` key.
FORMAT = 'nullspace_collision-trajectory-v1'
#: The comment keys every file has.
REQUIRED_KEYS = ('format', 'joints', 'rate_hz', 'period')
#: Largest rate accepted [Hz].
MAX_RATE = 10000.0
#: ``|dq|`` and ``|ddq|`` in row 0 at most this [rad/s, rad/s²]: at rest.
REST_TOLERANCE = 1e-8
#: The step from the last row back to row 0 may miss the Taylor prediction by at most this
#: many times the worst step between two rows of the file (plus 1e-9): closed.
CLOSURE_FACTOR = 10.0


def header(joints: Sequence[str]) -> list[str]:
    """Return the header row's columns for ``joints``."""
    return ['t', *(f'{kind}.{j}' for kind in ('q', 'dq', 'ddq') for j in joints)]


class _File:
    """Error messages that name the file, the row and the column."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, where: str, value: object, expected: str) -> ConfigError:
        return ConfigError(f'{self.path}: {where}: {value!r} is invalid, expected {expected}')


def _comments(f: _File, lines: list[str]) -> tuple[dict[str, str], int]:
    """Return the comment keys and the index of the first line after them."""
    keys: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].startswith('#'):
        text = lines[i]
        if not text.startswith('# ') or ':' not in text:
            raise f.fail(f'line {i + 1}', text, "a comment '# key: value'")
        key, _, value = text[2:].partition(':')
        keys[key.strip()] = value.strip()
        i += 1
    for key in REQUIRED_KEYS:
        if key not in keys:
            raise f.fail(f'comment key {key}', None, f'a "# {key}: ..." line before the header')
    if keys['format'] != FORMAT:
        raise f.fail('comment key format', keys['format'], FORMAT)
    return keys, i


def _number(f: _File, key: str, text: str, high: float) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0.0 < value <= high):
        raise f.fail(f'comment key {key}', text, f'a number in (0, {high:g}]')
    return value


def _rows(f: _File, lines: list[str], first: int, columns: list[str],
          rate: float, count: int) -> FloatArray:
    """Return the samples as an (N, 1 + 3n) array, checking every cell and the time."""
    reader = csv.reader(lines[first + 1:])
    rows: list[list[float]] = []
    for k, cells in enumerate(reader):
        where = f'row {k} (line {first + 2 + k})'
        if len(cells) != len(columns):
            raise f.fail(where, len(cells), f'{len(columns)} columns ({columns[0]}, ...)')
        values = []
        for column, cell in zip(columns, cells, strict=True):
            try:
                value = float(cell)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise f.fail(f'{where}, column {column}', cell, 'a finite number')
            values.append(value)
        t = values[0]
        if rows and t <= rows[-1][0]:
            raise f.fail(f'{where}, column t', t, f'a time after {rows[-1][0]!r} s (monotone)')
        if abs(t - k / rate) > 1e-9 * max(1.0, abs(t)):
            raise f.fail(f'{where}, column t', t, f'k / rate_hz = {k / rate!r} s')
        rows.append(values)
    if len(rows) != count:
        raise f.fail('rows', len(rows), f'round(period * rate_hz) = {count} sample rows')
    return np.array(rows, dtype=float)


def _check_motion(f: _File, model: RobotModel, q: FloatArray, dq: FloatArray,
                  ddq: FloatArray, h: float, first: int) -> None:
    """Check the joint limits, the rest at row 0 and that the last row closes onto row 0."""
    names = model.joint_names
    over = (q < model.lower - 1e-12) | (q > model.upper + 1e-12)
    if np.any(over):
        k, j = np.argwhere(over)[0]
        raise f.fail(f'row {k} (line {first + 2 + k}), column q.{names[j]}', float(q[k, j]),
                     f'a position within [{model.lower[j]:.4f}, {model.upper[j]:.4f}] rad '
                     f'(joint limits)')
    for kind, values in (('dq', dq[0]), ('ddq', ddq[0])):
        j = int(np.argmax(np.abs(values)))
        if abs(values[j]) > REST_TOLERANCE:
            raise f.fail(f'row 0 (line {first + 2}), column {kind}.{names[j]}',
                         float(values[j]), '0: the trajectory starts and ends at rest')
    nxt = np.roll(np.arange(q.shape[0]), -1)
    miss_q = np.abs(q[nxt] - (q + h * dq + 0.5 * h * h * ddq))
    miss_dq = np.abs(dq[nxt] - (dq + 0.5 * h * (ddq + ddq[nxt])))
    for kind, miss in (('q', miss_q), ('dq', miss_dq)):
        inner = float(miss[:-1].max(initial=0.0))
        j = int(np.argmax(miss[-1]))
        if miss[-1, j] > CLOSURE_FACTOR * inner + 1e-9:
            last = q.shape[0] - 1
            raise f.fail(f'row {last} (line {first + 2 + last}), column {kind}.{names[j]}',
                         float((q if kind == 'q' else dq)[last, j]),
                         f'a last row that leads back to row 0 (one period, closed: it misses '
                         f'by {miss[-1, j]:.3g}, rows within the file by at most {inner:.3g})')


def read_trajectory(path: str | Path, model: RobotModel, command: int = 1) -> TimedTrajectory:
    """Read and check a trajectory file for ``model``.

    Args:
        path: the CSV file.
        model: the arm (joint names, order and limits).
        command: the command number of the segment.

    Returns:
        The trajectory as a :class:`~.motion.TimedTrajectory` segment.

    Raises:
        ConfigError: the file is missing or breaks the format (names the file, the row and
            the column, or the comment key).
    """
    file = Path(path)
    f = _File(file)
    if not file.is_file():
        raise ConfigError(f'{file}: no such trajectory file')
    try:
        lines = file.read_text(encoding='utf-8').splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f'{file}: not a readable UTF-8 file ({err})') from err
    keys, first = _comments(f, lines)
    joints = keys['joints'].split()
    if tuple(joints) != model.joint_names:
        raise f.fail('comment key joints', keys['joints'],
                     f'the model\'s joints in order: {" ".join(model.joint_names)}')
    rate = _number(f, 'rate_hz', keys['rate_hz'], MAX_RATE)
    period = _number(f, 'period', keys['period'], 1e5)
    count = round(period * rate)
    if count < 2 or abs(period * rate - count) > 1e-6:
        raise f.fail('comment key period', keys['period'],
                     f'a whole number (>= 2) of samples at {rate:g} Hz')
    columns = header(joints)
    got = next(csv.reader(lines[first:first + 1]), [])
    if got != columns:
        bad = next((i for i, (a, b) in enumerate(zip(got, columns, strict=False))
                    if a != b),
                   min(len(got), len(columns)))
        shown = got[bad] if bad < len(got) else None
        raise f.fail(f'header (line {first + 1}), column {bad + 1}', shown,
                     repr(columns[bad]) if bad < len(columns) else 'no more columns')
    data = _rows(f, lines, first, columns, rate, count)
    n = model.n
    q, dq, ddq = data[:, 1:1 + n], data[:, 1 + n:1 + 2 * n], data[:, 1 + 2 * n:]
    _check_motion(f, model, q, dq, ddq, 1.0 / rate, first)
    for array in (q, dq, ddq):
        array.setflags(write=False)
    return TimedTrajectory(command=command, rate_hz=rate, q=q.copy(), dq=dq.copy(),
                           ddq=ddq.copy(), source=str(file))
