"""Contact sensing and logging of the MuJoCo plant (:mod:`sim.plants.mujoco_plant`).

The force on the end-effector is ``f = J_c^T lambda`` with ``lambda = f_n / |J_c| >= 0``
(``f_n`` the normal contact force from ``mj_contactForce``), the paper's sign (eq. 5). Each
sample logs (t [s], gap [m], f_n [N], |f_t| [N], slip speed [m/s]); the events (separation,
sliding, sticking, stick-slip) come from :mod:`sim.evaluation.contact_events`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pin_dem.errors import ContactLost
from pin_dem.sim.plants.mujoco_model import ContactSettings, mujoco

Array = NDArray[np.float64]


class MuJoCoContact:
    """The contact half of :class:`~sim.plants.mujoco_plant.MuJoCoPlant` (a mixin: the plant
    sets the attributes below)."""

    free_flight: bool
    mj_model: Any
    mj_data: Any
    settings: ContactSettings
    constraint: Any
    lam: Array
    t: float
    contact_log: list[tuple[float, float, float, float, float]]
    _ee_geom: int
    _ee_pa: Array
    _surf_geom: int
    _f6: Array
    _vel6: Array
    _Jc_norm: float | None
    _contact: tuple[float, float, float]
    #: |J_c| of a hyperplane (constant; None: evaluated at the sphere centre)
    _gap_norm: float | None
    #: (normal, point, buffer) of a hyperplane constraint (None: another constraint)
    _plane: tuple[Array, Array, Array] | None
    #: gap() and phi of the current MuJoCo evaluation (None: not read since ``mj_forward``)
    _gap_now: float | None = None
    _phi_now: Array | None = None
    _vel_now: bool = False

    def _read_contact(self) -> None:
        """Normal force f_n [N], friction |f_t| [N] and slip speed [m/s] of the sphere on the
        surface (``mj_contactForce`` in the contact frame: row 0 of ``frame`` is the normal),
        read only when MuJoCo has contacts; sets ``lam = f_n / |J_c|`` (zero when not
        touching)."""
        self._gap_now = None  # a new MuJoCo evaluation: the gap is read again
        self._phi_now = None
        self._vel_now = False  # the end-effector velocity in _vel6 is not this evaluation's
        if self.free_flight:
            return
        d = self.mj_data
        f_n = f_t = 0.0
        slip = float("nan")
        if d.ncon:
            f_n, f_t, slip = self._contact_forces(d)
        Jc_norm = self._Jc_norm if self._Jc_norm is not None else float(
            np.linalg.norm(self.constraint._jacobian(self._p_a())))
        self.lam = np.array([f_n / Jc_norm])
        self._contact = (f_n, f_t, slip)

    def _contact_forces(self, d: Any) -> tuple[float, float, float]:
        """(f_n, |f_t|, slip) summed over MuJoCo's contacts of the sphere with the surface."""
        m, f6, ee = self.mj_model, self._f6, self._ee_geom
        f_n = f_t = 0.0
        slip = float("nan")
        pair = {ee, self._surf_geom}
        radius = self.settings.ee_radius
        con = d.contact
        geoms = con.geom.tolist()
        for i in range(d.ncon):
            g1, g2 = geoms[i]
            if {g1, g2} != pair:
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            fn, ft1, ft2 = f6[:3].tolist()
            f_n += fn
            # hypot(x, +-0) = |x| exactly (C99 Annex F): frictionless contacts skip the call
            f_t += abs(ft1) if ft2 == 0.0 else float(np.hypot(ft1, ft2))
            # the sphere's contact-point velocity, tangential part (the surface is fixed)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, ee, self._vel6, 0)
            self._vel_now = True  # (the sensors read it too)
            wx, wy, wz, vx, vy, vz = self._vel6.tolist()
            nx, ny, nz = con.frame[i, :3].tolist()
            if g1 == ee:  # the normal points from geom1 to geom2
                nx, ny, nz = -nx, -ny, -nz
            r = -radius  # contact point = centre - r n: v + w x (-r n)
            ux = vx + r * (wy * nz - wz * ny)
            uy = vy + r * (wz * nx - wx * nz)
            uz = vz + r * (wx * ny - wy * nx)
            un = ux * nx + uy * ny + uz * nz
            slip = math.sqrt((ux - un * nx) ** 2 + (uy - un * ny) ** 2 + (uz - un * nz) ** 2)
        return f_n, f_t, slip

    def _p_a(self) -> Array:
        """The sphere centre's position rows of the constraint [m] (a view of MuJoCo's)."""
        return self._ee_pa

    def gap(self) -> float:
        """Distance [m] of the end-effector point to the constraint, phi / |J_c| (first order;
        negative: pressed into the surface), at the plant's last MuJoCo evaluation (reset,
        accel, step)."""
        if self._gap_now is None:  # once per MuJoCo evaluation (the check and the log)
            self._eval_phi()
        assert self._gap_now is not None
        return self._gap_now

    def _eval_phi(self) -> None:
        """phi (m,) and the gap at the sphere centre of the current MuJoCo evaluation (the
        sensors read the same phi)."""
        p_a = self._p_a()
        if self._plane is not None:  # a line or a plane: its _phi's own operations
            normal, point, diff = self._plane
            phi = np.array((normal.dot(np.subtract(p_a, point, out=diff)),))
            norm = self._gap_norm
        else:
            phi = self.constraint._phi(p_a)
            norm = float(np.linalg.norm(self.constraint._jacobian(p_a)))
        assert norm is not None
        self._phi_now = phi
        self._gap_now = float(phi[0]) / norm

    def _check_contact(self) -> None:
        if self.free_flight:
            return
        gap = self.gap()
        if gap > self.settings.separation_tolerance:
            raise ContactLost(self.t, f"end-effector {gap * 1e3:.3f} mm off the surface "
                              f"(tolerance {self.settings.separation_tolerance * 1e3:g} mm)",
                              self.lam)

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
