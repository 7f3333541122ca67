"""Per-sample reductions of a run's logs, one column at a time.

A log block is an (N, k) view with k small (1 to 7) into the run's (N, ny) buffer: a numpy
reduction along ``axis=1`` walks it one short row at a time (one inner loop per sample), so
these helpers combine its k columns elementwise instead (k vector operations of length N),
adding them in order as numpy's reduction of so few values does: the same floats
(``tests/test_evaluation_twin.py`` finds the metrics reduced here bit-equal to the plain
numpy expressions). The ``nan*`` ones are numpy's ``nanmax`` / ``nanmin`` / ``nanmean``
without their copies when nothing is NaN. :func:`zyx_rotations` and :func:`trace_cosines`
write the 3 x 3 products out for all samples at once: the sums of a matrix product in
another order (a rotation angle differs in its last digits, 2e-15 relative on
``spatial_plane``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def row_sumsq(a: Array) -> Array:
    """``sum_j a[:, j]^2`` per row (N,) (``np.sum(a * a, axis=1)``)."""
    out = a[:, 0] * a[:, 0]
    for j in range(1, a.shape[1]):
        out += a[:, j] * a[:, j]
    return out


def row_norm(a: Array) -> Array:
    """Euclidean norm per row (N,) (``np.linalg.norm(a, axis=1)``)."""
    return np.sqrt(row_sumsq(a))


def row_dist(a: Array, b: Array) -> Array:
    """``np.linalg.norm(a - b, axis=1)`` (N,) for a log block ``a`` (N, k) and ``b`` of the
    same shape or one row (k,) (a broadcast row is another slow inner loop per sample)."""
    two = b.ndim == 2
    d = a[:, 0] - (b[:, 0] if two else b[0])
    out = d * d
    for j in range(1, a.shape[1]):
        d = a[:, j] - (b[:, j] if two else b[j])
        out += d * d
    return np.sqrt(out)


def drift_max(a: Array) -> float:
    """``np.nanmax(np.abs(a - a[:1]))`` of a non-empty log block (N, k): the largest change
    of an entry from the first sample (NaN if every change is)."""
    if a.shape[1] == 1:  # one column: its own largest change (the fmax of one value)
        return nanmax(np.abs(a[:, 0] - a[0, 0]))
    return float(np.fmax.reduce([nanmax(np.abs(a[:, j] - a[0, j]))
                                 for j in range(a.shape[1])]))


def abs_columns(a: Array) -> list[Array]:
    """``np.abs`` of each column of a log block (N, k)."""
    return [np.abs(a[:, j]) for j in range(a.shape[1])]


def row_max(a: Array) -> Array:
    """Largest entry per row (N,), NaN where a row has one (``a.max(axis=1)``)."""
    out = a[:, 0].copy()
    for j in range(1, a.shape[1]):
        np.maximum(out, a[:, j], out=out)
    return out


def row_min(a: Array) -> Array:
    """Smallest entry per row (N,), NaN where a row has one (``a.min(axis=1)``)."""
    out = a[:, 0].copy()
    for j in range(1, a.shape[1]):
        np.minimum(out, a[:, j], out=out)
    return out


def rows_finite(a: Array) -> NDArray[np.bool_]:
    """Whether every entry of a row is finite (N,) (``np.isfinite(a).all(axis=1)``)."""
    out = np.isfinite(a[:, 0])
    for j in range(1, a.shape[1]):
        out &= np.isfinite(a[:, j])
    return out


def abs_max(a: Array) -> float:
    """``np.max(np.abs(a))`` of a non-empty log block (N, k), NaN if an entry is."""
    return max((float(np.abs(a[:, j]).max()) for j in range(a.shape[1])),
               key=lambda x: math.inf if x != x else x)


def nanmax(a: Array) -> float:
    """``np.nanmax(a)`` of a non-empty array (NaN if every entry is)."""
    return float(np.fmax.reduce(a, axis=None))


def nanmin(a: Array) -> float:
    """``np.nanmin(a)`` of a non-empty array (NaN if every entry is)."""
    return float(np.fmin.reduce(a, axis=None))


def nanmean(a: Array) -> float:
    """``np.nanmean(a)`` of a non-empty 1-D array (the plain mean when nothing is NaN: the
    same sum, divided by the same count)."""
    total = float(a.sum())
    if total == total:  # no NaN among the terms (an infinite one: inf, as nanmean)
        return total / a.shape[0]
    with np.errstate(invalid="ignore"):
        return float(np.nanmean(a)) if not np.isnan(a).all() else math.nan


def nanargmax(a: Array) -> int:
    """``np.nanargmax(a)`` of a non-empty 1-D array with a non-NaN entry."""
    k = int(np.argmax(a))
    return k if a[k] == a[k] else int(np.nanargmax(a))


def zyx_rotations(angles: Array) -> Array:
    """The rotation matrices (N, 3, 3) of ZYX angles (N, 3) [rad], ``R_z R_y R_x`` as
    :func:`pin_dem.euler.zyx_to_rotation` (written out entry by entry)."""
    cy, sy = np.cos(angles[:, 0]), np.sin(angles[:, 0])
    cp, sp = np.cos(angles[:, 1]), np.sin(angles[:, 1])
    cr, sr = np.cos(angles[:, 2]), np.sin(angles[:, 2])
    R = np.empty((angles.shape[0], 3, 3))
    R[:, 0, 0], R[:, 1, 0], R[:, 2, 0] = cy * cp, sy * cp, -sp
    R[:, 0, 1] = cy * sp * sr - sy * cr
    R[:, 1, 1] = sy * sp * sr + cy * cr
    R[:, 2, 1] = cp * sr
    R[:, 0, 2] = cy * sp * cr + sy * sr
    R[:, 1, 2] = sy * sp * cr - cy * sr
    R[:, 2, 2] = cp * cr
    return R


def trace_cosines(angles: Array) -> Array:
    """``(trace(R(a_0)^T R(a_k)) - 1) / 2`` per sample (N,) from ZYX angles (N, 3): the cosine
    of the rotation angle from the start (NaN where an angle is)."""
    R = zyx_rotations(angles)
    R0 = R[0]
    tr = np.zeros(angles.shape[0])  # trace(R0^T R_k) = sum_ij R0_ij R_k,ij
    for i in range(3):
        for j in range(3):
            tr += R0[i, j] * R[:, i, j]
    return (tr - 1.0) / 2.0


def angles_from_start(angles: Array) -> Array:
    """The rotation angle [rad] of ``R(a_0)^T R(a_k)`` per sample (N,) from ZYX angles (N, 3):
    ``acos`` of :func:`trace_cosines` clipped to [-1, 1], NaN where the cosine is."""
    return np.arccos(np.clip(trace_cosines(angles), -1.0, 1.0))
