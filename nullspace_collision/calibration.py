# SPDX-License-Identifier: BSD-3-Clause
r"""Threshold rules on the collision-free statistic of a recording, as the detector applies it.

The detector flags a sample when its statistic (``||tau_n||``, or the whitened statistic)
exceeds :math:`\sigma \max(1, g / g_{limit})` (the conditioning guard raises the threshold
where the projector's gain ``g`` is large). Calibration applies the same guard: the rules run on
:math:`s / \max(1, g / g_{limit})` (:func:`guarded_statistic`), so a threshold calibrated here
flags none of the calibration samples the detector would see, whatever the postures.

- the paper's rule, :math:`\sigma = f \max` with the safety factor
  :data:`~nullspace_collision.core.detector.PAPER_SAFETY_FACTOR` (Okabe and Honda 2026, §4);
- a quantile rule, :math:`f` times a high quantile, which one outlier does not move;
- for the whitened statistic, the :math:`\chi^2` rule: its square is :math:`\chi^2` with
  :math:`n - m` degrees of freedom when the compensation error is Gaussian with the estimated
  covariance, so :math:`\sigma = \sqrt{\chi^2_{n-m}(1 - \alpha)}` flags a fraction
  :math:`\alpha` of such samples (real compensation errors have heavier tails: compare the
  samples above it on the recording).

``calibrate``, ``analyze`` and ``demo`` all take their thresholds from here.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from .arrays import BoolArray, FloatArray
from .core.detector import PAPER_SAFETY_FACTOR, DetectionPipeline
from .core.runs import true_runs
from .exceptions import InvalidValue

__all__ = ['CHI2_LEVEL', 'DEFAULT_QUANTILE', 'Calibration', 'calibration_from_norms', 'check_rule',
           'chi2_threshold', 'covariance_from_moment', 'guarded_statistic', 'noise_covariance',
           'settled']


#: Default per-sample false-alarm probability of the chi-square rule [-].
CHI2_LEVEL = 1e-6

#: Default level of the quantile rule: the 99.9th percentile [-].
DEFAULT_QUANTILE = 0.999

#: Observer time constants after a contact before a sample counts as collision-free again
#: (the residual of a contact decays as exp(-K t): 0.7 % of it is left after 5 of them).
OBSERVER_SETTLING = 5.0


@dataclass(frozen=True)
class Calibration:
    """Both threshold rules on one collision-free recording.

    Attributes:
        samples: samples used.
        excluded: samples left out (ground-truth collisions in the bag).
        duration: time covered [s].
        max_norm: ``max ||tau_n||`` [N·m].
        max_time: when it occurred [s after the first sample].
        quantile: the quantile level [-] (by default :data:`DEFAULT_QUANTILE`).
        quantile_norm: that quantile of ``||tau_n||`` [N·m].
        factor: the safety factor [-] (the paper's, :data:`PAPER_SAFETY_FACTOR`).
        paper_threshold: ``factor * max_norm`` [N·m].
        quantile_threshold: ``factor * quantile_norm`` [N·m].
        above_paper: samples above the paper threshold (0 by construction).
        above_quantile: samples above the quantile threshold.
        longest_run_quantile: longest run of consecutive samples above it.
        mean_norm: mean ``||tau_n||`` [N·m].
        max_gain: largest projector gain seen [-] (set ``gain_limit`` about here).
        chi2_level: the chi-square rule's per-sample level alpha, or None (no such rule).
        chi2_threshold: its threshold, or None.
        above_chi2: samples above it (0 without the rule).

    The ``*_norm`` figures are of the guarded statistic (:func:`guarded_statistic`).
    """

    samples: int
    excluded: int
    duration: float
    max_norm: float
    max_time: float
    quantile: float
    quantile_norm: float
    factor: float
    paper_threshold: float
    quantile_threshold: float
    above_paper: int
    above_quantile: int
    longest_run_quantile: int
    mean_norm: float
    max_gain: float
    chi2_level: float | None = None
    chi2_threshold: float | None = None
    above_chi2: int = 0

    def threshold(self, rule: str) -> float:
        """Return the threshold of ``rule`` (``'paper'``, ``'quantile'`` or ``'chi2'``)."""
        check_rule(rule, whitened=self.chi2_threshold is not None)
        if rule == 'paper':
            return self.paper_threshold
        if rule == 'quantile':
            return self.quantile_threshold
        assert self.chi2_threshold is not None
        return self.chi2_threshold


def check_rule(rule: str, *, whitened: bool) -> None:
    """Check that ``rule`` is a threshold rule, and that ``'chi2'`` has its statistic.

    Raises:
        InvalidValue: an unknown rule, or ``'chi2'`` on the norm statistic.
    """
    if rule == 'chi2' and not whitened:
        raise InvalidValue('rule', "'chi2'", "'paper' or 'quantile' (chi2 needs the "
                           "whitened statistic: --statistic whitened)")
    if rule not in ('paper', 'quantile', 'chi2'):
        raise InvalidValue('rule', repr(rule), "'paper', 'quantile' or 'chi2'")


def guarded_statistic(pipeline: DetectionPipeline, q: Any, dq: Any, effort: Any,
                      stamps_ns: Any = None) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Return the statistic as the threshold sees it, the projector gain and ``tau_ext``.

    Args:
        pipeline: the detector's pipeline (model order of joints).
        q: positions [rad], (T, n).
        dq: velocities [rad/s], (T, n).
        effort: motor currents [A] or torques [N·m], (T, n).
        stamps_ns: the stamps [ns], (T,); needed with a momentum observer, which then runs
            over the samples as one recording (leave none out before: select after).

    Returns:
        ``statistic / max(1, gain / gain_limit)`` (T,), ``gain`` (T,) and ``tau_ext`` (T, n).
    """
    torques = pipeline.torques(q, dq, effort, stamps_ns)
    gain = np.asarray(torques.gain, dtype=float)
    scale = np.maximum(1.0, gain / pipeline.gain_limit)
    return np.asarray(torques.statistic, dtype=float) / scale, gain, torques.tau_ext


def settled(pipeline: DetectionPipeline, collision: Any, stamps_ns: Any) -> BoolArray:
    """Return the samples that are free of contact *and* of its after-effect on the residual.

    The quasi-static torque forgets a contact at once; a momentum observer's residual decays
    over a few time constants after it. Samples within :data:`OBSERVER_SETTLING` time
    constants after a collision sample are left out with it.

    Args:
        pipeline: the detector's pipeline.
        collision: the ground-truth collision flag per sample, (T,).
        stamps_ns: the stamps [ns], (T,), increasing.
    """
    hit = np.asarray(collision, dtype=bool)
    if pipeline.observer is None or not hit.any():
        return ~hit
    settle_ns = OBSERVER_SETTLING / float(np.min(pipeline.observer.gain)) * 1e9
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    last = np.where(hit, stamps, np.iinfo(np.int64).min)
    last_hit = np.maximum.accumulate(last)
    return ~hit & ((stamps - last_hit) > settle_ns)


def noise_covariance(tau_ext: Any) -> FloatArray:
    r"""Return the noise covariance of the compensated torque over a collision-free run.

    The second moment :math:`\frac1T \sum \tau_{ext} \tau_{ext}^T` about zero, not about the
    mean: what the whitened statistic must tolerate is the whole compensation error, its
    posture-dependent bias included (a bias removed as a mean would be flagged wherever it
    differs from that mean).

    Args:
        tau_ext: compensated torques of collision-free samples [N·m], (T, n), T > n.

    Raises:
        InvalidValue: fewer samples than joints, non-finite torques, or a singular result
            (a joint whose torque never varies).
    """
    tau = np.asarray(tau_ext, dtype=float)
    if tau.ndim != 2 or tau.shape[0] <= tau.shape[1]:
        raise InvalidValue('bag', f'{tau.shape[0]} collision-free samples',
                           f'more than {tau.shape[-1]} to estimate a covariance')
    if not np.all(np.isfinite(tau)):
        raise InvalidValue('tau_ext', 'non-finite values', 'finite torques')
    return covariance_from_moment(tau.T @ tau, tau.shape[0])


def covariance_from_moment(moment: Any, count: int) -> FloatArray:
    r"""Return :func:`noise_covariance` from :math:`\sum \tau_{ext} \tau_{ext}^T` and its count.

    The sums of several recordings add up to the sum of their concatenation, so the covariance
    of many bags is this function of the sum of their sums: equal to :func:`noise_covariance` of
    the concatenated samples but for the order of the additions (a relative 1e-15 or so).

    Args:
        moment: the sum of the outer products over the samples [N²·m²], (n, n).
        count: the number of samples, more than n.

    Raises:
        InvalidValue: too few samples, non-finite sums, or a singular result.
    """
    total = np.asarray(moment, dtype=float)
    if count <= total.shape[-1]:
        raise InvalidValue('bag', f'{count} collision-free samples',
                           f'more than {total.shape[-1]} to estimate a covariance')
    if not np.all(np.isfinite(total)):
        raise InvalidValue('tau_ext', 'non-finite values', 'finite torques')
    sigma = total / count
    if np.linalg.eigvalsh(sigma)[0] <= 1e-12 * max(float(np.trace(sigma)), 1e-300):
        raise InvalidValue('noise_covariance', 'a singular estimate',
                           'a recording in which every joint carries some torque error')
    return np.asarray(0.5 * (sigma + sigma.T))


def chi2_threshold(dof: int, level: float = CHI2_LEVEL) -> float:
    """Return the chi-square rule's threshold on the whitened statistic (its square root).

    Args:
        dof: degrees of freedom, ``n - m`` (joints less task directions).
        level: per-sample false-alarm probability alpha in (0, 0.5).

    Raises:
        InvalidValue: ``dof < 1`` or ``level`` outside (0, 0.5).
    """
    from scipy.stats import chi2

    if dof < 1:
        raise InvalidValue('dof', dof, 'at least 1 (more joints than task directions)')
    if not 0.0 < level < 0.5:
        raise InvalidValue('--chi2-level', level, 'a probability in (0, 0.5), e.g. 1e-6')
    return float(np.sqrt(chi2.isf(level, dof)))


def calibration_from_norms(t: Any, norms: Any, *, factor: float = PAPER_SAFETY_FACTOR,
                           quantile: float = DEFAULT_QUANTILE, gain: Any | None = None,
                           excluded: int = 0, dof: int | None = None,
                           chi2_level: float = CHI2_LEVEL) -> Calibration:
    """Return both threshold rules for the norms ``||tau_n||`` of a collision-free run.

    Args:
        t: sample times [s], (T,).
        norms: ``||tau_n||`` [N·m], (T,).
        factor: safety factor (> 1 keeps a margin above the calibration data).
        quantile: quantile level in (0.5, 1).
        gain: projector gains [-], (T,), or None.
        excluded: samples the caller left out.
        dof: the whitened statistic's degrees of freedom ``n - m`` (adds the chi-square
            rule), or None.
        chi2_level: the chi-square rule's per-sample level.

    Raises:
        InvalidValue: a factor below 1, a quantile outside (0.5, 1), or no samples.
    """
    if not (math.isfinite(factor) and factor >= 1.0):
        raise InvalidValue('--factor', factor, 'a number >= 1')
    if not (0.5 < quantile < 1.0):
        raise InvalidValue('--quantile', quantile, 'a level in (0.5, 1), e.g. 0.999')
    values = np.asarray(norms, dtype=float).reshape(-1)
    times = np.asarray(t, dtype=float).reshape(-1)
    if values.size == 0:
        raise InvalidValue('bag', 'no collision-free samples', 'a collision-free recording')
    k = int(np.argmax(values))
    peak = float(values[k])
    q_norm = float(np.quantile(values, quantile))
    paper, by_quantile = factor * peak, factor * q_norm
    chi2 = None if dof is None else chi2_threshold(dof, chi2_level)
    above_q = values > by_quantile
    runs = true_runs(above_q)
    longest = int(np.max(runs[:, 1] - runs[:, 0], initial=0))
    return Calibration(
        samples=int(values.size), excluded=int(excluded),
        duration=float(times[-1] - times[0]) if times.size > 1 else 0.0,
        max_norm=peak, max_time=float(times[k] - times[0]), quantile=float(quantile),
        quantile_norm=q_norm, factor=float(factor), paper_threshold=paper,
        quantile_threshold=by_quantile, above_paper=int(np.count_nonzero(values > paper)),
        above_quantile=int(np.count_nonzero(above_q)), longest_run_quantile=longest,
        mean_norm=float(values.mean()),
        max_gain=float(np.max(gain)) if gain is not None and np.size(gain) else math.nan,
        chi2_level=None if dof is None else float(chi2_level), chi2_threshold=chi2,
        above_chi2=0 if chi2 is None else int(np.count_nonzero(values > chi2)))
