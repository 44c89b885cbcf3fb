# SPDX-License-Identifier: BSD-3-Clause
"""Tests of analyze and calibrate over many bags (fleet.py, fleet_table.py, bag_*.py).

The fleet is built from the sample bags: copies of them, bags of their joint states under a
robot's namespace with later stamps, and a truncated one. The per-bag figures are compared
between ``--jobs 1``, ``--jobs 2``, a Dask ``LocalCluster`` (on 127.0.0.1, no dashboard) and
``analyze`` on each bag alone: all run the same code on the same data on one machine, so they
are compared for equality (tolerance 0); the JSON of ``analyze`` on one bag rounds to 4
digits, and is compared to that.
"""

from __future__ import annotations

from collections.abc import Iterator
import csv
import json
import math
from pathlib import Path
import shutil
from typing import Any

import numpy as np
import pytest
from repo_files import BAGS, MOCK_DETECTOR

from nullspace_collision import cli
from nullspace_collision.bag.reader import read_joint_states
from nullspace_collision.bag.writer import BagWriter
from nullspace_collision.bag_analysis import analyze_bag
from nullspace_collision.calibration import noise_covariance
from nullspace_collision.detector_setup import detector_setup
from nullspace_collision.exceptions import InvalidValue
from nullspace_collision.fleet import Outcome, expand_bags, names_one_bag, run_guarded

DAY_NS = 86_400 * 1_000_000_000


def write_states(source: Path, target: Path, topic: str, shift_ns: int = 0) -> Path:
    """Write the joint states of ``source`` to a new bag on ``topic``, stamps shifted."""
    arrays = read_joint_states(source)
    with BagWriter(target) as bag:
        bag.write_joint_states(topic, arrays.stamp_ns + shift_ns, arrays.names,
                               arrays.position, arrays.velocity, arrays.effort)
    return target


@pytest.fixture(scope='module')
def fleet_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a folder of bags: two of robot1, one of robot2, a truncated one, a bare .mcap."""
    root = tmp_path_factory.mktemp('fleet')
    write_states(BAGS / 'free_motion', root / 'robot1' / 'day1', '/robot1/joint_states', DAY_NS)
    write_states(BAGS / 'pick_and_place_free', root / 'robot1' / 'day2', '/robot1/joint_states',
                 2 * DAY_NS)
    shutil.copytree(BAGS / 'collision_only', root / 'robot2' / 'collision_only')
    broken = shutil.copytree(BAGS / 'paper_u_cycle_fast100', root / 'broken' / 'fast100')
    mcap = broken / 'paper_u_cycle_fast100_0.mcap'
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    (root / 'loose').mkdir()
    shutil.copy(BAGS / 'paper_u_cycle_fast100' / 'paper_u_cycle_fast100_0.mcap',
                root / 'loose' / 'fast100.mcap')
    (root / 'notes.txt').write_text('not a bag\n')
    return root


def good_bags(root: Path) -> list[str]:
    """Return the bags of the fleet that read, in the order expand_bags gives them."""
    return [str(root / 'loose'), str(root / 'robot1' / 'day1'), str(root / 'robot1' / 'day2'),
            str(root / 'robot2' / 'collision_only')]


def cli_json(capsys: pytest.CaptureFixture[str], *args: str,
             code: int = 0) -> dict[str, Any]:
    """Run the CLI with ``--json``, check its exit code and return what it printed."""
    assert cli.main([*args, '--json']) == code
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope='module')
def jobs1(fleet_dir: Path) -> dict[str, Any]:
    """Return ``analyze FLEET --jobs 1 --json`` (exit code 1: the truncated bag)."""
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli.main(['analyze', str(fleet_dir), '--jobs', '1', '--json']) == 1
    return json.loads(out.getvalue())


def test_directories_and_globs_expand_to_bags(fleet_dir: Path) -> None:
    """A folder of bags gives its bags sorted; a bag folder is one bag; globs and repeats."""
    bags = expand_bags([str(fleet_dir)])
    assert bags == sorted([str(fleet_dir / 'broken' / 'fast100'), *good_bags(fleet_dir)])
    day1 = str(fleet_dir / 'robot1' / 'day1')
    assert expand_bags([day1]) == [day1] and names_one_bag([day1], [day1])
    robot1 = expand_bags([str(fleet_dir / 'robot1')])
    assert robot1 == [day1, str(fleet_dir / 'robot1' / 'day2')]
    assert not names_one_bag([str(fleet_dir / 'robot1')], robot1)
    globbed = expand_bags([str(fleet_dir / 'robot*' / '*'), day1])  # day1 once, first place
    assert globbed == [*robot1, str(fleet_dir / 'robot2' / 'collision_only')]
    mcap = str(fleet_dir / 'loose' / 'fast100.mcap')
    assert expand_bags([str(fleet_dir / 'loose' / '*.mcap')]) == [mcap]
    assert not names_one_bag(['x*'], [mcap])
    empty = fleet_dir / 'robot2' / 'collision_only' / 'nothing_here'
    assert expand_bags([str(empty)]) == [str(empty)]  # reading it says there is no bag
    with pytest.raises(InvalidValue, match='matches at least one bag'):
        expand_bags([str(fleet_dir / 'nobody*')])


def test_a_failing_bag_gives_its_error_and_not_a_traceback() -> None:
    """run_guarded turns any exception of the per-bag function into a one-line error."""
    def broken(bag: str, progress: Any) -> None:
        raise ValueError(f'{bag}: bad\nsecond line')

    outcome = run_guarded(broken, 'b')
    assert outcome == Outcome('b', None, 'ValueError: b: bad second line') and not outcome.ok
    assert run_guarded(lambda bag, progress: 3, 'b') == Outcome('b', 3)


def test_the_table_has_a_row_per_bag_and_the_broken_one_says_why(
        jobs1: dict[str, Any], fleet_dir: Path) -> None:
    """Rows in order; the truncated bag's row has its error; robot, start and truth columns."""
    rows = {Path(r['bag']).relative_to(fleet_dir).as_posix(): r for r in jobs1['rows']}
    assert list(rows) == ['broken/fast100', 'loose', 'robot1/day1', 'robot1/day2',
                          'robot2/collision_only']
    broken = rows['broken/fast100']
    assert 'truncated' in broken['error'] and '\n' not in broken['error']
    assert broken['samples'] is None and broken['free_max'] is None
    assert jobs1['failed'] == [broken['bag']]
    assert rows['robot1/day1']['robot'] == 'robot1' and rows['robot2/collision_only'][
        'robot'] == ''
    assert rows['robot1/day1']['start'] == '2023-11-15T22:13:20.000Z'
    assert rows['robot1/day2']['start'] == '2023-11-16T22:13:20.000Z'
    assert rows['robot1/day1']['false_alarms'] is None  # no ground truth in it
    assert rows['robot2/collision_only']['collisions'] == 2
    assert rows['robot2/collision_only']['missed'] == 0
    for row in rows.values():
        if row['error'] is None:
            assert row['suggested_threshold'] == pytest.approx(1.2 * row['free_max'], rel=1e-12)
    top = max((r for r in rows.values() if r['error'] is None), key=lambda r: r['free_max'])
    assert jobs1['suggested_threshold']['threshold'] == pytest.approx(1.2 * top['free_max'],
                                                                      rel=1e-12)
    assert jobs1['samples'] == sum(r['samples'] for r in rows.values() if r['error'] is None)


def test_each_row_is_analyze_on_that_bag_alone(jobs1: dict[str, Any],
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """The figures equal analyze_bag exactly, and analyze BAG --json to its 4 digits."""
    setup = detector_setup()
    for row in jobs1['rows']:
        if row['error'] is not None:
            continue
        recording, _, found = analyze_bag(row['bag'], setup)
        assert row['free_max'] == found.suggested.max_norm
        assert row['suggested_threshold'] == found.suggested.paper_threshold
        assert (row['samples'], row['free_samples'], row['events']) == (
            found.samples, found.free_samples, len(found.events))
        assert row['duration_s'] == recording.duration
        alone = cli_json(capsys, 'analyze', row['bag'])
        assert row['free_max'] == pytest.approx(alone['suggested_threshold']['max_norm_nm'],
                                                abs=5e-5)
        assert row['suggested_threshold'] == pytest.approx(
            alone['suggested_threshold']['threshold_nm'], abs=5e-5)
        assert row['samples'] == alone['samples'] and row['events'] == len(alone['events'])
        assert row['missed'] == alone['missed']
        assert row['false_alarms'] == (None if alone['false_alarms'] is None else
                                       alone['false_alarms']['count'])


def _csv_rows(path: Path) -> list[dict[str, Any]]:
    """Read the CSV table back into the JSON rows' types."""
    def value(text: str) -> Any:
        if text == '':
            return None
        for kind in (int, float):
            try:
                return kind(text)
            except ValueError:
                pass
        return text

    with path.open(encoding='utf-8') as handle:
        return [{k: (v if k in ('bag', 'robot', 'topic', 'start', 'error') and v else value(v))
                 for k, v in row.items()} for row in csv.DictReader(handle)]


def test_two_processes_give_the_same_table(jobs1: dict[str, Any], fleet_dir: Path,
                                           tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """--jobs 2: the same rows bit for bit, written as CSV and JSON; --plot draws them."""
    table, plot = tmp_path / 'fleet.csv', tmp_path / 'fleet.png'
    data = cli_json(capsys, 'analyze', str(fleet_dir), '--jobs', '2', '--table', str(table),
                    '--plot', str(plot), code=1)
    assert data['rows'] == jobs1['rows']
    written = _csv_rows(table)
    for got, want in zip(written, jobs1['rows'], strict=True):
        assert got == {k: (v if v != '' else None) for k, v in want.items()}
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    as_json = tmp_path / 'fleet.json'
    cli_json(capsys, 'analyze', *good_bags(fleet_dir), '--jobs', '2', '--table', str(as_json))
    assert json.loads(as_json.read_text()) == [r for r in jobs1['rows'] if r['error'] is None]


def test_text_report_and_progress(fleet_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The text table names every bag, the error, the totals; --progress counts the bags."""
    code = cli.main(['analyze', str(fleet_dir), '--jobs', '1', '--progress'])
    captured = capsys.readouterr()
    assert code == 1
    lines = captured.out.splitlines()
    assert lines[0].startswith('analyze 5 bags: threshold 1.949')
    assert any('fast100' in line and 'error: ' in line and 'truncated' in line
               for line in lines)
    assert any(line.startswith('all bags') for line in lines)
    assert any(line.startswith('failed      1 of 5 bags') for line in lines)
    assert 'bags [' in captured.err and '(5/5, 1 failed;' in captured.err
    assert 'processing' in captured.err  # the running bag's own line, in this process


@pytest.fixture(scope='module')
def local_cluster() -> Iterator[str]:
    """Return the address of a Dask LocalCluster on 127.0.0.1: two in-process workers."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol='tcp',
                      host='127.0.0.1', dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def test_a_dask_cluster_gives_the_same_table(jobs1: dict[str, Any], fleet_dir: Path,
                                             local_cluster: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """--scheduler: the same rows as --jobs 1, the broken bag's error included."""
    assert local_cluster.startswith('tcp://127.0.0.1:')
    data = cli_json(capsys, 'analyze', str(fleet_dir), '--scheduler', local_cluster, code=1)
    for got, want in zip(data['rows'], jobs1['rows'], strict=True):
        if want['error'] is None:
            assert got == want
        else:  # the workers read the absolute path; the message names it
            assert got['bag'] == want['bag'] and 'truncated' in got['error']
    many = [str(fleet_dir / 'robot1'), str(fleet_dir / 'robot2')]
    on_cluster = cli_json(capsys, 'calibrate', *many, '--scheduler', local_cluster)
    here = cli_json(capsys, 'calibrate', *many, '--jobs', '1')
    assert on_cluster == here


def test_calibrating_many_bags_is_calibrating_their_concatenation(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One threshold for all: the rules of the concatenated bag (relative 1e-12), per-bag too.

    Quasi-static torque and recorded velocities: each sample's statistic depends on it
    alone, so the concatenation holds the same values (up to the last bits of vectorised
    kernels over arrays of other lengths: relative 1e-12).
    """
    a = write_states(BAGS / 'free_motion', tmp_path / 'a', '/joint_states')
    b = write_states(BAGS / 'pick_and_place_free', tmp_path / 'b', '/joint_states', DAY_NS)
    first, second = read_joint_states(a), read_joint_states(b)
    with BagWriter(tmp_path / 'ab') as bag:
        bag.write_joint_states('/joint_states', np.concatenate([first.stamp_ns,
                                                                second.stamp_ns]),
                               first.names, *(np.concatenate([getattr(first, f),
                                                              getattr(second, f)])
                                              for f in ('position', 'velocity', 'effort')))
    both = cli_json(capsys, 'calibrate', str(a), str(b), '--config', str(MOCK_DETECTOR),
                    '--jobs', '1')
    joined = cli_json(capsys, 'calibrate', str(tmp_path / 'ab'), '--config', str(MOCK_DETECTOR))
    for key in ('paper_threshold', 'quantile_threshold', 'max_norm', 'quantile_norm',
                'mean_norm', 'max_gain'):
        assert both['all'][key] == pytest.approx(joined[key], rel=1e-12), key
    assert both['all']['samples'] == joined['samples'] == len(first) + len(second)
    for bag, row in zip((a, b), both['rows'], strict=True):
        alone = cli_json(capsys, 'calibrate', str(bag), '--config', str(MOCK_DETECTOR))
        assert row['free_max'] == alone['max_norm']
        assert row['suggested_threshold'] == alone['paper_threshold']
        assert row['quantile_threshold'] == alone['quantile_threshold']
    assert both['all']['paper_threshold'] == max(r['suggested_threshold'] for r in both['rows'])


def test_the_table_headers_say_the_factor_and_quantile_used(
        capsys: pytest.CaptureFixture[str]) -> None:
    """With --factor 1.5 and --quantile 0.99 the headers say 1.5 and q99, as the values are."""
    bags = [str(BAGS / 'free_motion'), str(BAGS / 'collision_only')]
    args = ['calibrate', *bags, '--config', str(MOCK_DETECTOR), '--jobs', '1',
            '--factor', '1.5', '--quantile', '0.99']
    rows = cli_json(capsys, *args)['rows']
    assert all(r['suggested_threshold'] == pytest.approx(1.5 * r['free_max'], rel=1e-12)
               for r in rows)
    assert cli.main(args) == 0
    header = capsys.readouterr().out.splitlines()[1]
    assert '1.5 x max' in header and '1.5 x q99 ' in header and '1.2' not in header


def test_whitened_over_many_bags_estimates_one_covariance(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--statistic whitened: one covariance of all bags' samples, written with the threshold.

    The file holds 9 significant digits: compared to a relative 1e-8.
    """
    from nullspace_collision.bag_calibration import calibration_config
    from nullspace_collision.calibration import guarded_statistic
    from nullspace_collision.config import build_pipeline, load_detector_config

    target = tmp_path / 'detector.yaml'
    shutil.copy(MOCK_DETECTOR, target)
    bags = [BAGS / 'free_motion', BAGS / 'pick_and_place_free']
    data = cli_json(capsys, 'calibrate', *map(str, bags), '--config', str(MOCK_DETECTOR),
                    '--statistic', 'whitened', '--rule', 'chi2', '--write', str(target),
                    '--jobs', '1')
    written = load_detector_config(target)
    cfg = calibration_config(config=str(MOCK_DETECTOR))
    pipeline = build_pipeline(cfg)
    tau = np.concatenate([
        guarded_statistic(pipeline, *(getattr(s, f) for f in ('position', 'velocity',
                                                               'effort')))[2]
        for s in (read_joint_states(bag, None, cfg.joint_names) for bag in bags)])
    np.testing.assert_allclose(np.reshape(written.noise_covariance, (6, 6)),
                               noise_covariance(tau), rtol=1e-8, atol=0)
    assert written.statistic == 'whitened'
    assert written.threshold == pytest.approx(data['all']['written'], rel=1e-9)
    assert data['all']['written'] >= data['all']['chi2_threshold'] == data['all']['threshold']
    assert data['all']['bags'] == 2 and math.isfinite(data['all']['paper_threshold'])


def test_nothing_is_written_when_a_bag_fails(fleet_dir: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """A broken bag: its row says why, the threshold is still shown, the file is not written."""
    target = tmp_path / 'detector.yaml'
    code = cli.main(['calibrate', str(fleet_dir / 'robot1'), str(fleet_dir / 'broken'),
                     '--write', str(target), '--config', str(MOCK_DETECTOR), '--jobs', '2'])
    out = capsys.readouterr().out
    assert code == 1 and not target.exists()
    assert 'calibrate all 2 bags' in out and 'truncated' in out
    assert f'{target} not written' in out


@pytest.mark.parametrize('args, words', [
    (['analyze', '__FLEET__/nobody*'], ("BAG: '", "nobody*'", 'matches at least one bag')),
    (['calibrate', '__FLEET__/nobody*'], ('matches at least one bag',)),
    (['analyze', '__FLEET__', '--jobs', '0'], ('--jobs: 0', '>= 1')),
    (['calibrate', '__FLEET__', '--jobs', '-2'], ('--jobs: -2', '>= 1')),
    (['analyze', str(BAGS / 'free_motion'), '--jobs', '0'], ('--jobs: 0',)),
    (['analyze', '__FLEET__', '--scheduler', 'tcp://127.0.0.1:9'],
     ('--scheduler', 'tcp://127.0.0.1:9', 'reachable Dask scheduler')),
    (['calibrate', '__FLEET__', '--scheduler', 'tcp://'], ('--scheduler', "'tcp://'")),
    (['analyze', '__FLEET__', '--table', 'out.parquet'], ('--table', 'pyarrow')),
])
def test_bad_arguments_are_one_line_and_exit_2(
        fleet_dir: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        args: list[str], words: tuple[str, ...]) -> None:
    """No glob match, --jobs < 1, no scheduler there, a Parquet table: one line, exit 2."""
    monkeypatch.setattr('nullspace_collision.fleet_dask.SCHEDULER_TIMEOUT', 1.0)
    assert cli.main([a.replace('__FLEET__', str(fleet_dir / 'robot1')) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err, err
    for word in words:
        assert word in err


def test_jobs_and_scheduler_exclude_each_other(capsys: pytest.CaptureFixture[str]) -> None:
    """--jobs with --scheduler is a usage error: one line, exit 2."""
    with pytest.raises(SystemExit) as stop:
        cli.main(['analyze', str(BAGS / 'free_motion'), '--jobs', '2', '--scheduler', 'x'])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count('\n') == 1 and 'not allowed with' in err
