"""Kinematic and linear-algebra pieces of the compiled period (:mod:`sim.loop.compiled.period`)
as CasADi SX expressions, each the twin of a numpy one of the package: ZYX angles and their
rate matrix (:mod:`pin_dem.euler`), the DEM's task vector and Jacobian and its time variation
(:class:`pin_dem.DEMModel`), the Hadamard ratio (:mod:`pin_dem.task_space`) and an unrolled
Cholesky solve."""

from __future__ import annotations

from typing import Any

import casadi as ca

from pin_dem.dem import DEMModel


def zyx(R: Any) -> Any:
    """ZYX angles of a rotation matrix (:func:`pin_dem.euler.rotation_to_zyx`)."""
    return ca.vertcat(ca.atan2(R[1, 0], R[0, 0]),
                      ca.atan2(-R[2, 0], ca.sqrt(R[2, 1] ** 2 + R[2, 2] ** 2)),
                      ca.atan2(R[2, 1], R[2, 2]))


def rate_matrix(a: Any) -> Any:
    """E(angles), omega = E d(angles)/dt (:func:`pin_dem.euler.rate_matrix`)."""
    cy, sy, cp, sp = ca.cos(a[0]), ca.sin(a[0]), ca.cos(a[1]), ca.sin(a[1])
    return ca.vertcat(ca.horzcat(0.0, -sy, cy * cp), ca.horzcat(0.0, cy, sy * cp),
                      ca.horzcat(1.0, 0.0, -sp))


def task(dem: DEMModel, q: Any, pos: Any, rot: Any, J6: Any,
          phi0: Any = None) -> tuple[Any, Any]:
    """(p, J = dp/dq) of the DEM from the generated terms, as :class:`pin_dem.DEMModel`:
    planar [phi_ef, x, y] with the continuous angle sum and J6[[5, 0, 1]]; spatial
    [yaw, pitch, roll, x, y, z] and [E^{-1} J6_angular; J6_linear]."""
    if dem.planar:
        signs = dem._phi_signs
        phi = ca.dot(ca.DM(signs), q) + (dem._phi0 if phi0 is None else phi0)
        return ca.vertcat(phi, pos[0], pos[1]), J6[[5, 0, 1], :]
    ang = zyx(rot)
    return ca.vertcat(ang, pos), ca.vertcat(ca.solve(rate_matrix(ang), J6[3:, :]), J6[:3, :])


def task_dot(dem: DEMModel, p: Any, J: Any, dJ6: Any, v: Any) -> Any:
    """dJ/dt along v from the frame Jacobian's time variation, as
    ``DEMModel._Jdot_from_data``: planar rows [5, 0, 1]; spatial
    [E^{-1} (dJ6_angular - Edot E^{-1} J6_angular); dJ6_linear]."""
    if dem.planar:
        return dJ6[[5, 0, 1], :]
    a = p[:3]
    rates = ca.mtimes(J[:3, :], v)
    cy, sy, cp, sp = ca.cos(a[0]), ca.sin(a[0]), ca.cos(a[1]), ca.sin(a[1])
    dy, dp = rates[0], rates[1]
    Edot = ca.vertcat(ca.horzcat(0.0, -cy * dy, -sy * cp * dy - cy * sp * dp),
                      ca.horzcat(0.0, -sy * dy, cy * cp * dy - sy * sp * dp),
                      ca.horzcat(0.0, 0.0, -cp * dp))
    top = ca.solve(rate_matrix(a), dJ6[3:, :] - ca.mtimes(Edot, J[:3, :]))
    return ca.vertcat(top, dJ6[:3, :])


def hadamard(J: Any) -> tuple[Any, Any]:
    """(det J, |det J| / prod of row norms), as pin_dem.task_space.hadamard_ratio."""
    det = ca.det(J)
    norms = 1
    for i in range(J.shape[0]):
        norms = norms * ca.norm_2(J[i, :])
    return det, ca.if_else(norms > 0, ca.fabs(det) / norms, 0.0)


def chol_solve(M: Any, B: Any) -> Any:
    """M^{-1} B for a symmetric positive definite M (an SX Cholesky, unrolled)."""
    n = M.shape[0]
    L: list[list[Any]] = [[None] * n for _ in range(n)]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        L[j][j] = ca.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / L[j][j]
    cols = []
    for c in range(B.shape[1]):
        y: list[Any] = [None] * n
        for i in range(n):
            s = B[i, c]
            for k in range(i):
                s = s - L[i][k] * y[k]
            y[i] = s / L[i][i]
        x: list[Any] = [None] * n
        for i in reversed(range(n)):
            s = y[i]
            for k in range(i + 1, n):
                s = s - L[k][i] * x[k]
            x[i] = s / L[i][i]
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)
