# SPDX-License-Identifier: BSD-3-Clause
"""Shared bits of the benchmark scripts: machine description and result files."""

from __future__ import annotations

import argparse
from collections.abc import Callable
import datetime as dt
import json
import os
from pathlib import Path
import platform
import subprocess
import sys
from typing import Any

RESULTS = Path(__file__).resolve().parent / 'results'


def machine_info() -> dict[str, Any]:
    """Return what the numbers depend on: CPU, cores, Python and library versions."""
    import numpy
    import pinocchio

    cpu = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as handle:
            for line in handle:
                if line.startswith('model name'):
                    cpu = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True,
                                text=True, check=False, cwd=RESULTS.parent).stdout.strip()
    except OSError:
        commit = ''
    return {
        'cpu': cpu,
        'cores': os.cpu_count(),
        'python': sys.version.split()[0],
        'numpy': numpy.__version__,
        'pinocchio': pinocchio.__version__,
        'platform': platform.platform(),
        'commit': commit,
        'date': dt.datetime.now(dt.UTC).strftime('%Y-%m-%dT%H:%M:%SZ'),
    }


def write_result(name: str, payload: dict[str, Any], path: str | Path | None = None) -> Path:
    """Write the result with the machine info and return its path.

    Args:
        name: the benchmark's name.
        payload: its figures.
        path: where to write (a ``--quick`` run's scratch file); ``bench/results/<name>.json``
            when None.
    """
    path = RESULTS / f'{name}.json' if path is None else Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = {'benchmark': name, 'machine': machine_info(), **payload}
    path.write_text(json.dumps(body, indent=2, sort_keys=False) + '\n', encoding='utf-8')
    return path


def print_table(headers: list[str], rows: list[list[Any]]) -> None:
    """Print a plain aligned table."""
    cells = [[str(h) for h in headers]] + [[_fmt(v) for v in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    for k, row in enumerate(cells):
        print('  '.join(c.rjust(w) for c, w in zip(row, widths, strict=True)))
        if k == 0:
            print('  '.join('-' * w for w in widths))


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def bench_parser(doc: str, name: str, plot: Path | None, quick: str) -> argparse.ArgumentParser:
    """Return the argument parser a simulation benchmark shares: --quick, --out, --plot.

    The parsed arguments also carry ``name`` and ``plot`` for :func:`finish`.

    Args:
        doc: the script's docstring (its first line describes it).
        name: the result's name (``bench/results/<name>.json``).
        plot: the default plot file (None: the benchmark draws none).
        quick: what ``--quick`` runs.
    """
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help=quick)
    parser.add_argument('--out', help=f'result file (default bench/results/{name}.json)')
    shown = '(none)' if plot is None else plot.relative_to(RESULTS.parents[1])
    parser.add_argument('--plot', help=f'plot file (default {shown})')
    parser.set_defaults(result_name=name, default_plot=plot)
    return parser


def finish(payload: dict[str, Any], args: argparse.Namespace,
           draw: Callable[[Path], Path] | None = None) -> int:
    """End a :func:`bench_parser` benchmark: write the result, draw its plot, say where; 0.

    The plot is drawn on a full run (no ``--out``) or when ``--plot`` names a file.

    Args:
        payload: the result, with ``runtime_s`` and ``load_average``.
        args: the parsed arguments (``--out``, ``--plot``, the result's name, the plot).
        draw: draws the plot to the path it is given and returns it (None: no plot).
    """
    print(f'\nwrote {write_result(args.result_name, payload, args.out)}')
    if draw is not None and (args.out is None or args.plot):
        print(f'wrote {draw(Path(args.plot) if args.plot else args.default_plot)}')
    print(f'runtime {payload["runtime_s"]:.0f} s, load {payload["load_average"]}')
    return 0


def save_figure(fig: Any, path: Path) -> Path:
    """Write a matplotlib figure to ``path`` (folders made) at 100 dpi, close it, return path."""
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
