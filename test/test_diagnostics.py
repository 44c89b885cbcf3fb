# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nodes/diagnostics.py: diagnostic tasks merged into one status."""

from __future__ import annotations

import math

from nullspace_collision.nodes.diagnostics import (
    ERROR,
    OK,
    WARN,
    TaskStatus,
    fmt,
    run_tasks,
    yes_no,
)


def test_higher_level_replaces_equal_joins_lower_is_ignored() -> None:
    """The highest level wins; texts at that level are joined in task order."""
    stat = TaskStatus()
    stat.summary(OK, 'no collision')
    stat.summary(WARN, 'rate low')
    stat.summary(OK, 'ignored')
    stat.summary(WARN, 'stamps back')
    assert (stat.level, stat.message) == (WARN, 'rate low; stamps back')
    stat.summary(ERROR, 'stale')
    stat.summary(WARN, 'ignored too')
    assert (stat.level, stat.message) == (ERROR, 'stale')


def test_run_tasks_keeps_key_order() -> None:
    """run_tasks runs the tasks in order into one DiagnosticStatus with their key/values."""
    def first(stat: TaskStatus) -> None:
        stat.add('a', '1')
        stat.summary(OK, 'fine')

    def second(stat: TaskStatus) -> None:
        stat.add('b', '2')
        stat.summary(WARN, 'careful')

    status = run_tasks('node: check', 'arm', [first, second])
    assert (status.level, status.message, status.name, status.hardware_id) == (
        WARN, 'careful', 'node: check', 'arm')
    assert [(kv.key, kv.value) for kv in status.values] == [('a', '1'), ('b', '2')]
    assert run_tasks('n', 'h', []).level == OK


def test_formatting() -> None:
    """Numbers get significant digits, None and NaN are n/a, flags are true/false."""
    assert (fmt(1.23456789), fmt(None), fmt(math.nan), fmt(0.5, 2)) == (
        '1.235', 'n/a', 'n/a', '0.5')
    assert (yes_no(True), yes_no(False)) == ('true', 'false')
