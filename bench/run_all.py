# SPDX-License-Identifier: BSD-3-Clause
"""Run every benchmark script in turn (``make bench``); each writes bench/results/<name>.json."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys
import time

HERE = Path(__file__).resolve().parent
#: In order, quick ones first. A missing script is reported as a failure, never skipped.
SCRIPTS = ('compute.py', 'throughput.py', 'detection_quality.py', 'workspace_roc.py',
           'fast_motion.py', 'contact.py', 'latency.py')


def main() -> int:
    """Run the scripts; return non-zero when any failed or is missing."""
    failed = []
    for name in SCRIPTS:
        path = HERE / name
        if not path.is_file():
            print(f'== {name}: missing', flush=True)
            failed.append(name)
            continue
        print(f'== {name}', flush=True)
        start = time.monotonic()
        code = subprocess.call([sys.executable, str(path)], cwd=HERE.parent)
        print(f'== {name}: exit {code} after {time.monotonic() - start:.0f} s', flush=True)
        if code:
            failed.append(name)
    if failed:
        print(f'failed: {", ".join(failed)}', file=sys.stderr)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
