# SPDX-License-Identifier: BSD-3-Clause
"""One bag through the detector: read it, run the batch engine, find what happened.

:func:`analyze_bag` is what ``nullspace-collision analyze BAG`` runs; :func:`analysis_row` the
same on one bag of many, reduced to its row of the table
(:mod:`nullspace_collision.fleet_table`). It is the per-bag function of
:func:`~nullspace_collision.fleet.map_bags`: a module-level function whose arguments pickle, so
that it runs alike in this process, in worker processes and on a Dask cluster.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .analysis import Analysis, Recording, analyze, read_recording, run_engine
from .config import build_model, build_pipeline
from .core.detector import PAPER_SAFETY_FACTOR, BatchResult
from .detector_setup import DetectorSetup
from .fleet_table import iso_time, robot_name
from .progress import Progress

__all__ = ['analysis_row', 'analyze_bag']


def analyze_bag(bag: str | Path, setup: DetectorSetup, *, topic: str | None = None,
                progress: bool | Progress = False) -> tuple[Recording, BatchResult, Analysis]:
    """Read ``bag``, run the batch engine with ``setup`` and return what it found.

    Args:
        bag: the rosbag2 bag.
        setup: the detector configuration.
        topic: the JointState topic (None: the reader's choice).
        progress: show progress on stderr, or the progress line to show it on.

    Raises:
        BagFormatError: the bag cannot be read or has no usable joint states.
        ConfigError: the configuration does not fit the bag's joints.
    """
    bar = progress if isinstance(progress, Progress) else Progress(progress)
    try:
        cfg = setup.config
        model = build_model(cfg)
        recording = read_recording(bag, model, cfg.joint_names, topic=topic,
                                   on_topic=bar.topic)
        pipeline = build_pipeline(cfg, model)
        result = run_engine(pipeline, recording, on_progress=bar.samples)
    finally:
        bar.close()
    found = analyze(recording, result, debounce_samples=cfg.debounce_samples,
                    factor=PAPER_SAFETY_FACTOR, threshold=cfg.threshold, pipeline=pipeline)
    return recording, result, found


def analysis_row(bag: str, progress: Progress | None = None, *, setup: DetectorSetup,
                 topic: str | None = None) -> dict[str, Any]:
    """Return the table row of ``bag`` (see :mod:`nullspace_collision.fleet_table`).

    Args:
        bag: the bag.
        progress: the progress line (in this process), or None.
        setup: the detector configuration (the same for every bag).
        topic: the JointState topic.

    Raises:
        BagFormatError, ConfigError: as :func:`analyze_bag`.
    """
    recording, _, found = analyze_bag(bag, setup, topic=topic,
                                      progress=Progress(False) if progress is None else progress)
    suggested = found.suggested
    truth = found.ground_truth
    return {
        'bag': str(bag), 'robot': robot_name(recording.topic), 'topic': recording.topic,
        'start': iso_time(int(recording.stamp_ns[0])), 'duration_s': found.duration_s,
        'samples': found.samples, 'free_samples': found.free_samples,
        'free_max': None if suggested is None else suggested.max_norm,
        'suggested_threshold': None if suggested is None else suggested.paper_threshold,
        'events': len(found.events),
        'collisions': len(found.collisions) if truth else None,
        'missed': len(found.missed) if truth else None,
        'false_alarms': len(found.false_alarms) if truth else None,
        'error': None,
    }
