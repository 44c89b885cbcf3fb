# SPDX-License-Identifier: BSD-3-Clause
r"""Null-space torque: the part of a joint torque that no tool force along the task can explain.

Okabe and Honda (2026), eqs. (8) and (14). For a Jacobian :math:`J \in \mathbb{R}^{o \times n}`
of the tool centre point and task directions :math:`V = [v_1 \dots v_m] \in \mathbb{R}^{o
\times m}`,

.. math::

    \tau_n = \left(E - J^T V G^{-1} V^T (J^+)^T\right) \tau, \qquad G = V^T V,

and, with the full task space (no ``directions``), :math:`\tau_n = (E - J^T (J^+)^T)\tau`.
A tool force :math:`f = V x` gives :math:`\tau = J^T V x` and :math:`\tau_n = 0` whenever
:math:`J` has full row rank; a collision elsewhere leaves :math:`\|\tau_n\| > 0` unless its
torque lies in :math:`\mathrm{span}(J_c^T) \cap \mathrm{span}(J^T V)` (the paper's §5 blind
spot).

Every function takes one sample or a batch: leading axes of ``jacobian`` and ``tau`` are
broadcast against each other.

Three projections with the same null space. Each removes exactly the torques
:math:`X x` of tool forces along the task, :math:`X = J^T V`, and so has the same robustness to
manipulation forces and the same blind spot; they differ in what they keep and how they weigh
the joints. With :math:`\hat x` the estimate of the tool force along ``V``,
:math:`\tau_n = \tau - X \hat x`:

- ``paper``: :math:`\hat x = G^{-1} V^T (J^+)^T \tau` (the equations above). Oblique: its noise
  gain :math:`\|P\|_2` grows without bound near a singularity of ``J``.
- ``orthogonal``: :math:`\hat x = \arg\min_x \|\tau - X x\|`, the orthogonal projection onto
  the complement of :math:`\mathrm{span}(X)`; gain 1 in every posture, and no inverse of
  ``J`` (a singularity of the arm does not matter, only one of :math:`X`).
- ``whitened``: the generalised least-squares estimate
  :math:`\hat x = \arg\min_x (\tau - X x)^T \Sigma^{-1} (\tau - X x)` with the noise
  covariance :math:`\Sigma = L L^T` of the compensated torque; :math:`L^{-1}\tau_n` is the
  orthogonal projection of the whitened torque :math:`L^{-1}\tau`, and its squared norm is
  :math:`\chi^2` with :math:`n - m` degrees of freedom when the compensation error is Gaussian
  with covariance :math:`\Sigma`.

Speed. For a square Jacobian (o = n, the xArm 6) :math:`(J^T)^+ = J^{-T}` is computed with an
LU inverse (about 1 µs per sample in a batch, against 6 µs for numpy's SVD pseudo-inverse);
samples whose Frobenius condition estimate :math:`\|J\|_F \|J^{-1}\|_F` exceeds
:data:`FAST_INVERSE_MAX_CONDITION` (near or at a singularity), and every non-square Jacobian,
take numpy's SVD pseudo-inverse as before, so the behaviour at a singularity is numpy's
``pinv``. Each sample's result depends on that sample only: a batch gives, bit for bit, what
the samples give one at a time.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ..arrays import BoolArray, FloatArray
from ..exceptions import DimensionMismatch, InvalidValue, NoStaticRedundancy

__all__ = [
    'PROJECTIONS',
    'Conditioning',
    'Decomposition',
    'NullSpaceProjector',
    'Projection',
    'conditioning',
    'null_space_projector',
    'null_space_torque',
    'task_space_metric',
]

#: Directions whose Gram matrix has a reciprocal condition number below this are dependent.
DEPENDENT_RCOND = 1e-9

#: A square Jacobian whose condition estimate ``||J||_F ||J^-1||_F`` is below this is inverted
#: by LU; above it (within a factor 1e5 of numpy's ``pinv`` cut-off) the SVD pseudo-inverse is
#: used. The LU inverse is then accurate to about ``1e10 * 2e-16 = 2e-6`` relative at worst.
FAST_INVERSE_MAX_CONDITION = 1e10

Projection = Literal['paper', 'orthogonal', 'whitened']

#: The projections :class:`NullSpaceProjector` offers (see its docstring).
PROJECTIONS: tuple[Projection, ...] = ('paper', 'orthogonal', 'whitened')

#: Singular values of the whitened task torques below this fraction of the largest are
#: treated as zero (numpy's ``pinv`` cut-off): a task direction the arm cannot feel in some
#: posture removes nothing there instead of amplifying noise.
TASK_RCOND = 1e-10


def _finite(name: str, array: FloatArray) -> None:
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        index = tuple(int(i) for i in bad)
        msg_value = f'{float(array[index])} at index {index}'
        raise InvalidValue(name, msg_value, 'finite numbers')


def _regular_inverse(matrix: FloatArray) -> FloatArray | None:
    """Return the LU inverse of a well-conditioned square matrix, else None.

    Well-conditioned: the estimate ``||A||_F ||A^-1||_F`` is below
    :data:`FAST_INVERSE_MAX_CONDITION`.
    """
    try:
        inverse = np.linalg.inv(matrix)
    except np.linalg.LinAlgError:
        return None
    a, b = matrix.ravel(), inverse.ravel()
    with np.errstate(over='ignore', invalid='ignore'):  # a huge inverse: inf, then None
        estimate = math.sqrt(float(a @ a) * float(b @ b))
    if not estimate < FAST_INVERSE_MAX_CONDITION:
        return None
    return np.asarray(inverse)


def task_space_metric(directions: ArrayLike, task_dim: int | None = None) -> FloatArray:
    r"""Return the oblique projector :math:`W = V G^{-1} V^T` onto the limited task space.

    Args:
        directions: task directions ``V`` as columns, shape (o, m); they may be oblique and
            need not be normalised.
        task_dim: the expected number of rows ``o`` (the Jacobian's), checked when given.

    Returns:
        ``W``, shape (o, o), read-only.

    Raises:
        DimensionMismatch: ``directions`` is not 2-D or has ``task_dim`` wrong rows.
        InvalidValue: a direction is zero, non-finite, or the directions are dependent.
    """
    v = np.array(directions, dtype=float)
    if v.ndim == 1:
        v = v[:, None]
    if v.ndim != 2 or v.shape[1] == 0:
        raise DimensionMismatch('directions', '(o, m) with m >= 1', v.shape)
    if task_dim is not None and v.shape[0] != task_dim:
        raise DimensionMismatch('directions', f'({task_dim}, m)', v.shape)
    _finite('directions', v)
    norms = np.linalg.norm(v, axis=0)
    for column, norm in enumerate(norms):
        if norm == 0.0:
            raise InvalidValue(
                f'directions[:, {column}]', 'the zero vector', 'a non-zero direction'
            )
    metric = v.T @ v
    unit = v / norms
    singular = np.linalg.svd(unit, compute_uv=False)
    # More columns than rows are always dependent (the SVD then has only o values).
    if v.shape[1] > v.shape[0] or singular[-1] < np.sqrt(DEPENDENT_RCOND) * singular[0]:
        raise InvalidValue(
            'directions',
            f'{v.shape[1]} columns of rank {int(np.sum(singular > 1e-12))}',
            'linearly independent directions (G = V^T V is singular)',
        )
    w = v @ np.linalg.solve(metric, v.T)
    w.setflags(write=False)
    return w


@dataclass(frozen=True)
class Conditioning:
    """How well the projection is conditioned at a configuration (one sample or a batch).

    Attributes:
        sigma_min: smallest singular value of ``J`` (``0`` at a singularity).
        condition_number: ``sigma_max / sigma_min`` of ``J`` (``inf`` at a singularity).
        gain: spectral norm of the projector ``P``: how much a torque error can grow in
            ``tau_n``. An orthogonal projector has gain 1; an oblique one more. Near a
            singularity it grows like ``1 / sigma_min``; exactly at one, the pseudo-inverse
            drops the lost direction (numpy's ``rcond``) and the gain falls back to O(1), so
            judge a configuration by ``sigma_min``, not by the gain alone.
    """

    sigma_min: FloatArray
    condition_number: FloatArray
    gain: FloatArray


@dataclass(frozen=True)
class Decomposition:
    r"""A torque's split into tool force along the task and the rest, at one or more postures.

    :math:`\tau = X \hat x + \tau_n` with :math:`\hat x = Z \tau` and
    :math:`\tau_n = P \tau`, :math:`P = E - X Z`.

    Attributes:
        projector: ``P`` (..., n, n).
        gain: its noise gain ``||P||_2`` (...).
        task_torques: ``X = J^T V`` (..., n, m): the joint torques of unit tool forces.
        estimator: ``Z`` (..., m, n): the tool force's estimate from a torque.
    """

    projector: FloatArray
    gain: FloatArray
    task_torques: FloatArray
    estimator: FloatArray


class NullSpaceProjector:
    r"""The null-space projection for a fixed task space, applied to any Jacobian.

    Validates and keeps :math:`W = V G^{-1} V^T` (and the whitening :math:`L^{-1}`) once, so
    the per-sample work is one pseudo-inverse and a few products.

    Args:
        task_dim: rows ``o`` of the Jacobians this projector will see (6 for a spatial arm).
        joints: columns ``n`` of those Jacobians.
        directions: task directions ``V`` (o, m) or None for the full task space.
        projection: ``'paper'``, ``'orthogonal'`` or ``'whitened'`` (module docstring).
        noise_covariance: :math:`\Sigma` (n, n), symmetric positive definite [N²·m²]; needed
            by ``'whitened'`` and refused by the others.

    Attributes:
        whitening: :math:`L^{-1}` (n, n) for ``'whitened'`` (the statistic is
            :math:`\|L^{-1}\tau_n\|`), else None.

    Raises:
        NoStaticRedundancy: ``m >= n``.
        DimensionMismatch, InvalidValue: bad ``directions``, an unknown projection, or a
            covariance that is missing, not (n, n), not symmetric or not positive definite.
    """

    def __init__(self, task_dim: int, joints: int, directions: ArrayLike | None = None, *,
                 projection: Projection = 'paper',
                 noise_covariance: ArrayLike | None = None) -> None:
        if task_dim < 1 or joints < 1:
            raise InvalidValue('jacobian', f'shape ({task_dim}, {joints})', 'o >= 1 and n >= 1')
        if projection not in PROJECTIONS:
            raise InvalidValue('projection', repr(projection),
                               ' or '.join(repr(p) for p in PROJECTIONS))
        self.task_dim = int(task_dim)
        self.joints = int(joints)
        self.projection: Projection = projection
        self.whitening, self._colouring = self._whitening(noise_covariance)
        self._metric_inverse = np.zeros((0, 0))
        self._estimate_rows: FloatArray | None = None
        if directions is None:
            self.metric: FloatArray | None = None
            self.directions: FloatArray | None = None
            m = min(self.task_dim, self.joints)
        else:
            self.metric = task_space_metric(directions, self.task_dim)
            v = np.array(directions, dtype=float).reshape(self.task_dim, -1)
            v.setflags(write=False)
            self.directions = v
            m = v.shape[1]
            self._metric_inverse = np.linalg.inv(v.T @ v)  # G^-1, (m, m)
            self._estimate_rows = self._metric_inverse @ v.T  # G^-1 V^T, (m, o)
        if m >= self.joints:
            raise NoStaticRedundancy(m, self.joints)
        self.task_rank = m
        #: the one-sample path of :meth:`decompose` applies (paper, square, one direction).
        self._one_sample = (projection == 'paper' and self.task_dim == self.joints
                            and self.directions is not None and m == 1)
        self._eye = np.eye(self.joints)
        self._eye.setflags(write=False)

    def _whitening(self, covariance: ArrayLike | None) -> tuple[FloatArray | None,
                                                                FloatArray | None]:
        """Return ``L^-1`` and ``L`` of the noise covariance (None for the other projections)."""
        if self.projection != 'whitened':
            if covariance is not None:
                raise InvalidValue('noise_covariance', 'a matrix',
                                   "nothing unless the projection is 'whitened'")
            return None, None
        if covariance is None:
            raise InvalidValue('noise_covariance', 'None',
                               f"a ({self.joints}, {self.joints}) covariance for 'whitened'")
        sigma = np.array(covariance, dtype=float)
        if sigma.shape != (self.joints, self.joints):
            raise DimensionMismatch('noise_covariance', f'({self.joints}, {self.joints})',
                                    sigma.shape)
        _finite('noise_covariance', sigma)
        if not np.allclose(sigma, sigma.T, rtol=1e-9, atol=0.0):
            raise InvalidValue('noise_covariance', 'an asymmetric matrix', 'a symmetric matrix')
        try:
            low = np.linalg.cholesky(sigma)
        except np.linalg.LinAlgError as err:
            raise InvalidValue('noise_covariance', 'a matrix that is not positive definite',
                               'a symmetric positive definite covariance [N²·m²]') from err
        whitening = np.linalg.inv(low)
        for matrix in (whitening, low):
            matrix.setflags(write=False)
        return whitening, low

    @property
    def noise_covariance(self) -> FloatArray | None:
        """The noise covariance ``L L^T`` (n, n) of ``'whitened'``, else None."""
        if self._colouring is None:
            return None
        return np.asarray(self._colouring @ self._colouring.T)

    def _check_jacobian(self, jacobian: ArrayLike) -> FloatArray:
        jac = np.asarray(jacobian, dtype=float)
        if jac.ndim < 2 or jac.shape[-2:] != (self.task_dim, self.joints):
            expected = f'(..., {self.task_dim}, {self.joints})'
            raise DimensionMismatch('jacobian', expected, jac.shape)
        _finite('jacobian', jac)
        return jac

    def _pseudo_inverse_t(self, jac_t: FloatArray) -> tuple[FloatArray, BoolArray | None]:
        """Return ``(J^T)^+`` (..., o, n) and where it is a well-conditioned inverse (...).

        The mask is None for a non-square Jacobian (always numpy's SVD pseudo-inverse).
        """
        if self.task_dim != self.joints:
            return np.asarray(np.linalg.pinv(jac_t), dtype=np.float64), None
        n = self.joints
        lead = jac_t.shape[:-2]
        flat = jac_t.reshape(-1, n, n)
        try:
            inverse = np.linalg.inv(flat)
            regular = np.ones(flat.shape[0], dtype=bool)
        except np.linalg.LinAlgError:
            # Some pivot is exactly zero: find those samples (det uses the same LU).
            regular = np.linalg.det(flat) != 0.0
            inverse = np.zeros_like(flat)
            if np.any(regular):
                inverse[regular] = np.linalg.inv(flat[regular])
        with np.errstate(over='ignore', invalid='ignore'):
            estimate = (np.sqrt(np.einsum('kij,kij->k', flat, flat))
                        * np.sqrt(np.einsum('kij,kij->k', inverse, inverse)))
        regular &= estimate < FAST_INVERSE_MAX_CONDITION
        if not np.all(regular):
            inverse[~regular] = np.linalg.pinv(flat[~regular])
        return (np.asarray(inverse, dtype=np.float64).reshape(*lead, n, n),
                np.asarray(regular, dtype=np.bool_).reshape(lead))

    def _task_torque_map(self, jac: FloatArray) -> FloatArray:
        """Return the map ``A = E - P`` from a torque to its task part, shape (..., n, n)."""
        return self._maps(jac)[0]

    def _task_torques(self, jac: FloatArray) -> FloatArray:
        """Return ``X = J^T V`` (..., n, m), or ``J^T`` for the full task space."""
        jac_t = np.swapaxes(jac, -1, -2)
        return jac_t if self.directions is None else jac_t @ self.directions

    def _maps(self, jac: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray,
                                              FloatArray | None, BoolArray | None]:
        r"""Return ``A = X Z``, ``X`` (..., n, m), ``Z`` (..., m, n), ``(J^T)^+`` and its mask.

        ``Z`` maps a torque to the estimate :math:`\hat x = Z \tau` of the tool force along
        ``V``, and :math:`\tau_n = \tau - X \hat x`:

        - ``paper``: :math:`Z = G^{-1} V^T (J^+)^T` (``(J^+)^T`` and the mask of the samples
          that took the LU inverse are returned too, for the gain);
        - ``orthogonal`` and ``whitened``: :math:`Z = X_w^+ L^{-1}` with
          :math:`X_w = L^{-1} X` (``L`` the identity for ``orthogonal``); the pseudo-inverse
          drops directions of :math:`X_w` below :data:`TASK_RCOND` of its largest singular
          value.
        """
        x = self._task_torques(jac)
        if self.projection != 'paper':
            weighted = x if self.whitening is None else self.whitening @ x
            estimate = np.linalg.pinv(weighted, rcond=TASK_RCOND)
            if self.whitening is not None:
                estimate = estimate @ self.whitening
            return np.asarray(x @ estimate), x, np.asarray(estimate), None, None
        jac_t = np.swapaxes(jac, -1, -2)
        pinv_t, regular = self._pseudo_inverse_t(jac_t)  # (J^T)^+ = (J^+)^T, (..., o, n)
        estimate = pinv_t if self._estimate_rows is None else self._estimate_rows @ pinv_t
        return x @ estimate, x, estimate, pinv_t, regular

    def projector(self, jacobian: ArrayLike) -> FloatArray:
        """Return ``P = E - J^T W (J^+)^T`` for one Jacobian (o, n) or a batch (..., o, n)."""
        jac = self._check_jacobian(jacobian)
        return self._eye - self._task_torque_map(jac)

    def projector_with_gain(self, jacobian: ArrayLike) -> tuple[FloatArray, FloatArray]:
        r"""Return ``P`` (..., n, n) and its noise gain :math:`\|P\|_2` (...) without an SVD.

        ``P`` is :meth:`projector`'s. For a regular sample ``P`` is an idempotent other than
        0 and ``E``, so :math:`\|P\|_2 = \|E - P\|_2 = \|A\|_2` (Szyld 2006), and
        :math:`A = X G^{-1} Z` with :math:`X = J^T V`, :math:`Z = V^T (J^+)^T` has rank m:

        .. math:: \|A\|_2^2 = \lambda_{max}\left(X^T X\, G^{-1} Z Z^T G^{-1}\right),

        an m×m eigenvalue (a product for m = 1, a quadratic for m = 2); with the full task
        space ``P`` is an orthogonal projection and the gain is 1. Samples that took the SVD
        pseudo-inverse (near a singularity) and non-square Jacobians get the gain from the
        SVD of ``P``, as :meth:`conditioning` does. Agrees with the SVD to rounding (about
        1e-13 relative for the xArm 6).

        Args:
            jacobian: TCP Jacobian (o, n) or a batch (..., o, n).

        Returns:
            ``(P, gain)``.

        Raises:
            DimensionMismatch, InvalidValue: a bad Jacobian.
        """
        split = self.decompose(jacobian)
        return split.projector, split.gain

    def decompose(self, jacobian: ArrayLike) -> Decomposition:
        """Return the :class:`Decomposition` at ``jacobian`` (o, n) or a batch (..., o, n).

        ``projector`` and ``gain`` are :meth:`projector_with_gain`'s; ``task_torques`` and
        ``estimator`` give the tool force along ``V`` (:meth:`task_force`).

        Raises:
            DimensionMismatch, InvalidValue: a bad Jacobian.
        """
        jac = self._check_jacobian(jacobian)
        if jac.ndim == 2 and self._one_sample:
            split = self._decompose_one(jac)
            if split is not None:
                return split
        task, x, estimate, pinv_t, regular = self._maps(jac)
        proj = self._eye - task
        return Decomposition(proj, self._gain(jac, proj, pinv_t, regular), x, estimate)

    def _decompose_one(self, jac: FloatArray) -> Decomposition | None:
        r"""Return :meth:`decompose` of one regular square Jacobian, one task direction.

        The live step's case (the paper's projection, the xArm 6's square Jacobian, one
        direction): :math:`A = X Z` is rank one, so :math:`\|P\|_2 = \|X\| \|Z\|`, and the
        LU inverse is checked by the same condition estimate as the batch's; a sample near a
        singularity (None) takes the batch path. Equal to the batch path to rounding (bit
        for bit on the xArm 6 in the tests); 51 µs per call against 130 µs for the batch path
        on one sample (best of 3 x 20,000 calls, 2-core VM at a load average of 4).
        """
        parts = self._one_parts(jac)
        if parts is None:
            return None
        x, estimate, gain = parts
        return Decomposition(self._eye - x @ estimate, np.asarray(gain), x, estimate)

    def _one_parts(self, jac: FloatArray) -> tuple[FloatArray, FloatArray, float] | None:
        """Return ``X`` (n, 1), ``Z`` (1, n) and ``||X|| ||Z||`` of one Jacobian, or None.

        The shared part of :meth:`_decompose_one` and :meth:`split_one`: one regular square
        Jacobian, one direction; None near a singularity.
        """
        jac_t = jac.T
        inverse = _regular_inverse(jac_t)
        if inverse is None:
            return None
        assert self.directions is not None and self._estimate_rows is not None
        estimate = self._estimate_rows @ inverse  # (1, n)
        x = jac_t @ self.directions  # (n, 1)
        gain = math.sqrt(float(x[:, 0] @ x[:, 0]) * float(estimate[0] @ estimate[0]))
        return x, estimate, gain

    @property
    def splits_one(self) -> bool:
        """Whether :meth:`split_one` applies (paper projection, square, one direction)."""
        return self._one_sample

    def split_one(self, jacobian: FloatArray,
                  tau: FloatArray) -> tuple[FloatArray, FloatArray, float] | None:
        r"""Return ``(tau_n, x_hat, gain)`` of one torque at one checked Jacobian, or None.

        The live step's shortcut for :meth:`_decompose_one`'s case (paper, square, one
        direction): :math:`\tau_n = \tau - X (Z \tau)` without forming ``P``, and no
        checks of the Jacobian (the caller's comes from finite joint values). None where
        :meth:`decompose` must be used (another projection, or near a singularity). Equal to
        ``decompose(jacobian).projector @ tau`` to rounding (tested); 24 µs per call
        against 34 µs for :meth:`decompose` and its two products (median of 15 x 5,000
        calls, 2-core VM). It shares :meth:`_one_parts` with :meth:`_decompose_one`; its
        own copy of that arithmetic was under 1 µs faster.
        """
        parts = self._one_parts(jacobian) if self._one_sample else None
        if parts is None:
            return None
        x, estimate, gain = parts
        force = float(estimate[0] @ tau)
        return tau - force * x[:, 0], np.array([force]), gain

    def _gain(self, jac: FloatArray, proj: FloatArray, pinv_t: FloatArray | None,
              regular: BoolArray | None) -> FloatArray:
        """Return ``||P||_2`` per sample (see :meth:`projector_with_gain`)."""
        if self.projection != 'paper':
            # Orthogonal (in whitened coordinates for 'whitened'): the gain is 1 everywhere.
            return np.ones(jac.shape[:-2])
        assert pinv_t is not None
        if regular is None:
            return np.asarray(np.linalg.svd(proj, compute_uv=False)[..., 0])
        gain = np.empty(regular.shape)
        if self.directions is None or self.metric is None:
            gain[...] = 1.0
        else:
            gain[...] = self._oblique_gain(jac, pinv_t)
        if not np.all(regular):
            gain[~regular] = np.linalg.svd(proj[~regular], compute_uv=False)[..., 0]
        return gain

    def _oblique_gain(self, jac: FloatArray, pinv_t: FloatArray) -> FloatArray:
        r"""Return :math:`\|J^T W (J^+)^T\|_2` [-] of regular samples (see :meth:`gain`)."""
        v = self.directions
        assert v is not None
        x = np.swapaxes(jac, -1, -2) @ v  # J^T V, (..., n, m)
        z = np.swapaxes(pinv_t, -1, -2) @ v  # (V^T (J^+)^T)^T, (..., n, m)
        xx = np.swapaxes(x, -1, -2) @ x  # (..., m, m)
        ginv = self._metric_inverse
        zz = ginv @ (np.swapaxes(z, -1, -2) @ z) @ ginv
        m = v.shape[1]
        if m == 1:
            square = xx[..., 0, 0] * zz[..., 0, 0]
        else:
            prod = xx @ zz
            if m == 2:
                a, b = prod[..., 0, 0], prod[..., 0, 1]
                c, d = prod[..., 1, 0], prod[..., 1, 1]
                half = 0.5 * (a + d)
                square = half + np.sqrt(np.maximum(0.25 * (a - d) ** 2 + b * c, 0.0))
            else:
                low = np.linalg.cholesky(xx)
                sym = np.swapaxes(low, -1, -2) @ zz @ low
                square = np.linalg.eigvalsh(sym)[..., -1]
        return np.asarray(np.sqrt(square))

    def gain(self, jacobian: ArrayLike) -> FloatArray:
        """Return the noise gain ``||P||_2`` [-], shape (...); see :meth:`projector_with_gain`."""
        return self.projector_with_gain(jacobian)[1]

    def statistic(self, tau_n: ArrayLike) -> FloatArray:
        """Return what a threshold applies to for ``tau_n`` (..., n): the norm, shape (...).

        ``||tau_n||`` [N·m], or for ``'whitened'`` the Mahalanobis norm ``||L^-1 tau_n||`` [-].
        """
        t = np.asarray(tau_n, dtype=float)
        if self.whitening is not None:
            t = t @ self.whitening.T
        return np.asarray(np.linalg.norm(t, axis=-1))

    def torque(self, jacobian: ArrayLike, tau: ArrayLike) -> FloatArray:
        """Return ``tau_n = P tau`` [N·m], shape (..., n); leading axes broadcast."""
        jac = self._check_jacobian(jacobian)
        t = np.asarray(tau, dtype=float)
        if t.ndim < 1 or t.shape[-1] != self.joints:
            raise DimensionMismatch('tau', f'(..., {self.joints})', t.shape)
        try:
            np.broadcast_shapes(jac.shape[:-2], t.shape[:-1])
        except ValueError as err:
            expected = f'(..., {self.joints}) with leading axes broadcastable to {jac.shape[:-2]}'
            raise DimensionMismatch('tau', expected, t.shape) from err
        _finite('tau', t)
        task = self._task_torque_map(jac) @ t[..., None]
        return t - task[..., 0]

    def task_force(self, jacobian: ArrayLike, tau: ArrayLike) -> FloatArray:
        r"""Return the tool force along ``V`` that the projection removes, :math:`\hat x`.

        ``tau = X x_hat + tau_n``: the coefficients of the task directions' columns, shape
        (..., m) (for unit directions: the force [N] or moment [N·m] along each), or for the
        full task space the whole wrench (..., o) at the TCP. With ``'whitened'`` the
        generalised least-squares estimate; the wrench is :meth:`task_wrench`.
        """
        split = self.decompose(jacobian)
        t = np.asarray(tau, dtype=float)
        if t.ndim < 1 or t.shape[-1] != self.joints:
            raise DimensionMismatch('tau', f'(..., {self.joints})', t.shape)
        _finite('tau', t)
        return np.asarray((split.estimator @ t[..., None])[..., 0])

    def task_wrench(self, task_force: ArrayLike) -> FloatArray:
        """Return the wrench ``V x_hat`` (..., o) at the TCP of :meth:`task_force`'s ``x_hat``."""
        x = np.asarray(task_force, dtype=float)
        if self.directions is None:
            return x
        return np.asarray(x @ self.directions.T)

    def task_force_covariance(self, estimator: ArrayLike) -> FloatArray | None:
        r"""Return the covariance of :math:`\hat x` (..., m, m), :math:`Z \Sigma Z^T`, or None.

        Known only with a noise covariance (``'whitened'``): there it is the generalised
        least-squares covariance :math:`(X^T \Sigma^{-1} X)^{-1}`.

        Args:
            estimator: ``Z`` of :meth:`decompose` (..., m, n).
        """
        sigma = self.noise_covariance
        if sigma is None:
            return None
        z = np.asarray(estimator, dtype=float)
        return np.asarray(z @ sigma @ np.swapaxes(z, -1, -2))

    def conditioning(self, jacobian: ArrayLike) -> Conditioning:
        """Return the :class:`Conditioning` of ``J`` and of the projector it gives."""
        jac = self._check_jacobian(jacobian)
        singular = np.linalg.svd(jac, compute_uv=False)
        rank = min(self.task_dim, self.joints)
        sigma_min = singular[..., rank - 1]
        with np.errstate(divide='ignore'):
            ratio = singular[..., 0] / np.maximum(sigma_min, 1e-300)
            cond = np.where(sigma_min > 0.0, ratio, np.inf)
        proj = self._eye - self._task_torque_map(jac)
        gain = np.linalg.norm(proj, ord=2, axis=(-2, -1))
        return Conditioning(sigma_min=np.asarray(sigma_min), condition_number=np.asarray(cond),
                            gain=np.asarray(gain))


def _projector_for(jacobian: ArrayLike, directions: ArrayLike | None) -> NullSpaceProjector:
    jac = np.asarray(jacobian, dtype=float)
    if jac.ndim < 2:
        raise DimensionMismatch('jacobian', '(..., o, n)', jac.shape)
    return NullSpaceProjector(jac.shape[-2], jac.shape[-1], directions)


def null_space_projector(jacobian: ArrayLike, directions: ArrayLike | None = None) -> FloatArray:
    r"""Return the projector :math:`P = E - J^T V G^{-1} V^T (J^+)^T`.

    .. math::

        P = E - J^T V (V^T V)^{-1} V^T (J^+)^T \quad\text{or}\quad P = E - J^T (J^+)^T

    Args:
        jacobian: TCP Jacobian, shape (..., o, n), rows ``[v; w]`` in base-aligned axes.
        directions: task directions ``V`` (o, m), or None for the full task space.

    Returns:
        ``P``, shape (..., n, n). It is idempotent and annihilates ``J^T V x``.

    Raises:
        DimensionMismatch: wrong shapes.
        InvalidValue: non-finite input, a zero direction or dependent directions.
        NoStaticRedundancy: ``m >= n``.
    """
    return _projector_for(jacobian, directions).projector(jacobian)


def null_space_torque(
    jacobian: ArrayLike, tau: ArrayLike, directions: ArrayLike | None = None
) -> FloatArray:
    r"""Return the null-space torque :math:`\tau_n = P \tau` [N·m].

    Args:
        jacobian: TCP Jacobian, shape (..., o, n).
        tau: compensated joint torque ``tau_ext`` [N·m], shape (..., n).
        directions: task directions ``V`` (o, m), or None for the full task space.

    Returns:
        ``tau_n``, shape (..., n) (leading axes of ``jacobian`` and ``tau`` broadcast).

    Raises:
        DimensionMismatch: wrong shapes.
        InvalidValue: non-finite input, a zero direction or dependent directions.
        NoStaticRedundancy: ``m >= n``.
    """
    return _projector_for(jacobian, directions).torque(jacobian, tau)


def conditioning(jacobian: ArrayLike, directions: ArrayLike | None = None) -> Conditioning:
    """Return the :class:`Conditioning` of the projection at ``jacobian`` (one or a batch)."""
    return _projector_for(jacobian, directions).conditioning(jacobian)
