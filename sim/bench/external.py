"""The ``external`` section: MuJoCo (mass matrix, forward dynamics, an RK4 step of the
free-floating UR5 SM) and roboticstoolbox-python (inertia, Coriolis, Jacobian, forward
dynamics of the UARM DEM written as DH links), each checked against Pinocchio before it is
timed; both optional (the ``[bench]`` extra), a note in the report without them."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from pin_dem import DEMModel, SMModel
from pin_dem.examples import urdf_path
from pin_dem.integrators import rk4_step
from pin_dem.sim.bench.queries import _state
from pin_dem.sim.bench.timing import time_us

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


# --------------------------------------------------------------------- MuJoCo (optional)
def mjcf_from_pinocchio(model: pin.Model, name: str = "robot") -> str:
    """An MJCF text of a Pinocchio chain of revolute joints under a free-flyer, planar or
    fixed root (zero gravity): same bodies, placements and inertias. Free-flyer and planar
    roots become MuJoCo's free joint and slide-slide-hinge; their base velocity coordinates
    differ from Pinocchio's (world vs local), the joint-space blocks do not."""
    children: dict[int, list[int]] = {}
    for i in range(1, model.njoints):
        children.setdefault(model.parents[i], []).append(i)

    def fmt(a: Any) -> str:
        return " ".join(f"{float(x):.17g}" for x in np.asarray(a).ravel())

    def body(i: int, depth: int) -> str:
        j = model.joints[i]
        kind = j.shortname()
        M = model.jointPlacements[i]
        quat = pin.Quaternion(M.rotation)
        ind = "  " * depth
        if kind == "JointModelFreeFlyer":
            joint = f'{ind}  <freejoint name="root"/>\n'
        elif kind == "JointModelPlanar":
            joint = (f'{ind}  <joint name="root_x" type="slide" axis="1 0 0"/>\n'
                     f'{ind}  <joint name="root_y" type="slide" axis="0 1 0"/>\n'
                     f'{ind}  <joint name="root_th" type="hinge" axis="0 0 1"/>\n')
        elif kind in ("JointModelRX", "JointModelRY", "JointModelRZ"):
            axis = {"JointModelRX": "1 0 0", "JointModelRY": "0 1 0",
                    "JointModelRZ": "0 0 1"}[kind]
            joint = f'{ind}  <joint name="{model.names[i]}" type="hinge" axis="{axis}"/>\n'
        elif kind == "JointModelRevoluteUnaligned":
            axis = fmt(j.extract().axis)
            joint = f'{ind}  <joint name="{model.names[i]}" type="hinge" axis="{axis}"/>\n'
        else:
            raise ValueError(f"no MJCF for a {kind}")
        Y = model.inertias[i]
        I = np.asarray(Y.inertia)
        mass = max(float(Y.mass), 1e-9)
        full = [I[0, 0] + 1e-12, I[1, 1] + 1e-12, I[2, 2] + 1e-12, I[0, 1], I[0, 2], I[1, 2]]
        inertial = (f'{ind}  <inertial pos="{fmt(Y.lever)}" mass="{mass:.17g}" '
                    f'fullinertia="{fmt(full)}"/>\n')
        inner = "".join(body(c, depth + 1) for c in children.get(i, []))
        return (f'{ind}<body name="b{i}" pos="{fmt(M.translation)}" '
                f'quat="{quat.w:.17g} {quat.x:.17g} {quat.y:.17g} {quat.z:.17g}">\n'
                f"{joint}{inertial}{inner}{ind}</body>\n")

    tree = "".join(body(c, 2) for c in children.get(0, []))
    return (f'<mujoco model="{name}">\n  <option gravity="0 0 0" integrator="RK4" '
            f'timestep="0.001"/>\n  <worldbody>\n{tree}  </worldbody>\n</mujoco>\n')


def _arm_block(rigid: SMModel | DEMModel) -> slice:
    return slice(rigid.nv - rigid.n_active, rigid.nv)


def bench_mujoco(repeat: int, budget: float) -> dict[str, Any]:
    """MuJoCo against Pinocchio and pin_dem on the free-floating UR5 SM."""
    try:
        import mujoco
    except ImportError:
        from pin_dem.install import install_hint

        return {"available": False, "reason": f"mujoco is not installed "
                                              f"({install_hint('bench')})"}
    sm = SMModel.from_urdf(urdf_path("ur5_sm"))
    mj = mujoco.MjModel.from_xml_string(mjcf_from_pinocchio(sm.model, "ur5_sm"))
    md = mujoco.MjData(mj)
    q, v, tau, tau_full, _ = _state(sm)
    arm = _arm_block(sm)
    na = sm.n_active
    # same configuration: base pose (MuJoCo quaternion w first), joint angles; arm rates only
    md.qpos[:3] = q[:3]
    md.qpos[3:7] = [q[6], q[3], q[4], q[5]]
    md.qpos[7:] = q[7:]
    v0 = np.zeros(sm.nv)
    v0[arm] = v[arm]
    md.qvel[:] = v0
    md.qfrc_applied[:] = tau_full
    mujoco.mj_forward(mj, md)
    M_mj = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, md, M_mj)
    M_pin = sm.mass_matrix(q)
    err_M = float(np.abs(M_mj[-na:, -na:] - M_pin[arm, arm]).max() / np.abs(M_pin).max())
    md.qvel[:] = 0.0
    mujoco.mj_forward(mj, md)
    a_pin = sm.forward_dynamics(q, np.zeros(sm.nv), tau)
    err_a = float(np.abs(md.qacc[-na:] - a_pin[arm]).max() / np.abs(a_pin[arm]).max())
    md.qvel[:] = v0
    m, d = sm.model, sm.data
    h = 1e-3

    def mj_mass() -> None:
        mujoco.mj_kinematics(mj, md)
        mujoco.mj_comPos(mj, md)
        mujoco.mj_crb(mj, md)

    def mj_fd() -> None:
        mujoco.mj_forward(mj, md)

    qpos0, qvel0 = md.qpos.copy(), md.qvel.copy()

    def mj_rk4() -> None:
        md.qpos[:], md.qvel[:] = qpos0, qvel0
        mujoco.mj_step(mj, md)

    def ours_rk4() -> None:
        rk4_step(m, lambda t, qq, vv: sm.forward_dynamics(qq, vv, tau), 0.0, q, v0, h, False)

    def raw_rk4() -> None:  # RK4 on the Lie group with raw ABA and integrate (no dIntegrate)
        a1 = pin.aba(m, d, q, v0, tau_full)
        q2 = pin.integrate(m, q, 0.5 * h * v0)
        v2 = v0 + 0.5 * h * a1
        a2 = pin.aba(m, d, q2, v2, tau_full)
        q3 = pin.integrate(m, q, 0.5 * h * v2)
        v3 = v0 + 0.5 * h * a2
        a3 = pin.aba(m, d, q3, v3, tau_full)
        q4 = pin.integrate(m, q, h * v3)
        v4 = v0 + h * a3
        pin.aba(m, d, q4, v4, tau_full)

    rows = []
    for what, ours, raw, mjf in (
            ("mass_matrix", lambda: sm.mass_matrix(q), lambda: pin.crba(m, d, q), mj_mass),
            ("forward_dynamics", lambda: sm.forward_dynamics(q, v0, tau),
             lambda: pin.aba(m, d, q, v0, tau_full), mj_fd),
            ("rk4_step", ours_rk4, raw_rk4, mj_rk4)):
        o, r, j = (time_us(f, repeat, budget) for f in (ours, raw, mjf))
        rows.append({"query": what, "pin_dem_us": o, "pinocchio_us": r, "mujoco_us": j,
                     "pin_dem_over_mujoco": o / j, "pinocchio_over_mujoco": r / j})
    return {"available": True, "model": "ur5_sm (free-flyer + 6 revolute)", "nv": sm.nv,
            "mujoco": mujoco.__version__,
            "agreement": {"arm_mass_matrix_rel": err_M, "arm_accel_at_rest_rel": err_a},
            "notes": "mj_forward is MuJoCo's whole forward pass (collision, constraint "
                     "machinery included, nothing to collide here); mass matrix = "
                     "mj_kinematics + mj_comPos + mj_crb; rk4_step = mj_step with the RK4 "
                     "integrator against pin_dem.integrators.rk4_step (Munthe-Kaas RK4 on "
                     "the free-flyer, with dIntegrate) and a raw ABA RK4",
            "results": rows}


# ------------------------------------------------------- roboticstoolbox (optional)
def _uarm_dh(dem: DEMModel) -> Any:
    """The planar UARM DEM as standard DH links (a = link length, alpha = 0) with the same
    masses, centres of mass and inertias; None if the chain is not a planar x-axis chain."""
    import roboticstoolbox as rtb

    c = dem.chain
    lengths = [j.translation[0] for j in c.joints] + [c.ee_translation[0]]
    straight = all(np.allclose(j.rotation, np.eye(3)) and np.allclose(j.translation[1:], 0)
                   and np.allclose(j.axis, [0, 0, 1]) for j in c.joints)
    if not (c.planar and straight and np.allclose(c.ee_translation[1:], 0)):
        return None
    links = [rtb.RevoluteDH(a=float(a), alpha=0.0, m=b.mass,
                            r=(b.com - np.array([a, 0.0, 0.0])).tolist(), I=b.inertia,
                            Jm=0.0, G=1.0, B=0.0, Tc=[0.0, 0.0])
             for a, b in zip(lengths, c.bodies, strict=True)]
    robot = rtb.DHRobot(links, name=c.name, gravity=[0.0, 0.0, 0.0])
    return robot


def bench_rtb(repeat: int, budget: float) -> dict[str, Any]:
    """roboticstoolbox-python against Pinocchio and pin_dem on the UARM DEM as DH."""
    try:
        import roboticstoolbox  # noqa: F401
    except ImportError:
        from pin_dem.install import install_hint

        return {"available": False, "reason": f"roboticstoolbox-python is not installed "
                                              f"({install_hint('bench')})"}
    dem = DEMModel.from_urdf(urdf_path("uarm_dem"))
    robot = _uarm_dh(dem)
    if robot is None:
        return {"available": False, "reason": "the UARM DEM is not a planar x-axis chain"}
    q, v, tau, tau_full, _ = _state(dem)
    m, d = dem.model, dem.data
    M_r = np.asarray(robot.inertia(q))
    C_r = np.asarray(robot.coriolis(q, v))
    a_r = np.asarray(robot.accel(q, v, tau_full))
    J_r = np.asarray(robot.jacob0(q))
    M_p, C_p = dem.mass_matrix(q), dem.coriolis_matrix(q, v)
    a_p = dem.forward_dynamics(q, v, tau_full)
    J_p = pin.computeFrameJacobian(m, d, q, dem.ee_frame, _LWA)

    def rel(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))

    agreement = {"inertia_rel": rel(M_r, M_p), "coriolis_times_v_rel": rel(C_r @ v, C_p @ v),
                 "accel_rel": rel(a_r.ravel(), a_p), "jacobian_rel": rel(J_r, J_p)}
    rows = []
    for what, ours, raw, rt in (
            ("inertia", lambda: dem.mass_matrix(q), lambda: pin.crba(m, d, q),
             lambda: robot.inertia(q)),
            ("coriolis", lambda: dem.coriolis_matrix(q, v),
             lambda: pin.computeCoriolisMatrix(m, d, q, v), lambda: robot.coriolis(q, v)),
            ("jacobian", lambda: dem.task_jacobian(q),
             lambda: pin.computeFrameJacobian(m, d, q, dem.ee_frame, _LWA),
             lambda: robot.jacob0(q)),
            ("forward_dynamics", lambda: dem.forward_dynamics(q, v, tau),
             lambda: pin.aba(m, d, q, v, tau_full), lambda: robot.accel(q, v, tau_full))):
        o, r, t = (time_us(f, repeat, budget) for f in (ours, raw, rt))
        rows.append({"query": what, "pin_dem_us": o, "pinocchio_us": r, "rtb_us": t,
                     "rtb_over_pin_dem": t / o, "rtb_over_pinocchio": t / r})
    import roboticstoolbox as rtb

    return {"available": True, "model": "uarm_dem (3 revolute, standard DH)",
            "roboticstoolbox": rtb.__version__, "agreement": agreement,
            "notes": "coriolis compares C v (the factorisations of C differ); jacobian: "
                     "pin_dem's is the task Jacobian [phi, x, y] (3 x 3), rtb's and raw "
                     "Pinocchio's the 6 x 3 frame Jacobian", "results": rows}



def bench_external(repeat: int, budget: float) -> dict[str, Any]:
    """The section: MuJoCo and roboticstoolbox-python, each available or saying why not."""
    return {"mujoco": bench_mujoco(repeat, budget), "rtb": bench_rtb(repeat, budget)}


def table(external: dict[str, Any]) -> str:
    """The console tables of :func:`bench_external`."""
    out = []
    for key, col in (("mujoco", "mujoco_us"), ("rtb", "rtb_us")):
        ext = external.get(key)
        if not ext:
            continue
        if not ext["available"]:
            out.append(f"{key}: not run ({ext['reason']})")
            continue
        out.append(f"{key} on {ext['model']}: agreement "
                   + ", ".join(f"{k} {v:.1e}" for k, v in ext["agreement"].items()))
        out.append(f"{'query':<18} {'pin_dem':>9} {'pinocchio':>10} {key:>9}  [us]")
        out += [f"{r['query']:<18} {r['pin_dem_us']:>9.2f} {r['pinocchio_us']:>10.2f} "
                f"{r[col]:>9.2f}" for r in ext["results"]]
    return "\n".join(out)
