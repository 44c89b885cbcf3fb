# SPDX-License-Identifier: BSD-3-Clause
"""Tests of excitation.py and ``nullspace-collision excitation``: constraints, file, CLI."""

from __future__ import annotations

from functools import cache
import math
from pathlib import Path
import shlex

from conftest import example_robot_urdf
import numpy as np
import pytest
from repo_files import XARM6_URDF

from nullspace_collision import cli
from nullspace_collision.commands import excitation as excitation_command
from nullspace_collision.core.model import RobotModel
from nullspace_collision.exceptions import ConfigError, InvalidValue
from nullspace_collision.excitation import (
    TRAJECTORY_FORMAT,
    Excitation,
    ExcitationSettings,
    FourierSeries,
    Trajectory,
    _Parametrisation,
    base_columns,
    condition_number,
    design_excitation,
    dynamic_regressor,
    read_trajectory,
    write_trajectory,
)

START6 = (1.5708, -0.3, -0.7, 0.0, 1.0, 1.5708)
BOX6 = (-0.5, 0.5, 0.05, 0.75, 0.1, 0.8)
#: Small settings: a few seconds per design instead of the defaults' ten.
QUICK = {'period': 6.0, 'harmonics': 3, 'max_iterations': 15}
#: Tolerance of the limit checks [rad, rad/s, rad/s^2, m]: the scaling meets them exactly.
TOL = 1e-9


@cache
def xarm6() -> RobotModel:
    return RobotModel.from_urdf(XARM6_URDF)


@cache
def xarm7() -> RobotModel:
    return RobotModel.from_urdf(example_robot_urdf('xarm7.urdf'), tip_frame='link7')


@cache
def xarm6_design() -> tuple[ExcitationSettings, Excitation]:
    settings = ExcitationSettings(start=START6, box=BOX6, min_height=0.1, **QUICK)
    return settings, design_excitation(xarm6(), settings, rate_hz=100.0)


@cache
def xarm7_design() -> tuple[ExcitationSettings, Excitation]:
    settings = ExcitationSettings(start=(0.0, -0.2, 0.0, 0.6, 0.0, 0.8, 0.0), min_height=0.05,
                                  speed_factor=0.4, **QUICK)
    return settings, design_excitation(xarm7(), settings, rate_hz=250.0)


def _check_limits(model: RobotModel, settings: ExcitationSettings, traj: Trajectory) -> None:
    """Assert every limit on the samples, computed here from the model (not the module)."""
    lower = model.lower + settings.position_margin
    upper = model.upper - settings.position_margin
    assert np.all(traj.q >= lower - TOL) and np.all(traj.q <= upper + TOL)
    velocity = settings.speed_factor * model.velocity_limit
    acceleration = settings.speed_factor * np.broadcast_to(settings.max_acceleration, (model.n,))
    assert np.all(np.abs(traj.dq) <= velocity + TOL)
    assert np.all(np.abs(traj.ddq) <= acceleration + TOL)
    wrist = settings.wrist_frame or model.joint_names[-2]
    points = [model.tcp_pose(traj.q)[:, :3, 3], model.frame_pose(traj.q, wrist)[:, :3, 3]]
    if settings.box is not None:
        box = np.asarray(settings.box).reshape(3, 2)
        for p in points:
            assert np.all(p >= box[:, 0] - TOL) and np.all(p <= box[:, 1] + TOL)
    if settings.min_height is not None:
        for name in model.joint_names[2:]:
            points.append(model.frame_pose(traj.q, name)[:, :3, 3])
        for p in points:
            assert np.all(p[:, 2] >= settings.min_height - TOL)


# -- the series ------------------------------------------------------------------------------
def test_parametrisation_starts_at_rest_for_any_coefficients() -> None:
    """Every choice of the free coefficients gives a series at rest at the start at t = 0."""
    rng = np.random.default_rng(1)
    for harmonics in (2, 3, 5, 8):
        start = rng.uniform(-1.0, 1.0, 4)
        param = _Parametrisation(start, 7.0, harmonics)
        series = param.series(rng.standard_normal(4 * param.free))
        q, dq, ddq = series.evaluate([0.0, 7.0])
        np.testing.assert_allclose(q, [start, start], atol=1e-12)
        np.testing.assert_allclose(dq, 0.0, atol=1e-12)
        np.testing.assert_allclose(ddq, 0.0, atol=1e-12)


def test_series_derivatives_match_finite_differences() -> None:
    """The series' dq and ddq are the time derivatives of q and dq (central differences)."""
    rng = np.random.default_rng(2)
    series = FourierSeries(5.0, rng.standard_normal(3), rng.standard_normal((3, 4)),
                           rng.standard_normal((3, 4)))
    t, h = np.linspace(0.1, 4.9, 17), 1e-5
    q, dq, ddq = series.evaluate(t)
    qp, dqp, _ = series.evaluate(t + h)
    qm, dqm, _ = series.evaluate(t - h)
    np.testing.assert_allclose((qp - qm) / (2 * h), dq, atol=1e-7)
    np.testing.assert_allclose((dqp - dqm) / (2 * h), ddq, atol=1e-6)


def test_slowed_series_is_the_same_path_slower() -> None:
    """slowed(k): the same positions at k t, speeds divided by k, accelerations by k^2."""
    rng = np.random.default_rng(3)
    series = FourierSeries(4.0, rng.standard_normal(2), rng.standard_normal((2, 3)),
                           rng.standard_normal((2, 3)))
    slow = series.slowed(2.5)
    t = np.linspace(0.0, 4.0, 23)
    q, dq, ddq = series.evaluate(t)
    qs, dqs, ddqs = slow.evaluate(2.5 * t)
    assert slow.period == pytest.approx(10.0)
    np.testing.assert_allclose(qs, q, atol=1e-12)
    np.testing.assert_allclose(dqs, dq / 2.5, atol=1e-12)
    np.testing.assert_allclose(ddqs, ddq / 2.5 ** 2, atol=1e-12)


# -- the regressor ---------------------------------------------------------------------------
def test_regressor_reproduces_inverse_dynamics_with_armature_and_friction() -> None:
    """W [pi, Ia, fs, fv] equals RNEA + Ia ddq + fs (sigmoid - 1/2) + fv dq (1e-9 N·m)."""
    model = xarm6()
    rng = np.random.default_rng(4)
    q = rng.uniform(-1.0, 1.0, (5, model.n))
    dq, ddq = rng.uniform(-1.0, 1.0, (2, 5, model.n))
    armature, fs, fv = rng.uniform(0.1, 1.0, (3, model.n))
    w = dynamic_regressor(model, q, dq, ddq, friction_alpha=50.0)
    theta = np.concatenate([model.dynamic_parameters(), armature, fs, fv])
    expected = (model.inverse_dynamics(q, dq, ddq) + armature * ddq
                + fs * (1.0 / (1.0 + np.exp(-50.0 * dq)) - 0.5) + fv * dq)
    np.testing.assert_allclose(w @ theta, expected, atol=1e-9)


@pytest.mark.parametrize('name', ['xarm6', 'xarm7'])
def test_base_columns_span_every_column(name: str) -> None:
    """Base columns are independent and every other column lies in their span (1e-4)."""
    model = xarm6() if name == 'xarm6' else xarm7()
    cols = base_columns(model)
    rng = np.random.default_rng(5)
    q = rng.uniform(np.maximum(model.lower, -np.pi), np.minimum(model.upper, np.pi),
                    (200, model.n))
    dq, ddq = rng.uniform(-1.0, 1.0, (2, 200, model.n))
    stack = dynamic_regressor(model, q, dq, ddq).reshape(-1, 13 * model.n)
    assert condition_number(stack[:, cols]) < 1e5
    coef, *_ = np.linalg.lstsq(stack[:, cols], stack, rcond=None)
    resid = np.linalg.norm(stack - stack[:, cols] @ coef, axis=0)
    scale = np.maximum(np.linalg.norm(stack, axis=0), 1e-12 * np.linalg.norm(stack))
    assert np.all(resid / scale < 1e-4)


def test_condition_number_ignores_column_scale() -> None:
    """Orthogonal columns of any scale give 1; a repeated or zero column is singular."""
    q, _ = np.linalg.qr(np.random.default_rng(6).standard_normal((20, 4)))
    assert condition_number(q * [1.0, 1e3, 1e-3, 7.0]) == pytest.approx(1.0, abs=1e-12)
    assert condition_number(np.column_stack([q, q[:, 0]])) > 1e12  # inf up to rounding
    assert condition_number(np.zeros((5, 2))) == math.inf


# -- the design ------------------------------------------------------------------------------
@pytest.mark.parametrize('robot', ['xarm6', 'xarm7'])
def test_design_starts_at_rest_and_stays_inside_every_limit(robot: str) -> None:
    """Row 0 is the start at rest, the series is periodic, and every sample meets the limits."""
    model = xarm6() if robot == 'xarm6' else xarm7()
    settings, excitation = xarm6_design() if robot == 'xarm6' else xarm7_design()
    traj = excitation.trajectory
    assert traj.joint_names == model.joint_names and traj.q.shape == (traj.t.size, model.n)
    assert np.array_equal(traj.q[0], np.asarray(settings.start))
    assert not np.any(traj.dq[0]) and not np.any(traj.ddq[0])
    q, dq, ddq = excitation.series.evaluate([0.0, traj.period])
    np.testing.assert_allclose(q, [settings.start] * 2, atol=1e-12)
    np.testing.assert_allclose(np.vstack([dq, ddq]), 0.0, atol=1e-12)
    ends = excitation.series.evaluate([traj.period - 1.0 / traj.rate_hz])
    np.testing.assert_allclose(ends[0][0], traj.q[-1], atol=1e-12)
    _check_limits(model, settings, traj)
    assert excitation.margins.least >= -TOL
    assert np.all(excitation.margins.peak_velocity > 0.1)  # every joint moves


@pytest.mark.parametrize('robot', ['xarm6', 'xarm7'])
def test_optimised_condition_number_beats_the_naive_one(robot: str) -> None:
    """The optimised trajectory's condition number is under half the naive start's."""
    model = xarm6() if robot == 'xarm6' else xarm7()
    settings, excitation = xarm6_design() if robot == 'xarm6' else xarm7_design()
    traj = excitation.trajectory
    assert excitation.condition_number < 0.5 * excitation.naive_condition_number
    w = dynamic_regressor(model, traj.q, traj.dq, traj.ddq, settings.friction_alpha)
    again = condition_number(w.reshape(-1, 13 * model.n)[:, excitation.columns])
    assert again == pytest.approx(excitation.condition_number, rel=1e-6)


def test_design_is_deterministic_for_a_seed() -> None:
    """The same seed gives the same samples; another seed gives another trajectory."""
    quick = {**QUICK, 'harmonics': 2, 'max_iterations': 4}
    runs = [design_excitation(xarm6(), ExcitationSettings(start=START6, seed=seed, **quick))
            for seed in (7, 7, 8)]
    assert np.array_equal(runs[0].trajectory.q, runs[1].trajectory.q)
    assert not np.allclose(runs[0].trajectory.q, runs[2].trajectory.q, atol=1e-3)


def test_slow_down_stretches_the_period() -> None:
    """slow_down k: period k T, and the same peaks divided by k and k^2 as the fast design."""
    quick = {**QUICK, 'harmonics': 2, 'max_iterations': 4}
    fast = design_excitation(xarm6(), ExcitationSettings(start=START6, **quick))
    slow = design_excitation(xarm6(), ExcitationSettings(start=START6, slow_down=2.0, **quick))
    assert slow.trajectory.period == pytest.approx(2 * fast.trajectory.period)
    assert slow.trajectory.t.size == 2 * fast.trajectory.t.size
    # The same path up to the final scaling into the limits, which sees twice the samples
    # (and the peaks of twice the samples: 1e-3).
    np.testing.assert_allclose(slow.trajectory.q[::2], fast.trajectory.q, atol=1e-5)
    np.testing.assert_allclose(slow.margins.peak_velocity,
                               fast.margins.peak_velocity / 2.0, rtol=1e-3)
    np.testing.assert_allclose(slow.margins.peak_acceleration,
                               fast.margins.peak_acceleration / 4.0, rtol=1e-3)


@pytest.mark.parametrize(('change', 'field'), [
    ({'start': (0.0, 0.0, -0.7, 0.0, 1.0, 6.25)}, 'start'),  # joint 6 inside the margin
    ({'start': (1.5708, -0.3, -0.7, 0.0)}, 'start'),
    ({'box': (0.5, -0.5, 0.05, 0.75, 0.1, 0.8)}, 'box'),
    ({'box': (-0.5, 0.5, 0.5, 0.75, 0.1, 0.8)}, 'start'),  # the start is outside this box
    ({'harmonics': 1}, 'harmonics'),
    ({'speed_factor': 1.5}, 'speed_factor'),
    ({'period': float('nan')}, 'period'),
    ({'max_acceleration': (1.0, 2.0)}, 'max_acceleration'),
    ({'position_margin': 4.0}, 'position_margin'),
])
def test_bad_settings_name_the_field(change: dict, field: str) -> None:
    """Invalid settings raise InvalidValue or DimensionMismatch naming the field."""
    values = {'start': START6, 'box': BOX6, **change}
    with pytest.raises((InvalidValue, ValueError)) as info:
        design_excitation(xarm6(), ExcitationSettings(**values))
    assert str(info.value).startswith(field)


# -- the file --------------------------------------------------------------------------------
def test_file_round_trips_and_follows_the_format(tmp_path: Path) -> None:
    """The file reads back bit for bit and its text is exactly the format's."""
    _, excitation = xarm6_design()
    traj = excitation.trajectory
    path = write_trajectory(tmp_path / 'sub' / 'traj.csv', traj, {'seed': 0, 'note': 'a b'})
    back = read_trajectory(path)
    assert back.joint_names == traj.joint_names
    assert back.rate_hz == traj.rate_hz and back.period == traj.period
    for name in ('t', 'q', 'dq', 'ddq'):
        assert np.array_equal(getattr(back, name), getattr(traj, name))
    assert back.comments == {'seed': '0', 'note': 'a b'}
    lines = path.read_text(encoding='utf-8').splitlines()
    assert lines[:4] == [f'# format: {TRAJECTORY_FORMAT}',
                         '# joints: joint1 joint2 joint3 joint4 joint5 joint6',
                         '# rate_hz: 100.0', '# period: 6.0']
    header = lines.index(next(line for line in lines if not line.startswith('# ')))
    names = traj.joint_names
    assert lines[header].split(',') == ['t', *[f'{k}.{j}' for k in ('q', 'dq', 'ddq')
                                               for j in names]]
    rows = lines[header + 1:]
    assert len(rows) == round(6.0 * 100.0) == 600
    for k, row in enumerate(rows[::97]):
        cells = row.split(',')
        assert len(cells) == 1 + 3 * len(names)
        assert all(repr(float(cell)) == cell for cell in cells)
        assert float(cells[0]) == (97 * k) / 100.0


@pytest.mark.parametrize(('edit', 'message'), [
    (lambda s: s.replace(TRAJECTORY_FORMAT, 'other-v2'), 'expected'),
    (lambda s: s.replace('# rate_hz: 100.0\n', ''), 'rate_hz'),
    (lambda s: s.replace(',q.joint1,', ',q.joint_1,'), 'header'),
    (lambda s: s.rsplit('\n', 2)[0] + '\n', 'samples'),
    (lambda s: s.replace('\n0.01,', '\n0.011,'), 'k / rate_hz'),
    (lambda s: s.replace('# period:', '#period:'), 'comment'),
])
def test_reader_rejects_a_malformed_file(tmp_path: Path, edit, message: str) -> None:
    """A file that departs from the format raises ConfigError saying what is wrong."""
    _, excitation = xarm6_design()
    path = write_trajectory(tmp_path / 'good.csv', excitation.trajectory)
    bad = tmp_path / 'bad.csv'
    bad.write_text(edit(path.read_text(encoding='utf-8')), encoding='utf-8')
    with pytest.raises(ConfigError, match=message):
        read_trajectory(bad)


# -- the command -----------------------------------------------------------------------------
def test_command_writes_the_file_and_the_plot(tmp_path: Path, capsys) -> None:
    """The command with --rate 250 writes a readable 250 Hz file, its plot and a summary."""
    out = tmp_path / 'x.csv'
    argv = ['excitation', '-o', str(out), '--rate', '250', '--period', '6', '--harmonics', '3',
            '--iterations', '10', '--progress']
    assert cli.main(argv) == 0
    printed = capsys.readouterr()
    assert 'condition number' in printed.out and 'optimising [' in printed.err
    traj = read_trajectory(out)
    assert traj.rate_hz == 250.0 and traj.t.size == 1500
    assert traj.comments['command'] == ('nullspace-collision excitation -o ' + str(out)
                                        + ' --rate 250 --period 6 --harmonics 3 '
                                        '--iterations 10')
    assert float(traj.comments['condition_number']) < float(
        traj.comments['naive_condition_number'])
    assert out.with_suffix('.png').stat().st_size > 10_000
    settings = ExcitationSettings(start=START6, box=BOX6, min_height=0.1, period=6.0,
                                  harmonics=3)
    _check_limits(xarm6(), settings, traj)


@pytest.mark.parametrize(('args', 'option'), [
    (['--start', '1,2,3'], '--start'),
    (['--start', '1,x'], '--start'),
    (['--start', '0,0,-0.7,0,1,6.25'], '--start'),
    (['--box', '0.5,-0.5,0,1,0,1'], '--box'),
    (['--rate', '7.77'], '--rate'),
    (['--rate', '0'], '--rate'),
    (['--speed-factor', '2'], '--speed-factor'),
    (['--harmonics', '1'], '--harmonics'),
    (['--harmonics', 'five'], '--harmonics'),
    (['--max-acceleration', '1,2'], '--max-acceleration'),
    (['--tip-frame', 'nope'], '--tip-frame'),
    (['--urdf', 'missing.urdf', '--start', '0'], 'missing.urdf'),
    (['--urdf', str(XARM6_URDF)], '--start'),
])
def test_command_rejects_bad_options_with_one_line(tmp_path: Path, capsys, args: list[str],
                                                   option: str) -> None:
    """A bad option exits 2 with one stderr line naming it, and writes nothing."""
    out = tmp_path / 'x.csv'
    with pytest.raises(SystemExit) as info:
        code = cli.main(['excitation', '-o', str(out), *args])
        raise SystemExit(code)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and option in err and 'Traceback' not in err
    assert not out.exists()


def test_command_comment_reproduces_the_options() -> None:
    """The file's command line parses back to the same options, negative lists included."""
    argv = ['excitation', '-o', 'out dir/x.csv', '--start=-1.2345678901,0,-0.7,0,1,1.5708',
            '--box=-0.4,0.4,-0.1,0.7,0.1,0.8', '--min-height', 'none', '--rate', '250',
            '--max-acceleration', '8,9,10,11,12,13', '--seed', '3', '--slow-down', '2.5']
    parser = cli.build_parser()
    args = parser.parse_args(argv)
    line = excitation_command._command_line(args, args.defaults)
    words = shlex.split(line)
    assert words[:2] == ['nullspace-collision', 'excitation']
    again = parser.parse_args(words[1:])
    for name in ('output', 'start', 'box', 'min_height', 'rate', 'max_acceleration', 'seed',
                 'slow_down', 'period', 'harmonics', 'urdf'):
        assert getattr(again, name) == getattr(args, name), name


@pytest.mark.parametrize('rate', [100, 250])
def test_shipped_trajectories_follow_the_format_and_the_limits(rate: int) -> None:
    """A shipped file is the default command's, starts at rest and meets the default limits."""
    path = XARM6_URDF.parent / 'excitation' / f'xarm6_{rate}hz.csv'
    traj = read_trajectory(path)
    assert traj.rate_hz == rate and traj.period == 10.0 and traj.t.size == 10 * rate
    assert traj.comments['command'] == (f'nullspace-collision excitation -o '
                                        f'config/excitation/xarm6_{rate}hz.csv --rate {rate} '
                                        f'--tcp-offset 0,0,0.07')
    assert np.array_equal(traj.q[0], START6) and not np.any(traj.dq[0]) and not np.any(
        traj.ddq[0])
    settings = ExcitationSettings(start=START6, box=BOX6, min_height=0.1)
    _check_limits(xarm6(), settings, traj)
    assert float(traj.comments['condition_number']) < 0.1 * float(
        traj.comments['naive_condition_number'])
