# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nodes/startup.py: a failed rclpy start-up is told in one line."""

from __future__ import annotations

from pathlib import Path

from nullspace_collision.nodes.startup import init_ros, params_file_problem


def test_params_file_problems(tmp_path: Path) -> None:
    """A missing, malformed or section-less params file is named with what is wrong."""
    missing = tmp_path / 'none.yaml'
    assert params_file_problem(str(missing)) == (
        f'--params-file: {str(missing)!r} cannot be read (No such file or directory)')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters: [1, 2\n', encoding='utf-8')
    problem = params_file_problem(str(bad))
    assert problem is not None
    assert problem.startswith(f'--params-file: {str(bad)!r} is not valid YAML at line ')
    plain = tmp_path / 'plain.yaml'
    plain.write_text('threshold: 3.0\n', encoding='utf-8')
    assert params_file_problem(str(plain), 'mock_xarm') == (
        f'--params-file: {str(plain)!r} is not a ROS parameters file, expected "/**:" or '
        f'"mock_xarm:" sections with "ros__parameters:" mappings')
    good = tmp_path / 'good.yaml'
    good.write_text('/**:\n  ros__parameters:\n    threshold: 3.0\n', encoding='utf-8')
    assert params_file_problem(str(good)) is None


def test_unknown_ros_arguments_are_listed() -> None:
    """A refusal of unknown ROS arguments by rcl becomes one line listing them."""
    assert init_ros(['x', '--ros-args', '--bogus', '-x']) == (
        'unknown ROS arguments: --bogus -x (after --ros-args only ROS arguments go)')


def test_rcl_errors_lose_their_source_locations() -> None:
    """A malformed rule is reported in rcl's words, without its C source locations."""
    problem = init_ros(['x', '--ros-args', '-p', 'threshold'])
    assert problem is not None
    assert problem.startswith("failed to initialize rcl: Couldn't parse parameter override "
                              "rule: '-p threshold'")
    assert ' at /' not in problem and '.c:' not in problem


def test_a_bad_params_file_stops_before_rcl(tmp_path: Path) -> None:
    """init_ros checks --params-file itself and says which file is wrong."""
    missing = tmp_path / 'none.yaml'
    problem = init_ros(['x', '--ros-args', '--params-file', str(missing)])
    assert problem is not None and problem.startswith('--params-file: ')
    assert 'none.yaml' in problem
