# SPDX-License-Identifier: BSD-3-Clause
"""Tests of config.py: the one loader from YAML / ROS parameters to a validated configuration."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
import re

import numpy as np
import pytest
from repo_files import CONFIG, MOCK_IDENTIFIED
import yaml

from nullspace_collision.config import (
    LIVE_PARAMETERS,
    PARAMETERS,
    SPECS,
    DetectorConfig,
    build_model,
    build_pipeline,
    check_value,
    load_detector_config,
    parameter_table,
    resolve_file,
    shipped_urdf,
)
from nullspace_collision.core.detector import (
    DEBOUNCE_RANGE,
    GAIN_LIMIT_RANGE,
    THRESHOLD_RANGE,
    CollisionDetector,
)
from nullspace_collision.exceptions import ConfigError, InvalidValue, NullspaceCollisionError


def make(**values: object) -> DetectorConfig:
    """Return the configuration of the defaults with ``values`` changed."""
    return DetectorConfig.from_mapping(values, source='test')


def test_parameter_table_matches_the_dataclass() -> None:
    """Every parameter in PARAMETERS is a field of DetectorConfig, and the other way round."""
    names = [spec.name for spec in PARAMETERS]
    assert names == [f.name for f in fields(DetectorConfig) if f.name != 'source']
    for fixed in ('robot_description_file', 'tip_frame', 'tcp_offset', 'joint_names',
                  'task_directions', 'task_frame', 'threshold', 'effort_unit',
                  'torque_constants', 'gravity_compensation', 'gravity_parameters',
                  'friction_compensation', 'friction_s', 'friction_alpha', 'debounce_samples',
                  'latch', 'stale_timeout', 'fail_safe'):
        assert fixed in names
    assert {'threshold', 'task_directions', 'debounce_samples', 'latch'} <= LIVE_PARAMETERS
    assert 'robot_description_file' not in LIVE_PARAMETERS
    assert 'joint_names' not in LIVE_PARAMETERS


def test_dataclass_is_derived_from_the_declaration() -> None:
    """Each field's type and the docstring's attribute list come from PARAMETERS."""
    hints = DetectorConfig.__annotations__
    assert hints['threshold'] is float and hints['debounce_samples'] is int
    assert hints['tcp_offset'] == tuple[float, ...]
    assert hints['joint_names'] == tuple[str, ...]
    assert hints['task_frame'].__args__ == ('base', 'tool')
    doc = DetectorConfig.__doc__ or ''
    for spec in PARAMETERS:
        assert f'        {spec.name}: {spec.ros_description()}.' in doc
    config = DetectorConfig.default()
    assert [getattr(config, s.name) for s in PARAMETERS] == [
        check_value(s.name, s.default) if s.name != 'robot_description_file'
        else str(shipped_urdf()) for s in PARAMETERS]


def test_detector_domains_are_declared_once() -> None:
    """The parameters of the core detector take their domain from core, which checks it too."""
    assert SPECS['threshold'].number is THRESHOLD_RANGE
    assert SPECS['debounce_samples'].number is DEBOUNCE_RANGE
    assert SPECS['gain_limit'].number is GAIN_LIMIT_RANGE
    for value in (0.0, -1.0, float('inf'), float('nan')):
        with pytest.raises(InvalidValue, match='^threshold') as by_config:
            make(threshold=value)
        with pytest.raises(InvalidValue, match='^threshold') as by_core:
            CollisionDetector(value)
        assert str(by_config.value) == str(by_core.value)


def test_parameter_table_has_a_row_per_parameter() -> None:
    """parameter_table() gives one Markdown row per parameter: default, unit, live, domain."""
    lines = parameter_table().splitlines()
    assert lines[0] == '| parameter | default | unit | live | accepted | meaning |'
    rows = {line.split(' | ')[0].strip('| `'): line for line in lines[2:]}
    assert list(rows) == [spec.name for spec in PARAMETERS]
    assert rows['threshold'].startswith('| `threshold` | `7.2` | N·m | yes | a number > 0 '
                                        '| collision threshold')
    assert rows['joint_names'].startswith('| `joint_names` | `[joint1, joint2, joint3, '
                                          'joint4, joint5, joint6]` | - | no |')
    assert "| `task_frame` | `base` | - | no | 'base' or 'tool' |" in rows['task_frame']
    for line in lines[2:]:
        assert line.count(' | ') == 5, line  # no stray | inside a cell


def test_defaults_build_the_paper_pipeline() -> None:
    """The defaults are the paper's (v = y, sigma = 7.2 N·m) on the shipped URDF."""
    config = DetectorConfig.default()
    assert Path(config.robot_description_file) == shipped_urdf()
    assert config.threshold == 7.2
    np.testing.assert_array_equal(config.directions, [[0.0], [1.0], [0.0], [0.0], [0.0], [0.0]])
    pipe = build_pipeline(config)
    assert pipe.joint_names == tuple(f'joint{i}' for i in range(1, 7))
    assert pipe.detector.threshold == 7.2


BAD_VALUES = [
    ('threshold', 0.0), ('threshold', -1.0), ('threshold', float('nan')),
    ('threshold', float('inf')), ('threshold', 'high'), ('threshold', True),
    ('tcp_offset', [0.0, 0.1]), ('tcp_offset', [0.0, 0.0, float('nan')]),
    ('tcp_offset', 'up'),
    ('task_directions', [0.0, 1.0, 0.0]), ('task_directions', [0.0] * 6),
    ('task_directions', [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0]),
    ('task_directions', [1.0] * 36), ('task_directions', []),
    ('task_frame', 'world'), ('effort_unit', 'volts'),
    ('gravity_compensation', 'magic'), ('debounce_samples', 0), ('debounce_samples', 2.5),
    ('debounce_samples', 10**6), ('latch', 'yes'), ('fail_safe', 1),
    ('stale_timeout', 0.0), ('stale_timeout', -0.1), ('gain_limit', 0.5),
    ('min_rate', -1.0), ('joint_names', []), ('joint_names', ['joint1', 'joint1']),
    ('joint_names', 'joint1'), ('tip_frame', ''), ('friction_compensation', 'on'),
]


@pytest.mark.parametrize(('name', 'value'), BAD_VALUES,
                         ids=[f'{n}={v!r}' for n, v in BAD_VALUES])
def test_bad_values_name_the_parameter_and_value(name: str, value: object) -> None:
    """Each out-of-domain value raises InvalidValue/ConfigError naming the parameter and value."""
    with pytest.raises((InvalidValue, ConfigError)) as info:
        make(**{name: value})
    text = str(info.value)
    assert text.startswith(name), text
    items = value if isinstance(value, list) and value else [value]
    assert any(str(item) in text for item in items), text


@pytest.mark.parametrize(('changes', 'name'), [
    ({'effort_unit': 'current'}, 'torque_constants'),
    ({'effort_unit': 'current', 'torque_constants': [10.0] * 5}, 'torque_constants'),
    ({'torque_constants': [10.0, 10.0, 6.4, 0.0, 6.4, 4.0]}, 'torque_constants'),
    ({'friction_compensation': True, 'torque_constants': [1.0] * 6, 'friction_s': [0.1] * 6,
      'friction_alpha': [50.0] * 6, 'friction_viscous': [0.5] * 5}, 'friction_viscous'),
    ({'friction_compensation': True}, 'torque_constants'),
    ({'friction_compensation': True, 'torque_constants': [1.0] * 6,
      'friction_s': [0.1] * 6}, 'friction_alpha'),
    ({'friction_compensation': True, 'torque_constants': [1.0] * 6,
      'friction_s': [-0.1] * 6, 'friction_alpha': [50.0] * 6}, 'friction_s'),
    ({'statistic': 'whitened', 'projection': 'orthogonal'}, 'noise_covariance'),
    ({'statistic': 'whitened', 'noise_covariance': [1.0] * 36}, 'projection'),
    ({'noise_covariance': [1.0] * 36}, 'noise_covariance'),
    ({'statistic': 'whitened', 'projection': 'orthogonal', 'noise_covariance': [1.0] * 30},
     'noise_covariance'),
    ({'gravity_compensation': 'identified'}, 'gravity_parameters'),
    ({'gravity_compensation': 'identified', 'gravity_parameters': 'no/such/file.yaml'},
     'gravity_parameters'),
])
def test_parameters_that_contradict_each_other(changes: dict, name: str) -> None:
    """Combinations that cannot work are refused, naming the parameter to fix."""
    with pytest.raises((InvalidValue, ConfigError), match=f'^{name}'):
        make(**changes)


def test_missing_urdf(tmp_path: Path) -> None:
    """A URDF path that does not exist is refused, naming robot_description_file and the path."""
    missing = tmp_path / 'nothing.urdf'
    with pytest.raises(ConfigError, match=f'^robot_description_file: .*{missing.name}'):
        make(robot_description_file=str(missing))


def test_malformed_urdf(tmp_path: Path) -> None:
    """A file that is not a URDF is refused when the model is built, naming the parameter."""
    bad = tmp_path / 'bad.urdf'
    bad.write_text('<robot name="x"><link name="a"/><joint name="j" type="revolute">',
                   encoding='utf-8')
    config = make(robot_description_file=str(bad))
    with pytest.raises(ConfigError, match='^robot_description_file: .*bad.urdf'):
        build_model(config)


def test_unknown_tip_frame() -> None:
    """A tip_frame that is not a frame of the URDF is refused, naming tip_frame and the value."""
    with pytest.raises(ConfigError, match="^tip_frame: 'link_tool'"):
        build_model(make(tip_frame='link_tool'))


@pytest.mark.parametrize('names', [
    ['joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'gripper'],
    ['joint1', 'joint2', 'joint3', 'joint4', 'joint5'],
    ['xarm_joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'joint6'],
])
def test_joint_names_must_be_the_urdf_joints(names: list[str]) -> None:
    """joint_names that are not the URDF's chain joints are refused, naming joint_names."""
    with pytest.raises(ConfigError, match='^joint_names: ') as info:
        build_pipeline(make(joint_names=names))
    strange = [n for n in names if not re.fullmatch(r'joint[1-6]', n)]
    assert (strange[0] if strange else 'joint6') in str(info.value)


def test_per_joint_lists_follow_joint_names() -> None:
    """Torque constants given in joint_names order reach the model in URDF order."""
    names = ['joint6', 'joint5', 'joint4', 'joint3', 'joint2', 'joint1']
    constants = [4.0, 6.1, 6.2, 6.3, 9.0, 10.0]
    pipe = build_pipeline(make(joint_names=names, effort_unit='current',
                               torque_constants=constants))
    np.testing.assert_array_equal(pipe.estimator.torque_constants, constants[::-1])


def test_integers_pass_for_numbers() -> None:
    """YAML integers are accepted where numbers are expected ([0, 1, 0, 0, 0, 0], 7)."""
    config = make(task_directions=[0, 1, 0, 0, 0, 0], threshold=7, tcp_offset=[0, 0, 0])
    assert config.threshold == 7.0 and isinstance(config.threshold, float)
    assert config.task_directions == (0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    assert check_value('debounce_samples', 3.0) == 3


def test_unknown_parameter_is_refused() -> None:
    """A misspelt parameter is an error naming it, not a silent default."""
    with pytest.raises(ConfigError, match="unknown parameter 'treshold'"):
        DetectorConfig.from_mapping({'treshold': 3.0})
    config = DetectorConfig.from_mapping({'treshold': 3.0, 'use_sim_time': True}, strict=False)
    assert config.threshold == 7.2


def test_with_changes_revalidates() -> None:
    """with_changes returns a validated copy and refuses bad values, leaving the original."""
    config = DetectorConfig.default()
    changed = config.with_changes({'threshold': 3.5, 'latch': True})
    assert (changed.threshold, changed.latch) == (3.5, True)
    with pytest.raises(InvalidValue, match='^threshold'):
        config.with_changes({'threshold': -2.0})
    assert config.threshold == 7.2
    assert DetectorConfig.from_mapping(config.to_parameters()) == config


def test_ros_parameter_file(tmp_path: Path) -> None:
    """A /** section is read, and the node's own section overrides it."""
    file = tmp_path / 'detector.yaml'
    file.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'threshold': 5.0, 'latch': True}},
        'detector': {'ros__parameters': {'threshold': 4.0}},
        'mock_xarm': {'ros__parameters': {'rate_hz': 250.0}},
    }), encoding='utf-8')
    config = load_detector_config(file)
    assert (config.threshold, config.latch) == (4.0, True)
    assert load_detector_config(file, node_name='other').threshold == 5.0


def test_plain_file_with_relative_paths(tmp_path: Path) -> None:
    """A plain mapping is read; relative file parameters are relative to the file."""
    (tmp_path / 'arm.urdf').write_text(shipped_urdf().read_text(encoding='utf-8'),
                                       encoding='utf-8')
    file = tmp_path / 'plain.yaml'
    file.write_text('robot_description_file: arm.urdf\nthreshold: 3\n', encoding='utf-8')
    config = load_detector_config(file)
    assert Path(config.robot_description_file) == (tmp_path / 'arm.urdf').resolve()
    build_pipeline(config)


@pytest.mark.parametrize(('text', 'pattern'), [
    ('threshold: [1, 2\n', 'not valid YAML at line'),
    ('- 1\n- 2\n', 'expected a mapping'),
    ('other_node:\n  ros__parameters:\n    threshold: 1.0\n', "no ros__parameters section"),
    ('/**:\n  ros__parameters:\n    thresold: 1.0\n', "unknown parameter 'thresold'"),
    ('/**:\n  ros__parameters:\n    threshold: -1.0\n', '^threshold: -1.0'),
])
def test_bad_files(tmp_path: Path, text: str, pattern: str) -> None:
    """Malformed or misspelt parameter files raise one clear error."""
    file = tmp_path / 'bad.yaml'
    file.write_text(text, encoding='utf-8')
    with pytest.raises(NullspaceCollisionError, match=pattern):
        load_detector_config(file)


def test_missing_file(tmp_path: Path) -> None:
    """A parameters file that does not exist is a ConfigError naming it."""
    with pytest.raises(ConfigError, match='nothing.yaml'):
        load_detector_config(tmp_path / 'nothing.yaml')


def test_shipped_parameter_file() -> None:
    """config/xarm6_detector.yaml loads, builds and sets the real arm's current input."""
    config = load_detector_config(CONFIG / 'xarm6_detector.yaml')
    assert config.effort_unit == 'current'
    assert config.unused_parameters() == []
    build_pipeline(config)
    text = (CONFIG / 'xarm6_detector.yaml').read_text(encoding='utf-8')
    assert len(re.findall(r'^\s*threshold\s*:', text, re.MULTILINE)) == 1


def test_package_uri() -> None:
    """package://nullspace_collision/... resolves into this package; others must exist."""
    path = resolve_file('package://nullspace_collision/config/xarm6.urdf', 'p')
    assert path == shipped_urdf()
    with pytest.raises(InvalidValue, match='^p: '):
        resolve_file('package://', 'p')
    with pytest.raises(InvalidValue, match='^p: '):
        resolve_file('package://no_such_package_here/x.urdf', 'p')


def test_identified_gravity_uses_the_file() -> None:
    """gravity_compensation identified takes torque constants and friction from the file."""
    config = make(gravity_compensation='identified', gravity_parameters=str(MOCK_IDENTIFIED),
                  effort_unit='current', friction_compensation=True,
                  torque_constants=[1.0] * 6, tcp_offset=[0.0, 0.0, 0.07])
    assert config.unused_parameters() == ['torque_constants']
    pipe = build_pipeline(config)
    file = yaml.safe_load(MOCK_IDENTIFIED.read_text(encoding='utf-8'))
    np.testing.assert_allclose(pipe.estimator.torque_constants, file['torque_constants'])
    assert pipe.estimator.gravity_choice == 'identified'
    assert pipe.estimator.friction is not None


def test_identified_file_without_friction(tmp_path: Path) -> None:
    """Friction asked for but absent from the identified file is refused, naming the file."""
    data = yaml.safe_load(MOCK_IDENTIFIED.read_text(encoding='utf-8'))
    del data['friction']
    file = tmp_path / 'no_friction.yaml'
    file.write_text(yaml.safe_dump(data), encoding='utf-8')
    config = make(gravity_compensation='identified', gravity_parameters=str(file),
                  effort_unit='current', friction_compensation=True)
    with pytest.raises(ConfigError, match='^gravity_parameters: .*no_friction.yaml.*friction'):
        build_pipeline(config)
    build_pipeline(config.with_changes({'friction_compensation': False}))


def test_identified_file_for_another_arm(tmp_path: Path) -> None:
    """An identified file whose kinematics fingerprint differs is refused, naming the file."""
    text = MOCK_IDENTIFIED.read_text(encoding='utf-8')
    file = tmp_path / 'other.yaml'
    file.write_text(re.sub(r'kinematics_sha256: \w+', 'kinematics_sha256: ' + 'ab' * 32, text),
                    encoding='utf-8')
    config = make(gravity_compensation='identified', gravity_parameters=str(file))
    with pytest.raises(ConfigError, match='^gravity_parameters: .*other.yaml'):
        build_pipeline(config)


def test_noise_covariance_follows_joint_names_into_model_order() -> None:
    """A covariance given in joint_names order reaches the core in the URDF's joint order."""
    names = [f'joint{i}' for i in (6, 5, 4, 3, 2, 1)]
    diagonal = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])  # per joint of ``names``
    covariance = np.diag(diagonal)
    covariance[0, 1] = covariance[1, 0] = 0.5  # joint6 with joint5
    pipe = build_pipeline(make(joint_names=names, statistic='whitened', projection='orthogonal',
                               noise_covariance=covariance.ravel().tolist()))
    got = pipe.projector.noise_covariance
    np.testing.assert_allclose(np.diag(got), diagonal[::-1], rtol=1e-12)
    assert got[5, 4] == pytest.approx(0.5) and got[0, 1] == pytest.approx(0.0, abs=1e-15)
    assert pipe.projector.projection == 'whitened'


def test_a_covariance_that_is_not_positive_definite_is_refused() -> None:
    """A noise_covariance with a negative eigenvalue stops the build, naming the parameter."""
    bad = -np.eye(6)
    with pytest.raises(InvalidValue, match='^noise_covariance.*positive definite'):
        build_pipeline(make(statistic='whitened', projection='orthogonal',
                            noise_covariance=bad.ravel().tolist()))


def test_orthogonal_projection_builds_a_gain_one_pipeline() -> None:
    """projection: orthogonal gives the orthogonal projector (gain 1) with the norm statistic."""
    pipe = build_pipeline(make(projection='orthogonal'))
    assert pipe.projector.projection == 'orthogonal' and pipe.projector.whitening is None


def test_signed_torque_constants_and_viscous_friction() -> None:
    """A negative K_tau reads its current with the opposite sign; friction still opposes motion."""
    signs = np.array([1.0, -1.0, 1.0, -1.0, 1.0, 1.0])
    constants = signs * np.array([10.0, 10.0, 6.4, 6.4, 6.4, 4.0])
    cfg = make(effort_unit='current', torque_constants=constants.tolist(),
               gravity_compensation='none', friction_compensation=True,
               friction_s=[0.2] * 6, friction_alpha=[100.0] * 6, friction_viscous=[0.5] * 6)
    est = build_pipeline(cfg).estimator
    np.testing.assert_allclose(est.motor_torque(np.ones(6)), constants)
    dq = np.full(6, 0.4)
    friction = est.friction_torque(dq)
    assert np.all(friction > 0.0)  # along the motion on every joint, whatever K's sign
    expected = np.abs(constants) * 0.2 * (1 / (1 + np.exp(-100.0 * 0.4)) - 0.5) + 0.5 * 0.4
    np.testing.assert_allclose(friction, expected, rtol=1e-12)
