"""A frozen copy of the closed loop as it was before issue 11 (commit defc555): ``simulate``'s
fast path with the hot paths it called (plant stage, RK4, sensors, the adaptive H-infinity
step, the network, the adaptive law, the nominal model's J^{-1}, the small LAPACK helpers),
copied verbatim and bound onto a freshly built :class:`sim.setup.build.Setup`.

Only the benchmark uses it (``benchmarks/bench_fastpath.py``, ``pin-dem bench``): it measures
the old loop and today's in one process, so that their ratio means something on a busy
machine. It is not maintained with the package: do not import it from library code.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

from pin_dem import euler
from pin_dem.control import AdaptiveNNHinfController, Measurement
from pin_dem.control.measurement import check_measurement, is_trusted
from pin_dem.errors import (
    ControllerError,
    PinDemError,
    SimulationDiverged,
    SingularConfigurationError,
)
from pin_dem.integrators import rk4_step
from pin_dem.sim.loop.run import RunLog, RunResult
from pin_dem.sim.plants import DEMPlant, SMPlant
from pin_dem.sim.plants.base import ConstrainedPlant, PlantOutput
from pin_dem.sim.setup.build import Setup

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_RK4_WEIGHTS = np.array([1.0, 2.0, 2.0, 1.0])
_dgesv, _dgetrf = lapack.dgesv, lapack.dgetrf
_EYE: dict[int, np.ndarray] = {}


# ---------------------------------------------------------------- pin_dem.linalg (defc555)
def _eye(n):
    eye = _EYE.get(n)
    if eye is None:
        eye = np.eye(n)
        eye.setflags(write=False)
        _EYE[n] = eye
    return eye


def _solve(A, b):
    _, _, x, info = _dgesv(A, b)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular matrix (dgesv info = {info})")
    return x


def _det_from_lu(lu, piv):
    det = 1.0
    for u in lu.diagonal().tolist():
        det *= u
    swaps = sum(1 for i, p in enumerate(piv.tolist()) if p != i)
    return -det if swaps % 2 else det


def _inv_det(A):
    lu, piv, X, info = _dgesv(A, _eye(A.shape[0]))
    if info > 0:
        return np.full(A.shape, np.nan), 0.0
    return X, _det_from_lu(lu, piv)


def _ratio_from_det(J, det):
    norms = 1.0
    for row in J.tolist():
        norms *= math.sqrt(sum(x * x for x in row))
    return abs(det) / norms if norms > 0 else 0.0


def _hadamard_ratio_fast(J):
    lu, piv, info = _dgetrf(J)
    det = 0.0 if info > 0 else _det_from_lu(lu, piv)
    return det, _ratio_from_det(J, det)


# ------------------------------------------------------------- pin_dem.dem hot paths (defc555)
def _J_from_data(dem, p):
    J6 = pin.getFrameJacobian(dem._vmodel, dem._vdata, dem._vee, _LWA)
    if dem.planar:
        return J6[dem._rows, :]
    E = euler.rate_matrix(p[:3])
    return np.vstack([np.linalg.solve(E, J6[3:]), J6[:3]])


def _checked_inverse(dem, q, J):
    J_inv, det = _inv_det(J)
    ratio = _ratio_from_det(J, det)
    if not (math.isfinite(ratio) and ratio >= dem.singular_tol):
        raise SingularConfigurationError(q, det, ratio, dem.singular_tol)
    return J_inv


def _task_jacobian_inverse(dem, q):
    dem._require_square()
    qa = dem._q(q)
    pin.computeJointJacobians(dem._vmodel, dem._vdata, qa)
    pin.updateFramePlacement(dem._vmodel, dem._vdata, dem._vee)
    J = _J_from_data(dem, None if dem.planar else dem._p_from_data(qa))
    return J, _checked_inverse(dem, qa, J)


def _task_mass(dem, q):
    from pin_dem.task_space import TaskSpaceMass, task_inertia
    dem._require_square()
    qa = dem._q(q).copy()
    M = pin.crba(dem.model, dem.data, qa).copy()
    il = dem._tril
    M[il] = M.T[il]
    pin.computeJointJacobians(dem._vmodel, dem._vdata, qa)
    pin.updateFramePlacement(dem._vmodel, dem._vdata, dem._vee)
    p = dem._p_from_data(qa)
    J = _J_from_data(dem, p)
    J_inv = _checked_inverse(dem, qa, J)
    return TaskSpaceMass(qa, dem.n_u, M, p, J, J_inv, J_inv.T.copy(), task_inertia(M, J_inv))


# ---------------------------------------------------------------------- plants (defc555)
class _PlantV0(ConstrainedPlant):
    """The plant hot paths of defc555 (mixed in before the plant's own class)."""

    def _adopt_v0(self):
        c, nv = self.constraint, self.rigid.nv
        self._A = np.zeros((self.m, nv))
        self._gamma = np.zeros(self.m)
        self._tau_d = np.zeros(self.n)
        self._tau_full = np.zeros(nv)
        self._K = np.zeros((4, 2 * nv))
        self._nc = int(c.n)
        self._Jc_const = c._jacobian(np.zeros(c.n)).copy() if c.is_affine else None
        self._sensor_data = self.model.createData()
        self._prepared = None

    def accel(self, t, q, v, tau):
        key = self._prepared
        if key is None or not (q is key[1] and v is key[2] and t == key[0]):
            self._prepare(t, q, v)
        return self._solve(tau)

    def _prepare(self, t, q, v):
        model, data, ee, nc = self.model, self.data, self.ee, self._nc
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacement(model, data, ee)
        p_a = data.oMf[ee].translation[:nc]
        J_a = pin.getFrameJacobian(model, data, ee, _LWA)[:nc]
        drift = pin.getFrameClassicalAcceleration(model, data, ee, _LWA).linear[:nc]
        c, alpha, A = self.constraint, self.alpha, self._A
        if self._Jc_const is not None:
            Jc = self._Jc_const
            gamma = Jc @ drift
        else:
            Jc = c._jacobian(p_a)
            pdot_a = J_a @ v
            gamma = Jc @ drift + np.einsum("ijk,j,k->i", c._hessian(p_a), pdot_a, pdot_a)
        np.dot(Jc, J_a, out=A)
        gamma += (2.0 * alpha) * (A @ v)
        gamma += alpha**2 * c._phi(p_a)
        self._gamma[:] = gamma
        self._tau_d[:] = self.disturbance(t)
        self._prepared = (t, q, v) if (q is self.q and v is self.v) else None

    def _solve(self, tau):
        tau_full = self._tau_full
        np.add(tau, self._tau_d, out=tau_full[self.nb:])
        ddq = pin.forwardDynamics(self.model, self.data, tau_full, self._A, self._gamma, 0.0)
        self.lam = self.data.lambda_c[: self.m].copy()
        return ddq.copy()

    def step(self, tau, dt, substeps=1):
        tau = np.asarray(tau, dtype=float)
        h = dt / substeps
        for _ in range(substeps):
            if self.vector_space:
                q, v = self._rk4(tau, h)
            else:
                q, v = rk4_step(self.model, lambda t, q, v: self.accel(t, q, v, tau),
                                self.t, self.q, self.v, h, False)
            q.setflags(write=False)
            v.setflags(write=False)
            self.q, self.v = q, v
            self._advance_time(h)
        self.accel(self.t, self.q, self.v, tau)

    def _rk4(self, tau, h):
        nv, K, t = self.rigid.nv, self._K, self.t
        x0 = np.concatenate([self.q, self.v])
        K[0, :nv] = self.v
        K[0, nv:] = self.accel(t, self.q, self.v, tau)
        for i, c in ((1, 0.5 * h), (2, 0.5 * h), (3, h)):
            x = x0 + c * K[i - 1]
            K[i, :nv] = x[nv:]
            K[i, nv:] = self.accel(t + c, x[:nv], x[nv:], tau)
        x0 += (h / 6.0) * (_RK4_WEIGHTS @ K)
        return x0[:nv], x0[nv:]


class DEMPlantV0(_PlantV0, DEMPlant):
    def output(self):
        dem, model, data = self.dem, self.model, self._sensor_data
        pin.computeJointJacobians(model, data, self.q)
        pin.updateFramePlacement(model, data, self.ee)
        oMf = data.oMf[self.ee]
        J6 = pin.getFrameJacobian(model, data, self.ee, _LWA)
        w_v = J6 @ self.v
        p = dem.task_vector_from_placement(self.q, oMf)
        if dem.planar:
            pdot = np.array([w_v[5], w_v[0], w_v[1]])
            self._J = J6[dem._rows]
        else:
            E = euler.rate_matrix(p[:3])
            pdot = np.concatenate([np.linalg.solve(E, w_v[3:]), w_v[:3]])
            self._J = np.vstack([np.linalg.solve(E, J6[3:]), J6[:3]])
        p_a = p[dem.n_u:]
        return PlantOutput(self.t, self.q.copy(), self.v[self.nb:].copy(), p, pdot,
                           self.lam.copy(), self.constraint._phi(p_a))

    def task_jacobian(self):
        return self._J


class SMPlantV0(_PlantV0, SMPlant):
    def output(self):
        sm = self.sm
        q_dem, v_dem = sm.dem_state(self.q, self.v)
        nb = 1 if sm.planar else 3
        if self._att_prev is not None:
            q_dem[:nb] -= 2.0 * np.pi * np.round((q_dem[:nb] - self._att_prev) / (2.0 * np.pi))
        self._att_prev = q_dem[:nb].copy()
        data = self._sensor_data
        pin.computeJointJacobians(self.model, data, self.q)
        pin.updateFramePlacement(self.model, data, self.ee)
        oMf = data.oMf[self.ee]
        w_v = pin.getFrameJacobian(self.model, data, self.ee, _LWA) @ self.v
        if sm.planar:
            phi_ef = float(self._phi_signs @ q_dem) + self._phi0
            p = np.array([phi_ef, oMf.translation[0], oMf.translation[1]])
            pdot = np.array([w_v[5], w_v[0], w_v[1]])
        else:
            ang = euler.rotation_to_zyx(oMf.rotation)
            p = np.concatenate([ang, oMf.translation])
            pdot = np.concatenate([np.linalg.solve(euler.rate_matrix(ang), w_v[3:]), w_v[:3]])
        n_u = 1 if sm.planar else 3
        return PlantOutput(self.t, q_dem, v_dem[-self.n:].copy(), p, pdot, self.lam.copy(),
                           self.constraint.phi(p[n_u:]))


# ------------------------------------------------------------------ controller (defc555)
def _quintic(t, t0, tf):
    T = tf - t0
    tau = min(max((t - t0) / T, 0.0), 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    if tau <= 0.0 or tau >= 1.0:
        return s, 0.0, 0.0
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / T
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T**2
    return s, ds, dds


def _fill(ref, t, x1d, x1d_dot, x1d_ddot, lam_d):
    s, ds, dds = _quintic(t, ref.t0, ref.tf)
    d = ref.x1_end - ref.x1_start
    np.multiply(d, s, out=x1d)
    x1d += ref.x1_start
    np.multiply(d, ds, out=x1d_dot)
    np.multiply(d, dds, out=x1d_ddot)
    if callable(ref.lambda_d):
        lam_d[:] = np.asarray(ref.lambda_d(t), dtype=float).reshape(ref.m)
    else:
        lam_d[:] = ref.lambda_d


def _law_step(law, Theta, Xi, L, s2, dt):
    y = Xi.T @ (L @ s2)
    d, proj = law.rate(Theta, y)
    Theta += dt * d
    return law.project(Theta) or proj


def _xi_into(net, x_e, Xi, work):
    h = np.dot(net._W, x_e, out=work)
    h += net._b
    np.tanh(h, out=h)
    o = net.offsets
    for k in range(net.n):
        Xi[k, o[k]:o[k + 1]] = h[o[k]:o[k + 1]]
    return Xi


class AdaptiveHinfV0(AdaptiveNNHinfController):
    """The adaptive H-infinity step of defc555 (affine-constraint fast path)."""

    def _check_inputs(self, meas, ref):
        if not self._ready:
            raise ControllerError("step() called before reset()")
        if not is_trusted(meas):
            check_measurement(meas, self.model.nq, self.n, self.model.task_dim, self.m)
        if ref is not self._ref_ok:
            self._check_reference(ref)

    def _sense(self, meas, ref):
        if not (self._affine and self._ready):
            self._sense_reference(meas, ref)
            return
        self._check_inputs(meas, ref)
        p_a = meas.p[self.n_u:]
        x1 = self.x1 = p_a[self._x1i]
        x1dot = self.x1dot = meas.pdot[self.n_u:][self._x1i]
        _fill(ref, meas.t, self._x1d, self._x1d_dot, self._x1d_ddot, self._lam_d)
        s, r = self._s, self.r
        np.subtract(x1, self._x1d, out=s[:r])
        np.subtract(x1dot, self._x1d_dot, out=s[r:])
        s[r:] += self.gains.p * s[:r]
        self.p_on = self.constraint._lift(x1)
        self.L = self._L_const
        self.J_c = self._Jc_const
        np.subtract(meas.lam, self._lam_d, out=self._lam_c)
        self._lam_c *= -self.gains.k_lambda
        self._lam_c += self._lam_d

    def _hinf_bracket(self, h):
        b = self._bracket
        np.dot(self._T, self._s_ro[self.r:], out=b)
        b *= -self.gains.k0
        b += h
        b -= self.J_c.T @ self._lam_c
        return b

    def _network_term(self, meas, reference=False):
        if self.network is None:
            self._h[:] = 0.0
            return self._h
        c = self.constraint
        x1d, x1dd, x1ddd = self._x1d, self._x1d_dot, self._x1d_ddot
        if self._affine:
            pad = c._lift(x1d)
            pdd = self._L_const @ x1dd
            pddd = self._L_const @ x1ddd
        else:
            pad = c.lift(x1d, self.p_on[self._x2i])
            Ld = c.L(x1d, pad)
            pdd = Ld @ x1dd
            pddd = Ld @ x1ddd + c.Ldot(x1d, x1dd, pad) @ x1dd
        x_e, n, q_m = self._x_e, self.n, meas.q[self._nb:]
        x_e[:n] = q_m
        x_e[n:2 * n] = meas.qdot_m
        x_e[2 * n:3 * n] = pad
        x_e[3 * n:4 * n] = pdd
        x_e[4 * n:5 * n] = pddd
        _xi_into(self.network, x_e, self._Xi, self._work)
        np.dot(self._Xi, self._Theta, out=self._h)
        return self._h

    def step(self, meas, ref):
        self._sense(meas, ref)
        b = self._hinf_bracket(self._network_term(meas))
        nu, nb = self.n_u, self._nb
        if self.variant == "paper":
            _, J_inv = _task_jacobian_inverse(self.model, meas.q)
            G = J_inv[nb:, nu:].T
        else:
            tm = _task_mass(self.model, meas.q)
            G = tm.J_bar_aa - tm.M_efau @ _solve(tm.M_efuu, tm.J_bar_ua)
        tau = _solve(G, b)
        if self.law is not None:
            self.projected = _law_step(self.law, self._Theta, self._Xi, self.L,
                                       self._s_ro[self.r:], self.dt)
        if not np.isfinite(tau).all():
            raise ControllerError(f"non-finite torque {tau}")
        self._tau[:] = tau
        return tau


def adopt(setup: Setup) -> Setup:
    """Swap the old hot paths into a freshly built setup (its plant and controller)."""
    plant = setup.plant
    if setup.nominal.n_active > 3:  # the frozen loop predates task coordinates for n > 3
        raise NotImplementedError("no frozen loop for arms with more than 3 joints")
    if type(plant) is DEMPlant:
        plant.__class__ = DEMPlantV0
    elif type(plant) is SMPlant:
        plant.__class__ = SMPlantV0
    else:
        raise NotImplementedError(f"no frozen copy of {type(plant).__name__}")
    plant._adopt_v0()
    if type(setup.controller) is AdaptiveNNHinfController:
        setup.controller.__class__ = AdaptiveHinfV0
    return setup


def _absmax(a):
    return max(map(abs, a.tolist()))


def simulate_baseline(setup: Setup) -> RunResult:
    """``sim.loop.run.simulate`` (fast path) of defc555 on a freshly built setup."""
    adopt(setup)
    sc = setup.scenario
    plant, ctrl, ref, con = setup.plant, setup.controller, setup.reference, setup.constraint
    nominal = setup.nominal
    regressor = ctrl if ctrl.Theta.size else None
    dt = sc.sim.dt_control
    N = int(round(sc.sim.duration / dt)) + 1
    n, m, r = nominal.n_active, con.m, con.r
    log = RunLog(N, {"t": 1, "q": plant.rigid.nq, "v": plant.rigid.nv, "tau": n, "taud": n,
                     "lam": m, "lamd": m, "x1": r, "x1d": r, "phi": m,
                     "p": nominal.task_dim, "pdot": nominal.task_dim, "s_tilde": 2 * r,
                     "theta_norm": 1, "det_j": 1, "q_dem": nominal.nq,
                     **({"Xi": regressor.Xi.size} if regressor is not None else {})})
    x1d, x1d_dot, x1d_ddot, lam_d = (np.zeros(r), np.zeros(r), np.zeros(r), np.zeros(m))
    x1i = list(con.x1_index)
    n_u = nominal.n_u
    tau = np.zeros(n)
    plant.accel(plant.t, plant.q, plant.v, tau)
    plant_J = getattr(plant, "task_jacobian", None)
    D = log.data
    status, error = "ok", None
    t_wall = time.perf_counter()
    max_phi, min_ratio = sc.sim.max_constraint_violation, sc.sim.min_hadamard
    try:
        for k in range(N):
            out = plant.output()
            meas = Measurement.trusted(out.t, out.q_dem, out.qdot_m, out.p, out.pdot, out.lam)
            if k == 0:
                ctrl.reset(meas, ref)
            tau = ctrl.step(meas, ref)
            _fill(ref, out.t, x1d, x1d_dot, x1d_ddot, lam_d)
            D["t"][k, 0] = out.t
            D["q"][k] = plant.q
            D["v"][k] = plant.v
            D["tau"][k] = tau
            D["taud"][k] = plant.disturbance(out.t)
            D["lam"][k] = out.lam
            D["lamd"][k] = lam_d
            D["x1d"][k] = x1d
            D["phi"][k] = out.phi
            D["p"][k] = out.p
            D["pdot"][k] = out.pdot
            D["s_tilde"][k] = ctrl.s_tilde
            Theta = ctrl.Theta
            D["theta_norm"][k, 0] = math.sqrt(Theta @ Theta) if Theta.size else 0.0
            D["q_dem"][k] = out.q_dem
            if regressor is not None:
                D["Xi"][k] = regressor.Xi.ravel()
            J = plant_J() if plant_J is not None else \
                setup.plant_dem.task_jacobian(out.q_dem)
            det, ratio = _hadamard_ratio_fast(J)
            D["det_j"][k, 0] = det
            log.count = k + 1
            if not (np.isfinite(plant.q).all() and np.isfinite(tau).all()):
                raise SimulationDiverged(out.t, "non-finite state or torque", plant.q)
            if _absmax(out.phi) > max_phi:
                raise SimulationDiverged(out.t, f"constraint drift |phi| = "
                                         f"{_absmax(out.phi):.3e} m beyond "
                                         f"{max_phi:g} m", plant.q)
            if ratio < min_ratio:
                raise SimulationDiverged(out.t, f"task Jacobian near singular (Hadamard ratio "
                                         f"{ratio:.2e})", plant.q)
            if k == N - 1:
                break
            plant.step(tau, dt, sc.sim.substeps)
    except PinDemError as exc:
        status, error = "failed", f"{type(exc).__name__}: {exc}"
    D["x1"][: log.count] = D["p"][: log.count, n_u + np.array(x1i)]
    wall = time.perf_counter() - t_wall
    return RunResult(setup, log, status, error, wall)
