# SPDX-License-Identifier: BSD-3-Clause
"""What :func:`nullspace_collision.analysis.analyze` finds over a recording, as plain records.

:class:`Analysis` holds the detection :class:`Event` runs, one :class:`CollisionOutcome` per
ground-truth collision and the :class:`ManipulationPhase` runs; ``analysis`` re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .core.isolation import Contact

__all__ = ['Analysis', 'CollisionOutcome', 'Event', 'ManipulationPhase']


@dataclass(frozen=True)
class Event:
    """A run of samples the detector flagged as a collision.

    Attributes:
        start, stop: sample indices, ``[start, stop)``.
        start_s, end_s: times of the first and the last flagged sample [s from the start].
        peak_index: the sample of the largest ``||tau_n||`` in the run.
        peak_s: its time [s].
        peak_norm: ``||tau_n||`` there [N·m].
        threshold: the effective threshold there [N·m].
        tau_n: the null-space torque there, model joint order [N·m].
        tau_ext: the compensated joint torque there [N·m].
        command: the command number there (None without ground truth).
        collision: whether a ground-truth collision overlaps (None without ground truth).
        manipulation: whether a manipulation force acts during the run (None without it).
        channels: the channels that fired during the run, OR of their bits
            (:mod:`~nullspace_collision.core.task_force`; 0 when not known).
        contact: the link hit and the force, isolated at the peak (None when not asked or
            not known).
    """

    start: int
    stop: int
    start_s: float
    end_s: float
    peak_index: int
    peak_s: float
    peak_norm: float
    threshold: float
    tau_n: tuple[float, ...]
    tau_ext: tuple[float, ...]
    command: int | None
    collision: bool | None
    manipulation: bool | None
    channels: int = 0
    contact: Contact | None = None

    @property
    def samples(self) -> int:
        """Samples flagged."""
        return self.stop - self.start


@dataclass(frozen=True)
class CollisionOutcome:
    """What the detector did about one ground-truth collision (a run of collision samples).

    Attributes:
        start, stop: sample indices of the collision force, ``[start, stop)``.
        start_s, end_s: times of its first and last sample [s].
        peak_force: largest collision force [N] (None without the wrench topic).
        peak_norm: largest ``||tau_n||`` during it [N·m].
        command: the command number at its start (None without that topic).
        detected: whether a flagged sample falls in ``[start, stop + debounce - 1)``.
        detection_index: the first such sample (None if missed).
        delay_samples: ``detection_index - start``.
        delay_ms: the same in time, from the stamps [ms].
        force_at_detection: the collision force at the detection [N].
        event: index of the :class:`Event` that detected it.
    """

    start: int
    stop: int
    start_s: float
    end_s: float
    peak_force: float | None
    peak_norm: float
    command: int | None
    detected: bool
    detection_index: int | None
    delay_samples: int | None
    delay_ms: float | None
    force_at_detection: float | None
    event: int | None


@dataclass(frozen=True)
class ManipulationPhase:
    """A run of samples where the tool's force acts and no collision force does (ground truth).

    Attributes:
        start, stop: sample indices, ``[start, stop)``.
        start_s, end_s: times of its first and last sample [s].
        command: the command number at its start (None without that topic).
        peak_force: largest manipulation force [N].
        peak_norm: largest ``||tau_n||`` during it [N·m].
        flagged_samples: samples the detector flagged during it (each a false alarm's).
    """

    start: int
    stop: int
    start_s: float
    end_s: float
    command: int | None
    peak_force: float
    peak_norm: float
    flagged_samples: int


@dataclass(frozen=True)
class Analysis:
    """The findings over a recording (see the module docstring).

    Attributes:
        samples: joint states analysed.
        duration_s: time covered [s].
        rate_hz: median sample rate [Hz].
        joint_names: model joint order of every per-joint tuple.
        velocity_source: ``'bag'`` or ``'estimated'``.
        max_norm: largest ``||tau_n||`` of the whole recording [N·m].
        max_norm_s: when [s].
        free_basis: what counts as collision-free: ``'ground truth'`` or ``'outside
            detection events'``.
        free_samples: how many samples that is.
        free_max_norm: largest ``||tau_n||`` over them [N·m] (None if there are none).
        free_max_s: when [s].
        free_max_command: the command number then (None without that topic).
        events: the detection events, in time order.
        collisions: one outcome per ground-truth collision (empty without ground truth).
        missed: indices into :attr:`collisions` of those not detected.
        false_alarms: indices into :attr:`events` of those that overlap no collision
            (only with ground truth).
        suggested: the paper's rule on the collision-free samples (a
            :class:`~nullspace_collision.calibration.Calibration`), or None.
        degraded_samples: samples whose threshold the conditioning guard raised.
        ground_truth: whether the bag had the collision ground truth.
        manipulations: the manipulation phases (empty without the manipulation wrench).
    """

    samples: int
    duration_s: float
    rate_hz: float
    joint_names: tuple[str, ...]
    velocity_source: str
    max_norm: float
    max_norm_s: float
    free_basis: str
    free_samples: int
    free_max_norm: float | None
    free_max_s: float | None
    free_max_command: int | None
    events: tuple[Event, ...]
    collisions: tuple[CollisionOutcome, ...]
    missed: tuple[int, ...]
    false_alarms: tuple[int, ...]
    suggested: Any
    degraded_samples: int
    ground_truth: bool
    manipulations: tuple[ManipulationPhase, ...] = ()
