# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.compensation_file: the identified-parameters YAML and sidecar."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from repo_files import MOCK_IDENTIFIED, XARM6_URDF
import yaml

from nullspace_collision.compensation_file import (
    CompensationParameters,
    kinematics_fingerprint,
    load_compensation,
    save_compensation,
)
from nullspace_collision.core.compensation import (
    FrictionParameters,
    GravityBasis,
    IdentifiedGravity,
)
from nullspace_collision.core.model import RobotModel
from nullspace_collision.exceptions import ConfigError
from nullspace_collision.payload_file import (
    PayloadSegment,
    load_payloads,
    payload_arrays,
    save_payloads,
)

K = np.array([10.0, 9.8, 6.6, 6.2, 6.5, 3.85])


@pytest.fixture(scope='module')
def model() -> RobotModel:
    return RobotModel.from_urdf(XARM6_URDF)


@pytest.fixture(scope='module')
def params(model: RobotModel) -> CompensationParameters:
    basis = GravityBasis.from_model(model)
    theta = basis.base_parameters(model.dynamic_parameters()) * 1.05
    friction = FrictionParameters.create(6, np.full(6, 0.3), np.full(6, 120.0), np.full(6, 0.4))
    flags = np.array([False, True, True, True, True, True])
    return CompensationParameters(
        joint_names=model.joint_names, torque_constants=K, torque_constants_identified=flags,
        friction=friction, gravity_basis=basis, gravity_parameters=theta, urdf='xarm6.urdf',
        kinematics_sha256=kinematics_fingerprint(model), gravity_names=basis.names(model),
        statistics={'gravity': {'rms_Nm': 0.1, 'std': [np.nan, 0.2]}},
        provenance={'tool': 'test'})


@pytest.fixture
def saved(tmp_path: Path, params: CompensationParameters) -> Path:
    return save_compensation(tmp_path / 'params.yaml', params)


def mutate(path: Path, change: Any) -> Path:
    data = yaml.safe_load(path.read_text())
    change(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_round_trip_keeps_every_value(saved: Path, params: CompensationParameters) -> None:
    """Saved and loaded parameters equal the originals, arrays bit for bit."""
    back = load_compensation(saved)
    assert back.joint_names == params.joint_names
    np.testing.assert_array_equal(back.torque_constants, params.torque_constants)
    np.testing.assert_array_equal(back.torque_constants_identified,
                                  params.torque_constants_identified)
    for name in ('s', 'alpha', 'viscous'):
        np.testing.assert_array_equal(getattr(back.friction, name), getattr(params.friction, name))
    np.testing.assert_array_equal(back.gravity_basis.base_columns,  # type: ignore[union-attr]
                                  params.gravity_basis.base_columns)  # type: ignore[union-attr]
    np.testing.assert_array_equal(back.gravity_basis.combination,  # type: ignore[union-attr]
                                  params.gravity_basis.combination)  # type: ignore[union-attr]
    np.testing.assert_array_equal(back.gravity_parameters, params.gravity_parameters)  # type: ignore[arg-type]
    assert back.statistics['gravity']['std'][0] is None  # NaN is written as null
    assert back.kinematics_sha256 == params.kinematics_sha256


def test_loaded_file_gives_the_same_estimator(saved: Path, params: CompensationParameters,
                                              model: RobotModel) -> None:
    """The estimator of a loaded file computes the same tau_ext as the original's."""
    rng = np.random.default_rng(1)
    q, dq, i = rng.uniform(-1, 1, (20, 6)), rng.normal(0, 0.2, (20, 6)), rng.normal(0, 1, (20, 6))
    a = params.estimator(model, 'current').estimate(q, dq, i)
    b = load_compensation(saved).estimator(model, 'current').estimate(q, dq, i)
    np.testing.assert_array_equal(a, b)
    gravity = IdentifiedGravity(model, params.gravity_basis, params.gravity_parameters)  # type: ignore[arg-type]
    expected = K * i - gravity.gravity(q) - params.estimator(model).friction_torque(dq)
    np.testing.assert_allclose(a, expected, atol=1e-12)


def test_estimator_falls_back_to_urdf_gravity_without_gravity_block(
        tmp_path: Path, params: CompensationParameters, model: RobotModel) -> None:
    """A file without gravity parameters gives URDF gravity; asking for identified fails."""
    path = save_compensation(tmp_path / 'nog.yaml',
                             params.replace(gravity_basis=None, gravity_parameters=None,
                                            gravity_names=()))
    loaded = load_compensation(path)
    assert loaded.estimator(model).gravity_choice == 'urdf'
    with pytest.raises(ConfigError, match='no identified gravity'):
        loaded.estimator(model, gravity='identified')


@pytest.mark.parametrize(('change', 'key'), [
    (lambda d: d.pop('torque_constants'), 'torque_constants'),
    (lambda d: d.__setitem__('format_version', 3), 'format_version'),
    (lambda d: d.__setitem__('torque_constants', [1.0] * 5), 'torque_constants'),
    (lambda d: d.__setitem__('torque_constants', [1.0, -2, 3, 4, 5, 6]), 'torque_constants'),
    (lambda d: d['friction'].__setitem__('s', [0.1] * 5 + ['x']), 'friction.s'),
    (lambda d: d['friction'].__setitem__('alpha', [-1.0] * 6), 'friction.alpha'),
    (lambda d: d['gravity'].__setitem__('parameters', [0.0] * 9), 'gravity.parameters'),
    (lambda d: d['gravity'].__setitem__('base_columns', [11, 11]), 'gravity'),
    (lambda d: d['gravity'].__setitem__('combination', [[0.0]]), 'gravity.combination'),
    (lambda d: d['gravity'].__setitem__('regressor', 'other'), 'gravity.regressor'),
    (lambda d: d['robot'].__setitem__('joint_names', ['a', 'a']), 'robot.joint_names'),
    (lambda d: d.__setitem__('thresholds', 3), 'thresholds'),
    (lambda d: d.__setitem__('effort_unit', 'volt'), 'effort_unit'),
    (lambda d: d.__setitem__('torque_constants_identified', [True]),
     'torque_constants_identified'),
])
def test_bad_files_name_the_key(saved: Path, change: Any, key: str) -> None:
    """Every malformed key raises ConfigError whose message names that key."""
    mutate(saved, change)
    with pytest.raises(ConfigError, match=key.replace('.', r'\.')):
        load_compensation(saved)


def test_missing_and_non_yaml_files_are_config_errors(tmp_path: Path) -> None:
    """A missing file and a file that is not YAML raise ConfigError with the path."""
    with pytest.raises(ConfigError, match='does not exist'):
        load_compensation(tmp_path / 'none.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: [1, 2\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_compensation(bad)


def _leaves(data: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    if isinstance(data, dict):
        return [p for k, v in data.items() for p in _leaves(v, (*path, k))]
    if isinstance(data, list):
        return [p for k, v in enumerate(data) for p in _leaves(v, (*path, k))] or [path]
    return [path]


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_fuzzed_files_load_or_raise_config_error(saved: Path, model: RobotModel,
                                                 data: st.DataObject) -> None:
    """Any value swapped for junk either loads (and builds an estimator) or is a ConfigError."""
    original = yaml.safe_load(saved.read_text())
    leaves = _leaves(original)
    where = data.draw(st.sampled_from(leaves))
    junk = data.draw(st.one_of(st.none(), st.booleans(), st.integers(-5, 100),
                               st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5),
                               st.lists(st.floats(-1, 1), max_size=3)))
    doc = copy.deepcopy(original)
    node = doc
    for step in where[:-1]:
        node = node[step]
    if where:
        node[where[-1]] = junk
    target = saved.with_name('fuzz.yaml')
    target.write_text(yaml.safe_dump(doc))
    try:
        loaded = load_compensation(target)
    except ConfigError:
        return
    try:
        loaded.estimator(model)
    except ConfigError:
        pass


def test_other_kinematics_are_refused(tmp_path: Path, saved: Path) -> None:
    """Parameters identified on the xArm 6 refuse a model with a longer upper arm."""
    text = XARM6_URDF.read_text().replace('<origin xyz="0.0535 -0.2845 0.0"',
                                    '<origin xyz="0.0535 -0.3045 0.0"')
    other = tmp_path / 'other.urdf'
    other.write_text(text)
    with pytest.raises(ConfigError, match='kinematics'):
        load_compensation(saved).estimator(RobotModel.from_urdf(other))


def test_fingerprint_ignores_inertias_but_not_kinematics(tmp_path: Path,
                                                         model: RobotModel) -> None:
    """Changing a link mass keeps the fingerprint; changing a joint origin changes it."""
    heavier = tmp_path / 'heavier.urdf'
    heavier.write_text(XARM6_URDF.read_text().replace('<mass value="2.2675"/>',
                                                      '<mass value="2.5"/>'))
    assert kinematics_fingerprint(RobotModel.from_urdf(heavier)) == kinematics_fingerprint(model)
    moved = tmp_path / 'moved.urdf'
    moved.write_text(XARM6_URDF.read_text().replace('xyz="0.0775 0.3425 0.0"',
                                                    'xyz="0.0775 0.35 0.0"'))
    assert kinematics_fingerprint(RobotModel.from_urdf(moved)) != kinematics_fingerprint(model)


def test_shipped_mock_parameters_load_and_fit_the_shipped_urdf(model: RobotModel) -> None:
    """config/identified/xarm6_mock.yaml loads, fits config/xarm6.urdf and gives finite tau_ext."""
    params = load_compensation(MOCK_IDENTIFIED)
    est = params.estimator(model, 'current')
    assert est.gravity_choice == 'identified'
    tau = est.estimate(np.zeros(6), np.zeros(6), np.zeros(6))
    assert np.all(np.isfinite(tau))
    assert not params.torque_constants_identified[0]


def test_detector_configuration_uses_the_file(tmp_path: Path) -> None:
    """The detector's build_estimator with gravity_compensation identified reads this format."""
    from nullspace_collision.config import DetectorConfig, build_estimator, build_model

    cfg = DetectorConfig.from_mapping({
        'effort_unit': 'current', 'torque_constants': [10, 10, 6.4, 6.4, 6.4, 4.0],
        'gravity_compensation': 'identified', 'gravity_parameters': str(MOCK_IDENTIFIED)})
    model = build_model(cfg)
    est = build_estimator(cfg, model)
    np.testing.assert_array_equal(est.torque_constants,
                                  load_compensation(MOCK_IDENTIFIED).torque_constants)


# -- payload sidecar ---------------------------------------------------------------------------
def test_payload_sidecar_round_trip(tmp_path: Path) -> None:
    """Segments written and read back are equal."""
    segs = (PayloadSegment(0.5, 2.5, 0.0), PayloadSegment(3.0, 5.0, 2.0, (0.05, 0.0, 0.06)))
    path = save_payloads(tmp_path / 'p.yaml', segs)
    assert load_payloads(path) == segs


def test_payload_arrays_mark_unlisted_times_unused() -> None:
    """Times outside every segment get NaN mass; inside, the segment's mass and CoM."""
    segs = (PayloadSegment(1.0, 2.0, 1.5, (0.1, 0.0, 0.0)),)
    mass, com = payload_arrays(segs, [0.5, 1.5, 2.5])
    assert np.isnan(mass[0]) and mass[1] == 1.5 and np.isnan(mass[2])
    np.testing.assert_array_equal(com[1], [0.1, 0.0, 0.0])


def test_overlapping_segments_are_refused() -> None:
    """Two segments covering the same time raise ConfigError naming both ranges."""
    segs = (PayloadSegment(0.0, 2.0, 0.0), PayloadSegment(1.0, 3.0, 1.0))
    with pytest.raises(ConfigError, match='overlap'):
        payload_arrays(segs, [0.0])


@pytest.mark.parametrize(('text', 'key'), [
    ('format_version: 1\nsegments: [{start: 2, end: 1, mass: 1}]\n', 'segments[0].end'),
    ('format_version: 1\nsegments: [{start: 0, end: 1, mass: -1}]\n', 'segments[0].mass'),
    ('format_version: 1\nsegments: [{start: 0, end: 1, mass: 1, com: [0, 0]}]\n',
     'segments[0].com'),
    ('format_version: 1\nsegments: [{start: 0, end: 1}]\n', 'segments[0].mass'),
    ('format_version: 3\nsegments: []\n', 'format_version'),
    ('format_version: 1\nsegments: [{start: 0, end: 1, mass: 1, kg: 2}]\n', 'segments[0].kg'),
])
def test_bad_payload_files_name_the_key(tmp_path: Path, text: str, key: str) -> None:
    """A malformed sidecar raises ConfigError naming the key."""
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match=key.replace('[', r'\[').replace(']', r'\]')
                       .replace('.', r'\.')):
        load_payloads(path)
