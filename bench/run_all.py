# SPDX-License-Identifier: BSD-3-Clause
"""Run every benchmark in turn (``make bench``); together they write every bench/results file.

About an hour on the 2-core VM. Run it on an otherwise idle machine: the soak, latency and fleet
figures are timings. ``--only NAME ...`` runs some of them (by script name, ``soak`` included).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import subprocess
import sys
import time

HERE = Path(__file__).resolve().parent
RESULTS = HERE / 'results'
#: (script, its arguments), quick ones first. A missing script is a failure, never skipped.
RUNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ('compute.py', ()),
    ('throughput.py', ()),
    ('detection_quality.py', ()),
    ('workspace_roc.py', ()),
    ('fast_motion.py', ()),
    ('contact.py', ()),
    ('latency.py', ('--repeat', '5')),
    ('soak.py', ()),
    *(('soak.py', ('--minutes', '0.5', '--executor', kind,
                   '--out', str(RESULTS / f'soak_executor_{kind}.json')))
      for kind in ('single', 'multi', 'events')),
    ('fleet.py', ()),
)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks; return non-zero when any failed, missed a target or is missing."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--only', nargs='+', metavar='NAME',
                        choices=sorted({Path(name).stem for name, _ in RUNS}),
                        help='run only these scripts (e.g. compute soak)')
    args = parser.parse_args(argv)
    failed = []
    for name, extra in RUNS:
        if args.only and Path(name).stem not in args.only:
            continue
        label = ' '.join((name, *extra))
        path = HERE / name
        if not path.is_file():
            print(f'== {label}: missing', flush=True)
            failed.append(label)
            continue
        print(f'== {label}', flush=True)
        start = time.monotonic()
        code = subprocess.call([sys.executable, str(path), *extra], cwd=HERE.parent)
        print(f'== {label}: exit {code} after {time.monotonic() - start:.0f} s', flush=True)
        if code:
            failed.append(label)
    if failed:
        print(f'exit non-zero (failed, or a target missed): {", ".join(failed)}',
              file=sys.stderr)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
