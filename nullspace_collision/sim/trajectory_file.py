# SPDX-License-Identifier: BSD-3-Clause
"""Trajectory files for the simulator, checked against an arm and made a motion segment.

A file of :mod:`nullspace_collision.trajectory_file` becomes a
:class:`~.motion.TimedTrajectory` segment.

Beyond the format, the file must name the arm's joints in order, stay within their position
limits, start at rest, and close (its last row leads back to row 0: one period).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..arrays import FloatArray
from ..core.model import RobotModel
from ..exceptions import ConfigError
from ..trajectory_file import FORMAT, REQUIRED_KEYS, header, load_trajectory
from .motion import TimedTrajectory

__all__ = ['FORMAT', 'REQUIRED_KEYS', 'header', 'read_trajectory']

#: ``|dq|`` and ``|ddq|`` in row 0 at most this [rad/s, rad/s²]: at rest.
REST_TOLERANCE = 1e-8
#: The step from the last row back to row 0 may miss the Taylor prediction by at most this
#: many times the worst step between two rows of the file (plus 1e-9): closed.
CLOSURE_FACTOR = 10.0


def _fail(path: Path, where: str, value: object, expected: str) -> ConfigError:
    return ConfigError(f'{path}: {where}: {value!r} is invalid, expected {expected}')


def _check_motion(path: Path, model: RobotModel, q: FloatArray, dq: FloatArray,
                  ddq: FloatArray, h: float, first: int) -> None:
    """Check the joint limits, the rest at row 0 and that the last row closes onto row 0."""
    names = model.joint_names
    over = (q < model.lower - 1e-12) | (q > model.upper + 1e-12)
    if np.any(over):
        k, j = np.argwhere(over)[0]
        raise _fail(path, f'row {k} (line {first + 2 + k}), column q.{names[j]}', float(q[k, j]),
                     f'a position within [{model.lower[j]:.4f}, {model.upper[j]:.4f}] rad '
                     f'(joint limits)')
    for kind, values in (('dq', dq[0]), ('ddq', ddq[0])):
        j = int(np.argmax(np.abs(values)))
        if abs(values[j]) > REST_TOLERANCE:
            raise _fail(path, f'row 0 (line {first + 2}), column {kind}.{names[j]}',
                         float(values[j]), '0: the trajectory starts and ends at rest')
    nxt = np.roll(np.arange(q.shape[0]), -1)
    miss_q = np.abs(q[nxt] - (q + h * dq + 0.5 * h * h * ddq))
    miss_dq = np.abs(dq[nxt] - (dq + 0.5 * h * (ddq + ddq[nxt])))
    for kind, miss in (('q', miss_q), ('dq', miss_dq)):
        inner = float(miss[:-1].max(initial=0.0))
        j = int(np.argmax(miss[-1]))
        if miss[-1, j] > CLOSURE_FACTOR * inner + 1e-9:
            last = q.shape[0] - 1
            raise _fail(path, f'row {last} (line {first + 2 + last}), column {kind}.{names[j]}',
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
        ConfigError: the file is missing or breaks the format or the arm's limits (names the
            file, the row and the column, or the comment key).
    """
    file = Path(path)
    trajectory = load_trajectory(file, model.joint_names)
    q, dq, ddq = trajectory.q, trajectory.dq, trajectory.ddq
    _check_motion(file, model, q, dq, ddq, 1.0 / trajectory.rate_hz, trajectory.header_line)
    for array in (q, dq, ddq):
        array.setflags(write=False)
    return TimedTrajectory(command=command, rate_hz=trajectory.rate_hz, q=q.copy(),
                           dq=dq.copy(), ddq=ddq.copy(), source=str(file))
