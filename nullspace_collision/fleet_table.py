# SPDX-License-Identifier: BSD-3-Clause
"""The table of a run over many bags: one row per bag, printed, written, plotted.

A row is a plain mapping of :data:`ANALYZE_COLUMNS` or :data:`CALIBRATE_COLUMNS` to JSON-ready
values (None where a bag has no such figure, e.g. no ground truth to count false alarms
against; every figure None and ``error`` set for a bag that failed). Figures are kept at full
precision: the text table rounds them, the CSV and JSON files do not.

- ``bag``: the bag as the arguments named it; ``robot``: the namespace of its JointState
  topic (``/robot3/joint_states`` is ``robot3``; empty for ``/joint_states``); ``topic``;
- ``start``: its first joint state's stamp (ISO 8601, UTC); ``duration_s``; ``samples``: joint
  states; ``free_samples``: those that count as collision-free;
- ``free_max``: the largest collision-free value of the detector's statistic as its threshold
  sees it (over the conditioning guard: ``||tau_n||`` [N·m], or the whitened statistic);
  ``suggested_threshold``: the paper's rule on the bag, its factor (1.2, or calibrate's
  ``--factor``) x ``free_max``;
- ``analyze``: ``events``, and with the mock's ground truth ``collisions``, ``missed`` and
  ``false_alarms``;
- ``calibrate``: ``quantile_threshold`` (the factor x the ``--quantile``, the 99.9th
  percentile by default), ``max_gain``;
- ``error``: why the bag failed, on one line.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import csv
import datetime as dt
import json
from pathlib import Path
from typing import Any

import numpy as np

from .calibration import DEFAULT_QUANTILE
from .core.detector import PAPER_SAFETY_FACTOR
from .exceptions import InvalidValue
from .fleet import Outcome

__all__ = [
    'ANALYZE_COLUMNS',
    'CALIBRATE_COLUMNS',
    'check_table',
    'format_table',
    'iso_time',
    'plot_fleet',
    'robot_name',
    'stamp_duration',
    'table_rows',
    'write_outputs',
    'write_table',
]

_COMMON = ('bag', 'robot', 'topic', 'start', 'duration_s', 'samples', 'free_samples',
           'free_max', 'suggested_threshold')
#: Columns of ``analyze`` over many bags, in order.
ANALYZE_COLUMNS: tuple[str, ...] = (*_COMMON, 'events', 'collisions', 'missed', 'false_alarms',
                                    'error')
#: Columns of ``calibrate`` over many bags, in order.
CALIBRATE_COLUMNS: tuple[str, ...] = (*_COMMON, 'quantile_threshold', 'max_gain', 'error')

#: Header and format of each column in the text table (``topic`` is left out there).
_TEXT: Mapping[str, tuple[str, str]] = {
    'bag': ('bag', 's'), 'robot': ('robot', 's'), 'start': ('start (UTC)', 's'),
    'duration_s': ('duration [s]', '.1f'), 'samples': ('samples', 'd'),
    'free_samples': ('free', 'd'), 'free_max': ('free max', '.3f'),
    'suggested_threshold': ('{factor:g} x max', '.3f'), 'events': ('events', 'd'),
    'collisions': ('collisions', 'd'), 'missed': ('missed', 'd'),
    'false_alarms': ('false alarms', 'd'),
    'quantile_threshold': ('{factor:g} x q{percent:g}', '.3f'), 'max_gain': ('max gain', '.2f'),
}


def robot_name(topic: str) -> str:
    """Return the namespace of a topic (``/xarm/joint_states`` gives ``xarm``; ``''`` at root)."""
    return topic.rsplit('/', 1)[0].strip('/')


def iso_time(stamp_ns: int) -> str:
    """Return a stamp [ns since the Unix epoch] as ISO 8601 UTC, to the millisecond."""
    seconds, rest = divmod(int(stamp_ns), 1_000_000_000)
    when = dt.datetime.fromtimestamp(seconds, dt.UTC) + dt.timedelta(microseconds=rest // 1000)
    return when.strftime('%Y-%m-%dT%H:%M:%S.') + f'{when.microsecond // 1000:03d}Z'


def stamp_duration(stamp_ns: Any) -> float:
    """Return the time the stamps cover: first to last plus one median period [s].

    The rule of :attr:`nullspace_collision.analysis.Recording.duration`.
    """
    stamps = np.asarray(stamp_ns, dtype=np.int64)
    steps = np.diff(stamps)
    steps = steps[steps > 0]
    period = float(np.median(steps)) * 1e-9 if steps.size else 0.0
    return float((stamps[-1] - stamps[0]) * 1e-9) + period


def table_rows(outcomes: Sequence[Outcome], columns: Sequence[str],
               row_of: Callable[[Any], Mapping[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Return the table of the outcomes, one row per bag, ``bag`` as the arguments named it.

    A bag that went through gives ``row_of(value)`` (the value itself by default); one that
    failed its bag and its error, every figure None.
    """
    rows = []
    for outcome in outcomes:
        if outcome.ok:
            row = dict(outcome.value if row_of is None else row_of(outcome.value))
        else:
            row = {'error': outcome.error}
        row['bag'] = outcome.bag
        rows.append({c: row.get(c) for c in columns})
    return rows


def _cell(value: Any, spec: str) -> str:
    if value is None:
        return '-'
    return format(value, spec)


def format_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str], *,
                 factor: float = PAPER_SAFETY_FACTOR, quantile: float = DEFAULT_QUANTILE,
                 ) -> list[str]:
    """Return the text table of ``rows``: aligned columns, a failed bag's error after it.

    ``factor`` and ``quantile`` are those the rows' thresholds were computed with; the
    headers say them (``1.2 x max``, ``1.2 x q99.9``).
    """
    shown = [c for c in columns if c in _TEXT]
    cells = [[_TEXT[c][0].format(factor=factor, percent=quantile * 100) for c in shown]]
    cells += [[_cell(row.get(c), _TEXT[c][1]) for c in shown] for row in rows]
    widths = [max(len(line[i]) for line in cells) for i in range(len(shown))]
    lines = []
    for k, line in enumerate(cells):
        text = '  '.join(cell.ljust(w) if shown[i] in ('bag', 'robot', 'start') else
                         cell.rjust(w) for i, (cell, w) in enumerate(zip(line, widths,
                                                                          strict=True)))
        error = rows[k - 1].get('error') if k else None
        lines.append(text.rstrip() + (f'  error: {error}' if error else ''))
    return lines


def check_table(path: str | Path) -> Path:
    """Return ``path`` if it names a table this module writes (by its suffix).

    Raises:
        InvalidValue: neither ``.csv`` nor ``.json`` (Parquet would need pyarrow, not a
            dependency of this package: convert the CSV where pyarrow is installed).
    """
    out = Path(path)
    if out.suffix.lower() not in ('.csv', '.json'):
        raise InvalidValue('--table', str(out), 'a .csv or .json file (Parquet needs pyarrow, '
                           'which this package does not depend on: convert the CSV)')
    return out


def write_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str],
                path: str | Path) -> Path:
    """Write the rows as CSV or JSON (a list of objects), chosen by the file's suffix.

    Raises:
        InvalidValue: another suffix (:func:`check_table`).
    """
    out = check_table(path)
    suffix = out.suffix.lower()
    out.parent.mkdir(parents=True, exist_ok=True)
    records = [{c: row.get(c) for c in columns} for row in rows]
    if suffix == '.json':
        out.write_text(json.dumps(records, indent=2, ensure_ascii=False) + '\n',
                       encoding='utf-8')
        return out
    with out.open('w', newline='', encoding='utf-8') as handle:
        writer = csv.DictWriter(handle, fieldnames=list(columns))
        writer.writeheader()
        for record in records:
            writer.writerow({k: ('' if v is None else repr(v) if isinstance(v, float) else v)
                             for k, v in record.items()})
    return out


def write_outputs(rows: Sequence[Mapping[str, Any]], columns: Sequence[str], *,
                  table: str | Path | None, plot: str | Path | None,
                  thresholds: Mapping[str, float], title: str, **plot_options: Any,
                  ) -> dict[str, str]:
    """Write the table and the plot a fleet command was asked for.

    Args:
        rows: the table.
        columns: its columns (:data:`ANALYZE_COLUMNS`, :data:`CALIBRATE_COLUMNS`).
        table: the ``.csv`` or ``.json`` to write (:func:`write_table`), or None.
        plot: the PNG to draw (:func:`plot_fleet`), or None.
        thresholds: the plot's horizontal lines, label to value.
        title: the plot's title.
        **plot_options: more of :func:`plot_fleet`'s keywords (``ylabel``).

    Returns:
        The written paths under ``'table'`` and ``'plot'``, those asked for only.
    """
    written = {}
    if table is not None:
        written['table'] = str(write_table(rows, columns, table))
    if plot is not None:
        written['plot'] = str(plot_fleet(rows, plot, thresholds, title=title, **plot_options))
    return written


def plot_fleet(rows: Sequence[Mapping[str, Any]], path: str | Path,
               thresholds: Mapping[str, float], *, title: str,
               ylabel: str = 'collision-free max of the statistic [N·m]') -> Path:
    """Plot each bag's ``free_max`` over its start time, one colour per robot, with lines.

    Args:
        rows: the table (failed bags are left out).
        path: the PNG to write (its folder is created).
        thresholds: label to value of each horizontal line (the first solid, others dashed).
        title: the figure title.
        ylabel: the y axis label.

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    good = [r for r in rows if r.get('free_max') is not None]
    fig, ax = plt.subplots(figsize=(11, 5))
    robots = sorted({str(r.get('robot') or '') for r in good})
    for robot in robots:
        mine = [r for r in good if str(r.get('robot') or '') == robot]
        when = [dt.datetime.fromisoformat(str(r['start']).replace('Z', '+00:00')) for r in mine]
        ax.plot(when, [r['free_max'] for r in mine], 'o', ms=6,
                label=(robot or '(no namespace)') if len(robots) > 1 else None)
    for k, (label, value) in enumerate(thresholds.items()):
        ax.axhline(value, color='tab:red', lw=1.4, ls='-' if k == 0 else '--',
                   label=f'{label} {value:.3f}')
    ax.set_ylim(0.0, max([r['free_max'] for r in good] + list(thresholds.values()) + [1e-9])
                * 1.12)
    ax.set_xlabel('bag start (UTC)')
    ax.set_ylabel(ylabel)
    ax.grid(True, lw=0.4, alpha=0.6)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc='lower right', fontsize=9)
    ax.set_title(title)
    fig.autofmt_xdate()
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
