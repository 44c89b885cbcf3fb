# SPDX-License-Identifier: BSD-3-Clause
"""The detector parameters a run uses, and where they came from (``demo`` and ``analyze``).

By default the shipped ``config/xarm6_mock_detector.yaml``: the detector parameters for the
simulated xArm 6 that ``mock_xarm`` streams (the mock's identified compensation and a threshold
calibrated on a collision-free simulated run), so nothing is computed at start-up. Any other
detector parameters file is taken as it is. Switching the compensation to an
identified-parameters file invalidates the file's threshold (a threshold only holds with the
compensation it was calibrated with); then, or when asked (``'auto'``), the threshold is the
paper's rule on a collision-free simulated run (:func:`calibrated_threshold`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .config import DetectorConfig, load_detector_config, package_root
from .core.detector import PAPER_SAFETY_FACTOR
from .exceptions import ConfigError, InvalidValue
from .values import is_number, load_yaml

__all__ = [
    'CALIBRATION_SCENARIO',
    'CALIBRATION_SEED_OFFSET',
    'DetectorSetup',
    'calibrated_threshold',
    'detector_setup',
    'mock_parameters_file',
    'sets_threshold',
    'write_ros_params',
]

#: The scenario the shipped threshold is calibrated on.
CALIBRATION_SCENARIO = 'paper_u_cycle'
#: Seed offset of a collision-free calibration run (never the monitored run's own noise).
CALIBRATION_SEED_OFFSET = 1000


@dataclass(frozen=True)
class DetectorSetup:
    """The detector parameters of a run, and where they came from.

    Attributes:
        config: the validated configuration.
        source: the file(s) it came from.
        threshold_note: how the threshold was chosen (``--threshold``, ``from FILE``, or the
            calibration run).
        calibration: the collision-free run's numbers when the threshold was computed.
    """

    config: DetectorConfig
    source: str
    threshold_note: str
    calibration: dict[str, Any] = field(default_factory=dict)


def mock_parameters_file() -> Path:
    """Return the shipped detector parameters for the mock, ``config/xarm6_mock_detector.yaml``."""
    return package_root() / 'config' / 'xarm6_mock_detector.yaml'


def sets_threshold(path: str | Path) -> bool:
    """Return whether a parameters file sets ``threshold`` anywhere (False if unreadable)."""
    try:
        data = load_yaml(path)
    except ConfigError:
        return False  # loading the file reports why

    def walk(node: Any) -> bool:
        if isinstance(node, dict):
            return 'threshold' in node or any(walk(v) for v in node.values())
        return False

    return walk(data)


@lru_cache(maxsize=8)
def calibrated_threshold(config: DetectorConfig, scenario: str = CALIBRATION_SCENARIO,
                         rate_hz: float | None = None, seed: int = 0) -> dict[str, Any]:
    """Return the paper's threshold for ``config`` on a collision-free simulated run.

    The run is one default run of ``scenario`` (its ``cycles``) with the noise seed ``seed +``
    :data:`CALIBRATION_SEED_OFFSET`, its ground-truth collision samples left out; the
    threshold is ``1.2 x max ||tau_n||`` over it (Okabe and Honda 2026, §4). Computed once per
    configuration and process.

    Returns:
        ``threshold`` [N·m], ``max_norm`` [N·m], ``samples``, ``excluded``, ``seed``.
    """
    from .calibration import calibration_from_norms, guarded_statistic, settled
    from .config import build_pipeline
    from .sim import Simulator

    calibration_seed = seed + CALIBRATION_SEED_OFFSET
    run = Simulator(scenario, seed=calibration_seed, rate_hz=rate_hz).run()
    pipeline = build_pipeline(config)
    free = settled(pipeline, run.collision, run.stamp_ns)
    values, gain, _ = (a[free] for a in guarded_statistic(pipeline, run.q, run.dq, run.effort,
                                                          run.stamp_ns))
    cal = calibration_from_norms(run.t[free], values, factor=PAPER_SAFETY_FACTOR, gain=gain,
                                 excluded=int(np.count_nonzero(~free)))
    return {'threshold': float(cal.paper_threshold), 'max_norm': float(cal.max_norm),
            'samples': cal.samples, 'excluded': cal.excluded, 'seed': calibration_seed}


def detector_setup(config: str | Path | None = None, identified: str | Path | None = None,
                   threshold: float | str | None = None, *,
                   scenario: str = CALIBRATION_SCENARIO, rate_hz: float | None = None,
                   seed: int = 0, changes: dict[str, Any] | None = None) -> DetectorSetup:
    """Return the detector parameters of a run against the mock (or a recording of it).

    Args:
        config: a detector parameters file (ROS ``ros__parameters`` or plain YAML), taken as
            it is; None for the shipped :func:`mock_parameters_file`.
        identified: an identified-parameters file whose compensation to use instead, or None.
        threshold: the threshold [N·m]; ``'auto'`` for the paper's rule on a collision-free
            simulated run of ``scenario`` (:func:`calibrated_threshold`); None for the file's
            when it sets one and the compensation is the file's own, else ``'auto'``.
        scenario: the scenario ``'auto'`` calibrates on.
        rate_hz: its rate [Hz] (None: the scenario's).
        seed: the monitored run's noise seed (calibration uses it plus
            :data:`CALIBRATION_SEED_OFFSET`).
        changes: other parameters to set (``dynamics``, say); a threshold the file sets is
            then no longer its own: ``'auto'`` unless ``threshold`` is given.

    Returns:
        The configuration and where it came from.

    Raises:
        ConfigError, InvalidValue: a file that does not load, a bad threshold.
    """
    path = mock_parameters_file() if config is None else Path(config)
    cfg = load_detector_config(path)
    source = path.name if config is None else str(path)
    if identified is not None:
        from .compensation_file import identified_overrides

        cfg = cfg.with_changes(identified_overrides(identified))
        source += f' with the identified compensation {Path(identified).name}'
    if changes:
        cfg = cfg.with_changes(changes)
        source += ' with ' + ', '.join(f'{k} {v}' for k, v in changes.items())
    if is_number(threshold):
        cfg = cfg.with_changes({'threshold': float(threshold)})
        return DetectorSetup(cfg, source, '--threshold')
    if threshold is not None and threshold != 'auto':
        raise InvalidValue('threshold', repr(threshold), "a number [N·m], 'auto' or None")
    if threshold is None and identified is None and not changes and sets_threshold(path):
        return DetectorSetup(cfg, source, f'from {path.name}')
    cal = calibrated_threshold(cfg, scenario, rate_hz, seed)
    cfg = cfg.with_changes({'threshold': cal['threshold']})
    note = (f'{PAPER_SAFETY_FACTOR:g} x max ||tau_n|| {cal["max_norm"]:.3f} N·m of a simulated '
            f'collision-free run of {scenario}, seed {cal["seed"]}, {cal["samples"]} samples')
    return DetectorSetup(cfg, source, note, cal)


def write_ros_params(config: DetectorConfig, path: str | Path,
                     node_name: str = 'detector') -> Path:
    """Write ``config`` as a ROS parameters file for ``node_name`` (``--params-file``).

    Empty lists are left out (ROS cannot type them; absent means "not set").

    Returns:
        The path written.
    """
    values = {k: v for k, v in config.to_parameters().items() if v != []}
    out = Path(path)
    out.write_text(yaml.safe_dump({node_name: {'ros__parameters': values}}, sort_keys=False),
                   encoding='utf-8')
    return out
