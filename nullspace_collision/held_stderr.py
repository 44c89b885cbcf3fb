# SPDX-License-Identifier: BSD-3-Clause
"""Holding what native code writes to standard error, so that a failure is told once."""

from __future__ import annotations

import os
import sys
import tempfile
from typing import Any

__all__ = ['HeldStderr']


class HeldStderr:
    """Hold what native code (urdfdom, rcl) writes to file descriptor 2 while in the block.

    A failure is then reported once, on one line of this package (urdfdom prints its parse
    errors before pinocchio raises); on success what was held is written out after all, so
    that nothing is hidden.

    Attributes:
        text: what was written while in the block (set on exit).
    """

    def __enter__(self) -> HeldStderr:
        sys.stderr.flush()
        self._saved = os.dup(2)
        self._file = tempfile.TemporaryFile()
        os.dup2(self._file.fileno(), 2)
        self.text = ''
        return self

    def __exit__(self, kind: Any, error: Any, trace: Any) -> None:
        sys.stderr.flush()
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._file.seek(0)
        self.text = self._file.read().decode('utf-8', errors='replace')
        self._file.close()
        if kind is None:
            sys.stderr.write(self.text)
