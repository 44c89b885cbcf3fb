# SPDX-License-Identifier: BSD-3-Clause
"""The repository's files the tests read, one name each."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BAGS = REPO / 'bags'
CONFIG = REPO / 'config'
XARM6_URDF = CONFIG / 'xarm6.urdf'
#: the xArm 6's nominal detector parameters (URDF values, no identification).
NOMINAL = CONFIG / 'xarm6_nominal.yaml'
#: the mock's identified compensation (``identify`` on the sample bags).
MOCK_IDENTIFIED = CONFIG / 'identified' / 'xarm6_mock.yaml'
#: the detector's parameters for the mock (its compensation and calibrated threshold).
MOCK_DETECTOR = CONFIG / 'xarm6_mock_detector.yaml'
