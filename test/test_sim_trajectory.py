# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the trajectory motion: timed joint trajectory files, read, checked and played."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from nullspace_collision.exceptions import ConfigError
from nullspace_collision.sim import Simulator, load_scenario, make_truth, step_collision
from nullspace_collision.sim.motion import TimedTrajectory
from nullspace_collision.sim.trajectory_file import FORMAT, header, read_trajectory

JOINTS = ('joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'joint6')
PERIOD = 4.0  # [s]
FILE_RATE = 50.0  # [Hz]
CENTRE = np.array([1.5708, -0.3, -0.7, 0.0, 1.0, 1.5708])  # tool-down home [rad]
AMPLITUDE = np.array([0.3, 0.15, 0.2, 0.25, 0.25, 0.5])  # [rad]
HARMONIC = np.array([1, 2, 1, 2, 2, 1])


def analytic(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return q = c + a (1 - cos(k w t))^2 and its derivatives: periodic, at rest at t = 0."""
    w = 2.0 * np.pi / PERIOD * HARMONIC
    x = np.asarray(t, dtype=float)[:, None] * w
    c, s = np.cos(x), np.sin(x)
    q = CENTRE + AMPLITUDE * (1.0 - c) ** 2
    dq = AMPLITUDE * 2.0 * (1.0 - c) * s * w
    ddq = AMPLITUDE * 2.0 * (s * s + (1.0 - c) * c) * w * w
    return q, dq, ddq


def write_csv(path: Path, *, rows: list[list[str]] | None = None,
              keys: dict[str, str] | None = None, head: list[str] | None = None) -> Path:
    """Write the analytic trajectory in the v1 format (``rows``, ``keys``, ``head`` replace)."""
    count = round(PERIOD * FILE_RATE)
    t = np.arange(count) / FILE_RATE
    q, dq, ddq = analytic(t)
    comments = {'format': FORMAT, 'joints': ' '.join(JOINTS), 'rate_hz': repr(FILE_RATE),
                'period': repr(PERIOD), 'generator': 'test (1 - cos)^2', **(keys or {})}
    lines = [f'# {k}: {v}' for k, v in comments.items() if v is not None]
    lines.append(','.join(head if head is not None else header(JOINTS)))
    data = np.concatenate([t[:, None], q, dq, ddq], axis=1)
    body = rows if rows is not None else [[repr(float(v)) for v in row] for row in data]
    lines += [','.join(row) for row in body]
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def good_rows() -> list[list[str]]:
    t = np.arange(round(PERIOD * FILE_RATE)) / FILE_RATE
    data = np.concatenate([t[:, None], *analytic(t)], axis=1)
    return [[repr(float(v)) for v in row] for row in data]


def scenario_file(folder: Path, trajectory: Path, **extra: object) -> Path:
    """Write a scenario playing ``trajectory`` (named relative to the scenario file)."""
    data = {'description': 'an analytic periodic trajectory', 'rate_hz': 100, 'cycles': 2,
            'motion': {'type': 'trajectory', 'file': trajectory.name}, **extra}
    path = folder / 'played.yaml'
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return path


@pytest.fixture(scope='module')
def model():
    return make_truth().model


def test_samples_on_the_file_grid_are_used_as_they_are(tmp_path, model):
    """At the file's rate the simulator's q, dq, ddq are the file's numbers, bit for bit."""
    path = write_csv(tmp_path / 'excitation.csv')
    segment = read_trajectory(path, model)
    assert isinstance(segment, TimedTrajectory) and segment.duration == pytest.approx(PERIOD)
    sim = Simulator(load_scenario(scenario_file(tmp_path, path)), noise=False,
                    rate_hz=FILE_RATE)
    run = sim.run(PERIOD)
    np.testing.assert_array_equal(run.q_true, segment.q)
    np.testing.assert_array_equal(run.dq_true, segment.dq)
    np.testing.assert_array_equal(run.ddq_true, segment.ddq)


def test_between_samples_the_quintic_hermite_is_exact_enough(tmp_path, model):
    """From a 50 Hz file at 100, 1000, 30 Hz: q within 1e-9 rad, dq 1e-7 rad/s, ddq 1e-5 rad/s².

    (Measured: 2e-11, 3e-9, 1.1e-6: the quintic Hermite's O(h^6), O(h^5), O(h^4).)
    """
    segment = read_trajectory(write_csv(tmp_path / 'excitation.csv'), model)
    for rate in (100.0, 1000.0, 30.0):
        t = np.arange(round(PERIOD * rate)) / rate
        q, dq, ddq = segment.evaluate(t)
        want = analytic(t)
        assert np.abs(q - want[0]).max() < 1e-9, rate
        assert np.abs(dq - want[1]).max() < 1e-7, rate
        assert np.abs(ddq - want[2]).max() < 1e-5, rate
    # and it is continuous across the period: the end is the start
    end = segment.evaluate(np.array([PERIOD - 1e-6, PERIOD]))
    np.testing.assert_allclose(end[0][1], CENTRE, atol=1e-12)
    np.testing.assert_allclose(end[0][0], CENTRE, atol=1e-9)


def test_played_torque_is_the_true_rnea_plus_friction(tmp_path):
    """The simulated torque of a trajectory scenario is RNEA_true + friction_true (1e-9)."""
    path = write_csv(tmp_path / 'excitation.csv')
    sim = Simulator(load_scenario(scenario_file(tmp_path, path)), noise=False)
    run = sim.run()
    truth = sim.truth
    expected = (truth.model.inverse_dynamics(run.q_true, run.dq_true, run.ddq_true)
                + truth.friction_torque(run.dq_true))
    np.testing.assert_allclose(run.tau, expected, rtol=0, atol=1e-9)
    assert np.abs(run.dq_true).max() > 0.5 and set(run.command.tolist()) == {1}


def test_a_step_collision_variant_keeps_the_trajectory(tmp_path):
    """step_collision re-parses the scenario: the file, resolved once, is still found."""
    path = write_csv(tmp_path / 'excitation.csv')
    sc = step_collision('link6', [0.0, 0.0, 0.02], [0.0, 0.0, 20.0], 1.0, 0.2,
                        scenario=load_scenario(scenario_file(tmp_path, path)))
    assert isinstance(sc.program[0], TimedTrajectory)
    assert sc.cycle_duration == pytest.approx(PERIOD)


def _bad_rows(edit):
    rows = good_rows()
    edit(rows)
    return rows


def _set(row: int, column: int, value: str):
    def edit(rows):
        rows[row][column] = value
    return edit


@pytest.mark.parametrize(('kwargs', 'where', 'words'), [
    ({'keys': {'format': 'csv-v0'}}, 'comment key format', FORMAT),
    ({'keys': {'joints': 'joint1 joint2'}}, 'comment key joints', 'in order'),
    ({'keys': {'joints': ' '.join(reversed(JOINTS))}}, 'comment key joints', 'in order'),
    ({'keys': {'rate_hz': 'fast'}}, 'comment key rate_hz', 'a number'),
    ({'keys': {'rate_hz': None}}, 'comment key rate_hz', 'before the header'),
    ({'keys': {'period': '4.005'}}, 'comment key period', 'whole number'),
    ({'head': ['t', *header(JOINTS)[1:-1], 'ddq.joint7']}, 'header (line 6), column 19',
     "'ddq.joint6'"),
    ({'rows': _bad_rows(_set(7, 3, 'nan'))}, 'row 7 (line 14), column q.joint3', 'finite'),
    ({'rows': _bad_rows(_set(7, 3, 'abc'))}, 'row 7 (line 14), column q.joint3', 'finite'),
    ({'rows': _bad_rows(_set(9, 0, '0.1'))}, 'row 9 (line 16), column t', 'monotone'),
    ({'rows': _bad_rows(_set(9, 0, '0.1805'))}, 'row 9 (line 16), column t', 'k / rate_hz'),
    ({'rows': _bad_rows(lambda r: r[4].pop())}, 'row 4 (line 11)', '19 columns'),
    ({'rows': _bad_rows(lambda r: r.pop())}, 'rows', '200 samples'),
    ({'rows': _bad_rows(_set(0, 8, '0.01'))}, 'row 0 (line 7), column dq.joint2', 'at rest'),
    ({'rows': _bad_rows(_set(0, 17, '-0.2'))}, 'row 0 (line 7), column ddq.joint5', 'at rest'),
    ({'rows': _bad_rows(_set(50, 3, '-5.0'))}, 'row 50 (line 57), column q.joint3',
     'joint limits'),
    ({'rows': _bad_rows(lambda r: [row.__setitem__(5, repr(float(row[5]) + 0.05 * k / 200))
                                   for k, row in enumerate(r)])},
     'row 199 (line 206), column q.joint5', 'closed'),
])
def test_bad_files_are_refused_naming_file_row_and_column(tmp_path, model, kwargs, where,
                                                          words):
    """Every violation of the format raises ConfigError naming the file and where."""
    path = write_csv(tmp_path / 'bad.csv', **kwargs)
    with pytest.raises(ConfigError) as err:
        read_trajectory(path, model)
    message = str(err.value)
    assert message.startswith(f'{path}: {where}:') and words in message, message


def test_a_missing_file_is_named_by_the_scenario(tmp_path):
    """A scenario naming a file that does not exist fails naming it, relative to the scenario."""
    path = scenario_file(tmp_path, tmp_path / 'missing.csv')
    with pytest.raises(ConfigError, match=str(tmp_path / 'missing.csv')):
        load_scenario(path)
