r"""One closed-loop control period on the free-floating SM plant (:class:`sim.plants.SMPlant`)
as a CasADi SX function: the twin of :func:`sim.loop.compiled.period.build_graph` with the
real space manipulator (planar or free-flyer root) as the plant.

``period(x, s, w, theta) -> (x_next, y)`` as the DEM plant's, with the state
``x = [q, v, tau_prev, Theta, P, q_b^prev]``: q, v in Pinocchio's SM coordinates (planar root
``[x, y, cos, sin, q_m]``, free-flyer ``[x, y, z, quaternion (x, y, z, w), q_m]``, base
velocity in the base frame) and ``q_b^prev`` the base attitude reported at the previous
sample (the branch the sensors unwrap against, :meth:`SMPlant.output`). ``theta`` holds the
SM's, the plant's DEM's and the nominal DEM's :func:`pin_dem.casadi_terms.model_params`, then
the law's, the surface's and the rest as for the DEM plant (:func:`sm_numbers`). One period is
exactly the Python loop on the SM plant:

1. sensors at (t, q, v), as :meth:`SMPlant.output`: the DEM coordinates of the SM state
   (base attitude from the (cos, sin) pair or the normalised quaternion, ZYX angles, unwrapped
   against ``q_b^prev`` by whole turns), the joint rates, the end-effector pose and velocity
   in the inertial frame from the SM's own kinematics (planar ``[phi_ef, x, y]`` with the
   continuous angle sum; spatial ``[yaw, pitch, roll, x, y, z]``; with base-rooted task
   coordinates, more than three joints, then mapped to p = [q_b; pose; extra] and pdot as
   :meth:`pin_dem.DEMModel.task_from_pose` on the nominal DEM, R_ref an input number:
   :func:`sim.loop.compiled.kinematics.task_from_pose`), and lambda from the
   constrained accelerations under the torque held over the last period; det J and its
   Hadamard ratio on the plant's DEM at those coordinates (the Python loop's check);
2. the controller on the nominal DEM (:func:`sim.loop.compiled.law.step`, unchanged), or
   the contact controller's law (``[controller] kind = "contact"``,
   :func:`sim.loop.compiled.contact.contact_function`, its state ``[xi, mu_hat, c']`` after
   ``q_b^prev`` in ``x``, its weights in Theta's slot, its gains last in ``theta``);
3. the plant: the Runge-Kutta-Munthe-Kaas step of :func:`pin_dem.integrators.rk4_step` on
   the SM's configuration Lie group, ``q(t) = q0 (+) Omega``, ``dOmega/dt = Jr(Omega)^{-1} v``
   with Pinocchio's own ``integrate`` and ``dIntegrate`` on symbols
   (:func:`pin_dem.casadi_terms.structure_lie`), the constrained accelerations of
   :mod:`sim.plants.base` (KKT with Baumgarte, the constraint row in closed form as in
   :mod:`sim.loop.compiled.period`) at every stage, tau held, tau_d at the stage times.

A one-sided contact (``[contact] unilateral``) is the loop's check on lambda, as on the DEM
plant (:mod:`sim.loop.compiled.loop`): the plant itself holds the constraint as an equality.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from pin_dem.casadi_terms import (
    _JOINTS,
    CompiledPathUnavailable,
    model_params,
    rotation_entries,
    structure_lie,
    structure_terms,
)
from pin_dem.sim.loop.compiled import law
from pin_dem.sim.loop.compiled.contact import (
    GAINS,
    contact_gains,
    initial_state,
)
from pin_dem.sim.loop.compiled.kinematics import hadamard, task, task_from_pose, zyx
from pin_dem.sim.loop.compiled.law import CONSTRAINT_NUMERIC
from pin_dem.sim.loop.compiled.numbers import disturbance_numbers, law_constants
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
    kkt_accel,
    nominal_at,
    rref_numbers,
    saturate,
)
from pin_dem.sim.plants import SMPlant
from pin_dem.sim.setup.build import Setup

_TWO_PI = 2.0 * math.pi


def _contact(setup: Setup) -> bool:
    """Whether the controller slot runs the contact controller's law."""
    return setup.scenario.controller.kind == "contact"


def _sm_plant(setup: Setup) -> SMPlant:
    plant = setup.plant
    assert isinstance(plant, SMPlant)
    return plant


def unsupported_sm(setup: Setup) -> str | None:
    """Why the SM plant of ``setup`` is not compiled (None when it is): a joint the term
    generator does not read (e.g. a URDF ``continuous`` joint, two coordinates in q)."""
    model = setup.plant.model
    for i in range(1, model.njoints):
        name = model.joints[i].shortname()
        if name not in _JOINTS:
            return f"the SM plant's joint {model.names[i]} of type {name} (compiled: " \
                   f"revolute joints on a planar or free-flyer root)"
        if i > 1 and name in ("JointModelPlanar", "JointModelFreeFlyer"):
            return f"the SM plant's joint {model.names[i]}: a {name} past the root"
    return None


def _models(setup: Setup) -> list[tuple[Any, int]]:
    """(Pinocchio model, frame) of the SM, the plant's DEM (revolute twin) and the nominal
    DEM: the models whose numbers are inputs, in ``theta`` order."""
    plant, pdem, nominal = setup.plant, setup.plant_dem, setup.nominal
    return [(plant.model, plant.ee), (pdem._vmodel, pdem._vee),
            (nominal._vmodel, nominal._vee)]


def sm_numbers(setup: Setup) -> np.ndarray:
    """``theta`` of the SM period: the three models' :func:`model_params` (:func:`_models`),
    the law's numbers, the plant's surface, the Baumgarte gain alpha [1/s], the disturbance's
    [t_on, decay, omega, phase], the torque limits [N m] and the planar angle offsets [rad]
    (the SM's end-effector angle at zero angles, the nominal DEM's); for the contact
    controller its gains last (:func:`sim.loop.compiled.contact.contact_gains`)."""
    plant, nominal = _sm_plant(setup), setup.nominal
    K, Kp = law_constants(setup)
    lim = setup.scenario.sensor.torque_limit
    return np.concatenate([
        *(model_params(m, f) for m, f in _models(setup)),
        K.values(), (Kp if Kp is not None else K).values(CONSTRAINT_NUMERIC),
        [float(plant.alpha)], disturbance_numbers(setup), np.asarray(lim or (), dtype=float),
        [float(plant._phi0) if plant.sm.planar else 0.0,
         float(nominal._phi0) if nominal.planar else 0.0], rref_numbers(nominal),
        contact_gains(setup) if _contact(setup) else []])


def sm_fixed_numbers(setup: Setup) -> tuple[np.ndarray, np.ndarray]:
    """(mask, numbers): the entries of :func:`sm_numbers` the structure fixes (the models'
    rotations and every exact zero), as :func:`sim.loop.compiled.numbers.fixed_numbers`."""
    nums = sm_numbers(setup)
    fixed = nums == 0.0
    o = 0
    for model, frame in _models(setup):
        fixed[o + rotation_entries(model.njoints - 1)] = True
        o += len(model_params(model, frame))
    return fixed, nums


def sm_extra_state(setup: Setup) -> np.ndarray:
    """The state after P: the base attitude the sensors unwrap the first sample against
    (``SMPlant.reset(attitude=...)``, else the attitude of the plant's state itself); for
    the contact controller then its state after reset, ``[xi, mu_hat, c']``."""
    plant = _sm_plant(setup)
    prev = plant._att_prev
    if prev is None:
        prev = plant.sm.dem_state(plant.q, plant.v)[0][: _n_att(setup)]
    if _contact(setup):
        P = law.LawConstants.from_setup(setup).n_theta
        return np.concatenate([np.array(prev, dtype=float), initial_state(setup)[P:]])
    return np.array(prev, dtype=float)


def _n_extra(setup: Setup) -> int:
    """State entries after P: q_b^prev, then the contact controller's [xi, mu_hat, c']."""
    n_z = setup.constraint.m + 1 + setup.nominal.n_active if _contact(setup) else 0
    return _n_att(setup) + n_z


def _n_att(setup: Setup) -> int:
    return 1 if _sm_plant(setup).sm.planar else 3


def sm_layout(setup: Setup, disturbance_input: bool) -> Layout:
    """The state and log sizes of the SM period (as :func:`build_sm_graph` logs)."""
    plant, nominal, pdem, con = setup.plant, setup.nominal, setup.plant_dem, setup.constraint
    n = nominal.n_active
    nth = law.LawConstants.from_setup(setup).n_theta
    sizes = _sizes(plant.rigid.nq, plant.rigid.nv, n, con, pdem.task_dim, nominal.nq, nth)
    if disturbance_input:
        sizes["w_in"] = sizes["w_coupled"] = con.r
    return Layout(plant.rigid.nq, plant.rigid.nv, n, con.m, nth, sizes,
                  n_extra=_n_extra(setup), nq_sensor=nominal.nq)


def _sensors(sm: Any, q: Any, prev: Any) -> Any:
    """The DEM coordinates of the SM configuration ``q`` (:meth:`SMModel.dem_state`), the
    base attitude unwrapped against ``prev`` by whole turns (:meth:`SMPlant.output`; numpy's
    round differs from floor(x + 1/2) only at exact half turns)."""
    if sm.planar:
        att = ca.atan2(q[3], q[2])
    else:  # Eigen's normalized().toRotationMatrix(), then ZYX angles
        qx, qy, qz, qw = (q[3 + i] for i in range(4))
        nrm = ca.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        x, y, z, w = qx / nrm, qy / nrm, qz / nrm, qw / nrm
        tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
        twx, twy, twz = tx * w, ty * w, tz * w
        txx, txy, txz = tx * x, ty * x, tz * x
        tyy, tyz, tzz = ty * y, tz * y, tz * z
        R = ca.vertcat(ca.horzcat(1.0 - (tyy + tzz), txy - twz, txz + twy),
                       ca.horzcat(txy + twz, 1.0 - (txx + tzz), tyz - twx),
                       ca.horzcat(txz - twy, tyz + twx, 1.0 - (txx + tyy)))
        att = zyx(R)
    att = att - _TWO_PI * ca.floor((att - prev) / _TWO_PI + 0.5)
    angles = []
    for i, k in sm._joint_q:
        if k != 1:  # refused by unsupported_sm
            raise CompiledPathUnavailable("not compiled: an SM joint with two coordinates")
        angles.append(q[i])
    return ca.vertcat(att, *angles)


def _rate_matrix_inverse(a: Any) -> Any:
    """E(angles)^{-1} in closed form (:func:`pin_dem.euler.rate_matrix_inverse`)."""
    cy, sy, cp, sp = ca.cos(a[0]), ca.sin(a[0]), ca.cos(a[1]), ca.sin(a[1])
    return ca.vertcat(ca.horzcat(sp * cy / cp, sp * sy / cp, 1.0), ca.horzcat(-sy, cy, 0.0),
                      ca.horzcat(cy / cp, sy / cp, 0.0))


def _omega_dot(Jr: Any, vel: Any, nr: int) -> Any:
    """Jr^{-1} vel for the right Jacobian of the increment, block diagonal: the root's
    ``nr x nr`` block solved, the revolute joints' identity rows passed (checked on the
    generated expression; the whole matrix solved otherwise)."""
    Jr = ca.sparsify(Jr)
    rest = Jr[nr:, nr:]
    if (Jr[nr:, :nr].nnz() == 0 and Jr[:nr, nr:].nnz() == 0 and rest.is_constant()
            and np.array_equal(np.array(ca.DM(rest)), np.eye(rest.shape[0]))):
        return ca.vertcat(ca.solve(Jr[:nr, :nr], vel[:nr]), vel[nr:])
    return ca.solve(Jr, vel)


def build_sm_graph(setup: Setup, verbose: bool = True,
                   disturbance_input: bool = False) -> tuple[Any, Layout]:
    """The SM period function (module doc) and its layout, every number of the setup a part
    of ``theta`` (:func:`sm_numbers` order); ``disturbance_input`` as for the DEM plant
    (:func:`sim.loop.compiled.period.build_graph`)."""
    sc = setup.scenario
    plant, nominal, pdem = _sm_plant(setup), setup.nominal, setup.plant_dem
    sm = plant.sm
    con: Any = setup.constraint
    f_sm_p = structure_terms(plant.model, plant.ee, verbose=verbose)
    lie = structure_lie(plant.model, plant.ee, verbose=verbose)
    f_pdem_p = structure_terms(pdem._vmodel, pdem._vee, verbose=verbose)
    f_nom_p = structure_terms(nominal._vmodel, nominal._vee, verbose=verbose)
    th_sm = ca.SX.sym("theta_sm", f_sm_p.size1_in(2))
    th_pdem = ca.SX.sym("theta_plant_dem", f_pdem_p.size1_in(2))
    th_nom = ca.SX.sym("theta_nominal", f_nom_p.size1_in(2))
    S = PeriodSymbols.of(setup)
    K, Kp, alpha, th_dist, th_lim, th_phi0 = S.K, S.Kp, S.alpha, S.th_dist, S.th_lim, S.th_phi0
    nq, nv, n, m = plant.rigid.nq, plant.rigid.nv, nominal.n_active, con.m
    # the plant's surface: on the end-effector position (a base-rooted p_a wraps it in the
    # controller's PositionConstraint; the plant holds the surface itself)
    pcon = getattr(setup, "plant_constraint", None) or con
    nb, nc, nqd = nv - n, pcon.n, nominal.nq
    n_att = _n_att(setup)
    nth = K.n_theta
    dt, substeps = sc.sim.dt_control, sc.sim.substeps
    contact = _contact(setup)
    th_gain = ca.SX.sym("contact", len(GAINS) if contact else 0)
    theta = ca.vertcat(th_sm, th_pdem, th_nom, *S.theta(), th_gain)
    n_extra = _n_extra(setup)

    x = ca.SX.sym("x", nq + nv + n + nth + n + n_extra)
    s_k = ca.SX.sym("s")
    w = ca.SX.sym("w", nqd + n + m)  # sensor noise on q_dem, qdot_m, lambda
    d_in = ca.SX.sym("d", n) if disturbance_input else ca.SX.zeros(n)
    h = dt / substeps
    t = s_k * h
    o = nq + nv
    q, v = x[:nq], x[nq:o]
    tau_prev, Theta = x[o:o + n], x[o + n:o + n + nth]
    P = x[o + n + nth:o + 2 * n + nth]
    att_prev = x[o + 2 * n + nth:o + 2 * n + nth + n_att]
    z_rest = x[o + 2 * n + nth + n_att:]  # the contact controller's [xi, mu_hat, c']

    def accel(tt: Any, qq: Any, vv: Any, tau: Any) -> tuple[Any, Any, Any]:
        """Constrained qddot and lambda of the SM (sim.plants.base: KKT, Baumgarte)."""
        tau_full = ca.vertcat(ca.SX.zeros(nb), tau + _disturbance(setup, tt, P, th_dist)
                              + d_in)
        return kkt_accel(f_sm_p(q=qq, v=vv, theta=th_sm), vv, Kp, nc, alpha, m, tau_full)

    # 1. sensors (SMPlant.output), lambda under the torque held over the last period
    _, lam, (pos, rot, J6, phi) = accel(t, q, v, tau_prev)
    q_dem = _sensors(sm, q, att_prev)
    qdot_m = v[nb:]
    w_v = ca.mtimes(J6, v)
    if sm.planar:
        phi_ef = ca.dot(ca.DM(plant._phi_signs), q_dem) + th_phi0[0]
        p = ca.vertcat(phi_ef, pos[0], pos[1])
        pdot = ca.vertcat(w_v[5], w_v[0], w_v[1])
    else:
        ang = zyx(rot)
        p = ca.vertcat(ang, pos)
        pdot = ca.vertcat(ca.mtimes(_rate_matrix_inverse(ang), w_v[3:]), w_v[:3])
    if nominal.base_rooted:  # p = [q_b; pose; extra] from the pose (sim.loop.run), noise-free
        Tq = f_nom_p(q=q_dem, v=ca.SX.zeros(nominal._vmodel.nv), theta=th_nom)
        p, pdot = task_from_pose(nominal, q_dem, p, pdot, qdot_m, Tq["J"], S.R_ref)
    # det J on the plant's DEM at the reported coordinates (the Python loop's check)
    Tpd = f_pdem_p(q=q_dem, v=ca.SX.zeros(pdem._vmodel.nv), theta=th_pdem)
    det_j, ratio = hadamard(task(pdem, q_dem, Tpd["pos"], Tpd["rot"], Tpd["J"],
                                 R_ref=S.R_ref)[1])
    # 2. controller on the nominal DEM (as sim.loop.compiled.period)
    qm, qdm, lamm = q_dem + w[:nqd], qdot_m + w[nqd:nqd + n], lam + w[nqd + n:]
    T0, p_nom, J_nom, rates = nominal_at(f_nom_p, nominal, qm, th_nom, th_phi0[1], S.R_ref)
    tau, Theta_next, z_next, ctl = controller_step(
        setup, S, contact, t, qm, qdm, p, pdot, lamm, Theta, z_rest, J_nom, T0["M"], rates,
        th_nom, th_gain, verbose)
    if S.n_lim:
        tau = saturate(tau, th_lim)
    # 3. plant: RKMK on the Lie group (pin_dem.integrators.rk4_step), tau held
    nr = 3 if sm.planar else 6  # the root's tangent block

    def integrate(qq: Any, om: Any) -> Any:
        return lie(q=qq, omega=om)["q_next"]

    def omega_dot(qq: Any, om: Any, vel: Any) -> Any:
        return _omega_dot(lie(q=qq, omega=om)["Jr"], vel, nr)

    qk, vk = q, v
    for j in range(substeps):
        tk = t if j == 0 else (s_k + j) * h
        hh = 0.5 * h
        a1 = accel(tk, qk, vk, tau)[0]
        om2, v2 = hh * vk, vk + hh * a1
        a2 = accel(tk + hh, integrate(qk, om2), v2, tau)[0]
        k2 = omega_dot(qk, om2, v2)
        om3, v3 = hh * k2, vk + hh * a2
        a3 = accel(tk + hh, integrate(qk, om3), v3, tau)[0]
        k3 = omega_dot(qk, om3, v3)
        om4, v4 = h * k3, vk + h * a3
        a4 = accel(tk + h, integrate(qk, om4), v4, tau)[0]
        k4 = omega_dot(qk, om4, v4)
        omega = (h / 6.0) * (vk + 2.0 * k2 + 2.0 * k3 + k4)
        vk = vk + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        qk = integrate(qk, omega)
    taud = _disturbance(setup, t, P, th_dist) + d_in
    x_next = ca.vertcat(qk, vk, tau, Theta_next, P, q_dem[:n_att], z_next)

    sizes = _sizes(nq, nv, n, con, pdem.task_dim, nqd, nth)
    rows = log_rows(t, q, v, tau, taud, lam, phi, p, pdot, Theta_next, det_j, q_dem, ratio,
                    ctl)
    F = period_function(K, con, sizes, rows, x_next, [x, s_k, w, theta], d_in,
                        sm_fixed_numbers(setup), (T0, p_nom, J_nom, taud), disturbance_input)
    return F, Layout(nq, nv, n, m, nth, sizes, n_extra=n_extra, nq_sensor=nqd)
