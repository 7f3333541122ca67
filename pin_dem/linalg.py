"""Small dense linear algebra for the hot loops (2x2 to 6x6 systems).

``numpy.linalg.solve`` / ``inv`` / ``det`` spend ~3-6 us per call on argument checks and
dispatch for matrices this small, ten times the arithmetic. These helpers call the same
LAPACK routine (``dgesv``: LU with partial pivoting, as ``numpy.linalg`` does) through
``scipy.linalg.lapack`` (~1 us), and read the determinant off the same LU factors the way
``numpy.linalg.det`` does. Inputs are not checked: callers pass float arrays of the right
shapes.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

Array = NDArray[np.float64]

_dgesv = lapack.dgesv
_dgetrf = lapack.dgetrf
_EYE: dict[int, Array] = {}
#: per size n, the flat indices of the strict lower triangle and of its mirror image
_TRIL_FLAT: dict[int, tuple[NDArray[np.intp], NDArray[np.intp]]] = {}


def _eye(n: int) -> Array:
    eye = _EYE.get(n)
    if eye is None:
        eye = np.eye(n)
        eye.setflags(write=False)
        _EYE[n] = eye
    return eye


def solve(A: Array, b: Array) -> Array:
    """x with A x = b: Cramer's rule for a 2x2 A and a vector b, LAPACK dgesv otherwise;
    :class:`numpy.linalg.LinAlgError` if A is (exactly) singular."""
    if A.shape == (2, 2) and b.ndim == 1:
        (a11, a12), (a21, a22) = A.tolist()
        b1, b2 = b.tolist()
        det = a11 * a22 - a12 * a21
        if det == 0.0 or not math.isfinite(det):
            raise np.linalg.LinAlgError("singular matrix (2x2 determinant 0)")
        return np.array(((a22 * b1 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det))
    _, _, x, info = _dgesv(A, b)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular matrix (dgesv info = {info})")
    return x


def inv(A: Array) -> Array:
    """A^{-1} (LAPACK dgesv on the identity); NaN entries if A is exactly singular."""
    _, _, X, info = _dgesv(A, _eye(A.shape[0]))
    return X if info == 0 else np.full(A.shape, np.nan)


def _det_from_lu(lu: Array, piv: NDArray[np.int32]) -> float:
    """det A from LU factors: prod(diag U) times the sign of the row permutation (pure Python:
    for n <= 6 this beats numpy's reductions several times over)."""
    det = 1.0
    for u in lu.diagonal().tolist():
        det *= u
    swaps = sum(1 for i, p in enumerate(piv.tolist()) if p != i)
    return -det if swaps % 2 else det


def inv_det(A: Array) -> tuple[Array, float]:
    """(A^{-1}, det A) from one LU factorisation; the inverse is NaN-free only if det != 0.

    A singular A gives det = 0 and an inverse of NaN/inf entries (no exception), so that the
    caller can report the singularity with its own error and data.
    """
    lu, piv, X, info = _dgesv(A, _eye(A.shape[0]))
    if info > 0:
        return np.full(A.shape, np.nan), 0.0
    return X, _det_from_lu(lu, piv)


def symmetrize_upper(M: Array, tril: tuple[NDArray[np.intp], NDArray[np.intp]]) -> Array:
    """Mirror the upper triangle of the square ``M`` into its strict lower triangle, in place
    (``tril = numpy.tril_indices(n, -1)``, computed once by the caller); returns ``M``."""
    n = M.shape[0]
    i, j = tril
    flat = _TRIL_FLAT.get(n)
    if flat is None:
        flat = _TRIL_FLAT[n] = (i * n + j, j * n + i)
    lower, upper = flat
    M.put(lower, M.take(upper))  # flat indices: cheaper than a 2-D fancy index
    return M


def ratio_from_det(J: Array, det: float) -> float:
    """|det J| / prod of the row norms of J (the Hadamard ratio, in [0, 1])."""
    norms = 1.0
    for row in J.tolist():
        norms *= math.sqrt(sum(x * x for x in row))
    return abs(det) / norms if norms > 0 else 0.0


def inv_hadamard(J: Array) -> tuple[Array, float, float]:
    """(J^{-1}, det J, Hadamard ratio) of a square J: the adjugate over the determinant for
    2x2 and 3x3 (closed forms), one LAPACK LU (dgesv) otherwise. An exactly singular J gives
    det = 0 and a NaN inverse (no exception): the caller reports it with its own data."""
    rows = J.tolist()
    n = len(rows)
    if n == 3:
        (a, b, c), (d, e, f), (g, h, i) = rows
        A, B, C = e * i - f * h, f * g - d * i, d * h - e * g  # cofactors of row 0
        det = a * A + b * B + c * C
        inv = np.array(((A, c * h - b * i, b * f - c * e),
                        (B, a * i - c * g, c * d - a * f),
                        (C, b * g - a * h, a * e - b * d))) / det if det != 0.0 else None
    elif n == 2:
        (a, b), (c, d) = rows
        det = a * d - b * c
        inv = np.array(((d, -b), (-c, a))) / det if det != 0.0 else None
    else:
        lu, piv, X, info = _dgesv(J, _eye(n))
        det = 0.0 if info > 0 else _det_from_lu(lu, piv)
        inv = X if info == 0 else None
    norms = 1.0
    for row in rows:
        norms *= math.hypot(*row)
    ratio = abs(det) / norms if norms > 0 else 0.0
    return (np.full(J.shape, np.nan) if inv is None else inv), det, ratio


def hadamard_ratio_fast(J: Array) -> tuple[float, float]:
    """(det J, |det J| / prod of row norms), as :func:`pin_dem.task_space.hadamard_ratio`:
    the 2x2 and 3x3 determinants in closed form (cofactor expansion), larger ones from LAPACK's
    LU (dgetrf)."""
    rows = J.tolist()
    n = len(rows)
    if n == 3:
        (a, b, c), (d, e, f), (g, h, i) = rows
        det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    elif n == 2:
        (a, b), (c, d) = rows
        det = a * d - b * c
    else:
        lu, piv, info = _dgetrf(J)
        det = 0.0 if info > 0 else _det_from_lu(lu, piv)
    norms = 1.0
    for row in rows:
        norms *= math.hypot(*row)
    return det, (abs(det) / norms if norms > 0 else 0.0)
