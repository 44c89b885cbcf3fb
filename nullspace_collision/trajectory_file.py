# SPDX-License-Identifier: BSD-3-Clause
"""Timed joint trajectory files (``nullspace_collision-trajectory-v1``): write, read, check.

The format, shared by ``nullspace-collision excitation`` (which writes it) and the simulator's
``trajectory`` motion (which plays it), and meant for a robot controller's joint waypoints:

- a UTF-8 CSV file; leading comment lines start with ``# `` and carry ``key: value`` pairs,
  of which ``format: nullspace_collision-trajectory-v1``, ``joints: <name> ...``
  (space-separated, the model's joint order), ``rate_hz: <float>`` and ``period: <float
  seconds>`` are required (any other key is free);
- one header row ``t,q.<j1>,...,q.<jn>,dq.<j1>,...,dq.<jn>,ddq.<j1>,...,ddq.<jn>``;
- one row per sample at ``t = k / rate_hz``, k = 0 .. N-1, ``N = round(period * rate_hz)``,
  in s, rad, rad/s and rad/s², numbers with 17 significant digits;
- one period: the trajectory is periodic (a row at ``t = period`` would be row 0) and starts,
  hence ends, at rest (``dq = ddq = 0`` in row 0).

:func:`load_trajectory` checks the format and names the file, the row and the column of the
first problem; what a file must satisfy for a given arm (its joints, limits, the rest and the
closure) :func:`nullspace_collision.sim.read_trajectory` checks.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import csv
from dataclasses import dataclass
import math
from pathlib import Path

import numpy as np

from .arrays import FloatArray
from .exceptions import ConfigError, InvalidValue

__all__ = ['FORMAT', 'MAX_RATE', 'REQUIRED_KEYS', 'Trajectory', 'header', 'load_trajectory',
           'write_trajectory']

#: The value of the ``format`` key.
FORMAT = 'nullspace_collision-trajectory-v1'
#: The comment keys every file has.
REQUIRED_KEYS = ('format', 'joints', 'rate_hz', 'period')
#: Largest rate accepted [Hz].
MAX_RATE = 10000.0


def header(joints: Sequence[str]) -> list[str]:
    """Return the header row's columns for ``joints``."""
    return ['t', *(f'{kind}.{j}' for kind in ('q', 'dq', 'ddq') for j in joints)]


@dataclass(frozen=True)
class Trajectory:
    """One period of a sampled trajectory (the contents of a trajectory file).

    Attributes:
        joint_names: the joints, in the order of the columns.
        rate_hz: sample rate [Hz]; sample k is at ``t = k / rate_hz``.
        period: the period [s] (a whole number of samples).
        t: times [s], (N,).
        q, dq, ddq: positions [rad], velocities [rad/s], accelerations [rad/s^2], (N, n).
        comments: the file's ``# key: value`` comments other than the required keys.
        header_line: the index of the header line in the file (0-based; 0 when written
            here), for messages that name a row's line.
    """

    joint_names: tuple[str, ...]
    rate_hz: float
    period: float
    t: FloatArray
    q: FloatArray
    dq: FloatArray
    ddq: FloatArray
    comments: Mapping[str, str]
    header_line: int = 0


def write_trajectory(path: str | Path, trajectory: Trajectory,
                     comments: Mapping[str, object] | None = None) -> Path:
    """Write ``trajectory`` as a ``nullspace_collision-trajectory-v1`` CSV file.

    Args:
        path: the file (its folder is created).
        trajectory: one period of samples.
        comments: extra ``# key: value`` lines after the required ones (one line each).

    Returns:
        The written path.

    Raises:
        InvalidValue: a comment key or value spans lines or repeats a required key.
    """
    lines = [f'# format: {FORMAT}',
             f'# joints: {" ".join(trajectory.joint_names)}',
             f'# rate_hz: {float(trajectory.rate_hz)!r}',
             f'# period: {float(trajectory.period)!r}']
    for key, value in {**trajectory.comments, **(comments or {})}.items():
        text = str(value)
        if key in REQUIRED_KEYS or not key or ':' in key or any(ch in key + text for ch in '\r\n'):
            raise InvalidValue('comments', repr(key), 'a free one-line key: value pair')
        lines.append(f'# {key}: {text}')
    lines.append(','.join(header(trajectory.joint_names)))
    data = np.column_stack([trajectory.t, trajectory.q, trajectory.dq, trajectory.ddq])
    lines += [','.join(repr(float(v)) for v in row) for row in data]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return out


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
        raise f.fail('rows', len(rows), f'round(period * rate_hz) = {count} samples')
    return np.array(rows, dtype=float)


def load_trajectory(path: str | Path, joints: Sequence[str] | None = None) -> Trajectory:
    """Read a trajectory file, checking the format (not an arm's limits).

    Args:
        path: the CSV file.
        joints: the joint names the file must list, in order (None: any).

    Raises:
        ConfigError: the file is missing, unreadable or breaks the format (names the file,
            the row and the column, or the comment key).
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
    names = keys['joints'].split()
    if not names:
        raise f.fail('comment key joints', keys['joints'], 'joint names')
    if joints is not None and tuple(names) != tuple(joints):
        raise f.fail('comment key joints', keys['joints'],
                     f'the model\'s joints in order: {" ".join(joints)}')
    rate = _number(f, 'rate_hz', keys['rate_hz'], MAX_RATE)
    period = _number(f, 'period', keys['period'], 1e5)
    count = round(period * rate)
    if count < 2 or abs(period * rate - count) > 1e-6:
        raise f.fail('comment key period', keys['period'],
                     f'a whole number (>= 2) of samples at {rate:g} Hz')
    columns = header(names)
    got = next(csv.reader(lines[first:first + 1]), [])
    if got != columns:
        bad = next((i for i, (a, b) in enumerate(zip(got, columns, strict=False))
                    if a != b),
                   min(len(got), len(columns)))
        shown = got[bad] if bad < len(got) else None
        raise f.fail(f'header (line {first + 1}), column {bad + 1}', shown,
                     repr(columns[bad]) if bad < len(columns) else 'no more columns')
    data = _rows(f, lines, first, columns, rate, count)
    n = len(names)
    q, dq, ddq = (np.ascontiguousarray(data[:, 1 + k * n:1 + (k + 1) * n]) for k in range(3))
    comments = {k: v for k, v in keys.items() if k not in REQUIRED_KEYS}
    return Trajectory(tuple(names), rate, period, data[:, 0].copy(), q, dq, ddq, comments,
                      first)
