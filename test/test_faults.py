# SPDX-License-Identifier: BSD-3-Clause
"""Faults of a live system: the detector or the mock xArm killed and restarted under a stream.

The ``mock_xarm`` (collision-free motion, 100 Hz, motor currents) and the ``detector`` (the
shipped parameters with the mock's identified compensation, as ``demo`` runs them) are real
processes on a ROS domain of this module's own (loopback). A probe records the mock's
``joint_states`` and every detector output; each output is checked against the core pipeline
on the very input message it answers (matched by stamp).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import (
    ERROR,
    MOCK_MODULE,
    Probe,
    detector_command,
    leased_domain,
    module_command,
    open_context,
    ros_env,
    values,
)

from nullspace_collision.config import DetectorConfig, build_pipeline
from nullspace_collision.core.detector import DetectionPipeline
from nullspace_collision.detector_setup import detector_setup, write_ros_params
from nullspace_collision.nodes.conversions import JointStateReader, stamp_to_ns
from nullspace_collision.supervisor import Child

THRESHOLD = 30.0
STALE_TIMEOUT = 0.3
STREAM_TIMEOUT = 30.0
LOST = 'messages lost (sequence gaps)'


@dataclass
class Rig:
    """The running mock and detector, the probe, and the core pipeline for expected values."""

    mock: Child
    detector: Child
    probe: Probe
    core: DetectionPipeline
    reader: JointStateReader

    def expected(self, stamps: list[int]) -> np.ndarray:
        """Return the core's tau_n for the recorded inputs of ``stamps``."""
        inputs = {stamp_to_ns(m.header.stamp): m for m in self.probe.inputs}
        samples = [self.reader.read(inputs[s]) for s in stamps]
        return self.core.torques(np.array([s.q for s in samples]),
                                 np.array([s.dq for s in samples]),
                                 np.array([s.effort for s in samples])).tau_n

    def input_stamps(self) -> set[int]:
        """Return the stamps of the inputs the probe recorded."""
        return {stamp_to_ns(m.header.stamp) for m in self.probe.inputs}

    def check_outputs(self, first: int, inputs_from: int = 0) -> list[int]:
        """Every tau_n output from index ``first`` equals the core's; return their stamps.

        Outputs of inputs sent before the probe's own subscription matched the mock (from
        input index ``inputs_from`` on) cannot be checked: the probe never saw those inputs.
        Every later one must answer an input the probe recorded (waited for: the paths race).
        """
        self.probe.wait_until(lambda: len(self.probe.inputs) > inputs_from,
                              'the first recorded input')
        start = min(stamp_to_ns(m.header.stamp) for m in self.probe.inputs[inputs_from:])

        def checkable() -> list:  # type: ignore[type-arg]
            return [m for m in self.probe.tau_n[first:] if stamp_to_ns(m.header.stamp) >= start]

        # The probe may see its first input before the detector's answer to it arrives.
        self.probe.wait_until(lambda: bool(checkable()), 'an output of a recorded input')
        outputs = checkable()
        stamps = [stamp_to_ns(m.header.stamp) for m in outputs]
        self.probe.wait_until(lambda: set(stamps) <= self.input_stamps(),
                              'the inputs of every output')
        np.testing.assert_allclose([list(m.effort) for m in outputs], self.expected(stamps),
                                   atol=1e-9)
        return stamps

    def reported_lost(self, since: int) -> int:
        """Return the most inputs the detector reported lost in its diagnostics from ``since``.

        -1 before the first diagnostic that reports the count.
        """
        return max((int(values(s)[LOST]) for s in self.probe.diagnostics[since:]
                    if LOST in values(s)), default=-1)

    def wait_outputs(self, count: int, since: int) -> None:
        """Wait until ``count`` outputs arrived after index ``since``."""
        self.probe.wait_until(lambda: len(self.probe.tau_n) >= since + count,
                              f'{count} detector outputs', STREAM_TIMEOUT)


@pytest.fixture(scope='module')
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    """Start the mock and the detector and connect the probe."""
    logs = tmp_path_factory.mktemp('faults')
    config: DetectorConfig = detector_setup(threshold=THRESHOLD, scenario='free_motion').config
    config = config.with_changes({'stale_timeout': STALE_TIMEOUT, 'min_rate': 0.0})
    params = write_ros_params(config, Path(logs) / 'detector.yaml')
    for domain in leased_domain():
        env = ros_env(domain)
        context = open_context(domain)
        mock = Child('mock', module_command(MOCK_MODULE, 'scenario:=free_motion'), env,
                     Path(logs) / 'mock.log')
        detector = Child('detector', detector_command(params_file=params), env,
                         Path(logs) / 'detector.log')
        probe = Probe(context, publisher=False)
        core = build_pipeline(config)
        try:
            probe.connect()
            yield Rig(mock, detector, probe, core, JointStateReader(core.joint_names))
        finally:
            probe.close()
            detector.stop()
            mock.stop()
            context.try_shutdown()


def test_detector_restart_is_correct_at_once(rig: Rig) -> None:
    """A detector killed and restarted under the stream answers every message exactly.

    The input is best effort: an input lost on its way to the new process (a stalled CPU while
    discovery settles) has no output, and must be one the detector reports lost.
    """
    probe = rig.probe
    rig.wait_outputs(30, 0)
    rig.check_outputs(0)
    rig.detector.kill()
    assert not rig.detector.alive
    mark, since = len(probe.tau_n), len(probe.diagnostics)
    rig.detector.restart()
    rig.wait_outputs(50, mark)
    stamps = rig.check_outputs(mark)
    # From the first message the new process received on, every input has its output...
    first, last = min(stamps), max(stamps)
    sent = {stamp_to_ns(m.header.stamp) for m in probe.inputs
            if first <= stamp_to_ns(m.header.stamp) <= last}
    assert len(stamps) == len(set(stamps)) and set(stamps) <= sent
    # ... or is counted lost by the new process (its diagnostics, sequence gaps).
    missing = len(sent - set(stamps))
    probe.wait_until(lambda: rig.reported_lost(since) >= missing,
                     f'{missing} inputs without an output reported lost', STREAM_TIMEOUT)
    # Collision-free motion: once the input flows, the decisions are false.
    assert not np.any(np.linalg.norm(rig.expected(stamps), axis=-1) > THRESHOLD)
    probe.wait_until(lambda: probe.collision[-10:] == [False] * 10, 'quiet decisions')
    assert rig.mock.alive and rig.detector.alive


def test_mock_killed_goes_stale_and_recovers(rig: Rig) -> None:
    """Killing the mock gives a stale ERROR and fail-safe collisions; restarting it clears them."""
    probe = rig.probe
    rig.wait_outputs(10, len(probe.tau_n))
    since = len(probe.diagnostics)
    rig.mock.kill()
    status = probe.wait_diagnostic(ERROR, 'stale input', since=since, timeout=STREAM_TIMEOUT)
    assert f'stale_timeout {STALE_TIMEOUT:g} s' in status.message
    flags = len(probe.collision)
    probe.wait_until(lambda: len(probe.collision) >= flags + 3, 'fail-safe collisions')
    assert all(probe.collision[flags:])
    mark, inputs = len(probe.tau_n), len(probe.inputs)
    rig.mock.restart()
    rig.wait_outputs(30, mark)
    rig.check_outputs(mark, inputs)
    probe.wait_until(lambda: probe.collision[-10:] == [False] * 10, 'quiet decisions again')
    probe.wait_until(lambda: probe.last_level() != ERROR, 'the stale ERROR cleared',
                     STREAM_TIMEOUT)
    assert rig.detector.alive
