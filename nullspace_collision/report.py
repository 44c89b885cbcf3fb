# SPDX-License-Identifier: BSD-3-Clause
"""The findings of :func:`~nullspace_collision.analysis.analyze` as plain values and as text.

What ``nullspace-collision analyze`` prints for a bag and ``nullspace-collision demo`` for the
samples it received live: :func:`summarize` turns an
:class:`~nullspace_collision.analysis.Analysis` into JSON-ready values, :func:`format_findings`
into the lines of the text report. Each command adds its own header (the bag; the demo's run)
around them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import Analysis, Recording
from .core.detector import PAPER_SAFETY_FACTOR
from .core.task_force import channel_text
from .detector_setup import DetectorSetup

__all__ = ['TEXT_ROWS', 'format_findings', 'summarize']

#: Rows of the event and collision tables in the text report (``--json`` has them all).
TEXT_ROWS = 25


def _r(value: float | None, digits: int = 4) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return round(float(value), digits)


def summarize(recording: Recording, found: Analysis, setup: DetectorSetup) -> dict[str, Any]:
    """Return the analysis as plain JSON-ready values (times in seconds from the first sample).

    Args:
        recording: the samples analysed.
        found: :func:`~nullspace_collision.analysis.analyze`'s findings over them.
        setup: the detector configuration the decisions came from.

    Returns:
        ``topic``, ``samples``, ``duration_s``, ``rate_hz``, ``joints``, ``velocity``,
        ``ground_truth_topics``, ``detector``, ``max_norm_nm``, ``max_norm_s``,
        ``collision_free``, ``degraded_samples``, ``events``, ``ground_truth``,
        ``collisions``, ``detected``, ``delay_ms``, ``missed``, ``false_alarms``,
        ``manipulations`` and ``suggested_threshold``.
    """
    gt = found.ground_truth
    false_alarms = [found.events[i] for i in found.false_alarms]
    return {
        'topic': recording.topic,
        'samples': found.samples,
        'duration_s': _r(found.duration_s, 3),
        'rate_hz': _r(found.rate_hz, 3),
        'joints': list(found.joint_names),
        'velocity': found.velocity_source,
        'ground_truth_topics': dict(recording.truth.topics),
        'detector': _detector(setup),
        'max_norm_nm': _r(found.max_norm), 'max_norm_s': _r(found.max_norm_s),
        'collision_free': {'basis': found.free_basis, 'samples': found.free_samples,
                           'max_norm_nm': _r(found.free_max_norm),
                           'max_norm_s': _r(found.free_max_s),
                           'command': found.free_max_command},
        'degraded_samples': found.degraded_samples,
        'events': _events(found),
        'ground_truth': gt,
        'collisions': _collisions(found) if gt else None,
        'detected': sum(c.detected for c in found.collisions) if gt else None,
        'delay_ms': _delay_stats(found),
        'missed': len(found.missed) if gt else None,
        'false_alarms': ({'count': len(false_alarms),
                          'during_manipulation': sum(bool(e.manipulation)
                                                     for e in false_alarms),
                          'events': [i + 1 for i in found.false_alarms]}
                         if gt else None),
        'manipulations': [{
            'start_s': _r(m.start_s), 'end_s': _r(m.end_s), 'samples': m.stop - m.start,
            'command': m.command, 'peak_force_n': _r(m.peak_force, 2),
            'peak_norm_nm': _r(m.peak_norm), 'flagged_samples': m.flagged_samples,
        } for m in found.manipulations],
        'suggested_threshold': _suggested(found),
    }


def _detector(setup: DetectorSetup) -> dict[str, Any]:
    cfg = setup.config
    gravity: str = cfg.gravity_compensation
    if gravity == 'identified':
        gravity += f' ({Path(cfg.gravity_parameters).name})'
    return {
        'source': setup.source, 'threshold_nm': _r(cfg.threshold),
        'threshold_from': setup.threshold_note, 'debounce_samples': cfg.debounce_samples,
        'latch': cfg.latch, 'gain_limit': cfg.gain_limit, 'gravity': gravity,
        'effort_unit': cfg.effort_unit,
        'task_directions': [list(row) for row in np.reshape(cfg.task_directions,
                                                            (-1, 6)).tolist()],
        'task_frame': cfg.task_frame,
    }


def _events(found: Analysis) -> list[dict[str, Any]]:
    names = list(found.joint_names)
    return [{
        'index': k + 1, 'start_s': _r(e.start_s), 'end_s': _r(e.end_s),
        'samples': e.samples, 'peak_s': _r(e.peak_s), 'peak_norm_nm': _r(e.peak_norm),
        'threshold_nm': _r(e.threshold), 'command': e.command,
        'ground_truth': (None if e.collision is None else
                         'collision' if e.collision else
                         'manipulation' if e.manipulation else 'none'),
        'tau_n_nm': dict(zip(names, (_r(v, 3) for v in e.tau_n), strict=True)),
        'tau_ext_nm': dict(zip(names, (_r(v, 3) for v in e.tau_ext), strict=True)),
        'channels': channel_text(e.channels) or None,
        'contact': None if e.contact is None else {
            'link': e.contact.link, 'force_n': [_r(v, 2) for v in e.contact.force],
            'magnitude_n': _r(e.contact.magnitude, 2),
            'point_m': [_r(v, 4) for v in e.contact.point]},
    } for k, e in enumerate(found.events)]


def _collisions(found: Analysis) -> list[dict[str, Any]]:
    return [{
        'index': k + 1, 'start_s': _r(c.start_s), 'end_s': _r(c.end_s),
        'samples': c.stop - c.start, 'command': c.command, 'peak_force_n': _r(c.peak_force, 2),
        'peak_norm_nm': _r(c.peak_norm), 'detected': c.detected, 'delay_ms': _r(c.delay_ms, 3),
        'delay_samples': c.delay_samples, 'force_at_detection_n': _r(c.force_at_detection, 2),
        'event': None if c.event is None else c.event + 1,
    } for k, c in enumerate(found.collisions)]


def _suggested(found: Analysis) -> dict[str, Any] | None:
    cal = found.suggested
    if cal is None:
        return None
    return {'rule': f'{cal.factor:g} x max ||tau_n|| over the collision-free samples',
            'threshold_nm': _r(cal.paper_threshold), 'max_norm_nm': _r(cal.max_norm),
            'quantile_threshold_nm': _r(cal.quantile_threshold),
            'quantile': cal.quantile, 'samples': cal.samples,
            'max_gain': _r(cal.max_gain, 3)}


def _delay_stats(found: Analysis) -> dict[str, Any] | None:
    """Return min, median and max of the detection delays [ms], or None if none detected."""
    delays = [c.delay_ms for c in found.collisions if c.delay_ms is not None]
    if not delays:
        return None
    return {'detected': len(delays), 'min': _r(min(delays), 3),
            'median': _r(float(np.median(delays)), 3), 'max': _r(max(delays), 3)}


# -- text --------------------------------------------------------------------------------------
def _fmt(value: float | None, spec: str = '.2f', none: str = '-') -> str:
    return none if value is None else format(value, spec)


def format_findings(summary: dict[str, Any]) -> list[str]:
    """Return the lines of the text report of :func:`summarize`'s dictionary."""
    return [*_format_run(summary), *_format_events(summary), *_format_truth(summary),
            *_format_suggested(summary)]


def _format_run(summary: dict[str, Any]) -> list[str]:
    det, joints = summary['detector'], summary['joints']
    free = summary['collision_free']
    directions = ', '.join('[' + ' '.join(f'{v:g}' for v in row) + ']'
                           for row in det['task_directions']) or 'full task space'
    lines = [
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
    return lines


def _format_events(summary: dict[str, Any]) -> list[str]:
    events, joints = summary['events'], summary['joints']
    lines = [f'events      {len(events)} detection event(s)']
    if not events:
        return lines
    short = [f'{n[:1]}{n[-1]}' if n.startswith('joint') else n[:6] for n in joints]
    lines.append('     #  start [s]    end [s]  samples  peak [N·m]  at [s]   cmd  truth'
                 '         contact            tau_n at peak [N·m]: '
                 + ' '.join(f'{s:>6s}' for s in short))
    for e in events[:TEXT_ROWS]:
        cmd = '-' if e['command'] is None else str(e['command'])
        contact = e.get('contact')
        where = '-' if contact is None else f"{contact['link']} {contact['magnitude_n']:.0f} N"
        lines.append(
            f"  {e['index']:4d}  {e['start_s']:9.2f}  {e['end_s']:9.2f}  {e['samples']:7d}"
            f"  {e['peak_norm_nm']:10.3f}  {e['peak_s']:6.2f}  {cmd:>4s}  "
            f"{(e['ground_truth'] or '-'):12s}  {where:18s} {'':21s}"
            + ' '.join(f'{v:+6.2f}' for v in e['tau_n_nm'].values()))
    if len(events) > TEXT_ROWS:
        lines.append(f'  ... and {len(events) - TEXT_ROWS} more (every event is in --json)')
    return lines


def _format_truth(summary: dict[str, Any]) -> list[str]:
    if not summary['ground_truth']:
        return ['collisions  no ground truth in the bag: delays, misses and false alarms '
                'cannot be judged']
    collisions = summary['collisions']
    lines = [f"collisions  {len(collisions)} in the ground truth: "
             f"{summary['detected']} detected, {summary['missed']} missed"]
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
    return lines + _format_manipulations(summary) + _format_false_alarms(summary)


def _format_manipulations(summary: dict[str, Any]) -> list[str]:
    phases = summary['manipulations']
    if not phases:
        return []
    flagged = sum(m['flagged_samples'] for m in phases)
    lines = [f'manipulation {len(phases)} phase(s), {flagged} sample(s) flagged']
    for m in phases[:TEXT_ROWS]:
        cmd = '' if m['command'] is None else f"No.{m['command']} "
        lines.append(f"            {cmd}at {m['start_s']:.2f}-{m['end_s']:.2f} s, peak "
                     f"{m['peak_force_n']:.1f} N, max ||tau_n|| {m['peak_norm_nm']:.2f} N·m: "
                     f"{m['flagged_samples']} flagged")
    return lines


def _format_false_alarms(summary: dict[str, Any]) -> list[str]:
    fa = summary['false_alarms']
    listed = ', '.join(map(str, fa['events'][:TEXT_ROWS]))
    if len(fa['events']) > TEXT_ROWS:
        listed += ', ...'
    return [f"false alarms {fa['count']} ({fa['during_manipulation']} during "
            f"manipulation)" + (f': events {listed}' if fa['events'] else '')]


def _format_suggested(summary: dict[str, Any]) -> list[str]:
    sug = summary['suggested_threshold']
    lines = []
    if sug is not None:
        lines.append(f"suggested   threshold {sug['threshold_nm']:.3f} N·m = "
                     f"{PAPER_SAFETY_FACTOR:g} x max ||tau_n|| {sug['max_norm_nm']:.3f} N·m "
                     f"over {sug['samples']} collision-free samples (quantile rule: "
                     f"{sug['quantile_threshold_nm']:.3f} N·m)")
    if 'plot' in summary:
        lines.append(f"plot        {summary['plot']}")
    return lines
