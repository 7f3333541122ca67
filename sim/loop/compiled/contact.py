r"""The contact controller (:class:`control.ContactController`) as a CasADi function, for the
compiled plants: :func:`control.contact_law.step`, the source the numpy controller runs,
traced on SX symbols with the nominal model's terms generated from Pinocchio.

``F(t, q, qdot_m, p, pdot, lam, z, theta) -> (tau, z_next, s_tilde, lam_c, x1d, lam_d,
ratio, det, Xi)``:

- the measurement: t [s], q (nq of the nominal DEM) [rad], qdot_m (n) [rad/s], p and pdot
  (task_dim) [m, rad, /s], lam (m) [multiplier units], as :class:`control.Measurement`;
- the controller state ``z = [Theta (P), xi (m), mu_hat (1), cdot (n)]``
  (:func:`controller_state` reads it off a controller, :func:`set_controller_state` writes
  it back);
- ``theta``: the numbers (:func:`contact_numbers`): the nominal model's
  :func:`pin_dem.casadi_terms.model_params`, the law's (:meth:`LawConstants.values`) and the
  contact gains [k_i, integral_max, lambda_min, k_n, d_n, gamma_mu, mu_max, slip_speed, m],
  then the planar angle offset phi0 [rad] of the nominal DEM's task vector (0 if spatial)
  and, for base-rooted task coordinates, R_ref (9, column by column: the reference rotation
  of the orientation rows, :class:`pin_dem.DEMModel`);
- out: tau (n) [N m], the state after one period, s~ = [s~1; s~2] (2 r), lambda_c (m),
  x1^d (r) [m] and lambda^d (m) of the sample, and the Hadamard ratio and determinant of the
  nominal task Jacobian at q (the numpy controller stops with
  :class:`~pin_dem.errors.SingularConfigurationError` where the ratio falls below the nominal
  model's ``singular_tol``: a caller of ``F`` checks ``ratio`` itself), and the network's
  regressor Xi of the sample, row by row (n P; empty without a network).

Only the structure (the nominal model's joints, the constraint's kind, the network's sizes,
the switches coupled, consistent, com, the task layout) shapes the graph. Supported: what the
compiled period supports (line, plane or circle; a plane or line inside the base-rooted
layout's :class:`~control.constraints.PositionConstraint`) and a scalar Z.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from pin_dem.casadi_terms import CompiledPathUnavailable, model_params, structure_terms
from pin_dem.control import ContactController, contact_law, hinf_law
from pin_dem.control.xp_casadi import CASADI
from pin_dem.sim.loop.compiled import law
from pin_dem.sim.loop.compiled.kinematics import hadamard, task, task_dot
from pin_dem.sim.loop.compiled.law import LawConstants
from pin_dem.sim.loop.compiled.stepping import rref_numbers
from pin_dem.sim.setup.build import Setup

#: the files this function's graph is traced from (for a cache key: hash them, as the
#: compiled period's key hashes :data:`sim.loop.compiled.law.SOURCES`)
SOURCES = (*law.SOURCES, Path(contact_law.__file__ or ""), Path(__file__))

#: the contact gains in ``theta``, in order (``m``: the SM's total mass [kg])
GAINS = ("k_i", "integral_max", "lambda_min", "k_n", "d_n", "gamma_mu", "mu_max",
         "slip_speed", "m")


@dataclass(frozen=True)
class ContactFunction:
    """The traced contact law (module doc) and its sizes."""

    F: Any
    n_theta: int    # P, the number of network weights
    m: int
    n: int

    @property
    def nz(self) -> int:
        return self.n_theta + self.m + 1 + self.n


def _check(setup: Setup) -> ContactController:
    ctrl = setup.controller
    if not isinstance(ctrl, ContactController):
        raise CompiledPathUnavailable(f"not the contact controller: {type(ctrl).__name__}")
    why = law.constraint_unsupported(setup.constraint)
    if why is not None:
        raise CompiledPathUnavailable(why)
    if ctrl.law is not None and not ctrl.law._scalar:
        raise CompiledPathUnavailable("a matrix adaptation weight Z")
    return ctrl


def contact_gains(setup: Setup) -> np.ndarray:
    """The contact gains of ``setup``'s controller, :data:`GAINS` order."""
    ctrl = setup.controller
    assert isinstance(ctrl, ContactController)
    cg = ctrl.contact
    return np.asarray([getattr(cg, g) for g in GAINS[:-1]] + [ctrl.total_mass or 1.0], float)


def contact_structure(setup: Setup) -> tuple[Any, ...]:
    """What of the contact controller shapes the graph beyond the law's constants: the
    switches coupled, consistent and com (on only with a total mass) and the nominal DEM's
    task layout (the rows of p: :mod:`pin_dem.task_coords`)."""
    ctrl = _check(setup)
    cg = ctrl.contact
    lay = setup.nominal.layout
    return (cg.coupled, cg.consistent, cg.com and ctrl.total_mass is not None,
            None if lay is None else (lay.names, tuple(lay.orientation), tuple(lay.extra_v)))


def initial_state(setup: Setup) -> np.ndarray:
    """z after :meth:`ContactController.reset`: [Theta0, xi = 0, mu0, c' = 0]."""
    ctrl = setup.controller
    assert isinstance(ctrl, ContactController)
    return np.concatenate([np.asarray(ctrl._Theta0, float), np.zeros(ctrl.m),
                           [float(ctrl.contact.mu0)], np.zeros(ctrl.n)])


def contact_numbers(setup: Setup) -> np.ndarray:
    """``theta`` of :func:`contact_function` for ``setup`` (module doc)."""
    nom = setup.nominal
    return np.concatenate([model_params(nom._vmodel, nom._vee),
                           LawConstants.from_setup(setup).values(), contact_gains(setup),
                           [float(nom._phi0) if nom.planar else 0.0], rref_numbers(nom)])


def controller_state(ctrl: ContactController) -> np.ndarray:
    """z = [Theta, xi, mu_hat, cdot] of a contact controller now."""
    return np.concatenate([ctrl.Theta, ctrl.force_integral, [ctrl.mu_hat],
                           ctrl.com_velocity])


def set_controller_state(ctrl: ContactController, z: np.ndarray) -> None:
    """Write z = [Theta, xi, mu_hat, cdot] into a contact controller."""
    P, m = ctrl.Theta.size, ctrl.m
    ctrl._Theta[:] = z[:P]
    ctrl._xi[:] = z[P:P + m]
    ctrl.mu_hat = float(z[P + m])
    ctrl._cdot[:] = z[P + m + 1:]


def contact_function(setup: Setup, verbose: bool = False) -> ContactFunction:
    """The contact law of ``setup``'s controller as ``F`` (module doc). Raises
    :class:`~pin_dem.casadi_terms.CompiledPathUnavailable` where it cannot be traced."""
    ctrl = _check(setup)
    cg, nom = ctrl.contact, setup.nominal
    n, m, nu_, nb = ctrl.n, ctrl.m, ctrl.n_u, int(nom.nv) - ctrl.n
    f_nom_p = structure_terms(nom._vmodel, nom._vee, verbose=verbose)
    th_nom = ca.SX.sym("theta_nominal", f_nom_p.size1_in(2))
    K, th_law = LawConstants.from_setup(setup).symbolic("K_")
    th_gain = ca.SX.sym("contact", len(GAINS))
    th_phi0 = ca.SX.sym("phi0")
    R_ref = ca.SX.sym("R_ref", 3, 3) if nom.base_rooted else None
    th_rref = ca.vec(R_ref) if R_ref is not None else ca.SX(0, 1)
    g = dict(zip(GAINS, ca.vertsplit(th_gain), strict=True))
    P = K.n_theta
    t = ca.SX.sym("t")
    q, qdot_m = ca.SX.sym("q", nom.nq), ca.SX.sym("qdot_m", n)
    p, pdot = ca.SX.sym("p", nom.task_dim), ca.SX.sym("pdot", nom.task_dim)
    lam = ca.SX.sym("lam", m)
    z = ca.SX.sym("z", P + m + 1 + n)
    state = contact_law.ContactState(z[:P], z[P:P + m], z[P + m], z[P + m + 1:])

    T0 = f_nom_p(q=q, v=ca.SX.zeros(nom.nv), theta=th_nom)
    p_nom, J_nom = task(nom, q, T0["pos"], T0["rot"], T0["J"], th_phi0, R_ref)
    J_inv = ca.inv(J_nom)
    J_inv_T = J_inv.T
    M_ef = ca.mtimes([J_inv_T, T0["M"], J_inv])
    M_ef = 0.5 * (M_ef + M_ef.T)

    def reduced(pdot_rel: Any) -> tuple[Any, Any, Any, Any]:
        """control.contact_controller's terms of the nominal model (contact_law.Reduced)."""
        if pdot_rel is None:
            _, Mt, _, _ = law._eliminate_passive(K, M_ef, J_inv_T)
            return J_inv_T[nu_:, nb:], Mt, None, None
        v_est = ca.mtimes(J_inv, pdot_rel)                               # J^{-1} pdot_rel
        Tv = f_nom_p(q=q, v=v_est, theta=th_nom)
        Jdot = task_dot(nom, p_nom, J_nom, Tv["dJ"], v_est, T0["rot"], T0["J"], R_ref)
        C_ef = ca.mtimes([J_inv_T, Tv["C"] - ca.mtimes([T0["M"], J_inv, Jdot]), J_inv])
        Jt, Mt, Ca, Cu = law._eliminate_passive(K, M_ef, J_inv_T, C_ef)   # eq. (3)
        return Jt, Mt, Ca, Cu

    x1 = p[nu_:][list(K.i1)]
    x1dot = pdot[nu_:][list(K.i1)]
    x1d, x1d_dot, x1d_ddot, lam_d = law.reference(K, t)
    p_on = law.lift(K, x1)
    L, Jc = law.constraint_L(K, p_on), law.constraint_jacobian(K, p_on)
    network_in = None
    if P:  # the reference on the constraint, for x_e (eq. 14)
        pad = law.lift(K, x1d)
        Ld = law.constraint_L(K, pad)
        network_in = (q[nb:], qdot_m, pad, ca.mtimes(Ld, x1d_dot),
                      ca.mtimes(Ld, x1d_ddot)
                      + ca.mtimes(law.constraint_Ldot(K, x1d_dot, pad), x1d_dot))
    hnum = law.numbers(K)
    _, Xi, h = hinf_law.network_term(CASADI, hnum, network_in, state.Theta)
    slides = np.zeros(n)
    slides[: 3 if nom.base_rooted else n] = 1.0
    num = contact_law.ContactNumbers(
        hinf=hnum, k0=K.k0, k_i=g["k_i"], integral_max=g["integral_max"],
        lambda_min=g["lambda_min"], k_n=g["k_n"], d_n=g["d_n"], gamma_mu=g["gamma_mu"],
        mu_max=g["mu_max"], slip_speed=g["slip_speed"], total_mass=g["m"], slides=slides,
        coupled=cg.coupled, consistent=cg.consistent,
        com=cg.com and ctrl.total_mass is not None)
    out = contact_law.step(CASADI, num, x1, x1dot, x1d, x1d_dot, x1d_ddot, lam, lam_d, L,
                           law.constraint_Ldot(K, x1dot, p_on), Jc,
                           law.constraint_phi(K, p[nu_:]), pdot, state, Xi, h, reduced)
    nxt = out.state
    z_next = ca.vertcat(nxt.Theta, nxt.xi, nxt.mu_hat, nxt.cdot)
    theta = ca.vertcat(th_nom, th_law, th_gain, th_phi0, th_rref)
    det, ratio = hadamard(J_nom)
    F = ca.Function("contact", [t, q, qdot_m, p, pdot, lam, z, theta],
                    [out.tau, z_next, ca.vertcat(out.s1, out.s2), out.lam_c, x1d, lam_d, ratio,
                     det, ca.vec(Xi.T) if P else ca.SX(0, 1)],
                    ["t", "q", "qdot_m", "p", "pdot", "lam", "z", "theta"],
                    ["tau", "z_next", "s_tilde", "lam_c", "x1d", "lam_d", "ratio", "det",
                     "Xi"])
    return ContactFunction(F, P, m, n)


def controller_slot(setup: Setup, t: Any, q: Any, qdot_m: Any, p: Any, pdot: Any, lam: Any,
                    Theta: Any, z_rest: Any, th_nom: Any, th_law: Any, th_gain: Any,
                    phi0: Any, verbose: bool = False, th_rref: Any = None
                    ) -> tuple[Any, Any, Any, dict[str, Any]]:
    """The contact law in a compiled period's controller slot (:mod:`.sm_period`,
    :mod:`.com_period`), on the period's own symbols: the measurement, the weights
    ``Theta`` (the period's Theta slot) and ``z_rest = [xi, mu_hat, c']`` (its state after
    the plant's), the period's nominal-model numbers ``th_nom``, law numbers ``th_law`` (the
    :meth:`LawConstants.values` order), the contact gains ``th_gain`` (:data:`GAINS`), the
    nominal DEM's angle offset ``phi0`` [rad] and R_ref ``th_rref`` (9, base-rooted task
    coordinates; empty otherwise). Returns (tau [N m], Theta next, z_rest next,
    the log rows the Python loop logs of the controller: lamd, x1, x1d, s_tilde, Xi, and
    the checks' ratio_nominal and det_nominal)."""
    K = LawConstants.from_setup(setup)
    cf = contact_function(setup, verbose=verbose)
    out = cf.F(t=t, q=q, qdot_m=qdot_m, p=p, pdot=pdot, lam=lam, z=ca.vertcat(Theta, z_rest),
               theta=ca.vertcat(th_nom, th_law, th_gain, phi0,
                                th_rref if th_rref is not None else ca.SX(0, 1)))
    z_next, P = out["z_next"], cf.n_theta
    rows = {"lamd": out["lam_d"], "x1": p[K.n_u:][list(K.i1)], "x1d": out["x1d"],
            "s_tilde": out["s_tilde"], "Xi": out["Xi"], "ratio_nominal": out["ratio"],
            "det_nominal": out["det"]}
    return out["tau"], z_next[:P], z_next[P:], rows
