r"""One closed-loop control period on the DEM plant with the CoM translation.

``[plant] com_translation = true`` (:class:`sim.plants.DEMPlant` with ``com_mass``) as a
CasADi SX function: the pinned DEM plant's period (:mod:`sim.loop.compiled.period`) with the
plant's state ``q = [q_DEM, c]``, ``v = [qdot_DEM, cdot]`` (c [m], inertial frame) and the KKT
system of :mod:`sim.plants.dem_plant`

.. math::
    \ddot q = \ddot q_0 + M^{-1} A_q^T \lambda, \quad m \ddot c = J_c^T \lambda, \quad
    \lambda = -(A_q M^{-1} A_q^T + J_c J_c^T / m)^{-1} (\gamma + A_q \ddot q_0)

(``A_q = J_c J_a``; gamma, phi on the inertial end-effector ``c + p_DEM``, its rate
``cdot + J_a qdot``; Baumgarte as on the pinned plant). The sensors report the DEM's
coordinates and the inertial end-effector pose (``c`` added to the position rows), det J of
the DEM's own task Jacobian; classical RK4 on the whole ``[q; v]``; the controller unchanged,
or the contact controller's law (:func:`sim.loop.compiled.contact.controller_slot`, its state
``[xi, mu_hat, c']`` after P in ``x``). ``theta`` is the pinned plant's
(:func:`sim.loop.compiled.numbers.period_numbers`) followed by the SM's total mass m [kg]
(and the contact controller's gains).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from pin_dem.casadi_terms import structure_terms
from pin_dem.sim.loop.compiled import law
from pin_dem.sim.loop.compiled.contact import GAINS, initial_state
from pin_dem.sim.loop.compiled.kinematics import chol_solve, hadamard, task
from pin_dem.sim.loop.compiled.numbers import fixed_numbers
from pin_dem.sim.loop.compiled.period import (
    Layout,
    _disturbance,
    _sizes,
    log_rows,
    period_function,
)
from pin_dem.sim.loop.compiled.stepping import (
    PeriodSymbols,
    controller_step,
    nominal_at,
    rk4_held,
    saturate,
)
from pin_dem.sim.setup.build import Setup


def _n_extra(setup: Setup) -> int:
    """State entries after P: the contact controller's [xi, mu_hat, c'] (none otherwise)."""
    if setup.scenario.controller.kind != "contact":
        return 0
    return setup.constraint.m + 1 + setup.nominal.n_active


def com_extra_state(setup: Setup) -> Any:
    """The state after P: the contact controller's [xi, mu_hat, c'] after reset."""
    import numpy as np

    if not _n_extra(setup):
        return np.zeros(0)
    return initial_state(setup)[law.LawConstants.from_setup(setup).n_theta:]


def com_layout(setup: Setup, disturbance_input: bool) -> Layout:
    """The state and log sizes of the period with the CoM translation."""
    plant, nominal, pdem, con = setup.plant, setup.nominal, setup.plant_dem, setup.constraint
    n = nominal.n_active
    nth = law.LawConstants.from_setup(setup).n_theta
    sizes = _sizes(plant.nq, plant.nv, n, con, pdem.task_dim, nominal.nq, nth)
    if disturbance_input:
        sizes["w_in"] = sizes["w_coupled"] = con.r
    return Layout(plant.nq, plant.nv, n, con.m, nth, sizes, n_extra=_n_extra(setup),
                  nq_sensor=plant.rigid.nq)


def build_com_graph(setup: Setup, verbose: bool = True,
                    disturbance_input: bool = False) -> tuple[Any, Layout]:
    """The period function with the CoM translation (module doc) and its layout."""
    sc = setup.scenario
    plant, nominal, pdem = setup.plant, setup.nominal, setup.plant_dem
    con: Any = setup.constraint
    f_plant_p = structure_terms(plant.model, plant.ee, verbose=verbose)
    f_nom_p = structure_terms(nominal._vmodel, nominal._vee, verbose=verbose)
    th_plant = ca.SX.sym("theta_plant", f_plant_p.size1_in(2))
    th_nom = ca.SX.sym("theta_nominal", f_nom_p.size1_in(2))
    S = PeriodSymbols.of(setup)
    K, Kp, alpha, th_dist, th_lim, th_phi0 = S.K, S.Kp, S.alpha, S.th_dist, S.th_lim, S.th_phi0
    nqr, nvr, n, m = plant.rigid.nq, plant.rigid.nv, nominal.n_active, con.m
    nc = con.n
    nq, nv = nqr + nc, nvr + nc
    nb = nvr - n
    nth = K.n_theta
    dt, substeps = sc.sim.dt_control, sc.sim.substeps
    mass = ca.SX.sym("com_mass")
    n_extra = _n_extra(setup)
    th_gain = ca.SX.sym("contact", len(GAINS) if n_extra else 0)
    theta = ca.vertcat(th_plant, th_nom, *S.theta(), mass, th_gain)

    x = ca.SX.sym("x", nq + nv + n + nth + n + n_extra)
    s_k = ca.SX.sym("s")
    w = ca.SX.sym("w", nqr + n + m)  # sensor noise on q_DEM, qdot_m, lambda
    d_in = ca.SX.sym("d", n) if disturbance_input else ca.SX.zeros(n)
    h = dt / substeps
    t = s_k * h
    q, v = x[:nq], x[nq:nq + nv]
    tau_prev, Theta = x[nq + nv:nq + nv + n], x[nq + nv + n:nq + nv + n + nth]
    P = x[nq + nv + n + nth:nq + nv + 2 * n + nth]
    z_rest = x[nq + nv + 2 * n + nth:]  # the contact controller's [xi, mu_hat, c']

    def accel(tt: Any, qq: Any, vv: Any, tau: Any) -> tuple[Any, Any, Any]:
        """[qddot_DEM, c''] and lambda (module doc; DEMPlant._prepare / _solve)."""
        qr, vr, c, cdot = qq[:nqr], vv[:nvr], qq[nqr:], vv[nvr:]
        T_ = f_plant_p(q=qr, v=vr, theta=th_plant)
        M, nle, pos, rot, J6, acc = (T_[k] for k in ("M", "nle", "pos", "rot", "J", "acc"))
        J_a, drift = J6[:nc, :], acc[:nc]
        p_a = pos[:nc] + c
        pdot_a = ca.mtimes(J_a, vr) + cdot
        Jc = law.constraint_jacobian(Kp, p_a)
        A = ca.mtimes(Jc, J_a)
        phi = law.constraint_phi(Kp, p_a)
        gamma = ca.mtimes(Jc, drift) + law.constraint_curvature(Kp, pdot_a)
        gamma = gamma + (2.0 * alpha) * ca.mtimes(Jc, pdot_a) + alpha**2 * phi
        tau_full = ca.vertcat(ca.SX.zeros(nb), tau + _disturbance(setup, tt, P, th_dist)
                              + d_in)
        Y = chol_solve(M, ca.horzcat(tau_full - nle, A.T))
        qdd0, Z = Y[:, 0], Y[:, 1:]
        S = ca.mtimes(A, Z) + ca.mtimes(Jc, Jc.T) / mass
        rhs = -(gamma + ca.mtimes(A, qdd0))
        lam = rhs / S if m == 1 else ca.solve(S, rhs)
        cdd = ca.mtimes(Jc.T, lam) / mass
        return ca.vertcat(qdd0 + ca.mtimes(Z, lam), cdd), lam, (pos, rot, J6, phi)

    # 1. sensors (DEMPlant.output with the CoM): the inertial end-effector c + p_DEM
    _, lam, (pos, rot, J6, phi) = accel(t, q, v, tau_prev)
    q_dem = q[:nqr]
    p_r, J = task(pdem, q_dem, pos, rot, J6, th_phi0[0])
    pdot_r = ca.mtimes(J, v[:nvr])
    td = pdem.task_dim
    p = ca.vertcat(p_r[:td - nc], p_r[td - nc:] + q[nqr:])
    pdot = ca.vertcat(pdot_r[:td - nc], pdot_r[td - nc:] + v[nvr:])
    det_j, ratio = hadamard(J)
    # 2. controller on the nominal model (as sim.loop.compiled.period)
    qm, qdm, lamm = q_dem + w[:nqr], v[nb:nvr] + w[nqr:nqr + n], lam + w[nqr + n:]
    T0, p_nom, J_nom, rates = nominal_at(f_nom_p, nominal, qm, th_nom, th_phi0[1])
    tau, Theta_next, z_next, ctl = controller_step(
        setup, S, bool(n_extra), t, qm, qdm, p, pdot, lamm, Theta, z_rest, J_nom, T0["M"],
        rates, th_nom, th_gain, verbose)
    if S.n_lim:
        tau = saturate(tau, th_lim)
    # 3. plant: classical RK4 on [q; v] with tau held (DEMPlant._rk4)
    qk, vk = rk4_held(accel, q, v, tau, t, s_k, h, substeps)
    x_next = ca.vertcat(qk, vk, tau, Theta_next, P, z_next)
    taud = _disturbance(setup, t, P, th_dist) + d_in

    sizes = _sizes(nq, nv, n, con, td, nominal.nq, nth)
    rows = log_rows(t, q, v, tau, taud, lam, phi, p, pdot, Theta_next, det_j, q_dem, ratio,
                    ctl)
    F = period_function(K, con, sizes, rows, x_next, [x, s_k, w, theta], d_in,
                        fixed_numbers(setup), (T0, p_nom, J_nom, taud), disturbance_input)
    return F, Layout(nq, nv, n, m, nth, sizes, n_extra=n_extra, nq_sensor=nqr)
