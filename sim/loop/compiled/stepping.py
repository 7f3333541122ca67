r"""The symbolic pieces every compiled period shares (:mod:`.period` for the pinned DEM plant,
:mod:`.sm_period` for the free-floating SM, :mod:`.com_period` for the DEM with the CoM
translation): the constrained accelerations of the plant's KKT system with Baumgarte's
stabilisation (:mod:`sim.plants.base`), classical RK4 with the torque held over the period,
the torque limits as :meth:`sim.setup.sensors.Sensors.saturate` applies them, the symbols of
the numbers every period takes (:class:`PeriodSymbols`) and its controller slot
(:func:`controller_step`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca

from pin_dem.sim.loop.compiled import law
from pin_dem.sim.loop.compiled.kinematics import chol_solve, task, task_dot


def kkt_accel(terms: Any, vv: Any, Kp: Any, nc: int, alpha: Any, m: int,
              tau_full: Any) -> tuple[Any, Any, tuple[Any, Any, Any, Any]]:
    r"""The constrained accelerations and multiplier of a plant's KKT system.

    Returns ``(qddot, lambda, (pos, rot, J6, phi))`` of a plant whose terms (M, nle and the end
    effector's pos, rot, J, drift acc at the state (q, ``vv``)) are ``terms``, under the
    generalised force ``tau_full``:

    .. math::
        \ddot q = \ddot q_0 + M^{-1} A^T \lambda, \quad
        \lambda = -(A M^{-1} A^T)^{-1} (\gamma + A \ddot q_0)

    with ``A = J_c J_a`` and ``gamma = J_c a_drift + kappa(pdot_a) + 2 alpha A v + alpha^2
    phi`` (Baumgarte)."""
    M, nle, pos, rot, J6, acc = (terms[k] for k in ("M", "nle", "pos", "rot", "J", "acc"))
    J_a, drift, p_a = J6[:nc, :], acc[:nc], pos[:nc]
    Jc = law.constraint_jacobian(Kp, p_a)
    A = ca.mtimes(Jc, J_a)
    phi = law.constraint_phi(Kp, p_a)
    gamma = ca.mtimes(Jc, drift) + law.constraint_curvature(Kp, ca.mtimes(J_a, vv))
    gamma = gamma + (2.0 * alpha) * ca.mtimes(A, vv) + alpha**2 * phi
    Y = chol_solve(M, ca.horzcat(tau_full - nle, A.T))
    qdd0, Z = Y[:, 0], Y[:, 1:]
    S = ca.mtimes(A, Z)
    rhs = -(gamma + ca.mtimes(A, qdd0))
    lam = rhs / S if m == 1 else ca.solve(S, rhs)
    return qdd0 + ca.mtimes(Z, lam), lam, (pos, rot, J6, phi)


def rk4_held(accel: Callable[..., Any], q: Any, v: Any, tau: Any, t: Any, s_k: Any, h: float,
             substeps: int) -> tuple[Any, Any]:
    """Classical RK4 on [q; v] over ``substeps`` steps of ``h`` [s] with ``tau`` held (zero-order
    hold), ``accel(t, q, v, tau)[0]`` the acceleration; the substep times as the plant counts
    them (``(s_k + j) h``)."""
    qk, vk = q, v
    for j in range(substeps):
        tk = t if j == 0 else (s_k + j) * h
        k1v, k1a = vk, accel(tk, qk, vk, tau)[0]
        q2, v2 = qk + (0.5 * h) * k1v, vk + (0.5 * h) * k1a
        k2a = accel(tk + 0.5 * h, q2, v2, tau)[0]
        q3, v3 = qk + (0.5 * h) * v2, vk + (0.5 * h) * k2a
        k3a = accel(tk + 0.5 * h, q3, v3, tau)[0]
        q4, v4 = qk + h * v3, vk + h * k3a
        k4a = accel(tk + h, q4, v4, tau)[0]
        qk = qk + (h / 6.0) * (k1v + 2.0 * v2 + 2.0 * v3 + v4)
        vk = vk + (h / 6.0) * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
    return qk, vk


def saturate(tau: Any, limit: Any) -> Any:
    """What the joints apply: clip(tau, -limit, limit) [N m], as ``Sensors.saturate``; a
    non-finite torque stays non-finite (the run's check stops there, as the controller's own
    check does in the Python loop)."""
    return ca.if_else(ca.fabs(tau) <= 1e308, ca.fmin(ca.fmax(tau, -limit), limit), tau)


@dataclass(frozen=True)
class PeriodSymbols:
    """The symbols of the numbers every compiled period takes in its ``theta`` (in this
    order after the models' own): the law's constants ``th_law`` (``K`` on them), the plant's
    surface ``th_surf`` (``Kp``: ``K`` with the plant's constraint numbers), Baumgarte's
    ``alpha`` [1/s], the disturbance's ``th_dist`` (4), the torque limits ``th_lim`` [N m]
    (``n_lim`` of them), the plant's and the nominal DEM's angle offsets ``th_phi0`` (2)
    [rad] and, for base-rooted task coordinates, R_ref (3 x 3, ``R_ref``; its 9 entries
    column by column in ``th_rref``: the DEMs' reference rotation of the orientation rows,
    :class:`pin_dem.DEMModel`), empty otherwise."""

    K: Any
    th_law: Any
    Kp: Any
    th_surf: Any
    alpha: Any
    th_dist: Any
    n_lim: int
    th_lim: Any
    th_phi0: Any
    R_ref: Any = None
    th_rref: Any = None

    @classmethod
    def of(cls, setup: Any) -> PeriodSymbols:
        from pin_dem.sim.loop.compiled.law import CONSTRAINT_NUMERIC
        from pin_dem.sim.loop.compiled.numbers import law_constants

        K0, Kp0 = law_constants(setup)
        K, th_law = K0.symbolic("K_")
        # the plant's constraint: the real surface (tilted / offset from the controller's,
        # the plant of sim.setup.build) or the nominal one: its own numbers either way
        Kp, th_surf = (Kp0 if Kp0 is not None else K0).symbolic("Kp_", CONSTRAINT_NUMERIC)
        Kp = dataclasses.replace(K, **{k: getattr(Kp, k) for k in CONSTRAINT_NUMERIC})
        n_lim = len(setup.scenario.sensor.torque_limit or ())
        R_ref = ca.SX.sym("R_ref", 3, 3) if setup.nominal.base_rooted else None
        return cls(K, th_law, Kp, th_surf, ca.SX.sym("alpha"), ca.SX.sym("disturbance", 4),
                   n_lim, ca.SX.sym("torque_limit", n_lim), ca.SX.sym("phi0", 2), R_ref,
                   ca.vec(R_ref) if R_ref is not None else ca.SX(0, 1))

    def theta(self) -> list[Any]:
        """The symbols in ``theta``'s order (after the models' numbers)."""
        return [self.th_law, self.th_surf, self.alpha, self.th_dist, self.th_lim,
                self.th_phi0, self.th_rref]


def law_rows(out: Any, nth: int) -> dict[str, Any]:
    """The log rows of the law's step ``out`` (:func:`sim.loop.compiled.law.step`) that the
    Python loop logs of the controller, and the checks' nominal ratio and det."""
    return {"lamd": out.lam_d, "x1": out.x1, "x1d": out.x1d, "s_tilde": out.s_tilde,
            "Xi": ca.vec(out.Xi.T) if nth else ca.SX(0, 1),
            "ratio_nominal": out.ratio_nominal, "det_nominal": out.det_nominal}


def controller_step(setup: Any, S: PeriodSymbols, contact: bool, t: Any, qm: Any, qdm: Any,
                    p: Any, pdot: Any, lamm: Any, Theta: Any, z_rest: Any, J_nom: Any,
                    M_nom: Any, rates: Callable[[Any], tuple[Any, Any]], th_nom: Any,
                    th_gain: Any, verbose: bool) -> tuple[Any, Any, Any, dict[str, Any]]:
    """The controller of a period from what it measures (``qm``, ``qdm``, ``p``, ``pdot``,
    ``lamm``): the contact law in its slot (``contact``:
    :func:`sim.loop.compiled.contact.controller_slot`) or the law's step on the nominal model
    (``J_nom``, ``M_nom``, ``rates``). Returns (tau [N m], Theta next, the contact state
    next (empty without it), the controller's log rows)."""
    if contact:
        from pin_dem.sim.loop.compiled.contact import controller_slot

        return controller_slot(setup, t, qm, qdm, p, pdot, lamm, Theta, z_rest, th_nom,
                               S.th_law, th_gain, S.th_phi0[1], verbose, S.th_rref)
    out = law.step(S.K, t, qm, qdm, p, pdot, lamm, Theta, J_nom, M_nom, rates)
    return out.tau, out.Theta_next, ca.SX(0, 1), law_rows(out, S.K.n_theta)


def rref_numbers(dem: Any) -> Any:
    """R_ref of a base-rooted DEM, column by column (the numbers of ``th_rref``), else
    none."""
    import numpy as np

    return dem.orientation_ref.ravel(order="F") if dem.base_rooted else np.zeros(0)


def nominal_at(f_nom_p: Any, nominal: Any, qm: Any, th_nom: Any, phi0: Any,
               R_ref: Any = None) -> tuple[Any, Any, Any, Callable[[Any], tuple[Any, Any]]]:
    """The nominal DEM where the controller measures it (``qm``): its terms at zero velocity
    ``T0`` (``f_nom_p``, the structure's terms on its exact revolute twin, at the numbers
    ``th_nom``), its task vector and Jacobian (``phi0``: the angle offset [rad]) and
    ``rates(v_est) -> (C, Jdot v_est)`` (the model-based baseline's velocity terms);
    ``R_ref``: the base-rooted layout's reference rotation (3 x 3 symbol)."""
    T0 = f_nom_p(q=qm, v=ca.SX.zeros(nominal._vmodel.nv), theta=th_nom)
    p_nom, J_nom = task(nominal, qm, T0["pos"], T0["rot"], T0["J"], phi0, R_ref)

    def rates(v_est: Any) -> tuple[Any, Any]:
        Tv = f_nom_p(q=qm, v=v_est, theta=th_nom)
        return Tv["C"], task_dot(nominal, p_nom, J_nom, Tv["dJ"], v_est, T0["rot"], T0["J"],
                                 R_ref)

    return T0, p_nom, J_nom, rates
