# SPDX-License-Identifier: BSD-3-Clause
"""One self-updating progress line on stderr, for commands that read and process bags.

``analyze`` shows the topics it reads and the samples it has processed; over several bags,
``analyze`` and ``calibrate`` show the bags done (and the samples in them) with, when the bags
run in this process, the current bag's own line after it. The line is written only when
enabled (stderr is a terminal, or ``--progress``) and cleared at the end.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ['Progress']

#: Characters of a bar.
BAR_WIDTH = 30


def _bar(done: int, total: int) -> str:
    filled = int(BAR_WIDTH * done / max(total, 1))
    return f'[{"#" * filled}{"." * (BAR_WIDTH - filled)}] {100 * done / max(total, 1):3.0f}%'


class Progress:
    """One self-updating line on stderr (only when enabled).

    Attributes:
        enabled: whether anything is written.
        stream: where (default stderr).
        prefix: text put before each line (the bags' part of it, over several bags).
    """

    def __init__(self, enabled: bool, stream: TextIO | None = None) -> None:
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        self.prefix = ''
        self._start = time.monotonic()
        self._open = False

    def _write(self, text: str) -> None:
        if self.enabled:
            self.stream.write(f'\r\x1b[2K{self.prefix}{text}')
            self.stream.flush()
            self._open = True

    def _elapsed(self) -> str:
        return f'{time.monotonic() - self._start:.1f} s'

    def topic(self, name: str, count: int) -> None:
        """Say that topic ``name`` (``count`` messages) is being read."""
        self._write(f'reading {name} ({count} messages) ... {self._elapsed()}')

    def note(self, text: str) -> None:
        """Show ``text`` (what is being done)."""
        self._write(f'{text} ... {self._elapsed()}')

    def samples(self, done: int, total: int) -> None:
        """Show ``done`` of ``total`` samples processed."""
        self._write(f'processing {_bar(done, total)} ({done}/{total} samples) '
                    f'{self._elapsed()}')

    def bags(self, done: int, total: int, *, failed: int = 0, samples: int = 0) -> None:
        """Show ``done`` of ``total`` bags finished (``failed`` of them), ``samples`` in them.

        Sets :attr:`prefix` too, so a bag's own lines (:meth:`topic`, :meth:`samples`) follow
        the bags' count.
        """
        text = (f'bags {_bar(done, total)} ({done}/{total}'
                + (f', {failed} failed' if failed else '') + f'; {samples} samples) ')
        self.prefix = ''
        self._write(text + self._elapsed())
        self.prefix = text + '| '

    def close(self) -> None:
        """Clear the line (when one was written)."""
        if self.enabled and self._open:
            self.stream.write('\r\x1b[2K')
            self.stream.flush()
        self._open = False
