"""The DEM plant (default): the DEM itself, end-effector on the constraint.

Pinned (default): the DEM's passive joint, the system's centre of mass (CoM), stays at the
inertial origin. The motion relative to the CoM is the free-floating SM's exactly; the inertial
end-effector misses the CoM's translation once a contact force acts.

With the CoM translation (``com_mass`` = the SM's total mass m [kg], ``[plant]
com_translation = true``) it is the SM exactly under any contact force. By the barycentric
split of a free multibody system the motion relative to the CoM obeys the DEM's equations
with the contact force applied at the DEM's end-effector (a uniform fictitious field
``-m_i c''`` does no work on coordinates that keep the CoM fixed), and the CoM obeys
``m c'' = f = J_c^T lambda`` (eq. 5, position rows). The plant's state is then
``q = [q_DEM, c]``, ``v = [qdot_DEM, cdot]`` (c [m] in the inertial frame, 2 planar or 3
spatial), the constraint acts on the inertial end-effector ``c + p_DEM(q)`` and the KKT
system is

.. math::
    \\begin{bmatrix} M & 0 & -A_q^T \\\\ 0 & m I & -J_c^T \\\\ A_q & J_c & 0 \\end{bmatrix}
    \\begin{bmatrix} \\ddot q \\\\ \\ddot c \\\\ \\lambda \\end{bmatrix} =
    \\begin{bmatrix} B_\\tau(\\tau + \\tau_d) - h \\\\ 0 \\\\ -\\gamma \\end{bmatrix},
    \\qquad A_q = J_c J_a

with ``gamma = J_c (a_drift) + H[pdot, pdot] + 2 alpha phidot + alpha^2 phi`` on
``p = c + p_DEM``, ``pdot = cdot + J_a qdot``. The CoM is not a root joint of the DEM model:
the DEM's bodies do not have their CoM at its origin, a root joint would couple them wrongly.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from pin_dem import euler
from pin_dem.dem import DEMModel
from pin_dem.errors import InvalidModelError
from pin_dem.sim.plants.base import _LWA, Array, ConstrainedPlant, Disturbance, PlantOutput


class DEMPlant(ConstrainedPlant):
    """Constrained DEM; its state is in DEM coordinates ``q = [q_b, q_m]`` (pinned CoM), or
    ``q = [q_b, q_m, c]``, ``v = [qdot_b, qdot_m, cdot]`` with ``com_mass`` given (the CoM
    translation c [m], inertial frame, driven by ``m c'' = J_c^T lambda``)."""

    def __init__(self, dem: DEMModel, constraint, baumgarte: float = 50.0,
                 disturbance: Disturbance | None = None, com_mass: float | None = None) -> None:
        ncom = 0 if com_mass is None else int(constraint.n)
        if com_mass is not None and not (math.isfinite(com_mass) and com_mass > 0):
            raise InvalidModelError("com_mass", f"the total mass must be positive [kg], got "
                                    f"{com_mass!r}")
        super().__init__(dem, constraint, baumgarte, disturbance, extra=ncom)
        self.dem = dem
        #: the SM's total mass m [kg] (None: the CoM is pinned at the origin)
        self.com_mass = None if com_mass is None else float(com_mass)
        #: number of CoM coordinates in the state (0 when pinned)
        self.ncom = ncom
        if ncom:
            self._Acom = np.zeros((self.m, self.nv))  # [J_c J_a, J_c]
            self._Jc_now = np.zeros((self.m, ncom))
            #: one row: the CoM block folds into Pinocchio's KKT as a damping (see _solve)
            self._one_row = self.m == 1

    @property
    def vector_space(self) -> bool:
        return True

    # ------------------------------------------------------------ CoM-translation dynamics
    def _prepare(self, t: float, q: Array, v: Array) -> None:
        """As the pinned plant's, the constraint on ``c + p_DEM(q)``: the row
        ``[J_c J_a, J_c]`` and gamma of the module docstring."""
        if not self.ncom:
            super()._prepare(t, q, v)
            return
        model, data, ee, nc = self.model, self.data, self.ee, self._nc
        nq, nvr = self.rigid.nq, self.rigid.nv
        qr, vr = q[:nq], v[:nvr]
        pin.computeAllTerms(model, data, qr, vr)
        oMf = pin.updateFramePlacement(model, data, ee)
        J6 = pin.getFrameJacobian(model, data, ee, _LWA)
        drift = pin.getFrameClassicalAcceleration(model, data, ee, _LWA).linear[:nc]
        J_a = J6[:nc]
        p_a = oMf.translation[:nc] + q[nq:]  # inertial end-effector c + p_DEM
        pdot_a = J_a @ vr + v[nvr:]
        c = self.constraint
        Jc, gamma = self._velocity_terms(p_a, pdot_a, drift)
        A = self._Acom
        A[:, :nvr] = Jc @ J_a
        A[:, nvr:] = Jc
        self._Jc_now[:] = Jc
        phi_v = c._phi(p_a)
        gamma += (2.0 * self.alpha) * (Jc @ pdot_a) + self.alpha**2 * phi_v
        self._gamma[:] = gamma
        own = q is self.q and v is self.v
        if own:
            self._phi_val = phi_v
        self._keep(t, q, v, own, J6, oMf)

    def _solve(self, tau: Array, sense: bool = True) -> Array:
        """qddot = [qddot_DEM, c''] from the prepared row. The CoM block eliminated, the
        Delassus scalar of the one row is ``A_q M^-1 A_q^T + |J_c|^2 / m``: Pinocchio's
        ``forwardDynamics`` with that damping (its KKT ``[M, A_q^T; A_q, -rho]``) solves it;
        ``c'' = J_c^T lambda / m``. Several rows: the Schur complement in numpy."""
        if not self.ncom:
            return super()._solve(tau, sense)
        self._form_force(tau)
        Jc, mass, nvr = self._Jc_now, self.com_mass, self.rigid.nv
        assert mass is not None
        Aq = self._Acom[:, :nvr]
        if self._one_row:
            rho = float(Jc[0] @ Jc[0]) / mass
            a = pin.forwardDynamics(self.model, self.data, self._tau_full, Aq, self._gamma, rho)
            lam = self.data.lambda_c[:1]
        else:
            M = self.data.M
            M = np.triu(M) + np.triu(M, 1).T
            X = np.linalg.solve(M, np.column_stack((self._tau_full - self.data.nle, Aq.T)))
            G = Aq @ X[:, 1:] + (Jc @ Jc.T) / mass
            lam = np.linalg.solve(G, -self._gamma - Aq @ X[:, 0])
            a = X[:, 0] + X[:, 1:] @ lam
        if sense:
            self.lam = np.array(lam, dtype=float)
        return np.concatenate((a, (Jc.T @ lam) / mass))

    def accel_reference(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """The twin of :meth:`accel`; with the CoM translation the whole KKT system of the
        module docstring assembled (CRBA, RNEA at zero acceleration for h, a second
        kinematics pass for the drift, checked constraint calls) and solved by numpy."""
        if not self.ncom:
            return super().accel_reference(t, q, v, tau)
        model, data, ee, nc = self.model, self.data, self.ee, self._nc
        nq, nvr, d, m = self.rigid.nq, self.rigid.nv, self.ncom, self.m
        self._prepared, self._td_t = None, None
        qr, vr, c, cdot = q[:nq], v[:nvr], q[nq:], v[nvr:]
        M = pin.crba(model, data, qr)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.rnea(model, data, qr, vr, np.zeros(nvr))
        pin.computeJointJacobians(model, data, qr)
        J_a = pin.getFrameJacobian(model, data, ee, _LWA)[:nc]
        pin.forwardKinematics(model, data, qr, vr, np.zeros(nvr))
        pin.updateFramePlacements(model, data)
        drift = pin.getFrameClassicalAcceleration(model, data, ee, _LWA).linear[:nc]
        p = data.oMf[ee].translation[:nc] + c
        pdot = J_a @ vr + cdot
        con = self.constraint
        Jc = con.J_c(p)
        gamma = Jc @ drift + np.einsum("ijk,j,k->i", con.hessian(p), pdot, pdot) \
            + 2.0 * self.alpha * (Jc @ pdot) + self.alpha**2 * con.phi(p)
        tau_full = np.zeros(nvr)
        tau_full[self.nb:] = tau + self.disturbance(t)
        K = np.zeros((nvr + d + m, nvr + d + m))
        K[:nvr, :nvr] = M
        assert self.com_mass is not None
        K[nvr:nvr + d, nvr:nvr + d] = self.com_mass * np.eye(d)
        K[:nvr, nvr + d:] = -(Jc @ J_a).T
        K[nvr:nvr + d, nvr + d:] = -Jc.T
        K[nvr + d:, :nvr] = Jc @ J_a
        K[nvr + d:, nvr:nvr + d] = Jc
        x = np.linalg.solve(K, np.concatenate((tau_full - h, np.zeros(d), -gamma)))
        self.lam = x[nvr + d:].copy()
        return x[:nvr + d]

    def constraint_value(self) -> Array:
        """phi at the current state [m] (on the inertial end-effector)."""
        if not self.ncom:
            return super().constraint_value()
        d = self._sensor_data
        pin.framesForwardKinematics(self.model, d, self.q[: self.rigid.nq])
        return self.constraint.phi(d.oMf[self.ee].translation[: self._nc]
                                   + self.q[self.rigid.nq:])

    def kinetic_energy(self) -> float:
        """Kinetic energy [J]: the DEM's (motion relative to the CoM) plus ``m |cdot|^2 / 2``."""
        nq, nvr = self.rigid.nq, self.rigid.nv
        T = float(pin.computeKineticEnergy(self.model, self._sensor_data, self.q[:nq],
                                           self.v[:nvr]))
        if self.ncom:
            assert self.com_mass is not None
            cdot = self.v[nvr:]
            T += 0.5 * self.com_mass * float(cdot @ cdot)
        return T

    # ------------------------------------------------------------------------- sensors
    def com_positions(self, Q: Array) -> Array:
        """The system's CoM [m] (inertial frame, position rows) at logged states ``Q`` (N, nq):
        the c states, or zero when pinned."""
        Q = np.atleast_2d(Q)
        return np.array(Q[:, self.rigid.nq:]) if self.ncom else np.zeros((Q.shape[0], self._nc))

    def output(self) -> PlantOutput:
        dem = self.dem
        # the frame of the sampling pass (or a sensor pass): measured task velocity from the
        # true frame velocity (what a camera would see)
        J6, oMf = self._sensor_frame()
        q, v = self.q, self.v  # read-only, replaced (never written) by step: no copies
        nq, nvr, ncom = self.rigid.nq, self.rigid.nv, self.ncom
        if ncom:
            q, v = q[:nq], v[:nvr]
        if dem.planar:
            J = self._J = J6.take(dem._rows, 0)
            pdot = J @ v
            p = dem.task_vector_from_placement(q, oMf)
        else:  # the camera's pose [ZYX angles; position] (any task coordinates)
            w_v = J6 @ v
            p = dem.ee_pose_from_placement(oMf)
            E_inv = euler.rate_matrix_inverse(p[:3])
            pdot = np.concatenate((E_inv @ w_v[3:], w_v[:3]))
            self._J = np.vstack((E_inv @ J6[3:], J6[:3]))
        nc = self._nc
        if ncom:  # the camera sees the inertial end-effector c + p_DEM
            p[-nc:] += self.q[nq:]
            pdot[-nc:] += self.v[nvr:]
        phi = self._phi_val if self._J6 is J6 else self.constraint._phi(p[-nc:])
        return PlantOutput(self.t, q, v[self.nb:], p, pdot, self.lam, phi)

    def task_jacobian(self) -> np.ndarray:
        """dp/dq of the camera's pose at the last :meth:`output` (a diagnostic: det J; the
        paper's J for two and three joints)."""
        return self._J
