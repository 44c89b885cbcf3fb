# SPDX-License-Identifier: BSD-3-Clause
"""Least squares with standard errors and fit quality, as every identification step reports it."""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ...arrays import FloatArray

__all__ = ['MAX_CONDITION', 'Regression', 'finite_or_none', 'least_squares', 'r_squared']


#: Regressions whose condition number (unit-norm columns) exceeds this are refused.
MAX_CONDITION = 1e4


def least_squares(design: FloatArray, target: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Return (estimate, covariance, condition number) of a column-scaled least squares.

    The columns are scaled to unit norm before the SVD (the condition number is of the scaled
    matrix); singular values below ``1e-12`` of the largest are dropped, and the covariance is
    the residual variance times ``(A^T A)^-1``.

    Args:
        design: the regression matrix ``A``, (m, p).
        target: the left-hand side ``b``, (m,).
    """
    norms = np.linalg.norm(design, axis=0)
    norms[norms == 0.0] = 1.0
    scaled = design / norms
    u, s, vt = np.linalg.svd(scaled, full_matrices=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf
    keep = s > s[0] * 1e-12
    coef = (vt[keep].T @ ((u[:, keep].T @ target) / s[keep])) / norms
    resid = target - design @ coef
    dof = max(design.shape[0] - design.shape[1], 1)
    sigma2 = float(resid @ resid) / dof
    inv = (vt[keep].T / s[keep] ** 2) @ vt[keep]
    cov = sigma2 * inv / np.outer(norms, norms)
    return coef, cov, cond


def r_squared(target: FloatArray, resid: FloatArray) -> float:
    """Return the share of ``target``'s variance that the fit explains (NaN if it is constant)."""
    spread = float(np.sum((target - target.mean()) ** 2))
    return 1.0 - float(resid @ resid) / spread if spread > 0.0 else math.nan


@dataclass(frozen=True)
class Regression:
    """One least-squares fit: estimates, their standard errors and the fit's quality.

    Attributes:
        names: parameter names.
        value: estimates, in ``unit``.
        std_error: standard errors (from the residual variance and ``(A^T A)^-1``).
        unit: unit of the estimates (one for all, or ``'mixed'``).
        condition_number: of the design matrix with unit-norm columns [-].
        r2: coefficient of determination of the target explained [-].
        rms: RMS residual, in ``residual_unit``.
        residual_unit: unit of the target.
        samples: number of equations used.
    """

    names: tuple[str, ...]
    value: FloatArray
    std_error: FloatArray
    unit: str
    condition_number: float
    r2: float
    rms: float
    residual_unit: str
    samples: int

    def to_dict(self) -> dict[str, Any]:
        """Return the fit as JSON-ready data: arrays as lists (NaN as None), names as a list."""
        data = asdict(self)
        for key in ('value', 'std_error'):
            data[key] = finite_or_none(data[key])
        data['names'] = list(self.names)
        for key in ('condition_number', 'r2', 'rms'):
            data[key] = float(data[key])
        return data


def finite_or_none(values: ArrayLike) -> list[float | None]:
    """Return ``values`` flattened to a list of floats, None where a value is not finite.

    The form of arrays in JSON and in parameters files, where NaN marks what was not
    identified.
    """
    out: list[float | None] = []
    for v in np.asarray(values, dtype=float).reshape(-1):
        out.append(None if not math.isfinite(float(v)) else float(v))
    return out
