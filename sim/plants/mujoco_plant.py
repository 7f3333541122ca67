"""The MuJoCo plant: the free-floating SM in MuJoCo, touching a surface that only pushes.

The other two plants hold the end-effector on the constraint as an ideal bilateral constraint
(phi = 0 exactly, the multiplier free to pull). Here the contact is MuJoCo's: one-sided,
frictional (Coulomb, pyramidal or elliptic cone) and compliant (``solref``/``solimp``).

Model. The SM URDF (the DEM of the scenario mapped by :func:`pin_dem.dem_to_sm`) is read by
MuJoCo's own URDF import (``mujoco.MjSpec.from_string``, ``fusestatic`` off so that the
end-effector link survives as a body). Through the spec: a free joint on the spacecraft base,
gravity zero, the plant's (perturbed) masses, centres of mass, inertias and joint origins,
joint damping/armature, the collision sphere on the end-effector and the surface.

Surface. A fixed body of the world where the DEM's constraint is: the constraint restricts
the end-effector point, which is the centre of the collision sphere of radius r, so the surface
is the constraint's set moved by r towards the side where phi < 0 (line or plane: a plane geom
whose normal is J_c / |J_c|; circle: a solid cylinder of radius rho - r). The sphere centre on
phi = 0 just touches; phi > 0 is free space; the force on the end-effector is
``f = J_c^T lambda`` with ``lambda = f_n / |J_c| >= 0`` (``f_n`` the normal contact force from
``mj_contactForce``), the paper's sign (eq. 5).

Coordinates. MuJoCo's free joint: ``qpos = [x, y, z, qw, qx, qy, qz, theta]``,
``qvel = [v (world axes), omega (base axes), thetadot]``. Pinocchio's free-flyer has both base
velocities in base axes (``v_pin = R^T v_mj``), its planar root ``[x, y, cos, sin, theta]`` with
``[v_x, v_y]`` in base axes. The plant's state ``q, v`` is kept in the Pinocchio SM
coordinates of :class:`~sim.plants.sm_plant.SMPlant` (a planar chain stays in its plane: its
out-of-plane MuJoCo coordinates start at zero and no force leaves the plane), so the sensors,
logs and replays are the SM plant's; the controller never sees MuJoCo data.

Integration. ``mj_step`` with MuJoCo's RK4 (or implicitfast) at ``timestep``; the torque is
held over each control period, the disturbance tau_d evaluated at the midpoint of each MuJoCo
step (held over the step: MuJoCo's RK4 stages do not call back). After the period one
``mj_forward`` at the new state (same held torque) gives the contact force at the sampling
instant, as the other plants evaluate lambda there.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pin_dem import chain_to_urdf
from pin_dem.description import Chain
from pin_dem.errors import ContactLost, ScenarioError
from pin_dem.sim.plants.base import Disturbance
from pin_dem.sim.plants.sm_plant import SMPlant
from pin_dem.sm import SMModel

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - exercised by the no-extra test
    from pin_dem.install import install_hint

    raise ScenarioError("plant.kind", "the MuJoCo plant needs the mujoco extra: "
                        f"{install_hint('mujoco')}") from exc

Array = NDArray[np.float64]

_INTEGRATORS = {"RK4": mujoco.mjtIntegrator.mjINT_RK4,
                "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
          "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}


@dataclass(frozen=True)
class ContactSettings:
    """Contact and integration settings of the MuJoCo plant (see
    :class:`sim.setup.scenario.MuJoCoConfig` for the meaning and defaults)."""

    timestep: float = 1e-3
    integrator: str = "RK4"
    ee_radius: float = 0.005
    friction: float = 0.0
    solref: tuple[float, ...] = (0.02, 1.0)
    solimp: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)
    cone: str = "pyramidal"
    damping: float = 0.0
    armature: float = 0.0
    separation_tolerance: float = 2e-4
    slip_tolerance: float = 1e-4
    arm_contacts: bool = False


def sm_urdf_for_mujoco(chain: Chain) -> str:
    """URDF text of an SM chain with MuJoCo's URDF extension: keep fixed-joint links as bodies
    (``fusestatic="false"``: the end-effector link carries the collision sphere)."""
    text = chain_to_urdf(chain)
    end = text.index(">", text.index("<robot")) + 1  # end of the <robot ...> tag
    return (text[:end] + '\n  <mujoco><compiler fusestatic="false" discardvisual="true"/>'
            '</mujoco>' + text[end:])


def build_spec(nominal_sm: Chain, plant_sm: Chain, settings: ContactSettings,
               surface: dict[str, object] | None) -> mujoco.MjSpec:
    """The MuJoCo spec: ``nominal_sm``'s URDF through MuJoCo's importer, then ``plant_sm``'s
    (perturbed) inertial parameters and joint origins, free joint, the end-effector sphere and
    the surface (``None``: free flight) applied to the spec (options: :func:`compile_model`)."""
    spec = mujoco.MjSpec.from_string(sm_urdf_for_mujoco(nominal_sm))
    # the perturbed plant: body i carries plant_sm.bodies[i], its frame at joint i-1's origin
    for i, body in enumerate(plant_sm.bodies):
        b = _body(spec, body.name)
        b.mass = body.mass
        b.ipos = np.asarray(body.com)
        I = np.asarray(body.inertia)
        b.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
        b.explicitinertial = True
        if i > 0:
            jt = plant_sm.joints[i - 1]
            b.pos = np.asarray(jt.translation)
            b.quat = _quat_wxyz(np.asarray(jt.rotation))
    ee = _body(spec, plant_sm.ee_name)
    ee.pos = np.asarray(plant_sm.ee_translation)
    ee.quat = _quat_wxyz(np.asarray(plant_sm.ee_rotation))
    for j in spec.joints:
        j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        _set_scalar(j, "damping", settings.damping)
        _set_scalar(j, "armature", settings.armature)
    if not settings.arm_contacts:  # the links' own collision geometry (if any) stays clear
        for g in spec.geoms:
            g.contype, g.conaffinity = 0, 0
    _body(spec, plant_sm.bodies[0].name).add_freejoint()
    friction = [settings.friction, 0.0, 0.0]
    condim = 3 if settings.friction > 0 else 1
    sphere = ee.add_geom()
    sphere.name = "ee_sphere"
    sphere.type = mujoco.mjtGeom.mjGEOM_SPHERE
    sphere.size = [settings.ee_radius, 0.0, 0.0]
    sphere.density = 0.0  # the sphere adds no mass: the chain's inertials are the truth
    sphere.contype, sphere.conaffinity = 2, 2
    sphere.condim = condim
    sphere.friction = friction
    sphere.solref = list(settings.solref)
    sphere.solimp = list(settings.solimp)
    if surface is not None:
        body = spec.worldbody.add_body()
        body.name = "surface"
        g = body.add_geom()
        g.name = "surface"
        g.contype, g.conaffinity = 2, 2
        g.condim = condim
        g.friction = friction
        g.solref = list(settings.solref)
        g.solimp = list(settings.solimp)
        g.rgba = [0.6, 0.6, 0.7, 0.5]
        r = settings.ee_radius
        if surface["kind"] == "circle":
            centre = np.asarray(surface["center"], dtype=float)
            g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [float(surface["radius"]) - r, 1.0, 0.0]  # type: ignore[arg-type]
            body.pos = centre
        else:
            normal = np.asarray(surface["normal"], dtype=float)
            normal = normal / np.linalg.norm(normal)
            g.type = mujoco.mjtGeom.mjGEOM_PLANE
            g.size = [0.0, 0.0, 1.0]  # infinite plane (its +z side is free space)
            body.pos = np.asarray(surface["point"], dtype=float) - r * normal
            quat = np.zeros(4)
            mujoco.mju_quatZ2Vec(quat, normal)
            body.quat = quat
    return spec


def compile_model(spec: mujoco.MjSpec, settings: ContactSettings) -> mujoco.MjModel:
    """The compiled model with the simulation options: gravity zero, ``timestep``, integrator,
    friction cone (set on ``MjModel.opt``, MuJoCo's run-time options)."""
    m = spec.compile()
    m.opt.gravity[:] = 0.0
    m.opt.timestep = settings.timestep
    m.opt.integrator = int(_INTEGRATORS[settings.integrator])
    m.opt.cone = int(_CONES[settings.cone])
    return m


def _body(spec: mujoco.MjSpec, name: str):  # noqa: ANN202 - an MjsBody
    """The spec's body ``name`` (``spec.body`` in recent MuJoCo, ``find_body`` in 3.2.7)."""
    find = getattr(spec, "body", None) or spec.find_body
    b = find(name)
    if b is None:
        raise ScenarioError("robot.dem", f"MuJoCo's URDF import has no body {name!r}")
    return b


def _set_scalar(obj, name: str, value: float) -> None:
    """Set a scalar spec attribute (MuJoCo 4 made joint damping a 3-vector: (linear, 0, 0))."""
    try:
        setattr(obj, name, value)
    except TypeError:
        setattr(obj, name, [value, 0.0, 0.0])


def _quat_wxyz(R: Array) -> Array:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


def surface_of(constraint) -> dict[str, object]:
    """Where the surface goes, from the constraint in the inertial frame (3-vectors)."""
    def pad(x) -> Array:
        x = np.asarray(x, dtype=float).ravel()
        return np.pad(x, (0, 3 - x.size))

    if hasattr(constraint, "radius") and hasattr(constraint, "center"):
        return {"kind": "circle", "center": pad(constraint.center),
                "radius": float(constraint.radius)}
    return {"kind": "plane", "point": pad(constraint.point), "normal": pad(constraint.normal)}


class MuJoCoPlant(SMPlant):
    """The free-floating SM simulated by MuJoCo against a one-sided compliant surface.

    Same interface as :class:`~sim.plants.dem_plant.DEMPlant` and
    :class:`~sim.plants.sm_plant.SMPlant`: ``reset``, ``step``, ``output``, ``accel``;
    ``q, v`` in Pinocchio SM coordinates. ``constraint = None`` simulates free flight (no
    surface; ``lam`` stays empty).

    Attributes:
        mj_model, mj_data: the compiled MuJoCo model and its data.
        settings: the :class:`ContactSettings`.
        contact_log: per sample (t [s], gap [m], f_n [N], |f_t| [N], slip speed [m/s]); gap is
            the distance of the sphere centre to the constraint (phi / |J_c|, < 0 pressed in).
    """

    def __init__(self, sm: SMModel, constraint, settings: ContactSettings,
                 nominal_sm: Chain | None = None, disturbance: Disturbance | None = None
                 ) -> None:
        from pin_dem.control import LineConstraint, PlaneConstraint  # placeholders for free flight

        self.free_flight = constraint is None
        con = constraint
        if con is None:
            con = (LineConstraint(point=np.zeros(2), normal=np.array([0.0, 1.0]))
                   if sm.planar else PlaneConstraint(point=np.zeros(3),
                                                     normal=np.array([0.0, 0.0, 1.0])))
        super().__init__(sm, con, 50.0, disturbance)
        self.settings = settings
        self.spec = build_spec(nominal_sm if nominal_sm is not None else sm.chain, sm.chain,
                               settings, None if self.free_flight else surface_of(con))
        self.mj_model = compile_model(self.spec, settings)
        self.mj_data = mujoco.MjData(self.mj_model)
        m = self.mj_model
        self._ee_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ee_sphere")
        self._surf_geom = (-1 if self.free_flight else
                           mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "surface"))
        self._f6 = np.zeros(6)
        self._vel6 = np.zeros(6)
        #: |J_c| of an affine constraint (constant)
        self._Jc_norm = (float(np.linalg.norm(self._Jc_const)) if self._Jc_const is not None
                         else None)
        self.contact_log: list[tuple[float, float, float, float, float]] = []
        self._contact = (0.0, 0.0, float("nan"))  # f_n, |f_t|, slip at the last evaluation
        if self.free_flight:
            self.m = 0
            self.lam = np.zeros(0)

    # --------------------------------------------------------- coordinate maps
    def to_mujoco(self, q: Array, v: Array) -> tuple[Array, Array]:
        """(qpos, qvel) of MuJoCo from a Pinocchio SM state (see the module docstring)."""
        n = self.n
        qpos = np.zeros(7 + n)
        qvel = np.zeros(6 + n)
        if self.sm.planar:
            c, s = q[2], q[3]
            yaw = np.arctan2(s, c)
            qpos[:2] = q[:2]
            qpos[3], qpos[6] = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
            qpos[7:] = q[4:]
            qvel[0] = c * v[0] - s * v[1]  # world axes = R v_local
            qvel[1] = s * v[0] + c * v[1]
            qvel[5] = v[2]
            qvel[6:] = v[3:]
        else:
            qpos[:3] = q[:3]
            qpos[3], qpos[4:7] = q[6], q[3:6]  # Pinocchio (x, y, z, w) -> MuJoCo (w, x, y, z)
            qpos[7:] = q[7:]
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, qpos[3:7])
            qvel[:3] = R.reshape(3, 3) @ v[:3]
            qvel[3:] = v[3:]
        return qpos, qvel

    def from_mujoco(self, qpos: Array, qvel: Array) -> tuple[Array, Array]:
        """The Pinocchio SM state of MuJoCo's (qpos, qvel)."""
        R9 = np.zeros(9)
        quat = qpos[3:7] / np.linalg.norm(qpos[3:7])
        mujoco.mju_quat2Mat(R9, quat)
        R = R9.reshape(3, 3)
        v_local = R.T @ qvel[:3]
        if self.sm.planar:
            q = np.concatenate([qpos[:2], [R[0, 0], R[1, 0]], qpos[7:]])
            v = np.concatenate([v_local[:2], [qvel[5]], qvel[6:]])
        else:
            q = np.concatenate([qpos[:3], quat[1:], quat[:1], qpos[7:]])
            v = np.concatenate([v_local, qvel[3:6], qvel[6:]])
        return q, v

    # ---------------------------------------------------------------- dynamics
    def reset(self, q: Array, v: Array, t: float = 0.0,
              attitude: Array | None = None) -> None:
        super().reset(q, v, t, attitude)
        d = self.mj_data
        mujoco.mj_resetData(self.mj_model, d)
        d.qpos[:], d.qvel[:] = self.to_mujoco(self.q, self.v)
        d.time = float(t)
        mujoco.mj_forward(self.mj_model, d)  # kinematics and contacts of the new state
        self._read_contact()
        self.contact_log = []

    def preload(self, lam_d0: Array) -> float:
        """Press the end-effector into the surface until the contact force at rest (zero
        torque) gives the multiplier ``lam_d0``: the whole SM is translated rigidly by the
        penetration ``delta`` along -J_c / |J_c| (attitude and joint angles, hence the DEM
        state, unchanged). Returns ``delta`` [m] (bisection on MuJoCo's own contact force)."""
        lam0 = float(np.asarray(lam_d0, dtype=float).ravel()[0])
        if self.free_flight or lam0 <= 0:
            return 0.0
        q_rest, v_rest = np.array(self.q), np.zeros(self.rigid.nv)
        p_a = self._p_a_of(q_rest)
        Jc = self.constraint._jacobian(p_a).ravel()
        n_hat = np.pad(Jc / np.linalg.norm(Jc), (0, 3 - Jc.size))
        zero = np.zeros(self.n)
        nb = 2 if self.sm.planar else 3

        def lam_at(delta: float) -> float:
            q = q_rest.copy()
            q[:nb] -= delta * n_hat[:nb]
            self.accel(self.t, q, v_rest, zero - self.disturbance(self.t))
            return float(self.lam[0])

        lo, hi = 0.0, self.settings.ee_radius
        if lam_at(hi) < lam0:
            raise ScenarioError("reference.lambda_d", f"lambda_d(0) = {lam0:g} needs more than "
                                f"the sphere radius of penetration on this surface")
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if lam_at(mid) < lam0 else (lo, mid)
        delta = 0.5 * (lo + hi)
        q = q_rest.copy()
        q[:nb] -= delta * n_hat[:nb]
        att = self._att_prev
        self.reset(q, v_rest, self.t, attitude=att)
        return delta

    def _p_a_of(self, q: Array) -> Array:
        import pinocchio as pin

        d = self._sensor_data
        pin.framesForwardKinematics(self.model, d, q)
        return np.asarray(d.oMf[self.ee].translation[: self.constraint.n], dtype=float)

    def _set_force(self, t: float, tau: Array) -> None:
        qf = self.mj_data.qfrc_applied
        qf[6:] = tau + self.disturbance(t)

    def accel(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """MuJoCo's accelerations ``qacc`` (MuJoCo coordinates) at (t, q, v) under ``tau``;
        sets ``self.lam`` from the contact force there."""
        d = self.mj_data
        d.qpos[:], d.qvel[:] = self.to_mujoco(np.asarray(q), np.asarray(v))
        self._set_force(t, np.asarray(tau, dtype=float))
        mujoco.mj_forward(self.mj_model, d)
        self._read_contact()
        return d.qacc.copy()

    accel_reference = accel

    def step(self, tau: Array, dt: float, substeps: int = 1) -> None:
        """Advance by ``dt`` [s] with ``tau`` [N m] held (MuJoCo steps of ``timestep``)."""
        tau = np.asarray(tau, dtype=float)
        m, d, h = self.mj_model, self.mj_data, self.settings.timestep
        n_sub = int(round(dt / h))
        if n_sub < 1 or abs(n_sub * h - dt) > 1e-9 * dt:
            raise ScenarioError("plant.mujoco.timestep", f"{h:g} s must divide the control "
                                f"period {dt:g} s")
        t0 = self.t
        d.qpos[:], d.qvel[:] = self.to_mujoco(self.q, self.v)
        for k in range(n_sub):
            self._set_force(t0 + (k + 0.5) * h, tau)  # tau_d at the step's midpoint
            mujoco.mj_step(m, d)
        q, v = self.from_mujoco(d.qpos, d.qvel)
        self.q, self.v = _ro(q), _ro(v)
        self._advance_time(dt)
        self._set_force(self.t, tau)
        mujoco.mj_forward(m, d)  # the contact force at the sampling instant
        self._read_contact()
        self._check_contact()

    step_reference = step

    # ---------------------------------------------------------------- contact
    def _read_contact(self) -> None:
        """Normal force f_n [N], friction |f_t| [N] and slip speed [m/s] of the sphere on the
        surface (``mj_contactForce`` in the contact frame: row 0 of ``frame`` is the normal);
        sets ``lam = f_n / |J_c|`` (zero when not touching)."""
        if self.free_flight:
            return
        m, d, f6 = self.mj_model, self.mj_data, self._f6
        f_n = f_t = 0.0
        slip = float("nan")
        pair = {self._ee_geom, self._surf_geom}
        for i in range(d.ncon):
            c = d.contact[i]
            if {int(c.geom1), int(c.geom2)} != pair:
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            f_n += float(f6[0])
            f_t += float(np.hypot(f6[1], f6[2]))
            # the sphere's contact-point velocity, tangential part (the surface is fixed)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, self._ee_geom,
                                     self._vel6, 0)
            wx, wy, wz, vx, vy, vz = self._vel6.tolist()
            nx, ny, nz = c.frame[:3].tolist()
            if int(c.geom1) == self._ee_geom:  # the normal points from geom1 to geom2
                nx, ny, nz = -nx, -ny, -nz
            r = -self.settings.ee_radius  # contact point = centre - r n: v + w x (-r n)
            ux = vx + r * (wy * nz - wz * ny)
            uy = vy + r * (wz * nx - wx * nz)
            uz = vz + r * (wx * ny - wy * nx)
            un = ux * nx + uy * ny + uz * nz
            slip = float(np.sqrt((ux - un * nx) ** 2 + (uy - un * ny) ** 2
                                 + (uz - un * nz) ** 2))
        Jc_norm = self._Jc_norm if self._Jc_norm is not None else float(
            np.linalg.norm(self.constraint._jacobian(self._p_a())))
        self.lam = np.array([f_n / Jc_norm])
        self._contact = (f_n, f_t, slip)

    def _p_a(self) -> Array:
        pos = self.mj_data.geom_xpos[self._ee_geom]
        return np.asarray(pos[: self.constraint.n], dtype=float)

    def gap(self) -> float:
        """Distance [m] of the end-effector point to the constraint, phi / |J_c| (first order;
        negative: pressed into the surface)."""
        p_a = self._p_a()
        phi = float(self.constraint._phi(p_a)[0])
        return phi / float(np.linalg.norm(self.constraint._jacobian(p_a)))

    def _check_contact(self) -> None:
        if self.free_flight:
            return
        gap = self.gap()
        if gap > self.settings.separation_tolerance:
            raise ContactLost(self.t, f"end-effector {gap * 1e3:.3f} mm off the surface "
                              f"(tolerance {self.settings.separation_tolerance * 1e3:g} mm)",
                              self.lam)

    def output(self):  # type: ignore[override]
        """The SM plant's sensors, with the end-effector position and velocity read from
        MuJoCo itself (the sphere centre, ``mj_objectVelocity``): the camera sees the
        simulator, not Pinocchio's kinematics of the mapped state."""
        out = super().output()
        d, g, nc = self.mj_data, self._ee_geom, 2 if self.sm.planar else 3
        n_u = out.p.size - nc
        mujoco.mj_objectVelocity(self.mj_model, d, mujoco.mjtObj.mjOBJ_GEOM, g, self._vel6, 0)
        p, pdot = out.p.copy(), out.pdot.copy()
        p[n_u:] = d.geom_xpos[g][:nc]
        pdot[n_u:] = self._vel6[3:3 + nc]
        if not self.sm.planar:  # ZYX rates of the measured angular velocity
            from pin_dem import euler

            pdot[:3] = np.linalg.solve(euler.rate_matrix(p[:3]), self._vel6[:3])
        out = dataclasses.replace(out, p=p, pdot=pdot, phi=self.constraint._phi(p[n_u:])
                                  if not self.free_flight else out.phi)
        if not self.free_flight:
            f_n, f_t, slip = self._contact
            self.contact_log.append((self.t, self.gap(), f_n, f_t, slip))
        return out

    def contact_arrays(self) -> dict[str, Array]:
        """The contact log as arrays: t, gap, f_n, f_t, slip."""
        a = np.array(self.contact_log, dtype=float).reshape(-1, 5)
        return {k: a[:, i] for i, k in enumerate(("t", "gap", "f_n", "f_t", "slip"))}

    def contact_events(self) -> list[dict[str, object]]:
        """Separation, sliding, sticking and stick-slip events (see
        :mod:`sim.evaluation.contact_events`)."""
        from pin_dem.sim.evaluation.contact_events import contact_events

        a = self.contact_arrays()
        return contact_events(a["t"], a["f_n"], a["f_t"], a["slip"], self.settings.friction,
                              self.settings.slip_tolerance)

    def contact_summary(self) -> dict[str, object]:
        """Counts and times of the contact events, normal-force range, deepest penetration."""
        from pin_dem.sim.evaluation.contact_events import contact_summary

        a = self.contact_arrays()
        return contact_summary(a["t"], a["gap"], a["f_n"], a["f_t"], a["slip"],
                               self.settings.friction, self.settings.slip_tolerance)

    def mass_matrix_mujoco(self, qpos: Array) -> Array:
        """MuJoCo's joint-space inertia matrix at ``qpos`` (nv x nv, MuJoCo velocities)."""
        m, d = self.mj_model, mujoco.MjData(self.mj_model)
        d.qpos[:] = qpos
        mujoco.mj_fwdPosition(m, d)
        # column by column with mj_mulM (its signature is the same in MuJoCo 3 and 4, where
        # mj_fullM's changed)
        M = np.zeros((m.nv, m.nv))
        e, col = np.zeros(m.nv), np.zeros(m.nv)
        for i in range(m.nv):
            e[:] = 0.0
            e[i] = 1.0
            mujoco.mj_mulM(m, d, col, e)
            M[:, i] = col
        return M


def _ro(a: Array) -> Array:
    a.setflags(write=False)
    return a
