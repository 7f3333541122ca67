"""The MuJoCo plant: the free-floating SM in MuJoCo, touching a surface that only pushes.

The other two plants hold the end-effector on the constraint as an ideal bilateral constraint
(phi = 0 exactly, the multiplier free to pull). Here the contact is MuJoCo's: one-sided,
frictional (Coulomb, pyramidal or elliptic cone) and compliant (``solref``/``solimp``).
The model and the surface (the MJCF spec) are built by :mod:`sim.plants.mujoco_model`; the
contact force, the multiplier lambda and the contact log by :mod:`sim.plants.mujoco_contact`;
the sensors by :mod:`sim.plants.mujoco_sensors`; this module maps the state and steps the
plant. The per-period path (maps, steps, sensors, contact reading) is written for speed with
the very floats of its plain twin, :mod:`sim.plants.mujoco_reference` (``*_reference``
methods; ``tests/test_mujoco_fast.py`` compares whole runs bit for bit).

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
instant, as the other plants evaluate lambda there. :meth:`MuJoCoPlant.step` loops over the
MuJoCo steps in Python; :meth:`MuJoCoPlant.step_native` leaves them to MuJoCo (one
``mj_step(nstep)`` or one ``mujoco.rollout``), the same steps bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from pin_dem.description import Chain
from pin_dem.errors import ScenarioError
from pin_dem.sim.plants.base import Disturbance
from pin_dem.sim.plants.mujoco_contact import MuJoCoContact
from pin_dem.sim.plants.mujoco_model import (
    ContactSettings,
    build_spec,
    compile_model,
    mujoco,
    sm_urdf_for_mujoco,
    surface_of,
)
from pin_dem.sim.plants.mujoco_reference import MuJoCoReference
from pin_dem.sim.plants.mujoco_sensors import MuJoCoSensors
from pin_dem.sim.plants.sm_plant import SMPlant
from pin_dem.sm import SMModel

__all__ = ["ContactSettings", "MuJoCoPlant", "build_spec", "compile_model",
           "sm_urdf_for_mujoco", "surface_of"]

Array = NDArray[np.float64]

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
_QFRC = int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)


class MuJoCoPlant(MuJoCoSensors, MuJoCoReference, MuJoCoContact, SMPlant):
    """The free-floating SM simulated by MuJoCo against a one-sided compliant surface.

    Same interface as :class:`~sim.plants.dem_plant.DEMPlant` and
    :class:`~sim.plants.sm_plant.SMPlant`: ``reset``, ``step``, ``output``, ``accel``
    (and ``step_native``: the period's MuJoCo steps run by MuJoCo itself); ``q, v`` in
    Pinocchio SM coordinates. ``constraint = None`` simulates free flight (no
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
        #: |J_c| of a hyperplane for the gap (the same float as the norm of J_c(p_a))
        self._gap_norm = (float(np.linalg.norm(con._jacobian(np.zeros(con.n))))
                          if _is_hyperplane(con) else None)
        #: a hyperplane's phi = normal . (p_a - point) (its _phi, the same dot product)
        self._plane = ((con.normal, con.point, np.zeros(con.n)) if self._gap_norm is not None
                       else None)
        #: per-period buffers: the base rotation, MuJoCo's applied force on the joints
        self._R9 = np.zeros(9)
        self._R33 = self._R9.reshape(3, 3)
        self._quat = np.zeros(4)
        #: views of MuJoCo's arrays read or written per period (MjData keeps its buffers)
        d = self.mj_data
        self._qf_active = d.qfrc_applied[6:]
        self._qpos, self._qvel, self._qvel3 = d.qpos, d.qvel, d.qvel[:3]
        self._R33T = self._R33.T
        self._ee_xpos = d.geom_xpos[self._ee_geom]
        self._ee_pa = self._ee_xpos[: con.n]  # the constraint's position rows
        self.contact_log: list[tuple[float, float, float, float, float]] = []
        self._contact = (0.0, 0.0, float("nan"))  # f_n, |f_t|, slip at the last evaluation
        self._rollout_buf: tuple[Array, ...] | None = None
        self._dt_last, self._n_sub_last = float("nan"), 1
        if self.free_flight:
            self.m = 0
            self.lam = np.zeros(0)
        self._init_sensors()

    # --------------------------------------------------------- coordinate maps
    def to_mujoco(self, q: Array, v: Array) -> tuple[Array, Array]:
        """(qpos, qvel) of MuJoCo from a Pinocchio SM state (see the module docstring)."""
        return self.to_mujoco_reference(q, v)

    def _load_state(self, q: Array, v: Array) -> None:
        """:meth:`to_mujoco` written straight into ``mj_data.qpos, qvel`` (the same floats:
        scalar products of the planar map, numpy's transcendental functions, one matrix
        product of the spatial one)."""
        qpos, qvel = self._qpos, self._qvel
        ql, vl = q.tolist(), v.tolist()
        if self.sm.planar:
            c, s = ql[2], ql[3]
            half = 0.5 * self._yaw(q, ql)
            qpos[:] = [ql[0], ql[1], 0.0, np.cos(half), 0.0, 0.0, np.sin(half), *ql[4:]]
            v0, v1 = vl[0], vl[1]  # world axes = R v_local
            qvel[:] = [c * v0 - s * v1, s * v0 + c * v1, 0.0, 0.0, 0.0, *vl[2:]]
        else:
            # Pinocchio (x, y, z, w) -> MuJoCo (w, x, y, z)
            qpos[:] = [*ql[:3], ql[6], *ql[3:6], *ql[7:]]
            mujoco.mju_quat2Mat(self._R9, qpos[3:7])
            qvel[:3] = self._R33 @ v[:3]
            qvel[3:] = v[3:]

    def from_mujoco(self, qpos: Array, qvel: Array) -> tuple[Array, Array]:
        """The Pinocchio SM state of MuJoCo's (qpos, qvel) (new arrays)."""
        x = qpos[3:7]
        nrm = math.sqrt(x.dot(x))  # np.linalg.norm's float (the same dot, then sqrt)
        pl, vl = qpos.tolist(), qvel.tolist()
        quat = [pl[3] / nrm, pl[4] / nrm, pl[5] / nrm, pl[6] / nrm]
        self._quat[:] = quat
        mujoco.mju_quat2Mat(self._R9, self._quat)
        v_local = (self._R33T @ (self._qvel3 if qvel is self._qvel else qvel[:3])).tolist()
        if self.sm.planar:
            R = self._R9
            q = np.array([pl[0], pl[1], R[0], R[3], *pl[7:]])
            v = np.array([v_local[0], v_local[1], *vl[5:]])
        else:
            q = np.array([*pl[:3], *quat[1:], quat[0], *pl[7:]])
            v = np.array([*v_local, *vl[3:]])
        return q, v

    # ---------------------------------------------------------------- dynamics
    def reset(self, q: Array, v: Array, t: float = 0.0,
              attitude: Array | None = None) -> None:
        super().reset(q, v, t, attitude)
        d = self.mj_data
        mujoco.mj_resetData(self.mj_model, d)
        self._load_state(self.q, self.v)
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
        self.reset(q, v_rest, self.t, attitude=self._att_prev)
        return delta

    def _p_a_of(self, q: Array) -> Array:
        import pinocchio as pin

        d = self._sensor_data
        pin.framesForwardKinematics(self.model, d, q)
        return np.asarray(d.oMf[self.ee].translation[: self.constraint.n], dtype=float)

    def _set_force(self, t: float, tau: Array) -> None:
        """``qfrc_applied = [0 (base); tau + tau_d(t)]``; tau_d(t) kept for
        :meth:`disturbance_at` (the log reads it at the sampling instant)."""
        td = self.disturbance(t)
        np.add(tau, td, out=self._qf_active)
        self._tau_d, self._td_t = td, t

    def accel(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """MuJoCo's accelerations ``qacc`` (MuJoCo coordinates) at (t, q, v) under ``tau``;
        sets ``self.lam`` from the contact force there."""
        d = self.mj_data
        self._load_state(np.asarray(q, dtype=float), np.asarray(v, dtype=float))
        self._set_force(t, np.asarray(tau, dtype=float))
        mujoco.mj_forward(self.mj_model, d)
        self._read_contact()
        return d.qacc.copy()

    def step(self, tau: Array, dt: float, substeps: int = 1) -> None:
        """Advance by ``dt`` [s] with ``tau`` [N m] held (MuJoCo steps of ``timestep``)."""
        tau = np.asarray(tau, dtype=float)
        m, d, h = self.mj_model, self.mj_data, self.settings.timestep
        n_sub = self._n_sub(dt)
        t0 = self.t
        self._load_state(self.q, self.v)
        for k in range(n_sub):
            self._set_force(t0 + (k + 0.5) * h, tau)  # tau_d at the step's midpoint
            mujoco.mj_step(m, d)
        self._end_period(tau, dt)

    def step_native(self, tau: Array, dt: float, taud: Array | None = None) -> None:
        """:meth:`step` with the MuJoCo steps of the period run by MuJoCo itself, no Python
        per step: one ``mj_step`` (one step per period), ``mj_step(nstep)`` with the force
        held, or one ``mujoco.rollout`` whose applied force changes per step. The same steps
        as :meth:`step`, bit for bit (``tests/test_mujoco_compiled.py``).

        ``taud`` (n_steps, n) [N m]: the disturbance at each MuJoCo step's midpoint
        ``t + (k + 1/2) timestep`` (the values :meth:`step` evaluates; computed by the
        caller, e.g. compiled); None: the plant evaluates it at the first midpoint and holds
        it, which is :meth:`step` for one MuJoCo step per period or a zero disturbance."""
        tau = np.asarray(tau, dtype=float)
        m, d, h = self.mj_model, self.mj_data, self.settings.timestep
        n_sub = self._n_sub(dt)
        self._load_state(self.q, self.v)
        if taud is None or n_sub == 1:
            if taud is None:
                self._set_force(self.t + 0.5 * h, tau)
            else:
                np.add(tau, taud[0], out=self._qf_active)
            mujoco.mj_step(m, d, n_sub)
        else:
            self._rollout(tau, taud, n_sub)
        self._end_period(tau, dt)

    def _rollout(self, tau: Array, taud: Array, n_sub: int) -> None:
        """``n_sub`` MuJoCo steps in one ``mujoco.rollout`` call, the applied force of step k
        ``[0 (base); tau + taud[k]]``; ``mj_data`` left at the last step's state and solver
        warm start (as after ``n_sub`` calls of ``mj_step``)."""
        from mujoco import rollout

        m, d = self.mj_model, self.mj_data
        buf = self._rollout_buffers(n_sub)
        x0, ctrl, states, warm, sens = buf
        mujoco.mj_getState(m, d, x0[0], _FULL)
        warm[0] = d.qacc_warmstart
        np.add(tau, taud, out=ctrl[0, :, 6:])
        # skip_checks: the buffers are the wrapper's own shapes, model and data as lists
        rollout.rollout([m], [d], x0, ctrl, control_spec=_QFRC, skip_checks=True,
                        nstep=n_sub, initial_warmstart=warm, state=states, sensordata=sens)
        mujoco.mj_setState(m, d, states[0, -1], _FULL)
        d.qfrc_applied[6:] = ctrl[0, -1, 6:]

    def _rollout_buffers(self, n_sub: int) -> tuple[Array, ...]:
        buf = self._rollout_buf
        if buf is None or buf[1].shape[1] != n_sub:
            m = self.mj_model
            ns = mujoco.mj_stateSize(m, _FULL)
            buf = (np.zeros((1, ns)), np.zeros((1, n_sub, m.nv)), np.zeros((1, n_sub, ns)),
                   np.zeros((1, m.nv)), np.zeros((1, n_sub, m.nsensordata)))
            self._rollout_buf = buf
        return buf

    def _n_sub(self, dt: float) -> int:
        """MuJoCo steps per control period ``dt`` [s]."""
        if dt == self._dt_last:
            return self._n_sub_last
        h = self.settings.timestep
        n_sub = int(round(dt / h))
        if n_sub < 1 or abs(n_sub * h - dt) > 1e-9 * dt:
            raise ScenarioError("plant.mujoco.timestep", f"{h:g} s must divide the control "
                                f"period {dt:g} s")
        self._dt_last, self._n_sub_last = dt, n_sub
        return n_sub

    def _end_period(self, tau: Array, dt: float) -> None:
        """The state back in SM coordinates, the clock advanced by ``dt``, the contact force
        at the sampling instant (``mj_forward`` at the new state, the torque held)."""
        d = self.mj_data
        q, v = self.from_mujoco(self._qpos, self._qvel)
        self.q, self.v = _ro(q), _ro(v)
        self._advance_time(dt)
        self._set_force(self.t, tau)
        mujoco.mj_forward(self.mj_model, d)  # the contact force at the sampling instant
        self._read_contact()
        self._check_contact()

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


def _is_hyperplane(con) -> bool:
    """A line or a plane (constant J_c, whatever p_a)."""
    from pin_dem.control import LineConstraint, PlaneConstraint

    return isinstance(con, (LineConstraint, PlaneConstraint))


def _ro(a: Array) -> Array:
    a.setflags(write=False)
    return a
