# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.calibration and the calibrate command's use of it."""

from __future__ import annotations

import json
from pathlib import Path
import shutil

import numpy as np
import pytest
from repo_files import BAGS, MOCK_DETECTOR

from nullspace_collision import cli
from nullspace_collision.bag.reader import read_joint_states
from nullspace_collision.calibration import (
    calibration_from_norms,
    chi2_threshold,
    noise_covariance,
)
from nullspace_collision.config import build_pipeline, load_detector_config
from nullspace_collision.exceptions import InvalidValue

#: Three postures held with 0, 1 and 2 kg, two of them near the wrist singularity.
NEAR_SINGULAR = BAGS / 'ident_torque_constants'


def calibrate_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:  # type: ignore[type-arg]
    """Run ``calibrate ... --json`` and return what it printed."""
    assert cli.main(['calibrate', *args, '--json']) == 0
    return json.loads(capsys.readouterr().out)


def flags_on(config_file: Path, bag: Path, threshold: float) -> tuple[int, int]:
    """Return (samples flagged, degraded samples) of the detector of ``config_file`` on ``bag``."""
    cfg = load_detector_config(config_file).with_changes({'threshold': threshold})
    pipe = build_pipeline(cfg)
    arrays = read_joint_states(bag, None, cfg.joint_names)
    order = pipe.model.joint_index(cfg.joint_names)
    q, dq, effort = (np.empty((len(arrays), 6)) for _ in range(3))
    q[:, order], dq[:, order], effort[:, order] = arrays.position, arrays.velocity, arrays.effort
    batch = pipe.process(q, dq, effort)
    return int(np.count_nonzero(batch.collision)), int(np.count_nonzero(batch.degraded))


def test_calibration_applies_the_conditioning_guard(capsys: pytest.CaptureFixture[str]) -> None:
    """Near a singularity the rule runs on ||tau_n|| / max(1, g / g_limit), as the detector.

    The threshold then flags no calibration sample, and is far below the 1.2 x max ||tau_n||
    that the degraded samples alone would set.
    """
    data = calibrate_json(capsys, str(NEAR_SINGULAR), '--config', str(MOCK_DETECTOR))
    flagged, degraded = flags_on(MOCK_DETECTOR, NEAR_SINGULAR, data['paper_threshold'])
    assert degraded > 100 and flagged == 0
    assert data['max_gain'] > 100.0
    cfg = load_detector_config(MOCK_DETECTOR)
    pipe = build_pipeline(cfg)
    arrays = read_joint_states(NEAR_SINGULAR, None, cfg.joint_names)
    raw = pipe.torques(arrays.position, arrays.velocity, arrays.effort).norm
    assert data['paper_threshold'] < 0.2 * 1.2 * float(raw.max())


def test_whitened_calibration_writes_a_file_the_detector_holds_to(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """--statistic whitened --write: the file has the covariance; no calibration sample flagged."""
    target = tmp_path / 'detector.yaml'
    shutil.copy(MOCK_DETECTOR, target)
    bag = BAGS / 'free_motion'
    data = calibrate_json(capsys, str(bag), '--config', str(target), '--statistic',
                          'whitened', '--write', str(target), '--rule', 'chi2')
    cfg = load_detector_config(target)
    assert cfg.statistic == 'whitened' and cfg.projection == 'orthogonal'
    assert len(cfg.noise_covariance) == 36
    assert data['chi2_threshold'] == pytest.approx(chi2_threshold(5))
    assert cfg.threshold == pytest.approx(data['written']) and data['rule'] == 'chi2'
    flagged, degraded = flags_on(target, bag, data['paper_threshold'])
    assert flagged == 0 and degraded == 0
    sigma = np.asarray(cfg.noise_covariance).reshape(6, 6)
    np.testing.assert_allclose(sigma, sigma.T, rtol=1e-8)
    assert np.all(np.linalg.eigvalsh(sigma) > 0.0)


def test_the_chi2_rule_needs_the_whitened_statistic(capsys: pytest.CaptureFixture[str]) -> None:
    """--rule chi2 on the norm statistic exits non-zero with one line naming the rule."""
    code = cli.main(['calibrate', str(BAGS / 'free_motion'), '--config', str(MOCK_DETECTOR),
                     '--rule', 'chi2'])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and 'rule' in err[0] and 'whitened' in err[0]


def test_noise_covariance_is_the_second_moment() -> None:
    """The estimate is E[tau tau^T] about zero (bias included), symmetric, and needs T > n."""
    rng = np.random.default_rng(3)
    sigma = np.diag([0.5, 0.2, 0.1]) + 0.02
    tau = rng.multivariate_normal([0.3, 0.0, -0.1], sigma, size=20_000)
    got = noise_covariance(tau)
    np.testing.assert_allclose(got, sigma + np.outer([0.3, 0.0, -0.1], [0.3, 0.0, -0.1]),
                               atol=0.01)
    np.testing.assert_array_equal(got, got.T)
    with pytest.raises(InvalidValue, match='more than 3'):
        noise_covariance(tau[:3])
    with pytest.raises(InvalidValue, match='singular'):
        noise_covariance(np.column_stack([tau[:, :2], np.zeros(len(tau))]))


def test_chi2_threshold_and_rule() -> None:
    """The chi-square rule is sqrt of the upper alpha quantile; its domain is checked."""
    assert chi2_threshold(5, 1e-6) == pytest.approx(np.sqrt(35.888186879), rel=1e-8)
    assert chi2_threshold(1, 0.0455) == pytest.approx(2.0, rel=1e-3)  # the 2-sigma level
    for dof, level in ((0, 1e-6), (5, 0.0), (5, 0.6)):
        with pytest.raises(InvalidValue):
            chi2_threshold(dof, level)
    t = np.arange(1000) * 0.01
    values = np.abs(np.random.default_rng(4).normal(size=1000))
    cal = calibration_from_norms(t, values, dof=5, chi2_level=1e-3)
    assert cal.threshold('chi2') == pytest.approx(chi2_threshold(5, 1e-3))
    assert cal.above_chi2 == int(np.count_nonzero(values > cal.chi2_threshold))
    with pytest.raises(InvalidValue, match='whitened'):
        calibration_from_norms(t, values).threshold('chi2')
