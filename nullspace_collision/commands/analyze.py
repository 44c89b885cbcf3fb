# SPDX-License-Identifier: BSD-3-Clause
"""``nullspace-collision analyze``: the detector's batch engine over a bag, and what it found.

::

    nullspace-collision analyze BAG... [--params FILE] [--config DETECTOR_YAML] [--threshold X]
                                [--topic T] [--plot OUT.png] [--json] [--progress]
                                [--jobs N | --scheduler ADDRESS] [--table OUT.csv|OUT.json]

Reads the JointState topic and, when present, the mock's ground truth
(``/mock_xarm/ground_truth/collision``, ``.../collision_wrench``, ``.../manipulation_wrench``,
``/mock_xarm/command_number``), runs the detector's own pipeline over every sample (the batch
engine: :func:`nullspace_collision.analysis.run_engine`, the same numbers as the live node,
debounce and latch included) and prints: duration, rate, joints; the largest ``||tau_n||`` in
the collision-free stretches; the detection events (start, end, peak, the joint torque
pattern at the peak); with ground truth, each collision's detection delay (ms and samples)
and the force at detection, the missed collisions and the false alarms (events with no
collision, e.g. during manipulation); and the threshold the paper's rule (1.2 x the largest
collision-free ``||tau_n||``) suggests on this bag.

The detector configuration follows the demo's rules for the mock
(:func:`~nullspace_collision.detector_setup.detector_setup`): ``--config FILE`` as it is;
without it, the shipped ``config/xarm6_mock_detector.yaml`` (the mock's identified
compensation and its calibrated threshold). ``--params FILE`` switches to that
identified-parameters file's compensation instead. The threshold is ``--threshold`` when
given; else the file's own when the compensation is the file's; else the paper's rule on a
simulated collision-free run of ``paper_u_cycle`` (seed 1000, ground-truth collisions left
out), as ``nullspace-collision demo`` does. The output says which.

``--plot`` draws the paper's Fig. 7 (``||tau_n||`` with the threshold, command numbers on a
second axis, ground-truth collision and manipulation intervals shaded, detections marked)
over Fig. 8 (``|tau_ext|`` per joint). ``--json`` prints the same summary as one JSON object.
A progress line goes to stderr when it is a terminal, or with ``--progress``.

Several bags (paths, directories of bags, globs; a bag directory is one bag,
:func:`~nullspace_collision.fleet.expand_bags`) are analysed each on its own, by
:func:`~nullspace_collision.bag_analysis.analysis_row` in ``--jobs`` worker processes (default:
every CPU) or on the Dask cluster of ``--scheduler``, and reported as one table
(:mod:`nullspace_collision.fleet_table`): a row per bag, printed, written with ``--table``;
``--plot`` then draws each bag's collision-free maximum over its start time. A bag that fails
is reported in its row and the others go on; the exit code is then 1.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
from pathlib import Path
import sys
from typing import Any, TextIO

import numpy as np

from .. import report
from ..analysis import Analysis, Recording
from ..bag_analysis import analysis_row, analyze_bag
from ..config import build_pipeline
from ..core.detector import PAPER_SAFETY_FACTOR, BatchResult
from ..core.runs import true_runs
from ..detector_setup import DetectorSetup, detector_setup
from ..fleet import check_jobs, expand_bags, map_bags, names_one_bag
from ..fleet_table import ANALYZE_COLUMNS, check_table, format_table, table_rows, write_outputs
from ..progress import Progress
from . import options

__all__ = [
    'add_arguments',
    'analyze_bag',
    'command',
    'format_many',
    'format_summary',
    'plot_analysis',
    'run',
    'run_many',
    'summarize',
    'summarize_many',
]

#: Plots draw at most this many points per line (a max envelope keeps every peak).
PLOT_POINTS = 20_000


# -- the analysis ------------------------------------------------------------------------------
def summarize(bag: str | Path, recording: Recording, found: Analysis,
              setup: DetectorSetup) -> dict[str, Any]:
    """Return the analysis as plain JSON-ready values (what ``--json`` prints).

    ``bag`` and then :func:`nullspace_collision.report.summarize`'s values.
    """
    return {'bag': str(bag), **report.summarize(recording, found, setup)}


def format_summary(summary: dict[str, Any]) -> str:
    """Return the human-readable report of :func:`summarize`'s dictionary."""
    return '\n'.join([f"analyze {summary['bag']}", *report.format_findings(summary)])


# -- the figure --------------------------------------------------------------------------------
def _envelope(t: np.ndarray, values: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Return at most ``points`` samples keeping each bin's maximum (peaks stay visible)."""
    if t.size <= points:
        return t, values
    size = math.ceil(t.size / points)
    count = t.size // size
    head = values[:count * size].reshape(count, size, *values.shape[1:])
    return t[:count * size:size], head.max(axis=1)


def _shade(ax: Any, t: np.ndarray, mask: np.ndarray | None, color: str, label: str) -> None:
    """Shade the runs of ``mask``, each at least 0.2 % of the plot wide (visible on long bags)."""
    if mask is None:
        return
    least = 0.002 * float(t[-1] - t[0])
    first = True
    for a, b in true_runs(mask):
        end = max(t[b] if b < t.size else t[-1], t[a] + least)
        ax.axvspan(t[a], end, color=color, alpha=0.22, lw=0, label=label if first else None)
        first = False


def _draw_commands(cx: Any, t: np.ndarray, command: np.ndarray) -> None:
    """Draw the command numbers as steps on the second axis ``cx``, in its upper half."""
    tc, cmd = t, command
    if t.size > PLOT_POINTS:
        step = math.ceil(t.size / PLOT_POINTS)
        tc, cmd = t[::step], command[::step]
    cx.step(tc, cmd, where='post', color='tab:green', lw=1.0, alpha=0.8)
    numbers = np.unique(command)
    if numbers.size <= 12:
        cx.set_yticks(numbers)
    # Commands in the upper half, clear of the threshold line near the bottom.
    low, high = float(numbers.min()), float(numbers.max())
    cx.set_ylim(low - 0.5 - 1.2 * max(high - low, 1.0), high + 0.6)
    cx.set_ylabel('command No.', color='tab:green')
    cx.tick_params(axis='y', colors='tab:green')


def _title(recording: Recording, found: Analysis) -> str:
    """Return the default figure title: the bag's name and the findings."""
    parts = [f'{len(found.events)} event(s)']
    if found.ground_truth:
        detected = sum(c.detected for c in found.collisions)
        parts += [f'{detected}/{len(found.collisions)} collisions detected',
                  f'{len(found.false_alarms)} false alarm(s)']
    return f'analyze {Path(recording.path).name}: ' + ', '.join(parts)


def _draw_task_force(fx: Any, t: np.ndarray, result: BatchResult,
                     truth: np.ndarray | None) -> None:
    """Draw the tool force estimate per task direction (and the true manipulation force)."""
    force = np.asarray(result.task_force)
    if force.ndim == 2:
        tf, values = _envelope(t, np.abs(force), PLOT_POINTS)
        for k in range(values.shape[1]):
            fx.plot(tf, values[:, k], lw=1.0,
                    label=rf'$|\hat x_{k + 1}|$ (tool force estimate, direction {k + 1})')
    if truth is not None:
        tt, magnitude = _envelope(t, np.asarray(truth)[:, None], PLOT_POINTS)
        fx.plot(tt, magnitude[:, 0], color='tab:blue', lw=1.0, ls=':',
                label='|manipulation force| (ground truth)')
    fx.set_ylabel('tool force [N]')
    fx.set_xlabel('time [s]')
    fx.legend(loc='lower center', bbox_to_anchor=(0.5, 1.0), fontsize=9, ncol=4,
              frameon=False)


def plot_analysis(recording: Recording, result: BatchResult, found: Analysis,
                  setup: DetectorSetup, path: str | Path, title: str = '') -> Path:
    """Draw the paper's Fig. 7 (``||tau_n||``) over Fig. 8 (``|tau_ext|`` per joint) to a PNG.

    Below them the tool force estimate ``x_hat`` along each task direction (what the
    projection removes), beside the ground truth's manipulation force when the bag has it.

    Args:
        recording: the recording.
        result: the batch engine's result over it.
        found: the analysis.
        setup: the configuration (for the title).
        path: the image to write (its folder is created).
        title: the figure title (default: the bag's name and the findings).

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    t = recording.t
    truth = recording.truth
    fig, (ax, bx, fx) = plt.subplots(3, 1, figsize=(12, 10.5), sharex=True,
                                     gridspec_kw={'height_ratios': [1.15, 1.0, 0.8]})
    for axis in (ax, bx, fx):
        _shade(axis, t, truth.collision, 'tab:red', 'collision (ground truth)')
        _shade(axis, t, truth.manipulation, 'tab:blue', 'manipulation (ground truth)')
    tn, norm = _envelope(t, np.asarray(result.norm), PLOT_POINTS)
    ax.plot(tn, norm, color='k', lw=1.0, label=r'$\|\tau_n\|$')
    tt, limit = _envelope(t, np.asarray(result.threshold), PLOT_POINTS)
    ax.plot(tt, limit, color='tab:red', lw=1.4, ls='--',
            label=f'threshold {setup.config.threshold:.2f} N·m')
    top = max(float(np.max(result.norm)), float(setup.config.threshold)) * 1.08
    first = True
    least = max(0.002 * float(t[-1] - t[0]), 1.0 / max(found.rate_hz, 1.0))
    for e in found.events:
        ax.axvspan(e.start_s, max(e.end_s, e.start_s + least), ymin=0.94, ymax=1.0,
                   color='tab:orange', lw=0, label='detected' if first else None)
        first = False
    ax.set_ylim(0.0, top)
    ax.set_ylabel(r'$\|\tau_n\|$ [N·m]')
    if truth.command is not None:
        _draw_commands(ax.twinx(), t, truth.command)
    ax.legend(loc='lower center', bbox_to_anchor=(0.5, 1.0), fontsize=9, ncol=5,
              frameon=False)
    tj, torque = _envelope(t, np.abs(np.asarray(result.tau_ext)), PLOT_POINTS)
    for j, name in enumerate(recording.joint_names):
        bx.plot(tj, torque[:, j], lw=1.0, ls='-' if j < 3 else '--', label=name)
    bx.set_ylabel(r'$|\tau_{ext}|$ per joint [N·m]')
    bx.legend(loc='lower center', bbox_to_anchor=(0.5, 1.0), fontsize=9, ncol=8,
              frameon=False)
    _draw_task_force(fx, t, result, truth.manipulation_force)
    for axis in (ax, bx, fx):
        axis.grid(True, lw=0.4, alpha=0.6)
        axis.set_xlim(float(t[0]), float(t[-1]))
    fig.suptitle(title or _title(recording, found))
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


# -- the command -------------------------------------------------------------------------------
def run(bag: str, *, config: str | None = None, params: str | None = None,
        threshold: float | None = None, topic: str | None = None, plot: str | None = None,
        as_json: bool = False, progress: bool | None = None,
        out: TextIO | None = None, dynamics: dict[str, Any] | None = None) -> int:
    """Analyse ``bag`` and print the summary (text or JSON); return 0.

    Args:
        bag: the rosbag2 bag.
        config: a detector parameters file (default: the shipped ones, see the module).
        params: identified parameters whose compensation to use.
        threshold: the threshold [N·m] (default: the file's, else calibrated).
        topic: the JointState topic.
        plot: a PNG to draw, or None.
        as_json: print JSON instead of text.
        progress: show progress on stderr; None: when stderr is a terminal.
        out: the stream to print to (default stdout).
        dynamics: ``dynamics`` and ``observer_gain`` to use instead of the file's.

    Raises:
        BagFormatError, ConfigError, InvalidValue: bad input (one line via the CLI).
    """
    stream = sys.stdout if out is None else out
    show = sys.stderr.isatty() if progress is None else progress
    setup = detector_setup(config, identified=params, threshold=threshold, changes=dynamics)
    recording, result, found = analyze_bag(bag, setup, topic=topic, progress=show)
    summary = summarize(bag, recording, found, setup)
    if plot is not None:
        summary['plot'] = str(plot_analysis(recording, result, found, setup, plot))
    if as_json:
        stream.write(json.dumps(summary, indent=2, ensure_ascii=False) + '\n')
    else:
        stream.write(format_summary(summary) + '\n')
    return 0


# -- over many bags ----------------------------------------------------------------------------
def summarize_many(rows: list[dict[str, Any]], setup: DetectorSetup) -> dict[str, Any]:
    """Return what the bags' rows add up to, and the paper's rule over all of them.

    The rule's maximum over every bag's collision-free samples is the largest of the bags'
    ``free_max``: the threshold of calibrating on all of them together.
    """
    good = [r for r in rows if r['error'] is None]
    judged = [r for r in good if r['collisions'] is not None]
    with_free = [r for r in good if r['free_max'] is not None]
    top = max(with_free, key=lambda r: r['free_max'], default=None)

    def total(key: str, among: list[dict[str, Any]]) -> int | None:
        return sum(r[key] for r in among) if among else None

    return {
        'detector': {'source': setup.source, 'threshold': setup.config.threshold,
                     'threshold_from': setup.threshold_note},
        'bags': len(rows), 'failed': [r['bag'] for r in rows if r['error'] is not None],
        'samples': total('samples', good), 'duration_s': sum(r['duration_s'] for r in good),
        'events': total('events', good), 'bags_with_ground_truth': len(judged),
        **{key: total(key, judged) for key in ('collisions', 'missed', 'false_alarms')},
        'suggested_threshold': None if top is None else {
            'rule': f'{PAPER_SAFETY_FACTOR:g} x max over the collision-free samples of all bags',
            'threshold': PAPER_SAFETY_FACTOR * top['free_max'], 'free_max': top['free_max'],
            'bag': top['bag']},
    }


def format_many(rows: list[dict[str, Any]], summary: dict[str, Any]) -> str:
    """Return the text report over many bags: the table, the totals, the rule over all."""
    det, sug, failed = summary['detector'], summary['suggested_threshold'], summary['failed']
    lines = [f"analyze {summary['bags']} bags: threshold {det['threshold']:.3f} N·m "
             f"({det['threshold_from']}); detector from {det['source']}",
             *format_table(rows, ANALYZE_COLUMNS),
             f"all bags    {summary['samples'] or 0} samples over {summary['duration_s']:.1f} s; "
             f"{summary['events'] or 0} events"]
    if summary['bags_with_ground_truth']:
        lines[-1] += (f"; {summary['collisions']} collisions, {summary['missed']} missed, "
                      f"{summary['false_alarms']} false alarms (ground truth in "
                      f"{summary['bags_with_ground_truth']} of {summary['bags']} bags)")
    if sug is not None:
        lines.append(f"suggested   threshold {sug['threshold']:.3f} N·m = "
                     f"{PAPER_SAFETY_FACTOR:g} x max {sug['free_max']:.3f} N·m ({sug['bag']}) "
                     f"over the collision-free samples of all bags")
    if failed:
        lines.append(f"failed      {len(failed)} of {summary['bags']} bags (see their rows)")
    lines += [f'{key:11s} {summary[key]}' for key in ('table', 'plot') if key in summary]
    return '\n'.join(lines)


def run_many(bags: list[str], *, config: str | None = None, params: str | None = None,
             threshold: float | None = None, topic: str | None = None,
             plot: str | None = None, table: str | None = None, as_json: bool = False,
             progress: bool | None = None, jobs: int | None = None,
             scheduler: str | None = None, out: TextIO | None = None,
             dynamics: dict[str, Any] | None = None) -> int:
    """Analyse each of ``bags`` on its own, print the table; return 1 if any failed, else 0.

    Args:
        bags: the bags.
        config: a detector parameters file (as :func:`run`; the same for every bag).
        params: identified parameters whose compensation to use.
        threshold: the threshold [N·m] (default: the file's, else calibrated).
        topic: the JointState topic.
        plot: a PNG of each bag's collision-free maximum over its start time, or None.
        table: a ``.csv`` or ``.json`` file to write the table to, or None.
        as_json: print JSON (``rows`` and the totals) instead of text.
        progress: show progress on stderr; None: when stderr is a terminal.
        jobs: worker processes (None: every CPU; 1: in this process).
        scheduler: a Dask scheduler's address to run the bags on instead.
        out: the stream to print to (default stdout).
        dynamics: ``dynamics`` and ``observer_gain`` to use instead of the file's.

    Raises:
        ConfigError, InvalidValue: a configuration, ``jobs`` or scheduler that does not work.
    """
    stream = sys.stdout if out is None else out
    show = sys.stderr.isatty() if progress is None else progress
    check_jobs(jobs)
    if table is not None:
        check_table(table)
    setup = detector_setup(config, identified=params, threshold=threshold, changes=dynamics)
    build_pipeline(setup.config)  # a configuration that cannot work fails once, here
    task = functools.partial(analysis_row, setup=setup, topic=topic)
    outcomes = map_bags(task, bags, jobs=jobs, scheduler=scheduler, progress=Progress(show),
                        samples=lambda row: int(row['samples']))
    rows = table_rows(outcomes, ANALYZE_COLUMNS)
    summary = summarize_many(rows, setup)
    lines = {'detector threshold': setup.config.threshold}
    if summary['suggested_threshold'] is not None:
        lines[f'{PAPER_SAFETY_FACTOR:g} x max over all bags'] = \
            summary['suggested_threshold']['threshold']
    summary.update(write_outputs(
        rows, ANALYZE_COLUMNS, table=table, plot=plot, thresholds=lines,
        title=f'analyze {len(rows)} bags: collision-free max of the statistic per bag'))
    if as_json:
        stream.write(json.dumps({'rows': rows, **summary}, indent=2, ensure_ascii=False) + '\n')
    else:
        stream.write(format_many(rows, summary) + '\n')
    return 1 if summary['failed'] else 0


def command(args: argparse.Namespace) -> int:
    """Run ``analyze`` from parsed arguments (one bag as :func:`run`, several :func:`run_many`)."""
    bags = expand_bags(args.bags)
    common = {'config': args.config, 'params': args.params, 'threshold': args.threshold,
              'topic': args.topic, 'plot': args.plot, 'as_json': bool(args.json),
              'progress': True if args.progress else None,
              'dynamics': options.dynamics_options(args)}
    if names_one_bag(args.bags, bags) and args.table is None and args.scheduler is None:
        check_jobs(args.jobs)
        return run(bags[0], **common)
    return run_many(bags, table=args.table, jobs=args.jobs, scheduler=args.scheduler, **common)


#: One line for ``nullspace-collision --help``.
HELP = 'run the detector over bags: events, delays, false alarms, plot'

#: The text above the options in ``nullspace-collision analyze --help``.
DESCRIPTION = """\
Runs the detector pipeline (the batch engine, the same numbers as the live node) over a rosbag2
recording and reports the detection events and, with the mock's ground truth in the bag, each
collision's detection delay, the missed collisions and the false alarms, and the threshold the
paper's rule suggests. Over several bags (paths, directories of bags, globs), each bag is
analysed on its own and the result is one table, a row per bag; the exit code is 1 when a bag
failed (its row says why).
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``analyze`` options to its parser."""
    parser.add_argument('bags', metavar='BAG', nargs='+',
                        help='rosbag2 bag (directory or .mcap), a directory of bags, or a glob')
    options.add_params_option(parser)
    parser.add_argument('--config', metavar='DETECTOR_YAML',
                        help='detector parameters file (default: the shipped '
                             'config/xarm6_detector.yaml, else the mock\'s: '
                             'xarm6_nominal.yaml with identified/xarm6_mock.yaml)')
    parser.add_argument('--threshold', type=float, metavar='X',
                        help='collision threshold [N·m] (default: the file\'s, else the '
                             'paper\'s rule on a simulated collision-free run)')
    options.add_topic_option(parser)
    parser.add_argument('--plot', metavar='OUT.png',
                        help='draw ||tau_n|| (paper Fig. 7) and |tau_ext| (Fig. 8) to a PNG; '
                             'over several bags, each bag\'s collision-free max over its start '
                             'time with the thresholds')
    options.add_dynamics_options(parser)
    options.add_fleet_options(parser)
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    parser.add_argument('--progress', action='store_true',
                        help='show progress on stderr even when it is not a terminal')
