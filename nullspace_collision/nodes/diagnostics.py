# SPDX-License-Identifier: BSD-3-Clause
"""Diagnostics as small named tasks, in the shape of ros/diagnostics' ``diagnostic_updater``.

Each task looks at one thing and reports on a :class:`TaskStatus`: ``stat.summary(level,
text)`` and ``stat.add(key, value)``. :func:`run_tasks` runs them in order into one
``DiagnosticStatus``: the highest level wins, and the texts of the tasks at that level are
joined with ``'; '`` in task order. (``diagnostic_updater`` is not on PyPI; these few lines
are the part of it this package uses.)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

__all__ = ['ERROR', 'OK', 'WARN', 'DiagnosticTask', 'TaskStatus', 'fmt', 'run_tasks', 'yes_no']

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class TaskStatus:
    """The status the tasks of one :func:`run_tasks` fill: a level, a message, key/values."""

    def __init__(self) -> None:
        self.level: bytes | None = None
        self.message = ''
        self.values: dict[str, str] = {}

    def summary(self, level: bytes, text: str) -> None:
        """Report ``text`` at ``level``: a higher level replaces, an equal one joins."""
        if self.level is None or level > self.level:
            self.level, self.message = level, text
        elif level == self.level:
            self.message = f'{self.message}; {text}' if self.message else text

    def add(self, key: str, value: str) -> None:
        """Add the key/value ``key``: ``value``."""
        self.values[key] = value


#: A diagnostic task: reports on the status it is given.
DiagnosticTask = Callable[[TaskStatus], None]


def run_tasks(name: str, hardware_id: str, tasks: Sequence[DiagnosticTask]) -> DiagnosticStatus:
    """Return the DiagnosticStatus ``tasks`` report, in order (OK if none summarises)."""
    stat = TaskStatus()
    for task in tasks:
        task(stat)
    return DiagnosticStatus(
        level=OK if stat.level is None else stat.level, name=name, message=stat.message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in stat.values.items()])


def fmt(value: float | None, digits: int = 4) -> str:
    """Return ``value`` with ``digits`` significant digits, or ``n/a`` for None and NaN."""
    return 'n/a' if value is None or value != value else f'{value:.{digits}g}'


def yes_no(value: bool) -> str:
    """Return ``true`` or ``false``, as the diagnostics spell a flag."""
    return str(bool(value)).lower()
