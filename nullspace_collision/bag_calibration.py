# SPDX-License-Identifier: BSD-3-Clause
"""The collision threshold from collision-free bags: one bag, or many together.

:func:`calibrate` is what ``nullspace-collision calibrate BAG`` runs. Over many bags,
:func:`bag_statistic` is the per-bag function of :func:`~nullspace_collision.fleet.map_bags`
(a module-level function with picklable arguments): it returns a bag's collision-free samples
of the statistic as the threshold sees it, its own calibration (the table's row) and the sums
the noise covariance needs; :func:`combine` applies the rules to every bag's samples together,
which gives the numbers of calibrating on the bags' concatenation: the same maximum and the
same quantile of the same values (with the quasi-static torque, whose statistic depends on
each sample alone; a momentum observer restarts at each bag where a concatenation would run
on).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import functools
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .analysis import VELOCITY_TIME_CONSTANT
from .arrays import BoolArray, FloatArray, IntArray
from .calibration import (
    CHI2_LEVEL,
    DEFAULT_QUANTILE,
    Calibration,
    calibration_from_norms,
    check_rule,
    covariance_from_moment,
    guarded_statistic,
    noise_covariance,
    settled,
)
from .compensation_file import identified_overrides
from .config import DetectorConfig, build_model, build_pipeline, load_detector_config
from .core.compensation import VelocityEstimator
from .core.detector import PAPER_SAFETY_FACTOR, DetectionPipeline
from .core.model import RobotModel
from .exceptions import BagFormatError
from .fleet import Outcome, map_bags
from .fleet_table import iso_time, robot_name, stamp_duration
from .progress import Progress

__all__ = [
    'BagStatistic',
    'bag_statistic',
    'calibrate',
    'calibrate_many',
    'calibration_config',
    'combine',
    'degrees_of_freedom',
    'fleet_covariance',
    'whitened_config',
]

def _ground_truth_collision(bag: Path, stamps: NDArray[np.int64],
                            log_times: NDArray[np.int64]) -> NDArray[np.bool_] | None:
    """Return, per joint state, whether the bag's ground truth says a collision acts."""
    from .bag.reader import open_bag, read_topic_arrays

    with open_bag(bag) as handle:
        topics = [name for name, info in handle.topics.items()
                  if name.endswith('ground_truth/collision')
                  and info.msgtype == 'std_msgs/msg/Bool']
        if len(topics) != 1:
            return None
        truth = read_topic_arrays(handle, topics[0])
    if truth.log_time_ns.size == 0:
        return None
    index = np.searchsorted(truth.log_time_ns, log_times, side='right') - 1
    values = np.asarray(truth.values, dtype=bool)
    return np.where(index >= 0, values[np.clip(index, 0, None)], False)


def calibration_config(params: str | None = None, config: str | None = None, *,
                       statistic: str | None = None,
                       dynamics: dict[str, Any] | None = None) -> DetectorConfig:
    """Return the detector configuration a calibration runs with.

    Args:
        params: identified-parameters file (switches to identified compensation).
        config: detector parameters file (default: the shipped config/xarm6_detector.yaml,
            else the defaults).
        statistic: ``'norm'`` switches a whitened configuration to the norm; else the
            configuration's own statistic.
        dynamics: ``dynamics`` and ``observer_gain`` to use instead of the configuration's.
    """
    if config is not None:
        cfg = load_detector_config(config)
    else:
        from .config import package_root

        shipped = package_root() / 'config' / 'xarm6_detector.yaml'
        cfg = load_detector_config(shipped) if shipped.is_file() else DetectorConfig.default()
    if params is not None:
        cfg = cfg.with_changes(identified_overrides(params))
    if dynamics:
        cfg = cfg.with_changes(dynamics)
    if statistic == 'norm' and cfg.statistic != 'norm':
        cfg = cfg.with_changes({'statistic': 'norm', 'noise_covariance': []})
    return cfg


def whitened_config(cfg: DetectorConfig, model: RobotModel,
                    sigma: FloatArray) -> DetectorConfig:
    """Return ``cfg`` switched to the whitened statistic with ``sigma`` (model joint order)."""
    order = model.joint_index(cfg.joint_names)
    sigma = sigma[np.ix_(order, order)]  # joint_names order
    return cfg.with_changes({'statistic': 'whitened', 'projection': 'orthogonal',
                             'noise_covariance': sigma.ravel().tolist()})


@dataclass(frozen=True)
class _Samples:
    """A bag's joint states in model order, and which of them are collision-free."""

    topic: str
    stamp_ns: IntArray
    q: FloatArray
    dq: FloatArray
    effort: FloatArray
    keep: BoolArray

    def statistic(self, pipeline: DetectionPipeline) -> tuple[FloatArray, ...]:
        """Return the guarded statistic, the gain and ``tau_ext`` of the kept samples."""
        return tuple(a[self.keep] for a in guarded_statistic(pipeline, self.q, self.dq,
                                                             self.effort, self.stamp_ns))

    @property
    def t(self) -> FloatArray:
        """Times of the kept samples [s after the first sample]."""
        return np.asarray((self.stamp_ns[self.keep] - self.stamp_ns[0]) * 1e-9)


def _read(bag: str | Path, cfg: DetectorConfig, model: RobotModel, pipeline: DetectionPipeline,
          topic: str | None, use_ground_truth: bool) -> _Samples:
    """Read the joint states of ``bag`` and mark its collision-free samples."""
    from .bag.reader import read_joint_states

    arrays = read_joint_states(bag, topic, cfg.joint_names)
    order = model.joint_index(cfg.joint_names)
    q = np.empty((len(arrays), model.n))
    dq = np.empty_like(q)
    effort = np.empty_like(q)
    q[:, order], dq[:, order], effort[:, order] = (arrays.position, arrays.velocity,
                                                   arrays.effort)
    if len(arrays) < 2:
        raise BagFormatError(f'{bag}: {len(arrays)} joint states, expected a recording')
    for label, values in (('position', q), ('effort', effort)):
        if not np.all(np.isfinite(values)):
            raise BagFormatError(f'{bag}: some joint states lack {label} values for an arm '
                                 f'joint')
    if not np.all(np.isfinite(dq)):
        dq = VelocityEstimator(model.n, VELOCITY_TIME_CONSTANT).filter(arrays.stamp_ns, q)
    keep = np.ones(len(arrays), dtype=bool)
    if use_ground_truth:
        truth = _ground_truth_collision(Path(bag), arrays.stamp_ns, arrays.log_time_ns)
        if truth is not None:
            keep = settled(pipeline, truth, arrays.stamp_ns)
    return _Samples(arrays.topic, arrays.stamp_ns, q, dq, effort, keep)


def degrees_of_freedom(cfg: DetectorConfig, model: RobotModel,
                       pipeline: DetectionPipeline) -> int | None:
    """Return the whitened statistic's degrees of freedom ``n - m`` (None for the norm)."""
    return model.n - pipeline.projector.task_rank if cfg.statistic == 'whitened' else None


def calibrate(bag: str | Path, *, factor: float = PAPER_SAFETY_FACTOR,
              quantile: float = DEFAULT_QUANTILE, params: str | None = None,
              config: str | None = None, topic: str | None = None,
              use_ground_truth: bool = True, statistic: str | None = None,
              chi2_level: float = CHI2_LEVEL,
              dynamics: dict[str, Any] | None = None) -> tuple[Calibration, DetectorConfig]:
    """Compute the threshold rules over a collision-free bag.

    Args:
        bag: the recording (rosbag2 MCAP).
        factor: safety factor.
        quantile: quantile level of the quantile rule.
        params: identified-parameters file (switches to identified compensation).
        config: detector parameters file (default: the shipped config/xarm6_detector.yaml,
            else the defaults).
        topic: the JointState topic.
        use_ground_truth: leave out samples that the bag's ``.../ground_truth/collision``
            topic marks as collisions (recordings of the mock).
        statistic: ``'whitened'`` estimates the noise covariance on the bag and calibrates
            the whitened statistic (adds the chi-square rule); ``'norm'`` the norm; None the
            configuration's own.
        chi2_level: the chi-square rule's per-sample false-alarm probability.
        dynamics: ``dynamics`` and ``observer_gain`` to use instead of the configuration's.

    Returns:
        The calibration and the detector configuration used (with the estimated covariance
        for ``'whitened'``).
    """
    cfg = calibration_config(params, config, statistic=statistic, dynamics=dynamics)
    model: RobotModel = build_model(cfg)
    pipeline = build_pipeline(cfg, model)
    data = _read(bag, cfg, model, pipeline, topic, use_ground_truth)
    values, gain, tau_ext = data.statistic(pipeline)
    if statistic == 'whitened':
        cfg = whitened_config(cfg, model, noise_covariance(tau_ext))
        pipeline = build_pipeline(cfg, model)
        values, gain, _ = data.statistic(pipeline)
    result = calibration_from_norms(data.t, values, factor=factor, quantile=quantile, gain=gain,
                                    excluded=int(np.count_nonzero(~data.keep)),
                                    dof=degrees_of_freedom(cfg, model, pipeline),
                                    chi2_level=chi2_level)
    return result, cfg


@dataclass(frozen=True)
class BagStatistic:
    """One bag's part of a calibration over many.

    Attributes:
        row: the bag's row of the table (:data:`~nullspace_collision.fleet_table.
            CALIBRATE_COLUMNS`), from its own calibration.
        calibration: the rules on this bag alone.
        t: times of its collision-free samples [s after its first sample].
        values: the statistic there, over the conditioning guard.
        moment: ``sum tau_ext tau_ext^T`` over them (model joint order) [N²·m²].
    """

    row: dict[str, Any]
    calibration: Calibration
    t: FloatArray
    values: FloatArray
    moment: FloatArray


def bag_statistic(bag: str, progress: Progress | None = None, *, cfg: DetectorConfig,
                  topic: str | None = None, use_ground_truth: bool = True,
                  factor: float = PAPER_SAFETY_FACTOR, quantile: float = DEFAULT_QUANTILE,
                  chi2_level: float = CHI2_LEVEL) -> BagStatistic:
    """Return the collision-free statistic of ``bag`` under ``cfg`` and its own calibration.

    ``cfg`` is used as it is (a whitened one with the covariance it holds): the caller
    estimates a covariance over all bags from the :attr:`BagStatistic.moment` of a first pass.

    Raises:
        BagFormatError, ConfigError, InvalidValue: a bad bag, or no collision-free sample.
    """
    if progress is not None:
        progress.note(f'reading and processing {Path(bag).name}')
    model = build_model(cfg)
    pipeline = build_pipeline(cfg, model)
    data = _read(bag, cfg, model, pipeline, topic, use_ground_truth)
    values, gain, tau_ext = data.statistic(pipeline)
    cal = calibration_from_norms(data.t, values, factor=factor, quantile=quantile, gain=gain,
                                 excluded=int(np.count_nonzero(~data.keep)),
                                 dof=degrees_of_freedom(cfg, model, pipeline),
                                 chi2_level=chi2_level)
    row = {
        'bag': str(bag), 'robot': robot_name(data.topic), 'topic': data.topic,
        'start': iso_time(int(data.stamp_ns[0])), 'duration_s': stamp_duration(data.stamp_ns),
        'samples': int(data.stamp_ns.size), 'free_samples': cal.samples,
        'free_max': cal.max_norm, 'suggested_threshold': cal.paper_threshold,
        'quantile_threshold': cal.quantile_threshold, 'max_gain': cal.max_gain, 'error': None,
    }
    return BagStatistic(row, cal, data.t, values, np.asarray(tau_ext.T @ tau_ext))


def combine(parts: list[BagStatistic], *, factor: float = PAPER_SAFETY_FACTOR,
            quantile: float = DEFAULT_QUANTILE, dof: int | None = None,
            chi2_level: float = CHI2_LEVEL) -> Calibration:
    """Return the rules over every bag's collision-free samples together.

    The times run on from bag to bag (each starts where the previous one's duration ends), so
    ``duration`` is the bags' total and ``max_time`` counts from the first bag's start.
    """
    offsets = np.cumsum([0.0] + [p.row['duration_s'] for p in parts[:-1]])
    t = np.concatenate([p.t + offset for p, offset in zip(parts, offsets, strict=True)])
    values = np.concatenate([p.values for p in parts])
    gain = np.array([p.calibration.max_gain for p in parts])
    return calibration_from_norms(t, values, factor=factor, quantile=quantile, gain=gain,
                                  excluded=sum(p.calibration.excluded for p in parts),
                                  dof=dof, chi2_level=chi2_level)


def fleet_covariance(parts: list[BagStatistic]) -> FloatArray:
    """Return the noise covariance of every bag's collision-free samples together."""
    return covariance_from_moment(sum(p.moment for p in parts),
                                  sum(p.calibration.samples for p in parts))


def calibrate_many(bags: Sequence[str], *, factor: float = PAPER_SAFETY_FACTOR,
                   quantile: float = DEFAULT_QUANTILE, params: str | None = None,
                   config: str | None = None, topic: str | None = None,
                   use_ground_truth: bool = True, statistic: str | None = None,
                   chi2_level: float = CHI2_LEVEL, dynamics: dict[str, Any] | None = None,
                   rule: str = 'paper', jobs: int | None = None, scheduler: str | None = None,
                   progress: Progress | None = None,
                   ) -> tuple[list[Outcome], Calibration | None, DetectorConfig]:
    """Calibrate each bag, and all of them together (see the module docstring).

    The arguments are those of :func:`calibrate`, the same for every bag, and of
    :func:`~nullspace_collision.fleet.map_bags`. With ``statistic='whitened'`` a first pass
    over the bags estimates one noise covariance from all their collision-free samples, and
    a second calibrates the whitened statistic with it (the bags' own figures too).

    Returns:
        The outcome of each bag (a :class:`BagStatistic` as value), the rules over all the
        bags that went through (None if none did), and the configuration used.

    Raises:
        ConfigError, InvalidValue: a configuration that does not work, a rule it has not,
            bad ``jobs``, an unreachable scheduler.
    """
    cfg = calibration_config(params, config, statistic=statistic, dynamics=dynamics)
    check_rule(rule, whitened=statistic == 'whitened' or cfg.statistic == 'whitened')
    model = build_model(cfg)
    pipeline = build_pipeline(cfg, model)

    def over(used: DetectorConfig, names: Sequence[str]) -> list[Outcome]:
        task = functools.partial(bag_statistic, cfg=used, topic=topic, factor=factor,
                                 use_ground_truth=use_ground_truth, quantile=quantile,
                                 chi2_level=chi2_level)
        return map_bags(task, names, jobs=jobs, scheduler=scheduler, progress=progress,
                        samples=lambda part: int(part.row['samples']))

    outcomes = over(cfg, bags)
    good = [o.value for o in outcomes if o.ok]
    if statistic == 'whitened' and good:
        cfg = whitened_config(cfg, model, fleet_covariance(good))
        pipeline = build_pipeline(cfg, model)
        again = {o.bag: o for o in over(cfg, [o.bag for o in outcomes if o.ok])}
        outcomes = [again.get(o.bag, o) for o in outcomes]
        good = [o.value for o in outcomes if o.ok]
    combined = combine(good, factor=factor, quantile=quantile, chi2_level=chi2_level,
                       dof=degrees_of_freedom(cfg, model, pipeline)) if good else None
    return outcomes, combined, cfg
