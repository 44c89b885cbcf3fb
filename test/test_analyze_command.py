# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the ``nullspace-collision analyze`` sub-command (commands/analyze.py)."""

from __future__ import annotations

import json
from pathlib import Path
import shutil

import pytest
from repo_files import BAGS, MOCK_IDENTIFIED, NOMINAL, REPO

from nullspace_collision import cli
from nullspace_collision.detector_setup import detector_setup

U_CYCLE = BAGS / 'paper_u_cycle'


def analyze_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:  # type: ignore[type-arg]
    assert cli.main(['analyze', *args, '--json']) == 0
    return json.loads(capsys.readouterr().out)


def test_json_summary_of_the_u_cycle(capsys: pytest.CaptureFixture[str]) -> None:
    """The U cycle: both collisions detected on the force ramp, no false alarm, rule stated."""
    data = analyze_json(capsys, str(U_CYCLE))
    assert data['samples'] == 7950 and data['rate_hz'] == 100.0
    assert data['joints'] == [f'joint{i}' for i in range(1, 7)]
    assert data['ground_truth'] and data['detected'] == 2 and data['missed'] == 0
    assert data['false_alarms']['count'] == 0
    for collision in data['collisions']:
        assert collision['delay_ms'] == pytest.approx(10.0 * collision['delay_samples'])
        assert 0 < collision['delay_ms'] < 200.0
        assert collision['force_at_detection_n'] < collision['peak_force_n']
        assert collision['command'] == 1
    det = data['detector']
    assert det['threshold_from'] == 'from xarm6_mock_detector.yaml'
    assert det['gravity'].startswith('identified')
    free = data['collision_free']
    assert free['basis'] == 'ground truth' and free['max_norm_nm'] < det['threshold_nm']
    sug = data['suggested_threshold']
    assert sug['threshold_nm'] == pytest.approx(1.2 * free['max_norm_nm'], rel=1e-3)
    event = data['events'][0]
    assert set(event['tau_n_nm']) == set(data['joints'])
    assert event['ground_truth'] == 'collision'
    # The gauge press on link 6 at the paper's point loads no joint 6 torque: the isolation
    # names the link of the wrist it cannot tell apart, with the force's order of magnitude.
    longest = max(data['events'], key=lambda e: e['samples'])
    assert longest['channels'] == 'null space'
    assert longest['contact']['link'] in ('link5', 'link6')
    assert 10.0 < longest['contact']['magnitude_n'] < 100.0


def test_text_report_has_every_section(capsys: pytest.CaptureFixture[str],
                                       tmp_path: Path) -> None:
    """The text report names each finding; --plot writes a PNG and says where."""
    plot = tmp_path / 'fig' / 'u.png'
    assert cli.main(['analyze', str(U_CYCLE), '--plot', str(plot)]) == 0
    text = capsys.readouterr().out
    for word in ('recording', 'detector', '||tau_n||', 'events', 'collisions  2 in the ground '
                 'truth: 2 detected, 0 missed', 'false alarms 0', 'suggested', str(plot)):
        assert word in text
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and plot.stat().st_size > 20_000


def test_threshold_option_wins(capsys: pytest.CaptureFixture[str]) -> None:
    """--threshold far above every norm: no event, both collisions missed."""
    data = analyze_json(capsys, str(U_CYCLE), '--threshold', '100')
    assert data['detector']['threshold_from'] == '--threshold'
    assert data['events'] == [] and data['missed'] == 2


def test_config_file_threshold_and_params(capsys: pytest.CaptureFixture[str],
                                          tmp_path: Path) -> None:
    """A file's own threshold is kept; --params changes the compensation and recalibrates."""
    text = NOMINAL.read_text().replace('robot_description_file: xarm6.urdf',
                                       f'robot_description_file: {REPO / "config/xarm6.urdf"}')
    config = tmp_path / 'detector.yaml'
    config.write_text(text + 'threshold: 3.5\n')
    data = analyze_json(capsys, str(U_CYCLE), '--config', str(config))
    assert data['detector']['threshold_nm'] == 3.5
    assert data['detector']['threshold_from'] == 'from detector.yaml'
    assert data['detector']['gravity'] == 'urdf'
    data = analyze_json(capsys, str(U_CYCLE), '--config', str(config), '--params',
                        str(MOCK_IDENTIFIED))
    assert data['detector']['gravity'] == 'identified (xarm6_mock.yaml)'
    assert 'simulated' in data['detector']['threshold_from']
    auto = detector_setup(threshold='auto')
    assert data['detector']['threshold_nm'] == pytest.approx(auto.config.threshold, rel=1e-4)


def test_progress_goes_to_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    """--progress writes progress lines to stderr; stdout stays one JSON object."""
    assert cli.main(['analyze', str(BAGS / 'paper_u_cycle_fast100'), '--json',
                     '--progress']) == 0
    captured = capsys.readouterr()
    assert 'processing' in captured.err and 'reading' in captured.err
    assert json.loads(captured.out)['samples'] == 2152


def test_a_bag_without_truth_topics(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """Joint states alone: the report says the truth is missing and judges nothing."""
    from nullspace_collision.bag.reader import read_joint_states
    from nullspace_collision.bag.writer import BagWriter

    arrays = read_joint_states(BAGS / 'collision_only')
    with BagWriter(tmp_path / 'bag') as bag:
        bag.write_joint_states('/joint_states', arrays.stamp_ns, arrays.names,
                               arrays.position, arrays.velocity, arrays.effort)
    assert cli.main(['analyze', str(tmp_path / 'bag')]) == 0
    text = capsys.readouterr().out
    assert 'no ground truth in the bag' in text and 'outside detection events' in text
    data = analyze_json(capsys, str(tmp_path / 'bag'))
    assert data['collisions'] is None and data['false_alarms'] is None
    assert len(data['events']) >= 2  # the two collisions are still flagged


@pytest.mark.parametrize('args, words', [
    (['no/such/bag'], 'no such bag'),
    ([str(U_CYCLE), '--threshold', '-1'], 'threshold'),
    ([str(U_CYCLE), '--topic', '/nope'], '/nope'),
    ([str(U_CYCLE), '--config', 'missing.yaml'], 'missing.yaml'),
    ([str(U_CYCLE), '--params', 'missing.yaml'], 'missing.yaml'),
    (['__DIR__'], 'not a bag'),
])
def test_bad_input_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                          args: list[str], words: str) -> None:
    """A bad bag, threshold, topic or file ends with one line naming it, exit code 2."""
    args = [str(tmp_path) if a == '__DIR__' else a for a in args]
    assert cli.main(['analyze', *args]) == 2
    err = capsys.readouterr().err
    assert words in err and 'Traceback' not in err and err.count('\n') == 1


def test_a_copied_bag_and_a_bare_mcap_give_the_same_findings(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """The bag directory and its .mcap file alone are analysed alike."""
    whole = analyze_json(capsys, str(BAGS / 'collision_only'))
    mcap = tmp_path / 'c.mcap'
    shutil.copy(BAGS / 'collision_only' / 'collision_only_0.mcap', mcap)
    bare = analyze_json(capsys, str(mcap))
    for key in ('events', 'collisions', 'collision_free', 'suggested_threshold'):
        assert whole[key] == bare[key]


def test_help_lists_the_options(capsys: pytest.CaptureFixture[str]) -> None:
    """The help of analyze exits 0 and names every option."""
    with pytest.raises(SystemExit) as stop:
        cli.main(['analyze', '--help'])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    for option in ('--params', '--config', '--plot', '--json', '--threshold', '--topic',
                   '--progress'):
        assert option in out
