# SPDX-License-Identifier: BSD-3-Clause
"""Nodes run together as child processes: a ROS domain of their own and a supervisor.

One mechanism for everything that starts the package's nodes side by side without a ROS
launch system (``demo``, the DDS integration tests, the benchmarks):

- :class:`DomainLease`: a ``ROS_DOMAIN_ID`` held with an exclusive file lock in
  :data:`LOCK_DIR`, so runs on one machine (a test suite, a demo, a benchmark) never share a
  domain; the lock goes with the process, so a crashed run leaves nothing held;
- :func:`ros_environment`: the children's environment, DDS on loopback in that domain;
- :class:`Child`: a node process with its output in a log file, stopped with SIGINT, then
  SIGTERM, then SIGKILL, each after a bounded wait, and ended by Linux when its parent
  dies (no orphan keeps publishing into a domain that is leased again later);
- :class:`StopOnSignal`: the other side, a process asked to stop by SIGINT or SIGTERM that
  finishes its work first (``demo`` stops its children, ``record`` writes what has arrived).

No rclpy here: this module only starts and stops processes.
"""

from __future__ import annotations

from collections.abc import Sequence
import contextlib
import fcntl
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import tempfile
from typing import IO, Any

from .exceptions import ConfigError

__all__ = ['LOCK_DIR', 'STOP_WAITS', 'Child', 'DomainLease', 'StopOnSignal', 'console_command',
           'ros_environment']

#: Lock files of the ROS domains in use, one ``<id>.lock`` per domain.
LOCK_DIR = Path(tempfile.gettempdir()) / 'nullspace_collision_domains'

#: Waits after SIGINT, SIGTERM and SIGKILL when a child is stopped [s].
STOP_WAITS = (10.0, 3.0, 2.0)


class DomainLease:
    """A ``ROS_DOMAIN_ID`` held with an exclusive file lock, so parallel runs never share one.

    Args:
        low, high: the range to pick from (inclusive).
        lock_dir: where the lock files are (default :data:`LOCK_DIR`).

    Attributes:
        domain_id: the domain held.

    Raises:
        ConfigError: every domain of the range is in use.
    """

    def __init__(self, low: int = 1, high: int = 100, lock_dir: Path | None = None) -> None:
        folder = LOCK_DIR if lock_dir is None else Path(lock_dir)
        folder.mkdir(exist_ok=True)
        ids = list(range(low, high + 1))
        random.shuffle(ids)
        for domain in ids:
            handle = open(folder / f'{domain}.lock', 'w')  # held open: the lock
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            self.domain_id = domain
            self._handle: IO[str] | None = handle
            return
        raise ConfigError(f'ROS_DOMAIN_ID: every domain in {low}..{high} is in use')

    def release(self) -> None:
        """Give the domain back (idempotent)."""
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def ros_environment(domain: int, **extra: str) -> dict[str, str]:
    """Return this process's environment for a child node: DDS on loopback in ``domain``.

    Args:
        domain: the ``ROS_DOMAIN_ID``.
        **extra: more variables to set.
    """
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               RMW_IMPLEMENTATION=env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp'),
               PYTHONUNBUFFERED='1', **extra)
    return env


def console_command(name: str, module: str) -> list[str]:
    """Return the command of a console script: next to ``sys.executable``, else ``-m``."""
    script = Path(sys.executable).parent / name
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    return [sys.executable, '-m', module]


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """Ask Linux to SIGTERM this child when its parent dies (no orphans even on SIGKILL)."""
    try:
        import ctypes

        libc = ctypes.CDLL('libc.so.6', use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class Child:
    """A child process with its output (stdout and stderr) in a log file.

    Args:
        name: a short name for messages and the log file.
        argv: the command.
        env: its environment (see :func:`ros_environment`).
        log: the log file; after :meth:`restart`, ``<stem>-<run>.log`` beside it.
    """

    def __init__(self, name: str, argv: Sequence[str], env: dict[str, str], log: Path) -> None:
        self.name = name
        self.argv = list(argv)
        self.env = env
        self._first_log = Path(log)
        self._runs = 0
        self.log = self._first_log
        self.process: subprocess.Popen[bytes]
        self.restart()

    def restart(self) -> None:
        """Start the process (again, after it ended), logging to a new file."""
        self._runs += 1
        if self._runs > 1:
            self.log = self._first_log.with_name(
                f'{self._first_log.stem}-{self._runs}{self._first_log.suffix}')
        with open(self.log, 'wb') as out:  # the child keeps its own descriptor
            self.process = subprocess.Popen(
                self.argv, env=self.env, stdin=subprocess.DEVNULL, stdout=out,
                stderr=subprocess.STDOUT, start_new_session=True,
                preexec_fn=_die_with_parent if sys.platform.startswith('linux') else None)

    @property
    def pid(self) -> int:
        """The process id of the current run."""
        return self.process.pid

    @property
    def alive(self) -> bool:
        """Whether the current run is still running."""
        return self.process.poll() is None

    def output(self) -> str:
        """Return what the current run printed so far."""
        try:
            return self.log.read_text(encoding='utf-8', errors='replace')
        except OSError:
            return ''

    def tail(self, lines: int = 5) -> str:
        """Return the last lines of the current run's output."""
        return '\n'.join(self.output().strip().splitlines()[-lines:])

    def kill(self) -> None:
        """Kill the process at once (SIGKILL), as a crash would end it."""
        if self.alive:
            self.process.kill()
            self.process.wait(timeout=10)

    def stop(self, waits: Sequence[float] = STOP_WAITS) -> int:
        """Stop it: SIGINT, then SIGTERM, then SIGKILL, each followed by a bounded wait.

        Returns:
            The exit code (negative: the signal that ended it).
        """
        for sig, wait in zip((signal.SIGINT, signal.SIGTERM, signal.SIGKILL), waits,
                             strict=True):
            if not self.alive:
                break
            with contextlib.suppress(ProcessLookupError):
                self.process.send_signal(sig)
            try:
                self.process.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                continue
        code = self.process.poll()
        return -9 if code is None else code


class StopOnSignal:
    """While active, SIGINT and SIGTERM set :attr:`requested` instead of stopping the process.

    The handlers in place before are put back on exit. With rclpy, enter it after
    ``rclpy.init`` or start rclpy with ``signal_handler_options=SignalHandlerOptions.NO``:
    rclpy's own handler, installed by ``rclpy.init``, passes a signal on to the handler it
    found and shuts the context down too (checked with SIGTERM on rclpy 7, Jazzy).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested: int | None = None
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        self.requested = signum

    def __enter__(self) -> StopOnSignal:
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
