# SPDX-License-Identifier: BSD-3-Clause
"""``nullspace-collision excitation``: an identification trajectory for a real arm.

::

    nullspace-collision excitation -o config/excitation/xarm6_100hz.csv --rate 100

Optimises a finite Fourier series per joint that starts and ends at rest at the start
posture and keeps inside the joint limits, the speed and acceleration limits (times
``--speed-factor``) and the workspace box, for the lowest condition number of the dynamic
identification regressor (:mod:`nullspace_collision.excitation`). Writes one period as a
``nullspace_collision-trajectory-v1`` CSV file and, beside it, a plot of ``q``, ``dq`` and
``ddq`` per joint against the limits (``--plot`` elsewhere, ``--no-plot`` none).

The defaults are for the xArm 6 (``config/xarm6.urdf``, tip ``link_eef``, a tool-down start
posture and a box in front of the arm); with ``--urdf`` give ``--start`` too (and ``--box``:
without it only ``--min-height`` bounds the workspace).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import math
from pathlib import Path
import shlex
import sys
import time
from typing import Any, TextIO

import numpy as np

from .. import __version__
from ..exceptions import ConfigError, DimensionMismatch, InvalidValue, UnknownName
from ..excitation import (
    DEFAULT_FRICTION_ALPHA,
    DEFAULT_MAX_ACCELERATION,
    DEFAULT_POSITION_MARGIN,
    DEFAULT_SPEED_FACTOR,
    Excitation,
    ExcitationSettings,
    design_excitation,
    write_trajectory,
)

__all__ = [
    'DEFAULT_BOX',
    'DEFAULT_START',
    'add_arguments',
    'command',
    'plot_excitation',
    'run',
]

#: The xArm 6 start posture: the arm along +y, the tool pointing down [rad].
DEFAULT_START = (1.5708, -0.3, -0.7, 0.0, 1.0, 1.5708)

#: The xArm 6 workspace box for the TCP and the wrist, in front of the arm (+y), in the base
#: frame [m]: ``xmin, xmax, ymin, ymax, zmin, zmax``.
DEFAULT_BOX = (-0.5, 0.5, 0.05, 0.75, 0.1, 0.8)

#: Smallest height above the base plane of the TCP, the wrist and the joint origins [m].
DEFAULT_MIN_HEIGHT = 0.1

#: Option of each settings field, for messages.
_OPTIONS = {
    'start': '--start', 'box': '--box', 'period': '--period', 'harmonics': '--harmonics',
    'rate': '--rate', 'max_acceleration': '--max-acceleration',
    'speed_factor': '--speed-factor', 'position_margin': '--position-margin',
    'min_height': '--min-height', 'seed': '--seed', 'max_iterations': '--iterations',
    'slow_down': '--slow-down', 'friction_alpha': '--friction-alpha',
    'wrist_frame': '--wrist-frame',
}


def _numbers(text: str) -> tuple[float, ...]:
    """Parse ``a,b,c`` as finite numbers (an argparse type: errors name the value)."""
    try:
        values = tuple(float(v) for v in text.split(','))
    except ValueError:
        values = ()
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f'{text!r} is invalid, expected comma-separated '
                                         f'finite numbers')
    return values


def _height(text: str) -> float | None:
    """Parse a height [m] or ``none`` (an argparse type)."""
    if text.strip().lower() == 'none':
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r} is invalid, expected a height [m] or none')
    return value


def _number(value: float) -> str:
    """Return ``value`` short (``%g``) if that reads back exactly, else as ``repr``."""
    short = f'{value:g}'
    return short if float(short) == value else repr(float(value))


def _as_option(err: InvalidValue | DimensionMismatch) -> Exception:
    """Return ``err`` with the settings field replaced by the command-line option."""
    option = _OPTIONS.get(err.field)
    if option is None:
        return err
    if isinstance(err, DimensionMismatch):
        return DimensionMismatch(option, err.expected, err.got)
    return InvalidValue(option, err.value, err.expected)


# -- the plot --------------------------------------------------------------------------------
def _view(lo: float, hi: float, data: np.ndarray) -> tuple[float, float]:
    """Return y limits showing ``data`` and the limits ``lo``, ``hi`` that are near it."""
    span = max(float(np.ptp(data)), 1e-3)
    low = max(lo, float(data.min()) - 0.6 * span) if math.isfinite(lo) else data.min()
    high = min(hi, float(data.max()) + 0.6 * span) if math.isfinite(hi) else data.max()
    pad = 0.08 * (high - low)
    return float(low) - pad, float(high) + pad


def plot_excitation(excitation: Excitation, lower: np.ndarray, upper: np.ndarray,
                    path: str | Path, title: str = '') -> Path:
    """Draw ``q``, ``dq`` and ``ddq`` of each joint against the allowed limits to a PNG.

    Args:
        excitation: the designed trajectory (its margins give the allowed limits).
        lower: the allowed lower position limits [rad], (n,).
        upper: the allowed upper position limits [rad], (n,).
        path: the image file (its folder is created).
        title: the figure title.

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    traj, margins = excitation.trajectory, excitation.margins
    velocity = margins.velocity + margins.peak_velocity
    acceleration = margins.acceleration + margins.peak_acceleration
    n = len(traj.joint_names)
    fig, axes = plt.subplots(n, 3, figsize=(12, 1.7 * n + 1.0), sharex=True, squeeze=False)
    t = np.append(traj.t, traj.period)
    columns = ((traj.q, lower, upper, 'q [rad]'), (traj.dq, -velocity, velocity, 'dq [rad/s]'),
               (traj.ddq, -acceleration, acceleration, 'ddq [rad/s²]'))
    for j, name in enumerate(traj.joint_names):
        for c, (values, lo, hi, unit) in enumerate(columns):
            ax = axes[j, c]
            data = np.append(values[:, j], values[0, j])  # the period closes the loop
            ax.plot(t, data, lw=1.2, color=f'C{j % 10}')
            for bound in (lo[j], hi[j]):
                ax.axhline(bound, color='r', lw=0.9, ls='--')
            ax.set_ylim(*_view(float(lo[j]), float(hi[j]), data))
            ax.grid(True, lw=0.4, alpha=0.6)
            ax.margins(x=0.0)
            if j == 0:
                ax.set_title(unit, fontsize=10)
            if c == 0:
                ax.set_ylabel(name)
    for ax in axes[-1]:
        ax.set_xlabel('time [s]')
    fig.suptitle(title or 'excitation trajectory (dashed: allowed limits)')
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


# -- the command -----------------------------------------------------------------------------
class _Progress:
    """One self-updating line on stderr while the optimiser runs (only when enabled)."""

    def __init__(self, enabled: bool, total: int) -> None:
        self.enabled, self.total = enabled, max(int(total), 1)
        self._start = time.monotonic()

    def update(self, iteration: int, condition: float) -> None:
        if self.enabled:
            filled = int(30 * iteration / self.total)
            sys.stderr.write(f'\r\x1b[2Koptimising [{"#" * filled}{"." * (30 - filled)}] '
                             f'{iteration}/{self.total} iterations, condition number '
                             f'{condition:.4g}, {time.monotonic() - self._start:.1f} s')
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write('\r\x1b[2K')
            sys.stderr.flush()


def _comments(excitation: Excitation, settings: ExcitationSettings, urdf: str, tip: str,
              tcp: Sequence[float], command_line: str) -> dict[str, str]:
    """Return the free ``# key: value`` comments of the trajectory file."""
    def numbers(values: Any) -> str:
        return ' '.join(f'{float(v):.6g}' for v in np.ravel(values))

    m = excitation.margins
    return {
        'command': command_line,
        'generator': f'nullspace_collision {__version__} excitation (finite Fourier series, '
                     f'SLSQP on the condition number)',
        'urdf': Path(urdf).name, 'tip_frame': tip,
        'tcp_offset': ' '.join(repr(float(v)) for v in tcp),
        'start': ' '.join(repr(float(v)) for v in settings.start),
        'harmonics': str(settings.harmonics), 'optimised_period': repr(settings.period),
        'slow_down': repr(settings.slow_down), 'seed': str(settings.seed),
        'speed_factor': repr(settings.speed_factor),
        'max_acceleration': numbers(settings.max_acceleration),
        'position_margin': repr(settings.position_margin),
        'box': 'none' if settings.box is None else numbers(settings.box),
        'min_height': 'none' if settings.min_height is None else repr(settings.min_height),
        'friction_alpha': repr(settings.friction_alpha),
        'regressor': 'computeJointTorqueRegressor + armature + sigmoid and viscous friction, '
                     f'{excitation.columns.size} independent columns, unit-norm scaled',
        'condition_number': f'{excitation.condition_number:.6g}',
        'naive_condition_number': f'{excitation.naive_condition_number:.6g}',
        'peak_velocity': numbers(m.peak_velocity),
        'allowed_velocity': numbers(m.peak_velocity + m.velocity),
        'peak_acceleration': numbers(m.peak_acceleration),
        'allowed_acceleration': numbers(m.peak_acceleration + m.acceleration),
        'least_position_margin': f'{float(m.position.min()):.6g}',
        'least_workspace_margin': f'{m.workspace:.6g}',
    }


def _command_line(args: argparse.Namespace, parser_defaults: dict[str, Any]) -> str:
    """Return the command that reproduces this run (options that differ from the defaults)."""
    words = ['nullspace-collision', 'excitation', '-o', str(args.output), '--rate',
             _number(args.rate)]
    for option, dest in (('--urdf', 'urdf'), ('--tip-frame', 'tip_frame'),
                         ('--tcp-offset', 'tcp_offset'),
                         ('--start', 'start'), ('--box', 'box'), ('--min-height', 'min_height'),
                         ('--wrist-frame', 'wrist_frame'), ('--period', 'period'),
                         ('--harmonics', 'harmonics'),
                         ('--max-acceleration', 'max_acceleration'),
                         ('--speed-factor', 'speed_factor'),
                         ('--position-margin', 'position_margin'),
                         ('--friction-alpha', 'friction_alpha'), ('--seed', 'seed'),
                         ('--iterations', 'iterations'), ('--slow-down', 'slow_down')):
        value = getattr(args, dest)
        if value == parser_defaults.get(dest):
            continue
        if value is None:  # --min-height none: the only None that is not a default
            words += [option, 'none']
            continue
        text = ','.join(_number(v) for v in value) if isinstance(value, tuple) else (
            _number(value) if isinstance(value, float) else str(value))
        # A value that starts with a minus sign is written --option=value (else argparse
        # reads it as an option).
        words += [f'{option}={text}'] if text.startswith('-') else [option, text]
    return shlex.join(words)


def _settings(args: argparse.Namespace, default_urdf: bool) -> ExcitationSettings:
    start = args.start if args.start is not None else (DEFAULT_START if default_urdf else None)
    if start is None:
        raise ConfigError('--start: required with --urdf (the start posture of that arm, '
                          'one value per joint [rad])')
    box = args.box if args.box is not None else (DEFAULT_BOX if default_urdf else None)
    accel = args.max_acceleration
    try:
        return ExcitationSettings(
            start=tuple(start), period=args.period, harmonics=args.harmonics,
            max_acceleration=accel[0] if len(accel) == 1 else tuple(accel),
            speed_factor=args.speed_factor, position_margin=args.position_margin, box=box,
            min_height=args.min_height,
            wrist_frame=args.wrist_frame, friction_alpha=args.friction_alpha, seed=args.seed,
            max_iterations=args.iterations, slow_down=args.slow_down)
    except (InvalidValue, DimensionMismatch) as err:
        raise _as_option(err) from err


def _summary(excitation: Excitation, path: Path, plot: Path | None, seconds: float) -> str:
    traj, m = excitation.trajectory, excitation.margins
    lines = [
        f'excitation: wrote {path} ({traj.t.size} samples at {traj.rate_hz:g} Hz, period '
        f'{traj.period:g} s, {len(traj.joint_names)} joints) in {seconds:.1f} s',
        f'  condition number {excitation.condition_number:.4g} (naive start '
        f'{excitation.naive_condition_number:.4g}), {excitation.columns.size} regressor '
        f'columns, {excitation.iterations} iterations',
        '  peak |dq| [rad/s]    ' + ' '.join(f'{v:5.2f}' for v in m.peak_velocity)
        + f'  (allowed {float((m.peak_velocity + m.velocity).min()):.2f})',
        '  peak |ddq| [rad/s²]  ' + ' '.join(f'{v:5.2f}' for v in m.peak_acceleration)
        + f'  (allowed {float((m.peak_acceleration + m.acceleration).min()):.2f})',
        f'  least margins: position {float(m.position.min()):.3f} rad, workspace '
        f'{m.workspace:.3f} m',
    ]
    if plot is not None:
        lines.append(f'  plot: {plot}')
    return '\n'.join(lines)


def run(args: argparse.Namespace, defaults: dict[str, Any], out: TextIO | None = None) -> int:
    """Design, write and plot the trajectory; print a summary; return 0."""
    from ..core.model import RobotModel
    from ..package_files import shipped_urdf

    stream = sys.stdout if out is None else out
    default_urdf = args.urdf is None
    urdf = str(shipped_urdf()) if default_urdf else args.urdf
    try:
        model = RobotModel.from_urdf(urdf, tip_frame=args.tip_frame,
                                     tcp_offset=args.tcp_offset)
    except UnknownName as err:
        raise ConfigError(f'--tip-frame: {err}') from err
    settings = _settings(args, default_urdf)
    began = time.monotonic()
    progress = _Progress(args.progress or sys.stderr.isatty(), settings.max_iterations)
    try:
        excitation = design_excitation(model, settings, rate_hz=args.rate,
                                       on_iteration=progress.update)
    except (InvalidValue, DimensionMismatch) as err:
        raise _as_option(err) from err
    except UnknownName as err:
        raise ConfigError(f'--wrist-frame: {err}') from err
    finally:
        progress.close()
    seconds = time.monotonic() - began
    comments = _comments(excitation, settings, urdf, args.tip_frame, args.tcp_offset,
                         _command_line(args, defaults))
    path = write_trajectory(args.output, excitation.trajectory, comments)
    plot = None
    if not args.no_plot:
        lower = model.lower + settings.position_margin
        upper = model.upper - settings.position_margin
        plot = plot_excitation(excitation, lower, upper,
                               args.plot or Path(args.output).with_suffix('.png'),
                               title=f'excitation {Path(urdf).name}: condition number '
                                     f'{excitation.condition_number:.4g} (dashed: limits)')
    if args.json:
        data: dict[str, Any] = dict(comments)
        data.update({'file': str(path), 'plot': None if plot is None else str(plot),
                     'samples': int(excitation.trajectory.t.size), 'seconds': seconds,
                     'condition_number': excitation.condition_number,
                     'naive_condition_number': excitation.naive_condition_number})
        stream.write(json.dumps(data, indent=2) + '\n')
    else:
        stream.write(_summary(excitation, path, plot, seconds) + '\n')
    return 0


def _defaults(parser: argparse.ArgumentParser) -> dict[str, Any]:
    return {action.dest: action.default for action in parser._actions}


def command(args: argparse.Namespace) -> int:
    """Run ``excitation`` from parsed arguments."""
    return run(args, args.defaults)


#: One line for ``nullspace-collision --help``.
HELP = 'an excitation trajectory for dynamic identification on a real arm'

#: The text above the options in ``nullspace-collision excitation --help``.
DESCRIPTION = """\
Optimises a periodic joint trajectory (a finite Fourier series per joint) that starts and ends
at rest at the start posture, for the lowest condition number of the dynamic identification
regressor, inside the joint, speed, acceleration and workspace limits; writes one period as a
trajectory CSV and a plot beside it. Defaults are for the xArm 6.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``excitation`` options to its parser."""
    add = parser.add_argument
    add('-o', '--output', required=True, metavar='FILE', help='trajectory file to write (CSV)')
    add('--urdf', metavar='URDF', help='robot description (default: the shipped xArm 6)')
    add('--tip-frame', default='link_eef', help='TCP frame (default: link_eef)')
    add('--tcp-offset', type=_numbers, default=(0.0, 0.0, 0.0), metavar='X,Y,Z',
        help='the TCP of your tool in --tip-frame [m]: the box and the least height apply '
             'to it (default 0,0,0: the flange)')
    add('--start', type=_numbers, metavar='Q1,..,QN',
        help=f'start and end posture [rad] (default for the xArm 6: '
             f'{",".join(f"{v:g}" for v in DEFAULT_START)}; required with --urdf)')
    add('--box', type=_numbers, metavar='XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX',
        help=f'box the TCP and the wrist stay in, base frame [m] (default for the xArm 6: '
             f'{",".join(f"{v:g}" for v in DEFAULT_BOX)}; none with --urdf; write '
             f'--box=-0.5,... when the first value is negative)')
    add('--min-height', type=_height, default=DEFAULT_MIN_HEIGHT, metavar='M',
        help=f'least height of the TCP, wrist and joint origins above the base plane [m], or '
             f'none (default {DEFAULT_MIN_HEIGHT:g})')
    add('--wrist-frame', help='the wrist frame (default: the second-to-last joint\'s)')
    add('--period', type=float, default=10.0, metavar='S',
        help='period of the optimised trajectory [s] (default 10)')
    add('--harmonics', type=int, default=5, metavar='L', help='harmonics (default 5)')
    add('--rate', type=float, default=100.0, metavar='HZ',
        help='sample rate of the file [Hz] (default 100; 250 for a 250 Hz servo loop)')
    add('--max-acceleration', type=_numbers, default=(DEFAULT_MAX_ACCELERATION,),
        metavar='A[,..]', help=f'joint acceleration limit before --speed-factor [rad/s²], one '
                               f'value or one per joint (default {DEFAULT_MAX_ACCELERATION:g})')
    add('--speed-factor', type=float, default=DEFAULT_SPEED_FACTOR, metavar='K',
        help=f'fraction of the URDF velocity limits and of --max-acceleration used (default '
             f'{DEFAULT_SPEED_FACTOR:g})')
    add('--position-margin', type=float, default=DEFAULT_POSITION_MARGIN, metavar='RAD',
        help=f'distance kept from the joint limits [rad] (default '
             f'{DEFAULT_POSITION_MARGIN:g})')
    add('--friction-alpha', type=float, default=DEFAULT_FRICTION_ALPHA, metavar='S_PER_RAD',
        help=f'friction sigmoid steepness in the regressor [s/rad] (default '
             f'{DEFAULT_FRICTION_ALPHA:g})')
    add('--seed', type=int, default=0, help='seed of the optimiser\'s start (default 0)')
    add('--iterations', type=int, default=60, metavar='N',
        help='optimiser iterations (default 60)')
    add('--slow-down', type=float, default=1.0, metavar='K',
        help='play the optimised path K times slower: period x K, speeds / K, accelerations '
             '/ K² (default 1; 2 or 3 for a first run on a real arm)')
    add('--plot', metavar='PNG', help='plot file (default: FILE with .png)')
    add('--no-plot', action='store_true', help='write no plot')
    add('--json', action='store_true', help='print the result as JSON')
    add('--progress', action='store_true',
        help='show the optimiser\'s progress on stderr (default: when it is a terminal)')
    parser.set_defaults(defaults=_defaults(parser))

