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


def rate_matrix_inverse(a: Any) -> Any:
    """E(angles)^{-1} in closed form (:func:`pin_dem.euler.rate_matrix_inverse`)."""
    cy, sy, cp, sp = ca.cos(a[0]), ca.sin(a[0]), ca.cos(a[1]), ca.sin(a[1])
    return ca.vertcat(ca.horzcat(sp * cy / cp, sp * sy / cp, 1.0), ca.horzcat(-sy, cy, 0.0),
                      ca.horzcat(cy / cp, sy / cp, 0.0))


def rate_matrix_dot(a: Any, rates: Any) -> Any:
    """dE/dt along ``rates = d(angles)/dt`` (:func:`pin_dem.euler.rate_matrix_dot`)."""
    cy, sy, cp, sp = ca.cos(a[0]), ca.sin(a[0]), ca.cos(a[1]), ca.sin(a[1])
    dy, dp = rates[0], rates[1]
    return ca.vertcat(ca.horzcat(0.0, -cy * dy, -sy * cp * dy - cy * sp * dp),
                      ca.horzcat(0.0, -sy * dy, cy * cp * dy - sy * sp * dp),
                      ca.horzcat(0.0, 0.0, -cp * dp))


def zyx_to_rotation(a: Any) -> Any:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (:func:`pin_dem.euler.zyx_to_rotation`)."""
    cy, sy, cp, sp = ca.cos(a[0]), ca.sin(a[0]), ca.cos(a[1]), ca.sin(a[1])
    cr, sr = ca.cos(a[2]), ca.sin(a[2])
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr))


def _layout(dem: DEMModel) -> Any:
    lay = dem.layout
    assert lay is not None
    return [int(i) for i in lay.orientation], [int(i) for i in lay.extra_v]


def _extra_rows(dem: DEMModel, extra_v: list[int]) -> Any:
    """The rows e_extra^T of the base-rooted J (one 1 per extra joint)."""
    E = ca.DM.zeros(len(extra_v), dem.nv)
    for r, c in enumerate(extra_v):
        E[r, c] = 1.0
    return E


def task_base(dem: DEMModel, q: Any, pos: Any, rot: Any, J6: Any,
              R_ref: Any) -> tuple[Any, Any]:
    """(p, J) of the base-rooted layout (:mod:`pin_dem.task_coords`), as
    ``DEMModel.task_vector_from_placement`` and ``DEMModel._J_base``:
    p = [q_b; x, y, z; alpha_ZYX(R_ref^T R)_sel; q_extra],
    J = [I 0; J_v; (E^{-1} R_ref^T J_w)_sel; e_extra^T]; ``R_ref`` (3 x 3) a symbol or
    numbers."""
    orient, extra_v = _layout(dem)
    nv = dem.nv
    R_ref_T = R_ref.T
    ang = zyx(ca.mtimes(R_ref_T, rot))
    p = ca.vertcat(q[:3], pos, ang[orient] if orient else ca.SX(0, 1),
                   *[q[i] for i in extra_v])
    top = ca.horzcat(ca.DM.eye(3), ca.DM.zeros(3, nv - 3))
    rows = [top, J6[:3, :]]
    if orient:
        Jr = ca.mtimes(rate_matrix_inverse(ang), ca.mtimes(R_ref_T, J6[3:, :]))
        rows.append(Jr[orient, :])
    if extra_v:
        rows.append(_extra_rows(dem, extra_v))
    return p, ca.vertcat(*rows)


def task_dot_base(dem: DEMModel, rot: Any, J6: Any, dJ6: Any, v: Any, R_ref: Any) -> Any:
    """dJ/dt of the base-rooted layout along v, as ``DEMModel._Jdot_base``: zero rows for
    q_b and the extra joints, dJ_v, and E^{-1} (R_ref^T dJ_w - Edot E^{-1} R_ref^T J_w)."""
    orient, extra_v = _layout(dem)
    nv = dem.nv
    rows = [ca.DM.zeros(3, nv), dJ6[:3, :]]
    if orient:
        R_ref_T = R_ref.T
        ang = zyx(ca.mtimes(R_ref_T, rot))
        E_inv = rate_matrix_inverse(ang)
        Jw_ref = ca.mtimes(R_ref_T, J6[3:, :])
        Edot = rate_matrix_dot(ang, ca.mtimes(E_inv, ca.mtimes(Jw_ref, v)))
        top = ca.mtimes(E_inv, ca.mtimes(R_ref_T, dJ6[3:, :])
                        - ca.mtimes(Edot, ca.mtimes(E_inv, Jw_ref)))
        rows.append(top[orient, :])
    if extra_v:
        rows.append(ca.DM.zeros(len(extra_v), nv))
    return ca.vertcat(*rows)


def task_from_pose(dem: DEMModel, q: Any, pose: Any, rate: Any, qdot_m: Any, J6: Any,
                   R_ref: Any) -> tuple[Any, Any]:
    """(p, pdot) of the base-rooted layout from what is measured, as
    ``DEMModel.task_from_pose``: q = [q_b, q_m], the pose [yaw, pitch, roll, x, y, z] and its
    rate, the joint rates; qdot_b solved from the angular rows
    ``omega = J_wb qdot_b + J_wm qdot_m`` of the DEM's frame Jacobian ``J6`` at q."""
    orient, extra_v = _layout(dem)
    omega = ca.mtimes(rate_matrix(pose[:3]), rate[:3])
    Jw = J6[3:, :]
    qdot_b = ca.solve(Jw[:, :3], omega - ca.mtimes(Jw[:, 3:], qdot_m))
    R_ref_T = R_ref.T
    ang = zyx(ca.mtimes(R_ref_T, zyx_to_rotation(pose[:3])))
    ang_rate = ca.mtimes(rate_matrix_inverse(ang), ca.mtimes(R_ref_T, omega))
    v = ca.vertcat(qdot_b, qdot_m)
    none = ca.SX(0, 1)
    p = ca.vertcat(q[:3], pose[3:], ang[orient] if orient else none, *[q[i] for i in extra_v])
    pdot = ca.vertcat(qdot_b, rate[3:], ang_rate[orient] if orient else none,
                      *[v[i] for i in extra_v])
    return p, pdot


def task(dem: DEMModel, q: Any, pos: Any, rot: Any, J6: Any,
         phi0: Any = None, R_ref: Any = None) -> tuple[Any, Any]:
    """(p, J = dp/dq) of the DEM from the generated terms, as :class:`pin_dem.DEMModel`:
    planar [phi_ef, x, y] with the continuous angle sum and J6[[5, 0, 1]]; spatial
    [yaw, pitch, roll, x, y, z] and [E^{-1} J6_angular; J6_linear]; base-rooted
    :func:`task_base` (``R_ref``: the model's own numbers when None)."""
    if dem.base_rooted:
        return task_base(dem, q, pos, rot, J6,
                         ca.DM(dem.orientation_ref) if R_ref is None else R_ref)
    if dem.planar:
        signs = dem._phi_signs
        phi = ca.dot(ca.DM(signs), q) + (dem._phi0 if phi0 is None else phi0)
        return ca.vertcat(phi, pos[0], pos[1]), J6[[5, 0, 1], :]
    ang = zyx(rot)
    return ca.vertcat(ang, pos), ca.vertcat(ca.solve(rate_matrix(ang), J6[3:, :]), J6[:3, :])


def task_dot(dem: DEMModel, p: Any, J: Any, dJ6: Any, v: Any, rot: Any = None,
             J6: Any = None, R_ref: Any = None) -> Any:
    """dJ/dt along v from the frame Jacobian's time variation, as
    ``DEMModel._Jdot_from_data``: planar rows [5, 0, 1]; spatial
    [E^{-1} (dJ6_angular - Edot E^{-1} J6_angular); dJ6_linear]; base-rooted
    :func:`task_dot_base` (needs the frame's ``rot``, ``J6`` and ``R_ref``)."""
    if dem.base_rooted:
        return task_dot_base(dem, rot, J6, dJ6, v,
                             ca.DM(dem.orientation_ref) if R_ref is None else R_ref)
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
