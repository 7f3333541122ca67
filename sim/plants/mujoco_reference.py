"""The slow, clear twin of the MuJoCo plant's per-period path (:mod:`sim.plants.mujoco_plant`):
the coordinate maps, the sensors, the stepping and the contact reading written plainly (numpy
arrays built per call, the SM plant's sensors with MuJoCo's end-effector readings written over
them, one evaluation of phi per use). The fast methods of the plant give the same numbers bit for
bit (``tests/test_mujoco_fast.py``); the regression tests and the benchmark's before/after run
these (``output_reference``, ``step_reference``, ``step_native_reference``, ``accel_reference``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pin_dem.errors import ContactLost
from pin_dem.sim.plants.mujoco_model import mujoco
from pin_dem.sim.plants.sm_plant import SMPlant

Array = NDArray[np.float64]


#: the plant's fast per-period methods and their reference twins (tests, benchmark)
TWINS = {"_load_state": "_load_state_reference", "from_mujoco": "from_mujoco_reference",
         "accel": "accel_reference", "step": "step_reference",
         "step_native": "step_native_reference", "output": "output_reference",
         "_read_contact": "_read_contact_reference", "gap": "_gap_reference",
         "_check_contact": "_check_contact_reference"}


def use_reference(plant: Any) -> Any:
    """``plant`` with each fast per-period method replaced by its reference twin (on the
    instance; returns the plant)."""
    for fast, ref in TWINS.items():
        setattr(plant, fast, getattr(plant, ref))
    return plant


class MuJoCoReference:
    """The reference half of :class:`~sim.plants.mujoco_plant.MuJoCoPlant` (a mixin)."""

    sm: Any
    n: int
    t: float
    q: Array
    v: Array
    lam: Array
    mj_model: Any
    mj_data: Any
    settings: Any
    constraint: Any
    free_flight: bool
    contact_log: list[tuple[float, float, float, float, float]]
    disturbance: Any
    _ee_geom: int
    _surf_geom: int
    _f6: Array
    _vel6: Array
    _Jc_norm: float | None
    _contact: tuple[float, float, float]
    _gap_now: float | None
    _phi_now: Array | None
    _vel_now: bool

    # --------------------------------------------------------- coordinate maps
    def to_mujoco_reference(self, q: Array, v: Array) -> tuple[Array, Array]:
        """(qpos, qvel) of MuJoCo from a Pinocchio SM state (module doc of the plant)."""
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

    def from_mujoco_reference(self, qpos: Array, qvel: Array) -> tuple[Array, Array]:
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

    def _load_state_reference(self, q: Array, v: Array) -> None:
        d = self.mj_data
        d.qpos[:], d.qvel[:] = self.to_mujoco_reference(q, v)

    # ---------------------------------------------------------------- dynamics
    def _set_force_reference(self, t: float, tau: Array) -> None:
        qf = self.mj_data.qfrc_applied
        qf[6:] = tau + self.disturbance(t)

    def accel_reference(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """MuJoCo's ``qacc`` at (t, q, v) under ``tau``; sets ``self.lam``."""
        d = self.mj_data
        d.qpos[:], d.qvel[:] = self.to_mujoco_reference(np.asarray(q), np.asarray(v))
        self._set_force_reference(t, np.asarray(tau, dtype=float))
        mujoco.mj_forward(self.mj_model, d)
        self._read_contact_reference()
        return d.qacc.copy()

    def step_reference(self, tau: Array, dt: float, substeps: int = 1) -> None:
        """Advance by ``dt`` [s] with ``tau`` [N m] held (MuJoCo steps of ``timestep``)."""
        tau = np.asarray(tau, dtype=float)
        m, d, h = self.mj_model, self.mj_data, self.settings.timestep
        n_sub = self._n_sub(dt)  # type: ignore[attr-defined]
        t0 = self.t
        d.qpos[:], d.qvel[:] = self.to_mujoco_reference(self.q, self.v)
        for k in range(n_sub):
            self._set_force_reference(t0 + (k + 0.5) * h, tau)  # tau_d at the midpoint
            mujoco.mj_step(m, d)
        self._end_period_reference(tau, dt)

    def step_native_reference(self, tau: Array, dt: float, taud: Array | None = None) -> None:
        """``step_native`` with the reference maps and contact reading."""
        tau = np.asarray(tau, dtype=float)
        m, d, h = self.mj_model, self.mj_data, self.settings.timestep
        n_sub = self._n_sub(dt)  # type: ignore[attr-defined]
        d.qpos[:], d.qvel[:] = self.to_mujoco_reference(self.q, self.v)
        if taud is None or n_sub == 1:
            if taud is None:
                self._set_force_reference(self.t + 0.5 * h, tau)
            else:
                d.qfrc_applied[6:] = tau + taud[0]
            mujoco.mj_step(m, d, n_sub)
        else:
            self._rollout(tau, taud, n_sub)  # type: ignore[attr-defined]
        self._end_period_reference(tau, dt)

    def _end_period_reference(self, tau: Array, dt: float) -> None:
        d = self.mj_data
        q, v = self.from_mujoco_reference(d.qpos, d.qvel)
        q.setflags(write=False)
        v.setflags(write=False)
        self.q, self.v = q, v
        self._advance_time(dt)  # type: ignore[attr-defined]
        self._set_force_reference(self.t, tau)
        mujoco.mj_forward(self.mj_model, d)  # the contact force at the sampling instant
        self._read_contact_reference()
        self._check_contact_reference()

    # ----------------------------------------------------------------- sensors
    def output_reference(self):  # noqa: ANN201 - a PlantOutput
        """The SM plant's sensors, the end-effector position and velocity read from MuJoCo."""
        out = SMPlant.output(self)  # type: ignore[arg-type]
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
            self.contact_log.append((self.t, self._gap_reference(), f_n, f_t, slip))
        return out

    # ----------------------------------------------------------------- contact
    def _read_contact_reference(self) -> None:
        self._gap_now = None
        self._phi_now = None
        self._vel_now = False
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
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, self._ee_geom,
                                     self._vel6, 0)
            wx, wy, wz, vx, vy, vz = self._vel6.tolist()
            nx, ny, nz = c.frame[:3].tolist()
            if int(c.geom1) == self._ee_geom:
                nx, ny, nz = -nx, -ny, -nz
            r = -self.settings.ee_radius
            ux = vx + r * (wy * nz - wz * ny)
            uy = vy + r * (wz * nx - wx * nz)
            uz = vz + r * (wx * ny - wy * nx)
            un = ux * nx + uy * ny + uz * nz
            slip = float(np.sqrt((ux - un * nx) ** 2 + (uy - un * ny) ** 2
                                 + (uz - un * nz) ** 2))
        pos = np.asarray(d.geom_xpos[self._ee_geom][: self.constraint.n], dtype=float)
        Jc_norm = self._Jc_norm if self._Jc_norm is not None else float(
            np.linalg.norm(self.constraint._jacobian(pos)))
        self.lam = np.array([f_n / Jc_norm])
        self._contact = (f_n, f_t, slip)

    def _gap_reference(self) -> float:
        if self._gap_now is None:
            p_a = np.asarray(self.mj_data.geom_xpos[self._ee_geom][: self.constraint.n],
                             dtype=float)
            phi = float(self.constraint._phi(p_a)[0])
            self._gap_now = phi / float(np.linalg.norm(self.constraint._jacobian(p_a)))
        return self._gap_now

    def _check_contact_reference(self) -> None:
        if self.free_flight:
            return
        gap = self._gap_reference()
        if gap > self.settings.separation_tolerance:
            raise ContactLost(self.t, f"end-effector {gap * 1e3:.3f} mm off the surface "
                              f"(tolerance {self.settings.separation_tolerance * 1e3:g} mm)",
                              self.lam)
