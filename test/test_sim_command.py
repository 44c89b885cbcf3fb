# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.commands.simulate: the ``simulate`` sub-command."""

from __future__ import annotations

import argparse
import json

import pytest

from nullspace_collision.cli import add_command
from nullspace_collision.commands import simulate
from nullspace_collision.exceptions import UnknownName


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_command(parser.add_subparsers(dest='command'), simulate)
    return parser.parse_args(['simulate', *argv])


def test_json_summary_reports_samples_peaks_and_commands(capsys):
    """--json prints one object with the sample count, each contact's peak and the commands."""
    args = parse(['paper_u_cycle_fast250', '--json', '--rate', '250', '--seed', '4'])
    assert args.func(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['scenario'] == 'paper_u_cycle_fast250' and summary['rate_hz'] == 250.0
    assert summary['seed'] == 4 and summary['cycles'] == 8
    assert summary['samples'] == round(summary['duration_s'] * 250)
    assert summary['contact_peak_n']['tcp_on_gauge'] == pytest.approx(42.0, abs=0.5)
    assert summary['contact_peak_n']['link6_on_gauge'] == pytest.approx(45.5, abs=0.5)
    assert summary['command_numbers'] == [1, 2, 3, 4, 5, 6]
    assert summary['commands_run'] == 80
    assert set(summary['max_current_a']) == {f'joint{i}' for i in range(1, 7)}
    peaks = summary['null_space_torque_max_nm']
    assert set(peaks) == {'nominal', 'true'}
    assert peaks['nominal']['collision_free'] > peaks['true']['collision_free'] > 0.0


def test_text_summary_and_plot(tmp_path, capsys):
    """The text summary names the duration and forces; --plot writes a PNG."""
    out = tmp_path / 'img' / 'run.png'
    args = parse(['step_collision', '--duration', '8', '--plot', str(out)])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert 'duration     8.00 s' in text and 'max force    forearm_step: 40.0 N' in text
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_no_noise_and_free_motion(capsys):
    """--no-noise runs exactly; a scenario without contacts says so."""
    assert simulate.simulate('free_motion', duration=1.0, noise=False) == 0
    assert 'no contacts' in capsys.readouterr().out


def test_unknown_scenario_is_a_package_error():
    """An unknown scenario raises UnknownName (the CLI prints it as one line)."""
    with pytest.raises(UnknownName, match='valid: '):
        simulate.simulate('no_such_scenario')
