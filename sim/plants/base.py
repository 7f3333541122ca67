"""Constrained plants: a rigid model whose end-effector is held on a holonomic constraint.

The plant is the simulated truth. It integrates

.. math::
    M(q)\\ddot q + C(q, \\dot q)\\dot q = B_\\tau (\\tau + \\tau_d) + A(q)^T \\lambda, \\qquad
    A \\ddot q = -\\dot A \\dot q - 2\\alpha \\dot\\phi - \\alpha^2 \\phi

(eq. 1 with the constraint force ``J^T B_c f = J_a^T J_c^T lambda`` of eq. 5,
``A = J_c J_a``, Baumgarte stabilisation with rate ``alpha`` [1/s]) by solving the KKT
system with Pinocchio's ``forwardDynamics``. ``lambda`` is the multiplier a force sensor
reads; with ``J_c = [-1 -1]`` (the paper's line) ``lambda > 0`` pushes the end-effector along
``-(1, 1)``. The torque is held constant over a control period (zero-order hold); the
disturbance ``tau_d(t)`` is evaluated at every Runge-Kutta stage. A plant may carry
coordinates beyond its rigid model's (``extra``: the DEM plant's centre-of-mass translation,
:mod:`sim.plants.dem_plant`), appended to q and v.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from pin_dem.errors import DimensionError
from pin_dem.integrators import rk4_step
from pin_dem.rigid import RigidModel

Array = NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: weights of the classical Runge-Kutta stages
_RK4_WEIGHTS = np.array([1.0, 2.0, 2.0, 1.0])

#: disturbance callback tau_d(t) -> (n_active,) [N m]
Disturbance = Callable[[float], Array]


def _frozen(a: Array) -> Array:
    """``a`` made read-only (the plant's state: callers must not write into it)."""
    a.setflags(write=False)
    return a


def no_disturbance(n: int) -> Disturbance:
    """tau_d = 0."""
    zero = np.zeros(n)
    return lambda t: zero


@dataclass(frozen=True)
class PlantOutput:
    """What the plant's sensors read at one instant (copies, read-only).

    Attributes:
        t: time [s].
        q_dem: base attitude and joint angles in DEM coordinates [rad].
        qdot_m: active joint rates [rad/s].
        p: end-effector task vector (orientation [rad], position [m]), inertial frame.
        pdot: its rate.
        lam: contact multiplier lambda (m,).
        phi: constraint value (m,) [m] (a diagnostic, not a sensor).
    """

    t: float
    q_dem: Array
    qdot_m: Array
    p: Array
    pdot: Array
    lam: Array
    phi: Array


class ConstrainedPlant(ABC):
    """Base of the constrained plants (DEM and free-floating SM)."""

    def __init__(self, rigid: RigidModel, constraint, baumgarte: float = 50.0,
                 disturbance: Disturbance | None = None, extra: int = 0) -> None:
        """``extra``: position coordinates the plant carries beside those of its rigid model
        (appended to q and v; the DEM plant's centre-of-mass translation)."""
        self.rigid = rigid
        self.model = rigid.model
        self.data = pin.Data(rigid.model)  # createData() without its Python wrapper
        self.ee = rigid.ee_frame
        self.constraint = constraint
        self.alpha = float(baumgarte)
        self.n = rigid.n_active
        self.m = int(constraint.m)
        self.disturbance = disturbance or no_disturbance(self.n)
        self.nb = rigid.nv - self.n
        #: sizes of the plant's state q, v (the rigid model's, plus ``extra``)
        self.nq, self.nv = rigid.nq + int(extra), rigid.nv + int(extra)
        self._zero_a = np.zeros(rigid.nv)
        self._tau_full = np.zeros(rigid.nv)
        self._pos_rows = list(range(constraint.n))
        self._nc = int(constraint.n)
        #: affine constraint: constant J_c, zero Hessian (no per-evaluation calls into it)
        self._affine = bool(constraint.is_affine)
        self._Jc_const: Array | None = (constraint._jacobian(np.zeros(constraint.n)).copy()
                                        if self._affine else None)
        #: sensors read through their own Data, so that the dynamics Data stays as the last
        #: accel() left it (see _prepare)
        self._sensor_data = pin.Data(rigid.model)
        self._prepared: tuple[float, Array, Array] | None = None
        self._A = np.zeros((self.m, rigid.nv))
        self._gamma = np.zeros(self.m)
        self._tau_d = np.zeros(self.n)
        self._K = np.zeros((4, 2 * self.nv))  # RK4 stage derivatives [v_i; a_i]
        self._x = np.zeros(2 * self.nv)  # an RK4 stage state [q_i; v_i]
        #: view of the active rows of the generalized force (written in place per stage)
        self._tau_active = self._tau_full[self.nb:]
        #: one affine row (every shipped constraint: line, plane): gamma in Python floats,
        #: A = J_c J_a from one product of the padded normal with the 6-row frame Jacobian
        self._affine1 = self._affine and self.m == 1
        if self._affine1:
            assert self._Jc_const is not None
            self._Jc6 = np.zeros((1, 6))
            self._Jc6[0, :self._nc] = self._Jc_const[0]
            self._nu = self._Jc_const[0].tolist()
            self._p0 = [float(x) for x in getattr(constraint, "point", np.zeros(self._nc))]
        #: tau_d at the last stage time (stages 2 and 3 share t + h/2, the sampling instant
        #: and the next period's first stage share t)
        self._td_t: float | None = None
        #: the tau (object, held by step()) and the tau_d time the active generalized force
        #: was last formed from; cleared outside step()
        self._tau_in: Array | None = None
        self._td_in: float | None = None
        #: the end-effector frame at the last prepared plant state: LWA Jacobian (6, nv) and
        #: placement; the sensors read them instead of a kinematics pass of their own
        self._J6: Array | None = None
        self._oMf: pin.SE3 | None = None
        self._phi_val = np.zeros(self.m)
        self.t = 0.0
        self._t0, self._steps, self._h = 0.0, 0, 0.0  # t = t0 + steps h, not a running sum
        self.q = _frozen(np.concatenate((rigid.neutral(), np.zeros(int(extra)))))
        self.v = _frozen(np.zeros(self.nv))
        self.lam = np.zeros(self.m)

    # ---------------------------------------------------------------- subclass hooks
    @property
    @abstractmethod
    def vector_space(self) -> bool:
        """Whether q lives in a vector space (plain RK4)."""

    @abstractmethod
    def output(self) -> PlantOutput:
        """Sensor readings at the current state (lambda as last evaluated)."""

    def com_positions(self, Q: Array) -> Array:
        """The system's centre of mass [m] in the inertial frame (position rows, (N, n_c)) at
        logged plant states ``Q`` (N, nq): post-run diagnostics (``com_drift_m``)."""
        raise NotImplementedError(f"{type(self).__name__} does not say where its CoM is")

    # ------------------------------------------------------------------- dynamics
    def reset(self, q: Array, v: Array, t: float = 0.0) -> None:
        """Set the state (plant coordinates) and time."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if q.shape != (self.nq,):
            raise DimensionError("q", (self.nq,), q.shape)
        if v.shape != (self.nv,):
            raise DimensionError("v", (self.nv,), v.shape)
        self.q, self.v, self.t = _frozen(q.copy()), _frozen(v.copy()), float(t)
        self._t0, self._steps, self._h = float(t), 0, 0.0
        self._prepared = None
        self._td_t = None

    def accel(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """Constrained accelerations at (t, q, v) under active torques ``tau``; sets
        ``self.lam``. One computeAllTerms pass (it also leaves the zero-acceleration
        kinematics that give the drift), one KKT solve.

        At the plant's own state (``q is self.q``, ``v is self.v``, ``t == self.t``) the
        kinematics of the previous call there are reused: the evaluation that reads lambda at a
        sampling instant and the first Runge-Kutta stage of the next period differ only in tau.
        """
        key = self._prepared
        if key is None or not (q is key[1] and v is key[2] and t == key[0]):
            self._prepare(t, q, v)
        self._tau_in = None  # a caller's tau may be a buffer it rewrites: form the force anew
        return self._solve(tau)

    def _prepare(self, t: float, q: Array, v: Array) -> None:
        """Kinematics and the constraint row of the KKT system at (t, q, v).

        ``A = J_c J_a`` (m, nv) and ``gamma = J_c a_drift + H[pdot_a, pdot_a] + 2 alpha phidot
        + alpha^2 phi`` with ``A qddot = -gamma``; M and the nonlinear effects stay in
        ``self.data`` for :meth:`_solve`. At the plant's own state the frame Jacobian,
        placement and phi are kept for the sensors (:meth:`output`).
        """
        model, data, ee, nc = self.model, self.data, self.ee, self._nc
        # M, nle, joint Jacobians and the accelerations at qddot = 0 (gravity is zero)
        pin.computeAllTerms(model, data, q, v)
        oMf = pin.updateFramePlacement(model, data, ee)
        J6 = pin.getFrameJacobian(model, data, ee, _LWA)
        drift = pin.getFrameClassicalAcceleration(model, data, ee, _LWA).linear
        c, alpha, A = self.constraint, self.alpha, self._A
        own = q is self.q and v is self.v
        if self._affine1:  # one affine row: gamma in floats, no temporaries
            np.dot(self._Jc6, J6, out=A)
            nu, p0 = self._nu, self._p0
            dl = drift.tolist()
            pl = oMf.translation.tolist()
            g = 0.0
            phi = 0.0
            for i in range(nc):
                g += nu[i] * dl[i]
                phi += nu[i] * (pl[i] - p0[i])
            g += (2.0 * alpha) * A.dot(v).item()  # phidot = J_c J_a v
            g += alpha**2 * phi
            self._gamma[0] = g
            if own:
                self._phi_val = np.array((phi,))
        else:
            p_a = oMf.translation[:nc]
            J_a = J6[:nc]
            Jc, gamma = self._velocity_terms(p_a, J_a @ v, drift[:nc])
            np.dot(Jc, J_a, out=A)
            gamma += (2.0 * alpha) * (A @ v)  # phidot = J_c J_a v
            phi_v = c._phi(p_a)
            gamma += alpha**2 * phi_v
            self._gamma[:] = gamma
            if own:
                self._phi_val = phi_v
        self._keep(t, q, v, own, J6, oMf)

    def _velocity_terms(self, p_a: Array, pdot_a: Array, drift: Array) -> tuple[Array, Array]:
        """``(J_c, J_c a_drift + H[pdot_a, pdot_a])`` at ``p_a``: the constraint row and the
        part of gamma that does not depend on the Baumgarte terms (phi differentiated twice
        along the motion, ``a_drift`` the end-effector acceleration at qddot = 0); an affine
        constraint has its constant J_c and no Hessian term."""
        if self._Jc_const is not None:
            return self._Jc_const, self._Jc_const @ drift
        c = self.constraint
        Jc = c._jacobian(p_a)
        return Jc, Jc @ drift + np.einsum("ijk,j,k->i", c._hessian(p_a), pdot_a, pdot_a)

    def _keep(self, t: float, q: Array, v: Array, own: bool, J6: Array, oMf: pin.SE3) -> None:
        """The end of a prepare: tau_d at t, and at the plant's own state the frame for the
        sensors."""
        if t != self._td_t:
            self._tau_d = self.disturbance(t)
            self._td_t = t
        if own:
            self._prepared = (t, q, v)
            self._J6, self._oMf = J6, oMf
        else:
            self._prepared = None

    def _solve(self, tau: Array, sense: bool = True) -> Array:
        """KKT solve with the prepared kinematics: qddot (a new array); sets ``self.lam``
        unless ``sense`` is False (the inner Runge-Kutta stages: nobody reads their lambda)."""
        self._form_force(tau)
        ddq = pin.forwardDynamics(self.model, self.data, self._tau_full, self._A, self._gamma,
                                  0.0)  # a fresh array
        if sense:
            self.lam = self.data.lambda_c[: self.m].copy()
        return ddq

    def _form_force(self, tau: Array) -> None:
        """The active rows of the generalized force, tau + tau_d; within one step() tau is
        held, so the force changes only with the stage time."""
        if tau is not self._tau_in or self._td_t != self._td_in:
            np.add(tau, self._tau_d, out=self._tau_active)
            self._tau_in, self._td_in = tau, self._td_t

    def _accel_stage(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """:meth:`accel` inside a Runge-Kutta step (lambda not kept)."""
        key = self._prepared
        if key is None or not (q is key[1] and v is key[2] and t == key[0]):
            self._prepare(t, q, v)
        return self._solve(tau, False)

    def step(self, tau: Array, dt: float, substeps: int = 1) -> None:
        """Advance by ``dt`` [s] with the active torque ``tau`` [N m] held constant."""
        tau = np.asarray(tau, dtype=float)
        h = dt / substeps
        self._tau_in = None
        for _ in range(substeps):
            if self.vector_space:
                q, v = self._rk4(tau, h)
            else:
                q, v = rk4_step(self.model, lambda t, q, v: self._accel_stage(t, q, v, tau),
                                self.t, self.q, self.v, h, False)
            self.q, self.v = _frozen(q), _frozen(v)
            self._advance_time(h)
        # lambda at the sampling instant (its force equals the last stage's: same tau, t)
        key = self._prepared
        if key is None or not (key[1] is self.q and key[2] is self.v and key[0] == self.t):
            self._prepare(self.t, self.q, self.v)
        self._solve(tau)
        self._tau_in = None

    def _advance_time(self, h: float) -> None:
        """t <- t0 + k h with an integer step count (a running sum drifts: after 1000 steps of
        1/3 ms it sits below 1 s and a disturbance switched on at 1 s would start late)."""
        if h != self._h:
            self._t0, self._steps, self._h = self.t, 0, h
        self._steps += 1
        self.t = self._t0 + self._steps * h

    def _rk4(self, tau: Array, h: float) -> tuple[Array, Array]:
        """Classical RK4 on x = [q; v] in a vector space (as :func:`pin_dem.integrators.rk4_step`),
        stage derivatives k_i = [v_i; a_i] kept as the rows of one buffer, stage states written
        into one buffer (its halves are the q_i, v_i views the stage reads)."""
        nv, K, t, x = self.nv, self._K, self.t, self._x
        xq, xv = x[:nv], x[nv:]
        x0 = np.concatenate((self.q, self.v))
        np.concatenate((self.v, self._accel_stage(t, self.q, self.v, tau)), out=K[0])
        for i, c in ((1, 0.5 * h), (2, 0.5 * h), (3, h)):
            np.multiply(K[i - 1], c, out=x)
            x += x0
            np.concatenate((xv, self._accel_stage(t + c, xq, xv, tau)), out=K[i])
        x0 += (h / 6.0) * (_RK4_WEIGHTS @ K)
        return x0[:nv], x0[nv:]

    def disturbance_at(self, t: float) -> Array:
        """tau_d(t) [N m]: the value of the last evaluation when it was at t."""
        return self._tau_d if t == self._td_t else self.disturbance(t)

    def _sensor_frame(self) -> tuple[Array, pin.SE3]:
        """End-effector LWA frame Jacobian (6, nv) and placement at the current state: the
        ones the last evaluation at the plant's own state computed (the sampling pass of
        :meth:`step`), or a kinematics pass of the sensors' own Data."""
        key = self._prepared
        if key is not None and key[1] is self.q and key[2] is self.v and self._J6 is not None:
            assert self._oMf is not None
            return self._J6, self._oMf
        model, data = self.model, self._sensor_data
        pin.computeJointJacobians(model, data, self.q[: self.rigid.nq])
        oMf = pin.updateFramePlacement(model, data, self.ee)
        return pin.getFrameJacobian(model, data, self.ee, _LWA), oMf

    # ------------------------------------------------- slow, clear twins (regression tests)
    def accel_reference(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """The straightforward twin of :meth:`accel` (checked constraint calls, a second
        zero-acceleration kinematics pass for the drift, no reuse); sets ``self.lam``."""
        model, data = self.model, self.data
        self._prepared, self._td_t = None, None
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacement(model, data, self.ee)
        p_a = data.oMf[self.ee].translation[self._pos_rows]
        J_a = pin.getFrameJacobian(model, data, self.ee, _LWA)[self._pos_rows, :]
        pin.forwardKinematics(model, data, q, v, self._zero_a)
        drift = pin.getFrameClassicalAcceleration(model, data, self.ee, _LWA).linear[
            self._pos_rows]
        c = self.constraint
        Jc = c.J_c(p_a)
        pdot_a = J_a @ v
        phi = c.phi(p_a)
        phidot = Jc @ pdot_a
        gamma = Jc @ drift + np.einsum("ijk,j,k->i", c.hessian(p_a), pdot_a, pdot_a) \
            + 2.0 * self.alpha * phidot + self.alpha**2 * phi
        tau_full = np.zeros(self.rigid.nv)
        tau_full[self.nb:] = tau + self.disturbance(t)
        ddq = pin.forwardDynamics(model, data, tau_full, Jc @ J_a, gamma, 0.0)
        self.lam = np.array(data.lambda_c[: self.m])
        return np.array(ddq)

    def step_reference(self, tau: Array, dt: float, substeps: int = 1) -> None:
        """The straightforward twin of :meth:`step` (:func:`rk4_step` on
        :meth:`accel_reference`)."""
        tau = np.asarray(tau, dtype=float)
        h = dt / substeps
        f = lambda t, q, v: self.accel_reference(t, q, v, tau)  # noqa: E731
        for _ in range(substeps):
            q, v = rk4_step(self.model, f, self.t, self.q, self.v, h, self.vector_space)
            self.q, self.v = _frozen(q), _frozen(v)
            self._advance_time(h)
        self.accel_reference(self.t, self.q, self.v, tau)  # lambda at the sampling instant

    def constraint_value(self) -> Array:
        """phi at the current state [m]."""
        d = self._sensor_data
        pin.framesForwardKinematics(self.model, d, self.q)
        return self.constraint.phi(d.oMf[self.ee].translation[self._pos_rows])

    def kinetic_energy(self) -> float:
        """Kinetic energy [J]."""
        return float(pin.computeKineticEnergy(self.model, self._sensor_data, self.q, self.v))
