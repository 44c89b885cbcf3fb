# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.supervisor: leased ROS domains and supervised child processes."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import sys
import time

import pytest

from nullspace_collision.exceptions import ConfigError
from nullspace_collision.supervisor import (
    Child,
    DomainLease,
    StopOnSignal,
    console_command,
    ros_environment,
)

#: A child that ignores SIGINT, says so, and sleeps until SIGTERM ends it.
STUBBORN = ('import signal, sys, time\n'
            'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
            'print("ready", flush=True)\n'
            'time.sleep(60)\n')


def test_domain_leases_are_exclusive(tmp_path: Path) -> None:
    """Two leases held at once never get the same ROS domain; a released one is free again."""
    with DomainLease(1, 2, tmp_path) as a, DomainLease(1, 2, tmp_path) as b:
        assert {a.domain_id, b.domain_id} == {1, 2}
        with pytest.raises(ConfigError, match='in use'):
            DomainLease(1, 2, tmp_path)
    with DomainLease(1, 2, tmp_path) as c:
        assert c.domain_id in (1, 2)


def test_the_environment_keeps_dds_on_loopback_in_the_domain() -> None:
    """A child's environment names the domain, loopback discovery and unbuffered output."""
    env = ros_environment(42, EXTRA='1')
    assert env['ROS_DOMAIN_ID'] == '42' and env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['PYTHONUNBUFFERED'] == '1' and env['EXTRA'] == '1'
    assert env['RMW_IMPLEMENTATION']


def test_a_child_logs_its_output_and_gives_its_exit_code(tmp_path: Path) -> None:
    """A finished child's output is in its log; stop() then returns its own exit code."""
    child = Child('talker', [sys.executable, '-c', 'print("hello"); raise SystemExit(3)'],
                  ros_environment(1), tmp_path / 'talker.log')
    child.process.wait(timeout=30)
    assert not child.alive
    assert child.tail() == 'hello' and child.stop() == 3


def test_a_child_that_ignores_sigint_is_ended_by_the_next_signal(tmp_path: Path) -> None:
    """stop() escalates: SIGINT is ignored, SIGTERM ends it within the bounded waits."""
    child = Child('stubborn', [sys.executable, '-c', STUBBORN], ros_environment(1),
                  tmp_path / 'stubborn.log')
    deadline = time.monotonic() + 30.0
    while 'ready' not in child.output() and child.alive and time.monotonic() < deadline:
        time.sleep(0.05)
    assert 'ready' in child.output()
    assert child.stop(waits=(0.5, 10.0, 5.0)) == -15  # SIGTERM
    assert not child.alive


def test_a_restarted_child_logs_to_a_new_file(tmp_path: Path) -> None:
    """restart() runs the command again with its output in <name>-2.log."""
    child = Child('once', [sys.executable, '-c', 'print("run")'], ros_environment(1),
                  tmp_path / 'once.log')
    child.process.wait(timeout=30)
    child.restart()
    child.process.wait(timeout=30)
    assert child.log == tmp_path / 'once-2.log'
    assert (tmp_path / 'once.log').read_text().strip() == 'run' == child.output().strip()


def test_console_scripts_are_found_beside_the_interpreter() -> None:
    """The venv's detector script is used when present, else ``python -m`` of the module."""
    assert console_command('detector', 'x.y') == [str(Path(sys.executable).parent / 'detector')]
    assert console_command('no-such-script', 'x.y') == [sys.executable, '-m', 'x.y']


@pytest.mark.parametrize('number', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_stop_on_signal_notes_the_signal_and_restores_the_handler(number) -> None:
    """Inside the block a signal is noted, not acted on; afterwards the old handler is back."""
    before = signal.getsignal(number)
    with StopOnSignal() as stop:
        assert stop.requested is None
        os.kill(os.getpid(), number)
        deadline = time.monotonic() + 5.0
        while stop.requested is None and time.monotonic() < deadline:
            time.sleep(0.001)  # Python runs the handler between bytecodes of the main thread
        assert stop.requested == number
    assert signal.getsignal(number) is before
