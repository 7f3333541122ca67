"""The ``queries`` section: every ``pin_dem`` dynamics query beside the raw Pinocchio calls it
wraps and (task-space queries) beside the same math written inline in plain numpy."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from pin_dem import DEMModel, SMModel
from pin_dem.examples import urdf_path
from pin_dem.sim.bench.timing import time_us

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


JOINT_SPACE = ("mass_matrix", "coriolis_matrix", "forward_dynamics", "inverse_dynamics",
               "forward_dynamics_derivatives")
TASK_SPACE = ("task_vector", "task_jacobian", "task_jacobian_dot", "task_mass",
              "task_dynamics")
#: (label, class, URDF, queries)
QUERY_MODELS = (
    ("uarm_dem", DEMModel, "uarm_dem", JOINT_SPACE + TASK_SPACE),
    ("spatial3_dem", DEMModel, "spatial3_dem", JOINT_SPACE + TASK_SPACE),
    ("ur5_sm", SMModel, "ur5_sm", JOINT_SPACE),
    ("ur5_dem", DEMModel, "ur5_dem", JOINT_SPACE),
)


def _state(rigid: DEMModel | SMModel, seed: int = 0) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    nb = 1 if rigid.planar else 3
    q_dem = rng.uniform(-0.8, 0.8, nb + rigid.n_active)
    v_dem = rng.uniform(-0.5, 0.5, nb + rigid.n_active)
    if isinstance(rigid, SMModel):
        q, v = rigid.state_from_dem(q_dem, v_dem)
    else:
        q, v = q_dem, v_dem
    tau = rng.uniform(-1.0, 1.0, rigid.n_active)
    return q, v, tau, rigid.B_tau @ tau, rng.uniform(-1.0, 1.0, rigid.nv)


def query_calls(rigid: DEMModel | SMModel) -> dict[str, tuple[Callable[[], object],
                                                              Callable[[], object]]]:
    """query -> (the pin_dem call, the raw Pinocchio calls it makes)."""
    q, v, tau, tau_full, a = _state(rigid)
    m, d = rigid.model, rigid.data
    vm, vd = rigid._vmodel, rigid._vdata  # the spatial DEM's exact twin (pin_dem.dem)
    out: dict[str, tuple[Callable[[], object], Callable[[], object]]] = {
        "mass_matrix": (lambda: rigid.mass_matrix(q), lambda: pin.crba(m, d, q)),
        "coriolis_matrix": (lambda: rigid.coriolis_matrix(q, v),
                            lambda: pin.computeCoriolisMatrix(vm, vd, q, v)),
        "forward_dynamics": (lambda: rigid.forward_dynamics(q, v, tau),
                             lambda: pin.aba(m, d, q, v, tau_full)),
        "inverse_dynamics": (lambda: rigid.inverse_dynamics(q, v, a),
                             lambda: pin.rnea(m, d, q, v, a)),
        "forward_dynamics_derivatives": (
            lambda: rigid.forward_dynamics_derivatives(q, v, tau),
            lambda: pin.computeABADerivatives(vm, vd, q, v, tau_full)),
    }
    if isinstance(rigid, DEMModel):
        dem, ee = rigid, rigid._vee

        def raw_jacobian() -> object:
            pin.computeJointJacobians(vm, vd, q)
            pin.updateFramePlacement(vm, vd, ee)
            return pin.getFrameJacobian(vm, vd, ee, _LWA)

        def raw_jacobian_dot() -> object:
            pin.computeJointJacobiansTimeVariation(vm, vd, q, v)
            pin.updateFramePlacement(vm, vd, ee)
            return pin.getFrameJacobianTimeVariation(vm, vd, ee, _LWA)

        def raw_task_mass() -> object:
            pin.crba(m, d, q)
            return raw_jacobian()

        def raw_task_dynamics() -> object:
            pin.crba(m, d, q)
            pin.computeCoriolisMatrix(vm, vd, q, v)
            pin.updateFramePlacement(vm, vd, ee)
            pin.getFrameJacobian(vm, vd, ee, _LWA)
            return pin.getFrameJacobianTimeVariation(vm, vd, ee, _LWA)

        out.update({
            "task_vector": (lambda: dem.task_vector(q),
                            lambda: pin.framesForwardKinematics(vm, vd, q)),
            "task_jacobian": (lambda: dem.task_jacobian(q), raw_jacobian),
            "task_jacobian_dot": (lambda: dem.task_jacobian_dot(q, v), raw_jacobian_dot),
        })
        if dem.square:
            out.update({
                "task_mass": (lambda: dem.task_mass(q), raw_task_mass),
                "task_dynamics": (lambda: dem.task_dynamics(q, v), raw_task_dynamics),
            })
    return out


def _zyx_inline(R: np.ndarray) -> tuple[float, float, float]:
    return (math.atan2(R[1, 0], R[0, 0]), math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2])),
            math.atan2(R[2, 1], R[2, 2]))


def _E_inv_inline(yaw: float, pitch: float) -> np.ndarray:
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    return np.array([[sp * cy / cp, sp * sy / cp, 1.0], [-sy, cy, 0.0], [cy / cp, sy / cp, 0.0]])


def _E_dot_inline(yaw: float, pitch: float, dy: float, dp: float) -> np.ndarray:
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    return np.array([[0.0, -cy * dy, -sy * cp * dy - cy * sp * dp],
                     [0.0, -sy * dy, cy * cp * dy - sy * sp * dp], [0.0, 0.0, -cp * dp]])


def inline_calls(dem: DEMModel) -> dict[str, Callable[[], object]]:
    """The task-space queries written inline, as a user would without pin_dem: the same
    Pinocchio calls and the same equations (eq. 3) in plain numpy (``numpy.linalg.inv``,
    ``@``), no argument checks, no result objects, no singularity check. The comparator for
    the wrapper's own overhead: Pinocchio has no task-space query in these coordinates, so
    the bare Pinocchio calls leave out the math. Each returns what the query returns (the
    tests hold them equal)."""
    q, v, _, _, _ = _state(dem)
    m, d = dem.model, dem.data
    vm, vd, ee = dem._vmodel, dem._vdata, dem._vee
    planar = dem.planar
    rows = [5, 0, 1]

    def p_of(oMf: pin.SE3) -> np.ndarray:
        if planar:
            t = oMf.translation
            return np.array([dem._phi_signs @ q + dem._phi0, t[0], t[1]])
        return np.concatenate([_zyx_inline(oMf.rotation), oMf.translation])

    def J_of(oMf: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
        J6 = pin.getFrameJacobian(vm, vd, ee, _LWA)
        if planar:
            return J6[rows], J6
        ang = _zyx_inline(oMf.rotation)
        return np.vstack([_E_inv_inline(ang[0], ang[1]) @ J6[3:], J6[:3]]), J6

    def Jdot_of(oMf: pin.SE3, J: np.ndarray) -> np.ndarray:
        dJ6 = pin.getFrameJacobianTimeVariation(vm, vd, ee, _LWA)
        if planar:
            return dJ6[rows]
        ang = _zyx_inline(oMf.rotation)
        rates = J[:3] @ v
        Ei = _E_inv_inline(ang[0], ang[1])
        Edot = _E_dot_inline(ang[0], ang[1], rates[0], rates[1])
        return np.vstack([Ei @ (dJ6[3:] - Edot @ J[:3]), dJ6[:3]])

    def full_M() -> np.ndarray:
        M = pin.crba(m, d, q)
        return np.triu(M) + np.triu(M, 1).T

    def task_vector() -> object:
        pin.forwardKinematics(vm, vd, q)
        return p_of(pin.updateFramePlacement(vm, vd, ee))

    def task_jacobian() -> object:
        pin.computeJointJacobians(vm, vd, q)
        return J_of(pin.updateFramePlacement(vm, vd, ee))[0]

    def task_jacobian_dot() -> object:
        pin.computeJointJacobiansTimeVariation(vm, vd, q, v)
        oMf = pin.updateFramePlacement(vm, vd, ee)
        return Jdot_of(oMf, J_of(oMf)[0])

    def task_mass() -> object:
        M = full_M()
        pin.computeJointJacobians(vm, vd, q)
        oMf = pin.updateFramePlacement(vm, vd, ee)
        J = J_of(oMf)[0]
        J_inv = np.linalg.inv(J)
        return p_of(oMf), J, J_inv, J_inv.T @ M @ J_inv

    def task_dynamics() -> object:
        M = full_M()
        C = pin.computeCoriolisMatrix(vm, vd, q, v)
        oMf = pin.updateFramePlacement(vm, vd, ee)
        J = J_of(oMf)[0]
        J_inv = np.linalg.inv(J)
        Jdot = Jdot_of(oMf, J)
        return (p_of(oMf), J, J_inv, J_inv.T @ M @ J_inv, Jdot,
                J_inv.T @ (C - M @ J_inv @ Jdot) @ J_inv)

    out: dict[str, Callable[[], object]] = {"task_vector": task_vector,
                                            "task_jacobian": task_jacobian,
                                            "task_jacobian_dot": task_jacobian_dot}
    if dem.square:
        out.update({"task_mass": task_mass, "task_dynamics": task_dynamics})
    return out


def bench_queries(repeat: int, budget: float) -> list[dict[str, Any]]:
    """us per call of every query, pin_dem and raw Pinocchio, and their ratio; for the
    task-space queries also the same computation written inline (:func:`inline_calls`) and
    the ratio to it (the wrapper's own overhead)."""
    rows = []
    for label, cls, urdf, queries in QUERY_MODELS:
        rigid = cls.from_urdf(urdf_path(urdf))
        calls = query_calls(rigid)
        inline = inline_calls(rigid) if isinstance(rigid, DEMModel) else {}
        for query in queries:
            ours, raw = calls[query]
            ours_us, raw_us = time_us(ours, repeat, budget), time_us(raw, repeat, budget)
            row = {"model": label, "nv": rigid.nv, "query": query, "wrapper_us": ours_us,
                   "raw_us": raw_us, "overhead_us": ours_us - raw_us,
                   "ratio": ours_us / raw_us}
            if query in inline:
                inline_us = time_us(inline[query], repeat, budget)
                row.update({"inline_us": inline_us, "ratio_inline": ours_us / inline_us})
            rows.append(row)
    return rows



def table(rows: list[dict[str, Any]]) -> str:
    """The console table of :func:`bench_queries`."""
    out = [f"{'model':<13} {'nv':>3} {'query':<29} {'pin_dem':>8} {'raw pin':>8} "
           f"{'ratio':>6} {'inline':>8} {'ratio':>6}   [us per call; inline = the "
           "same math in plain numpy]"]
    out += [f"{r['model']:<13} {r['nv']:>3} {r['query']:<29} {r['wrapper_us']:>8.2f} "
            f"{r['raw_us']:>8.2f} {r['ratio']:>6.2f}"
            + (f" {r['inline_us']:>8.2f} {r['ratio_inline']:>6.2f}" if "inline_us" in r
               else "") for r in rows]
    return "\n".join(out)
