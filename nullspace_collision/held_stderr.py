# SPDX-License-Identifier: BSD-3-Clause
"""Holding what native code writes to standard error, so that a failure is told once."""

from __future__ import annotations

import os
import sys
import tempfile
import threading
from typing import Any

__all__ = ['HeldStderr']

#: File descriptor 2 belongs to the process: one thread holds it at a time (a thread that
#: restored it while another held it would leave it on the other's file; bags analysed in
#: the threads of a Dask worker each build a model).
_LOCK = threading.RLock()


class HeldStderr:
    """Hold what native code (urdfdom, rcl) writes to file descriptor 2 while in the block.

    A failure is then reported once, on one line of this package (urdfdom prints its parse
    errors before pinocchio raises); on success what was held is written out after all, so
    that nothing is hidden.

    Attributes:
        text: what was written while in the block (set on exit).
    """

    def __enter__(self) -> HeldStderr:
        _LOCK.acquire()
        try:
            sys.stderr.flush()
            self._saved = os.dup(2)
            self._file = tempfile.TemporaryFile()
            os.dup2(self._file.fileno(), 2)
        except BaseException:
            _LOCK.release()
            raise
        self.text = ''
        return self

    def __exit__(self, kind: Any, error: Any, trace: Any) -> None:
        try:
            sys.stderr.flush()
            os.dup2(self._saved, 2)
            os.close(self._saved)
            self._file.seek(0)
            self.text = self._file.read().decode('utf-8', errors='replace')
            self._file.close()
        finally:
            _LOCK.release()
        if kind is None:
            sys.stderr.write(self.text)
