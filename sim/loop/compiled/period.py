r"""One closed-loop control period of a built :class:`~sim.setup.build.Setup` as a CasADi SX
function, on the dynamics terms Pinocchio generates for the plant's and the nominal DEM
(:mod:`pin_dem.casadi_terms`).

``period(x, s, w, theta) -> (x_next, y)`` with the state ``x = [q, v, tau_prev, Theta,
P]``, the number of plant substeps ``s`` taken so far (the sample time is ``t = s h``, as the
plant counts it), the sample's sensor noise ``w = [on q, on qdot_m, on lambda]``
(``[sensor]`` noise, drawn by :func:`sim.setup.sensors.noise_sequence`; zeros without), the
per-trial parameters ``P = [tau_d amplitude (n)]`` (carried unchanged), the setup's numbers
``theta`` (:func:`sim.loop.compiled.numbers.period_numbers`: the plant's and the nominal model's
masses, inertias, centres of mass and link placements, the controller's gains, network and
reference, the surfaces, the disturbance's onset, decay, frequency and phase, the Baumgarte
gain, the torque limits) and the log row ``y`` (the same quantities :func:`sim.loop.run.simulate`
logs). Only the structure (:func:`sim.loop.compiled.cache.period_key`: the robots' joint trees,
the controller's kind, the constraint's kind, the time step...) shapes the graph, so one
function, built once per process and saved on disk, serves every trial and every gain of
that structure. One period is exactly the Python loop's:

1. sensors at (t, q, v): task vector p, pdot = J v (plant's terms), phi, and lambda from the
   constrained accelerations under the torque held over the previous period (tau_prev, zero
   at t = 0), as the plant's :meth:`~sim.plants.base.ConstrainedPlant.step` leaves it;
2. the controller on the nominal model (:mod:`sim.loop.compiled.law`, the CasADi twin of
   :class:`control.AdaptiveNNHinfController`): tau and Theta advanced by dt;
3. the plant: classical RK4 on [q; v] with tau held (zero-order hold) and tau_d(t)
   evaluated at every stage, the constraint row solved in closed form (Schur complement)

.. math::
    \ddot q = \ddot q_0 + M^{-1} A^T \lambda, \quad \ddot q_0 = M^{-1}(B_\tau(\tau + \tau_d)
      - C\dot q), \quad \lambda = -(A M^{-1} A^T)^{-1} (\gamma + A \ddot q_0)

with ``A = J_c J_a`` and ``gamma = J_c a_drift + 2 alpha phidot + alpha^2 phi`` (Baumgarte,
the plant's KKT system of :mod:`sim.plants.base`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from pin_dem.casadi_terms import CompiledPathUnavailable, model_terms, structure_terms
from pin_dem.sim.loop.compiled import law
from pin_dem.sim.loop.compiled.kinematics import hadamard, task
from pin_dem.sim.loop.compiled.law import LawConstants
from pin_dem.sim.loop.compiled.numbers import disturbance_numbers, fixed_numbers
from pin_dem.sim.loop.compiled.stepping import (
    PeriodSymbols,
    controller_step,
    kkt_accel,
    nominal_at,
    rk4_held,
    saturate,
)
from pin_dem.sim.setup.build import Setup


def unsupported(setup: Setup) -> str | None:
    """Why the compiled period cannot run ``setup`` (None when it can)."""
    sc = setup.scenario
    if setup.nominal.base_rooted:
        why = base_rooted_unsupported(setup)
        if why is not None:
            return why
    if sc.plant_kind == "sm":
        from pin_dem.sim.loop.compiled.sm_period import unsupported_sm

        why = unsupported_sm(setup)
        if why is not None:
            return why
    elif sc.plant_kind != "dem":
        return f"plant '{sc.plant_kind}' (compiled: the DEM and the free-floating SM plants)"
    why = law.constraint_unsupported(setup.constraint)
    if why is not None:
        return why
    if sc.controller.kind == "contact":
        if sc.plant_kind != "sm" and not sc.plant.com_translation:
            return f"controller 'contact' on plant '{sc.plant_kind}' (compiled: on the " \
                   "free-floating SM plant and the DEM plant with the CoM translation)"
    elif sc.controller.kind not in ("adaptive_hinf", "hinf_no_nn", "pd_force", "model_based"):
        return f"controller '{sc.controller.kind}' (not compiled)"
    if sc.disturbance.kind not in ("none", "paper"):
        return f"disturbance '{sc.disturbance.kind}'"
    if sc.sensor.delay_periods:
        return "a measurement delay ([sensor] delay_periods) runs in the Python loop"
    for role, obj in (("controller", setup.controller), ("plant", setup.plant)):
        why = _changed_in_python(role, obj)
        if why is not None:
            return why
    ctrl = setup.controller
    lw = getattr(ctrl, "law", None)
    if lw is not None and not lw._scalar:
        return "a matrix adaptation weight Z"
    return None


def base_rooted_unsupported(setup: Setup) -> str | None:
    """Why the base-rooted task coordinates of ``setup`` (more than three joints,
    :mod:`pin_dem.task_coords`) are not compiled in a period (None when they are): compiled
    on the free-floating SM plant, whose sensors report the pose that
    :meth:`pin_dem.DEMModel.task_from_pose` maps to p (:mod:`.sm_period`), with R_ref the
    nominal's and the plant DEM's one; the MuJoCo plant's are compiled in the controller
    function (:mod:`.controller_fn`). The DEM plant reports the pose too, but its period
    computes p from its own state (not compiled there)."""
    import numpy as np

    sc = setup.scenario
    if sc.plant_kind != "sm":
        return f"task coordinates with the base attitude (more than three joints) on plant " \
               f"'{sc.plant_kind}' (compiled: on the SM plant, and with the contact " \
               "controller on MuJoCo)"
    if not np.array_equal(setup.nominal.orientation_ref, setup.plant_dem.orientation_ref):
        return "the plant's DEM and the nominal one with different orientation references"
    return None


def _changed_in_python(role: str, obj: Any) -> str | None:
    """Why the compiled period would not be ``obj``'s behaviour: a class of the user's own
    (a subclass may change any step), or a method replaced on the instance (the compiled
    period re-expresses the package's classes, it never calls them)."""
    cls = type(obj)
    if not cls.__module__.startswith("pin_dem."):
        return f"a {role} of class {cls.__name__} from {cls.__module__} (compiled: the " \
               "package's own classes only)"
    patched = sorted(k for k, v in vars(obj).items()
                     if callable(v) and callable(getattr(cls, k, None)))
    if patched:
        return f"the {role}'s {patched[0]} replaced on the instance"
    return None


@dataclass(frozen=True)
class Layout:
    """Sizes of the state and of the log row. ``n_extra``: state entries after P (the SM
    plant's previous base attitude, :mod:`sim.loop.compiled.sm_period`); ``nq_sensor``: the
    coordinates the sensor noise acts on (the DEM's, nq when 0)."""

    nq: int
    nv: int
    n: int
    m: int
    n_theta: int
    sizes: dict[str, int]
    n_extra: int = 0
    nq_sensor: int = 0

    @property
    def nx(self) -> int:
        return self.nq + self.nv + 2 * self.n + self.n_theta + self.n_extra

    @property
    def nq_noise(self) -> int:
        """Width of the noise on q in the sample's noise input w."""
        return self.nq_sensor or self.nq

    @property
    def ny(self) -> int:
        return sum(self.sizes.values())

    def slices(self) -> dict[str, slice]:
        out, o = {}, 0
        for name, s in self.sizes.items():
            out[name] = slice(o, o + s)
            o += s
        return out


def _disturbance(setup: Setup, t: Any, amp: Any, num: Any = None) -> Any:
    """tau_d(t) of :func:`sim.setup.disturbance.make_disturbance` (amplitude a trial parameter;
    ``num`` = [t_on [s], decay [1/s], omega [rad/s], phase [rad]], the scenario's when
    None)."""
    cfg = setup.scenario.disturbance
    n = setup.nominal.n_active
    if cfg.kind == "none":
        return ca.SX.zeros(n)
    t_on, decay, omega, phase = disturbance_numbers(setup) if num is None else \
        (num[0], num[1], num[2], num[3])
    shift = t_on if cfg.time_origin == "onset" else 0.0
    s = t - shift
    val = amp * (ca.exp(-decay * s) * ca.sin(omega * s + phase))
    return ca.if_else(t < t_on, ca.SX.zeros(n), val)


def _entering(K: LawConstants, T0: Any, p_nom: Any, J_nom: Any, taud: Any) -> tuple[Any, Any]:
    """(L^T G tau_d, L^T J_bar_aa tau_d): the disturbance entering the reduced error
    dynamics (10), ``G = J_bar_aa - M_efau M_efuu^{-1} J_bar_ua`` (passive rows eliminated),
    and the paper's literal map (eq. 7-8), on the nominal model's terms ``T0`` at q."""
    nu_ = K.n_u
    J_inv_T = ca.inv(J_nom).T
    J_bar_aa = J_inv_T[nu_:, K.nb:]
    L_T = law.constraint_L(K, p_nom[nu_:]).T
    M_ef = ca.mtimes([J_inv_T, T0["M"], J_inv_T.T])
    M_ef = 0.5 * (M_ef + M_ef.T)
    G = J_bar_aa - ca.mtimes(M_ef[nu_:, :nu_], ca.solve(M_ef[:nu_, :nu_], J_inv_T[:nu_, K.nb:]))
    return ca.mtimes(L_T, ca.mtimes(G, taud)), ca.mtimes(L_T, ca.mtimes(J_bar_aa, taud))


def entering_function(setup: Setup) -> Any:
    """``entering(q, tau_d) -> (w, w_literal, ratio)`` on the nominal model (see
    :func:`_entering`; ``ratio`` the Hadamard ratio of its task Jacobian), to be mapped over
    a run's samples."""
    nominal = setup.nominal
    K = LawConstants.from_setup(setup)
    f_nom = model_terms(nominal._vmodel, nominal._vee, verbose=False)
    q = ca.SX.sym("q", nominal.nq)
    taud = ca.SX.sym("taud", nominal.n_active)
    T0 = f_nom(q=q, v=ca.SX.zeros(nominal._vmodel.nv))
    p_nom, J_nom = task(nominal, q, T0["pos"], T0["rot"], T0["J"])
    w_c, w_l = _entering(K, T0, p_nom, J_nom, taud)
    return ca.Function("entering", [q, taud], [w_c, w_l, hadamard(J_nom)[1]])


def layout_of(setup: Setup, disturbance_input: bool) -> Layout:
    """The state and log sizes of ``setup``'s period (as :func:`build_graph` logs)."""
    if setup.scenario.plant_kind == "sm":
        from pin_dem.sim.loop.compiled.sm_period import sm_layout

        return sm_layout(setup, disturbance_input)
    if setup.scenario.plant.com_translation:
        from pin_dem.sim.loop.compiled.com_period import com_layout

        return com_layout(setup, disturbance_input)
    plant, nominal, pdem, con = setup.plant, setup.nominal, setup.plant_dem, setup.constraint
    n = nominal.n_active
    nth = LawConstants.from_setup(setup).n_theta
    sizes = _sizes(plant.rigid.nq, plant.rigid.nv, n, con, pdem.task_dim, nominal.nq, nth)
    if disturbance_input:
        sizes["w_in"] = sizes["w_coupled"] = con.r
    return Layout(plant.rigid.nq, plant.rigid.nv, n, con.m, nth, sizes)


def _sizes(nq: int, nv: int, n: int, con: Any, task_dim: int, nq_dem: int,
           nth: int) -> dict[str, int]:
    m = con.m
    return {"t": 1, "q": nq, "v": nv, "tau": n, "taud": n, "lam": m, "lamd": m,
            "x1": con.r, "x1d": con.r, "phi": m, "p": task_dim, "pdot": task_dim,
            "s_tilde": 2 * con.r, "theta_norm": 1, "det_j": 1, "q_dem": nq_dem,
            "Xi": n * nth if nth else 0, "ratio": 1, "ratio_nominal": 1, "det_nominal": 1}


def build_graph(setup: Setup, verbose: bool = True,
                      disturbance_input: bool = False) -> tuple[Any, Layout]:
    """The period function (module doc) and its layout, every number of the setup a part of
    the input ``theta`` (:func:`sim.loop.compiled.numbers.period_numbers` order). Raises
    CompiledPathUnavailable.

    ``disturbance_input``: the function takes a fourth input ``d`` (n) [N m], a joint
    disturbance held over the period and added to the scenario's tau_d at every RK4 stage,
    and logs one more row, ``w_in`` (r): the disturbance entering the reduced error dynamics
    (10) at the sample, ``L^T J_bar_aa tau_d`` on the nominal model (eq. 7-8), as
    :func:`sim.studies.attenuation.entering_disturbance` computes it from a log. The
    worst-case search (:mod:`sim.studies.worst_case`) differentiates a run through it."""
    why = unsupported(setup)
    if why is not None:
        raise CompiledPathUnavailable(f"not compiled: {why}")
    sc = setup.scenario
    if sc.plant_kind == "sm":  # the free-floating SM plant: its own module
        from pin_dem.sim.loop.compiled.sm_period import build_sm_graph

        return build_sm_graph(setup, verbose, disturbance_input)
    if sc.plant.com_translation:  # the DEM plant with the CoM translation: its own module
        from pin_dem.sim.loop.compiled.com_period import build_com_graph

        return build_com_graph(setup, verbose, disturbance_input)
    plant, nominal = setup.plant, setup.nominal
    con: Any = setup.constraint
    pdem = setup.plant_dem
    f_plant_p = structure_terms(plant.model, plant.ee, verbose=verbose)
    # the nominal DEM's velocity-dependent terms on its exact revolute twin (pin_dem.dem)
    f_nom_p = structure_terms(nominal._vmodel, nominal._vee, verbose=verbose)
    th_plant = ca.SX.sym("theta_plant", f_plant_p.size1_in(2))
    th_nom = ca.SX.sym("theta_nominal", f_nom_p.size1_in(2))

    def f_plant(q: Any, v: Any) -> Any:
        return f_plant_p(q=q, v=v, theta=th_plant)

    S = PeriodSymbols.of(setup)
    K, Kp, alpha, th_dist, th_lim, th_phi0 = S.K, S.Kp, S.alpha, S.th_dist, S.th_lim, S.th_phi0
    nq, nv, n, m = plant.rigid.nq, plant.rigid.nv, nominal.n_active, con.m
    nb, nc = nv - n, con.n
    nth = K.n_theta
    dt, substeps = sc.sim.dt_control, sc.sim.substeps
    theta = ca.vertcat(th_plant, th_nom, *S.theta())

    x = ca.SX.sym("x", nq + nv + n + nth + n)
    s_k = ca.SX.sym("s")  # substeps taken so far: t = s h exactly as the plant counts time
    w = ca.SX.sym("w", nq + n + m)  # sensor noise of this sample on q, qdot_m, lambda
    d_in = ca.SX.sym("d", n) if disturbance_input else ca.SX.zeros(n)  # [N m], held
    h = dt / substeps
    t = s_k * h
    q, v = x[:nq], x[nq:nq + nv]
    tau_prev, Theta = x[nq + nv:nq + nv + n], x[nq + nv + n:nq + nv + n + nth]
    P = x[nq + nv + n + nth:]

    def accel(tt: Any, qq: Any, vv: Any, tau: Any) -> tuple[Any, Any, Any]:
        """Constrained qddot, lambda and the terms (module doc)."""
        tau_full = ca.vertcat(ca.SX.zeros(nb), tau + _disturbance(setup, tt, P, th_dist)
                              + d_in)
        return kkt_accel(f_plant(q=qq, v=vv), vv, Kp, nc, alpha, m, tau_full)

    # 1. sensors (lambda from the torque held over the last period)
    _, lam, (pos, rot, J6, phi) = accel(t, q, v, tau_prev)
    p, J = task(pdem, q, pos, rot, J6, th_phi0[0])
    pdot = ca.mtimes(J, v)
    det_j, ratio = hadamard(J)
    # 2. controller on the nominal model, from what it measures: q, qdot_m and lambda plus
    # this sample's sensor noise w (sim.setup.sensors: drawn outside, the same stream as the
    # Python loop's; zeros without [sensor] noise), p and pdot as the plant gives them
    qm, qdm, lamm = q + w[:nq], v[nb:] + w[nq:nq + n], lam + w[nq + n:]
    T0, p_nom, J_nom, rates = nominal_at(f_nom_p, nominal, qm, th_nom, th_phi0[1])
    tau, Theta_next, _, ctl = controller_step(setup, S, False, t, qm, qdm, p, pdot, lamm,
                                              Theta, None, J_nom, T0["M"], rates, th_nom,
                                              None, verbose)
    if S.n_lim:
        tau = saturate(tau, th_lim)
    # 3. plant: RK4 with tau held
    qk, vk = rk4_held(accel, q, v, tau, t, s_k, h, substeps)
    x_next = ca.vertcat(qk, vk, tau, Theta_next, P)
    taud = _disturbance(setup, t, P, th_dist) + d_in

    sizes = _sizes(nq, nv, n, con, pdem.task_dim, nominal.nq, nth)
    rows = log_rows(t, q, v, tau, taud, lam, phi, p, pdot, Theta_next, det_j, q, ratio, ctl)
    F = period_function(K, con, sizes, rows, x_next, [x, s_k, w, theta], d_in,
                        fixed_numbers(setup), (T0, p_nom, J_nom, taud), disturbance_input)
    return F, Layout(nq, nv, n, m, nth, sizes)


def log_rows(t: Any, q: Any, v: Any, tau: Any, taud: Any, lam: Any, phi: Any, p: Any,
             pdot: Any, Theta_next: Any, det_j: Any, q_dem: Any, ratio: Any,
             ctl: dict[str, Any]) -> dict[str, Any]:
    """The log row of a period by name (:mod:`sim.loop.runlog`'s columns): the sample's
    state, torques, multiplier, task coordinates, ||Theta|| after the update, the checks'
    det J and ratio, the DEM coordinates ``q_dem`` and the controller's own ``ctl``."""
    nth = Theta_next.numel()
    return {"t": t, "q": q, "v": v, "tau": tau, "taud": taud, "lam": lam, "phi": phi, "p": p,
            "pdot": pdot, "theta_norm": ca.sqrt(ca.dot(Theta_next, Theta_next)) if nth
            else ca.SX(0.0), "det_j": det_j, "q_dem": q_dem, "ratio": ratio, **ctl}


def fold_fixed(ins: list[Any], names: list[str], x_next: Any, y: Any,
               fixed_values: tuple[Any, Any]) -> Any:
    """``period(ins) -> (x_next, y)`` with the structure's fixed numbers (rotations, exact
    zeros: :func:`sim.loop.compiled.cache.period_key`) of ``theta`` (``ins[3]``) as
    constants, folded out of the graph (a zero inertia product or a zero of a normal costs
    nothing), and identical subexpressions merged (e.g. the plant's and the nominal model's
    sin/cos of q, the network's repeated hidden rows: about 30 % fewer instructions, same
    values)."""
    raw = ca.Function("period_raw", ins, [x_next, y], names, ["x_next", "y"])
    theta_in = ca.SX.sym("theta", ins[3].numel())
    fixed, values = fixed_values
    used = [ca.SX(float(values[i])) if fixed[i] else theta_in[i] for i in range(len(fixed))]
    x_next, y = raw(ins[0], ins[1], ins[2], ca.vertcat(*used), *ins[4:])
    x_next, y = ca.cse([x_next, y])
    ins = [*ins[:3], theta_in, *ins[4:]]
    return ca.Function("period", ins, [x_next, y], names, ["x_next", "y"])


def period_function(K: LawConstants, con: Any, sizes: dict[str, int], rows: dict[str, Any],
                    x_next: Any, ins: list[Any], d_in: Any, fixed: Any,
                    entering: tuple[Any, Any, Any, Any], disturbance_input: bool) -> Any:
    """The period's function of ``ins = [x, s, w, theta]``: ``x_next`` and the log row ``y``
    (the ``rows`` of ``sizes``, in its order), the fixed numbers folded in. With
    ``disturbance_input`` the disturbance is an input ``d`` and the row gains w = L^T G tau_d on
    the nominal model (``entering = (T0, p_nom, J_nom, taud)``: ``w_in``, ``w_coupled``;
    ``sizes`` gains them too)."""
    names = ["x", "s", "w", "theta"]
    if disturbance_input:
        w_c, w_l = _entering(K, *entering)
        sizes["w_in"] = sizes["w_coupled"] = con.r
        rows["w_in"], rows["w_coupled"] = w_l, w_c
        ins, names = [*ins, d_in], [*names, "d"]
    y = ca.vertcat(*[rows[k] for k in sizes])
    return fold_fixed(ins, names, x_next, y, fixed)


def extra_state(setup: Setup) -> Any:
    """The period's state after P for ``setup`` (empty on the DEM plant; the SM plant's
    previous base attitude)."""
    import numpy as np

    if setup.scenario.plant_kind == "sm":
        from pin_dem.sim.loop.compiled.sm_period import sm_extra_state

        return sm_extra_state(setup)
    if setup.scenario.plant.com_translation:
        from pin_dem.sim.loop.compiled.com_period import com_extra_state

        return com_extra_state(setup)
    return np.zeros(0)
