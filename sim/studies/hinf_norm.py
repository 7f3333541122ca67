r"""The H-infinity norm of a discrete-time linear system by Hamiltonian bisection (SciPy only).

The loop frozen at one sample, ``x_{k+1} = A x_k + B w_k``, ``z_k = C x_k``, carries modes
that the input cannot reach or the output cannot see (the amplitude state, directions of the
weights Theta): on the unit circle, they would make a norm computation fail although they do
not enter the transfer function. :func:`minimal` removes them (orthonormal Krylov bases of
the reachable subspace and of the observable one; modes on the unit circle whose part of
the transfer function vanishes to rounding are split off the Schur form), :func:`hinf_norm`
then maps the system to
continuous time by the bilinear transform, which keeps the H-infinity norm
(``G_c(s) = G_d((1 + s) / (1 - s))``), and bisects on gamma with the test of Boyd,
Balakrishnan and Kabamba (1989): gamma > ||G||_inf iff the Hamiltonian

.. math::
    H(\gamma) = \begin{bmatrix} A + B R^{-1} D^T C & B R^{-1} B^T \\
      -C^T (I + D R^{-1} D^T) C & -(A + B R^{-1} D^T C)^T \end{bmatrix},
    \quad R = \gamma^2 I - D^T D,

has no eigenvalue on the imaginary axis (A stable).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import schur, solve_sylvester

Array = NDArray[np.float64]


def _krylov_basis(A: Array, B: Array, tol: float) -> Array:
    """Orthonormal basis of span [B, A B, A^2 B, ...] (block Arnoldi, twice orthogonalised;
    a new direction counts when it keeps more than ``tol`` of its norm)."""
    n = A.shape[0]
    V = np.zeros((n, 0))
    blk = B
    while V.shape[1] < n and blk.shape[1]:
        ref = np.linalg.norm(blk, axis=0).max()
        for _ in range(2):
            blk = blk - V @ (V.T @ blk)
        U, s, _ = np.linalg.svd(blk, full_matrices=False)
        keep = s > tol * max(ref, 1e-300)
        if not keep.any():
            break
        V = np.hstack([V, U[:, keep]])[:, :n]
        blk = A @ U[:, keep]
    return V


def minimal(A: Array, B: Array, C: Array, tol: float = 1e-9) -> tuple[Array, Array, Array]:
    """(A, B, C) restricted to the reachable, then to the observable subspace."""
    V = _krylov_basis(A, B, tol)
    A1, B1, C1 = V.T @ A @ V, V.T @ B, C @ V
    W = _krylov_basis(A1.T, C1.T, tol)
    return W.T @ A1 @ W, W.T @ B1, C1 @ W


def drop_cancelled_marginal_modes(A: Array, B: Array, C: Array, tol: float = 1e-7,
                                  margin: float = 1e-6) -> tuple[Array, Array, Array]:
    """Remove the modes with |eigenvalue| >= 1 - ``margin`` when their part of the transfer
    function is negligible (``|C_2| |B_2| <= tol |C| |B|`` after block-diagonalising the
    ordered real Schur form): a numerical rank decision of :func:`minimal` can keep such a
    mode (reachable or observable to rounding). Otherwise the system is returned as it is."""
    if A.shape[0] == 0:
        return A, B, C
    T, Z, k = schur(A, output="real", sort=lambda x, y: np.hypot(x, y) < 1.0 - margin)
    if k == A.shape[0]:
        return A, B, C
    X = solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:])  # T11 X - X T22 = -T12
    Bz, Cz = Z.T @ B, C @ Z
    B1, B2 = Bz[:k] - X @ Bz[k:], Bz[k:]
    C1, C2 = Cz[:, :k], Cz[:, :k] @ X + Cz[:, k:]
    if np.linalg.norm(C2) * np.linalg.norm(B2) > tol * np.linalg.norm(C) * np.linalg.norm(B):
        return A, B, C
    return T[:k, :k], B1, C1


def hinf_norm(A: Array, B: Array, C: Array, D: Array | None = None, rtol: float = 1e-6,
              tol: float = 1e-7) -> float:
    """||C (zI - A)^{-1} B + D||_inf of a discrete-time system (module doc); ``inf`` when the
    minimal realisation (``tol`` of :func:`minimal`) has a mode on or outside the unit
    circle."""
    A, B, C = drop_cancelled_marginal_modes(*minimal(A, B, C, tol), tol)
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else D
    if A.shape[0] == 0:
        return float(np.linalg.norm(D, 2))
    if np.abs(np.linalg.eigvals(A)).max() >= 1.0 - 1e-12:
        return float("inf")
    n = A.shape[0]
    I = np.eye(n)
    Pi = np.linalg.inv(A + I)
    Ac = Pi @ (A - I)
    Bc = np.sqrt(2.0) * Pi @ B
    Cc = np.sqrt(2.0) * C @ Pi
    Dc = D - C @ Pi @ B

    def crosses(g: float) -> bool:
        R = g**2 * np.eye(B.shape[1]) - Dc.T @ Dc
        Ri = np.linalg.inv(R)
        F = Ac + Bc @ Ri @ Dc.T @ Cc
        H = np.block([[F, Bc @ Ri @ Bc.T],
                      [-Cc.T @ (np.eye(C.shape[0]) + Dc @ Ri @ Dc.T) @ Cc, -F.T]])
        ev = np.linalg.eigvals(H)
        return bool(np.any(np.abs(ev.real) < 1e-8 * max(1.0, float(np.abs(ev).max()))))

    # lower bound: the larger of |D_c| and the gain at DC and at Nyquist
    lo = max(float(np.linalg.norm(Dc, 2)),
             float(np.linalg.norm(C @ np.linalg.solve(I - A, B) + D, 2)),
             float(np.linalg.norm(C @ np.linalg.solve(-I - A, B) + D, 2)), 1e-12)
    hi = 2.0 * lo
    while crosses(hi):
        lo, hi = hi, 2.0 * hi
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if crosses(mid):
            lo = mid
        else:
            hi = mid
    return hi
