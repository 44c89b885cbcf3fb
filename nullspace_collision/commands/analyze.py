# SPDX-License-Identifier: BSD-3-Clause
"""``nullspace-collision analyze``: the detector's batch engine over a bag, and what it found.

::

    nullspace-collision analyze BAG [--params FILE] [--config DETECTOR_YAML] [--threshold X]
                                [--topic T] [--plot OUT.png] [--json] [--progress]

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
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import time
from typing import Any, TextIO

import numpy as np

from ..analysis import Analysis, Recording, analyze, read_recording, run_engine
from ..config import (
    build_model,
    build_pipeline,
)
from ..core.detector import PAPER_SAFETY_FACTOR, BatchResult
from ..core.runs import true_runs
from ..detector_setup import DetectorSetup, detector_setup

__all__ = [
    'analyze_bag',
    'command',
    'format_summary',
    'plot_analysis',
    'register',
    'run',
    'summarize',
]

#: Plots draw at most this many points per line (a max envelope keeps every peak).
PLOT_POINTS = 20_000
#: Rows of the event and collision tables in the text report (``--json`` has them all).
TEXT_ROWS = 25


# -- progress ----------------------------------------------------------------------------------
class _Progress:
    """One self-updating line on stderr (only when enabled)."""

    def __init__(self, enabled: bool, stream: TextIO | None = None) -> None:
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        self._start = time.monotonic()
        self._open = False

    def _write(self, text: str) -> None:
        if self.enabled:
            self.stream.write(f'\r\x1b[2K{text}')
            self.stream.flush()
            self._open = True

    def topic(self, name: str, count: int) -> None:
        self._write(f'reading {name} ({count} messages) ... '
                    f'{time.monotonic() - self._start:.1f} s')

    def samples(self, done: int, total: int) -> None:
        width = 30
        filled = int(width * done / max(total, 1))
        self._write(f'processing [{"#" * filled}{"." * (width - filled)}] '
                    f'{100 * done / max(total, 1):3.0f}% ({done}/{total} samples) '
                    f'{time.monotonic() - self._start:.1f} s')

    def close(self) -> None:
        if self.enabled and self._open:
            self.stream.write('\r\x1b[2K')
            self.stream.flush()
        self._open = False


# -- the analysis ------------------------------------------------------------------------------
def analyze_bag(bag: str | Path, setup: DetectorSetup, *, topic: str | None = None,
                progress: bool = False) -> tuple[Recording, BatchResult, Analysis]:
    """Read ``bag``, run the batch engine with ``setup`` and return what it found.

    Raises:
        BagFormatError: the bag cannot be read or has no usable joint states.
        ConfigError: the configuration does not fit the bag's joints.
    """
    bar = _Progress(progress)
    try:
        cfg = setup.config
        model = build_model(cfg)
        recording = read_recording(bag, model, cfg.joint_names, topic=topic,
                                   on_topic=bar.topic)
        pipeline = build_pipeline(cfg, model)
        result = run_engine(pipeline, recording, on_progress=bar.samples)
    finally:
        bar.close()
    found = analyze(recording, result, debounce_samples=cfg.debounce_samples,
                    factor=PAPER_SAFETY_FACTOR)
    return recording, result, found


def _r(value: float | None, digits: int = 4) -> float | None:
    return None if value is None else round(float(value), digits)


def summarize(bag: str | Path, recording: Recording, found: Analysis,
              setup: DetectorSetup) -> dict[str, Any]:
    """Return the analysis as plain JSON-ready values (what ``--json`` prints)."""
    cfg = setup.config
    names = list(found.joint_names)
    events = []
    for k, e in enumerate(found.events):
        events.append({
            'index': k + 1, 'start_s': _r(e.start_s), 'end_s': _r(e.end_s),
            'samples': e.samples, 'peak_s': _r(e.peak_s), 'peak_norm_nm': _r(e.peak_norm),
            'threshold_nm': _r(e.threshold), 'command': e.command,
            'ground_truth': (None if e.collision is None else
                             'collision' if e.collision else
                             'manipulation' if e.manipulation else 'none'),
            'tau_n_nm': dict(zip(names, (_r(v, 3) for v in e.tau_n), strict=True)),
            'tau_ext_nm': dict(zip(names, (_r(v, 3) for v in e.tau_ext), strict=True)),
        })
    collisions = [{
        'index': k + 1, 'start_s': _r(c.start_s), 'end_s': _r(c.end_s),
        'samples': c.stop - c.start, 'command': c.command, 'peak_force_n': _r(c.peak_force, 2),
        'peak_norm_nm': _r(c.peak_norm), 'detected': c.detected, 'delay_ms': _r(c.delay_ms, 3),
        'delay_samples': c.delay_samples, 'force_at_detection_n': _r(c.force_at_detection, 2),
        'event': None if c.event is None else c.event + 1,
    } for k, c in enumerate(found.collisions)]
    suggested = None
    cal = found.suggested
    if cal is not None:
        suggested = {'rule': f'{cal.factor:g} x max ||tau_n|| over the collision-free samples',
                     'threshold_nm': _r(cal.paper_threshold), 'max_norm_nm': _r(cal.max_norm),
                     'quantile_threshold_nm': _r(cal.quantile_threshold),
                     'quantile': cal.quantile, 'samples': cal.samples,
                     'max_gain': _r(cal.max_gain, 3)}
    false_alarms = [found.events[i] for i in found.false_alarms]
    gravity: str = cfg.gravity_compensation
    if gravity == 'identified':
        gravity += f' ({Path(cfg.gravity_parameters).name})'
    return {
        'bag': str(bag),
        'topic': recording.topic,
        'samples': found.samples,
        'duration_s': _r(found.duration_s, 3),
        'rate_hz': _r(found.rate_hz, 3),
        'joints': names,
        'velocity': found.velocity_source,
        'ground_truth_topics': dict(recording.truth.topics),
        'detector': {
            'source': setup.source, 'threshold_nm': _r(cfg.threshold),
            'threshold_from': setup.threshold_note, 'debounce_samples': cfg.debounce_samples,
            'latch': cfg.latch, 'gain_limit': cfg.gain_limit, 'gravity': gravity,
            'effort_unit': cfg.effort_unit,
            'task_directions': [list(row) for row in np.reshape(cfg.task_directions,
                                                                (-1, 6)).tolist()],
            'task_frame': cfg.task_frame,
        },
        'max_norm_nm': _r(found.max_norm), 'max_norm_s': _r(found.max_norm_s),
        'collision_free': {'basis': found.free_basis, 'samples': found.free_samples,
                           'max_norm_nm': _r(found.free_max_norm),
                           'max_norm_s': _r(found.free_max_s),
                           'command': found.free_max_command},
        'degraded_samples': found.degraded_samples,
        'events': events,
        'ground_truth': found.ground_truth,
        'collisions': collisions if found.ground_truth else None,
        'detected': sum(c.detected for c in found.collisions) if found.ground_truth else None,
        'delay_ms': _delay_stats(found),
        'missed': len(found.missed) if found.ground_truth else None,
        'false_alarms': ({'count': len(false_alarms),
                          'during_manipulation': sum(bool(e.manipulation)
                                                     for e in false_alarms),
                          'events': [i + 1 for i in found.false_alarms]}
                         if found.ground_truth else None),
        'suggested_threshold': suggested,
    }


def _delay_stats(found: Analysis) -> dict[str, Any] | None:
    """Return min, median and max of the detection delays [ms], or None if none detected."""
    delays = [c.delay_ms for c in found.collisions if c.delay_ms is not None]
    if not delays:
        return None
    return {'detected': len(delays), 'min': _r(min(delays), 3),
            'median': _r(float(np.median(delays)), 3), 'max': _r(max(delays), 3)}


def _fmt(value: float | None, spec: str = '.2f', none: str = '-') -> str:
    return none if value is None else format(value, spec)


def format_summary(summary: dict[str, Any]) -> str:
    """Return the human-readable report of :func:`summarize`'s dictionary."""
    det = summary['detector']
    joints = summary['joints']
    free = summary['collision_free']
    directions = ', '.join('[' + ' '.join(f'{v:g}' for v in row) + ']'
                           for row in det['task_directions']) or 'full task space'
    lines = [
        f"analyze {summary['bag']}",
        f"recording   {summary['samples']} joint states on {summary['topic']}, "
        f"{summary['duration_s']:.2f} s at {summary['rate_hz']:g} Hz; joints "
        f"{', '.join(joints)}; velocity from the {summary['velocity']}".replace(
            'from the estimated', 'estimated from positions'),
        f"detector    threshold {det['threshold_nm']:.3f} N·m ({det['threshold_from']}); "
        f"debounce {det['debounce_samples']}, latch {'on' if det['latch'] else 'off'}; gravity "
        f"{det['gravity']}; task directions {directions} ({det['task_frame']} frame)",
        f"            from {det['source']}",
        f"||tau_n||   max {summary['max_norm_nm']:.3f} N·m at {summary['max_norm_s']:.2f} s; "
        f"collision-free ({free['basis']}, {free['samples']} samples): max "
        f"{_fmt(free['max_norm_nm'], '.3f')} N·m at {_fmt(free['max_norm_s'])} s"
        + (f" (command No.{free['command']})" if free['command'] is not None else ''),
    ]
    if summary['degraded_samples']:
        lines.append(f"            {summary['degraded_samples']} samples near a singularity "
                     f"(threshold raised by the conditioning guard)")
    events = summary['events']
    lines.append(f'events      {len(events)} detection event(s)')
    if events:
        short = [f'{n[:1]}{n[-1]}' if n.startswith('joint') else n[:6] for n in joints]
        lines.append('     #  start [s]    end [s]  samples  peak [N·m]  at [s]   cmd  truth'
                     '         tau_n at peak [N·m]: ' + ' '.join(f'{s:>6s}' for s in short))
        for e in events[:TEXT_ROWS]:
            cmd = '-' if e['command'] is None else str(e['command'])
            lines.append(
                f"  {e['index']:4d}  {e['start_s']:9.2f}  {e['end_s']:9.2f}  {e['samples']:7d}"
                f"  {e['peak_norm_nm']:10.3f}  {e['peak_s']:6.2f}  {cmd:>4s}  "
                f"{(e['ground_truth'] or '-'):12s}  {'':21s}"
                + ' '.join(f'{v:+6.2f}' for v in e['tau_n_nm'].values()))
        if len(events) > TEXT_ROWS:
            lines.append(f'  ... and {len(events) - TEXT_ROWS} more (every event is in --json)')
    if summary['ground_truth']:
        collisions = summary['collisions']
        lines.append(f"collisions  {len(collisions)} in the ground truth: "
                     f"{summary['detected']} detected, {summary['missed']} missed")
        if collisions:
            lines.append('     #  start [s]    end [s]  peak force [N]  peak ||tau_n|| [N·m]  '
                         'delay [ms]  [samples]  force at detection [N]')
            for c in collisions[:TEXT_ROWS]:
                delay = ('missed' if not c['detected'] else f"{c['delay_ms']:.1f}")
                samples = '-' if c['delay_samples'] is None else str(c['delay_samples'])
                lines.append(
                    f"  {c['index']:4d}  {c['start_s']:9.2f}  {c['end_s']:9.2f}  "
                    f"{_fmt(c['peak_force_n'], '14.1f', '             -')}  "
                    f"{c['peak_norm_nm']:20.3f}  {delay:>10s}  {samples:>9s}  "
                    f"{_fmt(c['force_at_detection_n'], '22.1f', '                     -')}")
            if len(collisions) > TEXT_ROWS:
                lines.append(f'  ... and {len(collisions) - TEXT_ROWS} more (every collision is '
                             f'in --json)')
        stats = summary['delay_ms']
        if stats is not None:
            lines.append(f"            delay over the {stats['detected']} detected: min "
                         f"{stats['min']:.1f} ms, median {stats['median']:.1f} ms, max "
                         f"{stats['max']:.1f} ms")
        fa = summary['false_alarms']
        listed = ', '.join(map(str, fa['events'][:TEXT_ROWS]))
        if len(fa['events']) > TEXT_ROWS:
            listed += ', ...'
        lines.append(f"false alarms {fa['count']} ({fa['during_manipulation']} during "
                     f"manipulation)" + (f': events {listed}' if fa['events'] else ''))
    else:
        lines.append('collisions  no ground truth in the bag: delays, misses and false alarms '
                     'cannot be judged')
    sug = summary['suggested_threshold']
    if sug is not None:
        lines.append(f"suggested   threshold {sug['threshold_nm']:.3f} N·m = "
                     f"{PAPER_SAFETY_FACTOR:g} x max ||tau_n|| {sug['max_norm_nm']:.3f} N·m "
                     f"over {sug['samples']} collision-free samples (quantile rule: "
                     f"{sug['quantile_threshold_nm']:.3f} N·m)")
    if 'plot' in summary:
        lines.append(f"plot        {summary['plot']}")
    return '\n'.join(lines)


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


def plot_analysis(recording: Recording, result: BatchResult, found: Analysis,
                  setup: DetectorSetup, path: str | Path, title: str = '') -> Path:
    """Draw the paper's Fig. 7 (``||tau_n||``) over Fig. 8 (``|tau_ext|`` per joint) to a PNG.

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
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(12, 8), sharex=True,
                                 gridspec_kw={'height_ratios': [1.15, 1.0]})
    for axis in (ax, bx):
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
        cx = ax.twinx()
        tc, cmd = t, truth.command
        if t.size > PLOT_POINTS:
            step = math.ceil(t.size / PLOT_POINTS)
            tc, cmd = t[::step], truth.command[::step]
        cx.step(tc, cmd, where='post', color='tab:green', lw=1.0, alpha=0.8)
        numbers = np.unique(truth.command)
        if numbers.size <= 12:
            cx.set_yticks(numbers)
        # Commands in the upper half, clear of the threshold line near the bottom.
        low, high = float(numbers.min()), float(numbers.max())
        cx.set_ylim(low - 0.5 - 1.2 * max(high - low, 1.0), high + 0.6)
        cx.set_ylabel('command No.', color='tab:green')
        cx.tick_params(axis='y', colors='tab:green')
    ax.legend(loc='lower center', bbox_to_anchor=(0.5, 1.0), fontsize=9, ncol=5,
              frameon=False)
    tj, torque = _envelope(t, np.abs(np.asarray(result.tau_ext)), PLOT_POINTS)
    for j, name in enumerate(recording.joint_names):
        bx.plot(tj, torque[:, j], lw=1.0, ls='-' if j < 3 else '--', label=name)
    bx.set_ylabel(r'$|\tau_{ext}|$ per joint [N·m]')
    bx.set_xlabel('time [s]')
    bx.legend(loc='lower center', bbox_to_anchor=(0.5, 1.0), fontsize=9, ncol=8,
              frameon=False)
    for axis in (ax, bx):
        axis.grid(True, lw=0.4, alpha=0.6)
        axis.set_xlim(float(t[0]), float(t[-1]))
    if not title:
        parts = [f'{len(found.events)} event(s)']
        if found.ground_truth:
            detected = sum(c.detected for c in found.collisions)
            parts += [f'{detected}/{len(found.collisions)} collisions detected',
                      f'{len(found.false_alarms)} false alarm(s)']
        title = f'analyze {Path(recording.path).name}: ' + ', '.join(parts)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


# -- the command -------------------------------------------------------------------------------
def run(bag: str, *, config: str | None = None, params: str | None = None,
        threshold: float | None = None, topic: str | None = None, plot: str | None = None,
        as_json: bool = False, progress: bool | None = None,
        out: TextIO | None = None) -> int:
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

    Raises:
        BagFormatError, ConfigError, InvalidValue: bad input (one line via the CLI).
    """
    stream = sys.stdout if out is None else out
    show = sys.stderr.isatty() if progress is None else progress
    setup = detector_setup(config, identified=params, threshold=threshold)
    recording, result, found = analyze_bag(bag, setup, topic=topic, progress=show)
    summary = summarize(bag, recording, found, setup)
    if plot is not None:
        summary['plot'] = str(plot_analysis(recording, result, found, setup, plot))
    if as_json:
        stream.write(json.dumps(summary, indent=2, ensure_ascii=False) + '\n')
    else:
        stream.write(format_summary(summary) + '\n')
    return 0


def command(args: argparse.Namespace) -> int:
    """Run ``analyze`` from parsed arguments."""
    return run(args.bag, config=args.config, params=args.params, threshold=args.threshold,
               topic=args.topic, plot=args.plot, as_json=bool(args.json),
               progress=True if args.progress else None)


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``analyze`` parser to the CLI's sub-parsers."""
    parser = subparsers.add_parser(
        'analyze', help='run the detector over a bag: events, delays, false alarms, plot',
        description=(
            'Runs the detector pipeline (the batch engine, the same numbers as the live '
            'node) over a rosbag2 recording and reports the detection events and, with the '
            "mock's ground truth in the bag, each collision's detection delay, the missed "
            'collisions and the false alarms, and the threshold the paper\'s rule suggests.'))
    parser.add_argument('bag', metavar='BAG', help='rosbag2 bag (directory or .mcap)')
    parser.add_argument('--params', metavar='FILE',
                        help='identified parameters (from identify): use their compensation')
    parser.add_argument('--config', metavar='DETECTOR_YAML',
                        help='detector parameters file (default: the shipped '
                             'config/xarm6_detector.yaml, else the mock\'s: '
                             'xarm6_nominal.yaml with identified/xarm6_mock.yaml)')
    parser.add_argument('--threshold', type=float, metavar='X',
                        help='collision threshold [N·m] (default: the file\'s, else the '
                             'paper\'s rule on a simulated collision-free run)')
    parser.add_argument('--topic', metavar='T', help='JointState topic (default: the only '
                                                     'one, or the xArm\'s joint_states)')
    parser.add_argument('--plot', metavar='OUT.png',
                        help='draw ||tau_n|| (paper Fig. 7) and |tau_ext| (Fig. 8) to a PNG')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    parser.add_argument('--progress', action='store_true',
                        help='show progress on stderr even when it is not a terminal')
    parser.set_defaults(func=command)
    return parser
