# SPDX-License-Identifier: BSD-3-Clause
"""Shared fixtures: DDS on loopback, a ROS domain of each test's own, private rclpy contexts."""

from __future__ import annotations

from collections.abc import Iterator
import importlib.metadata
import os
from pathlib import Path

import pytest
from repo_files import XARM6_URDF

from nullspace_collision.supervisor import DomainLease

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('MPLBACKEND', 'Agg')


def example_robot_urdf(filename: str) -> Path:
    """Return a URDF installed by the ``example-robot-data`` distribution (no network)."""
    dist = importlib.metadata.distribution('example-robot-data')
    for entry in dist.files or ():
        if entry.name == filename and entry.suffix == '.urdf':
            return Path(str(dist.locate_file(entry)))
    raise FileNotFoundError(f'{filename} is not among the files of example-robot-data')


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """Return a ROS_DOMAIN_ID of this test's own, exported for child processes too."""
    lease = DomainLease()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture
def ros_context(ros_domain: int):
    """Return a private, initialised rclpy Context on the test's own domain."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        yield context
    finally:
        context.try_shutdown()


@pytest.fixture
def xarm6_urdf() -> Path:
    """Return the shipped xArm 6 URDF."""
    return XARM6_URDF
