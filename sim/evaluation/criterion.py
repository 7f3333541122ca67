"""Both sides of the H-infinity criterion (21) on a simulated run (DEM plant): a *wiring*
check, not evidence of attenuation.

What this is: the unknown term omega is identified as whatever closes the nominal reduced
model (8)-(10) along the logged run, so for a controller that implements (22)-(23) as written
the inequality follows from the algebra of the proof (the storage function argument) up to
discretisation: it holds on every run of the paper law, including runs that diverge (it is
evaluated on every run, up to the failure). It fails when the logged torques, s~ and weights
are *not* those of the law (a sign flipped in the input map, a wrong gain): that is what it
checks. The attenuation the theorem promises is measured separately, by
``pin-dem study attenuation`` (:mod:`sim.studies.attenuation`).

The simulator knows the truth, so the unknown term of eq. (15) can be identified along the
run. Only its reduced image enters the error dynamics (10) (``B = [0; -M_bar^{-1} L^T]``; the
component along ``J_c^T`` is balanced by the contact force), so we evaluate, at every sample,
with the nominal model at the true state (q, qdot):

.. math::
    L^T \\bar H = L^T \\bar J_{aa} \\tau - \\bar M_{ef} \\dot{\\tilde s}_2
                  - \\bar C_{ef} \\tilde s_2                          \\quad (8)-(10)

(``s~2`` as logged by the controller, its rate by central differences) and take
``omega = L^T (H_bar - Xi Theta*)`` (eq. 17, reduced). The theorem holds for the optimal
``Theta*`` of section 3, which is unknown; the proof goes through for any fixed ``Theta*`` in
the weight ball, so we report the *tightest* right-hand side: ``Theta*`` minimising
``||Theta(0) - Theta*||_Z0^2 + gamma^2 int |omega|^2`` (a ridge regression towards Theta(0),
radially clipped to the ball). A plain least-squares fit would push Theta* to the ball's edge
(the tanh features are nearly collinear) and make the check vacuous. Weights: (Q, R) from
:func:`control.weights_from_gains` for the run's (gamma, p, k0), R = (gamma^2/2) I;
``P0 = diag(K, T11 M_bar(0))``; ``Z0 = T11 Z`` (the storage of the proof, scaled as P0);
``u~ = k0 s~2`` (eq. 19 reduced by L^T, since L^T T = I).

Theorem 3.1 covers the paper-literal law only (``hinf_criterion_covered_by_theorem``): the
coupled variant's Schur-reduced dynamics lose the skew symmetry the proof uses, and the
baselines are not the theorem's controller; their two sides are reported for comparison.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pin_dem.control import design_gains, performance_criterion, weights_from_gains
from pin_dem.control.reduced_model import reduced_order_model
from pin_dem.errors import PinDemError
from pin_dem.sim.loop.runlog import RunResult

Array = NDArray[np.float64]


def identify_unknown_term(res: RunResult) -> tuple[Array, Array, Array, Array]:
    """(t, L^T H_bar, L^T Xi, M_bar(0)) along a DEM-plant run, from the nominal model at the
    logged true state: ``L^T H_bar = L^T J_bar_aa tau - M_bar s~2dot - C_bar s~2``.

    One Pinocchio pass (:meth:`~pin_dem.DEM.task_dynamics`) per sample; the reduced model
    (8) is then formed for all samples at once (on an affine constraint L is constant and
    Ldot = 0). :func:`identify_unknown_term_per_sample` is the same one sample at a time (the
    tests hold the two together to 1e-12)."""
    L = _finite_prefix(res)
    N = L["t"].shape[0]
    nominal, con = res.setup.nominal, res.setup.constraint
    r, n_u = con.r, nominal.n_u
    t = L["t"][:, 0]
    s2 = L["s_tilde"][:, r:]
    s2dot = np.gradient(s2, t, axis=0)
    P = L["Xi"].shape[1] // nominal.n_active if "Xi" in L else 0
    n = nominal.n_active
    Maa = np.zeros((N, n, n))
    Caa = np.zeros((N, n, n))
    Jtau = np.zeros((N, n))
    x1i = list(con.x1_index)
    Lk = np.zeros((N, n, r))
    Ldk = np.zeros((N, n, r))
    affine = bool(con.is_affine)
    for k in range(N):
        try:
            td = nominal.task_dynamics(L["q"][k, :nominal.nq], L["v"][k, :nominal.nv])
            if not affine or k == 0:
                p_a = L["p"][k, n_u:]
                Lk[k] = con.L(p_a[x1i], p_a)
                Ldk[k] = con.Ldot(p_a[x1i], L["pdot"][k, n_u:][x1i], p_a)
        except PinDemError:  # the nominal model is singular where the run failed: stop there
            N = k
            break
        Maa[k] = td.M_efaa
        Caa[k] = td.C_efaa
        Jtau[k] = td.J_bar_aa @ L["tau"][k]
    t, s2, s2dot = t[:N], s2[:N], s2dot[:N]
    Maa, Caa, Jtau, Lk, Ldk = Maa[:N], Caa[:N], Jtau[:N], Lk[:N], Ldk[:N]
    if N == 0:
        return t, np.zeros((0, r)), np.zeros((0, r, P)), np.zeros((r, r))
    if affine:  # eq. (6): constant L, Ldot = 0 (as the constraint's own Ldot returns)
        Lk[:] = Lk[0]
        Ldk[:] = 0.0
    LT = Lk.transpose(0, 2, 1)
    M_bar = LT @ Maa @ Lk  # eq. (8): L^T M_efaa L
    M_bar = 0.5 * (M_bar + M_bar.transpose(0, 2, 1))
    C_bar = LT @ (Caa @ Lk + Maa @ Ldk)  # eq. (8): L^T C_efaa^L
    LtH = (np.einsum("kni,kn->ki", Lk, Jtau) - np.einsum("kij,kj->ki", M_bar, s2dot)
           - np.einsum("kij,kj->ki", C_bar, s2))
    LtXi = LT @ L["Xi"][:N].reshape(N, n, P) if P else np.zeros((N, r, 0))
    return t, LtH, LtXi, M_bar[0]


def identify_unknown_term_per_sample(res: RunResult) -> tuple[Array, Array, Array, Array]:
    """:func:`identify_unknown_term` one sample at a time through
    :func:`control.reduced_model.reduced_order_model` (the clear reference of the batched
    one)."""
    L = _finite_prefix(res)
    N = L["t"].shape[0]
    nominal, con = res.setup.nominal, res.setup.constraint
    r, n_u = con.r, nominal.n_u
    t = L["t"][:, 0]
    s2 = L["s_tilde"][:, r:]
    s2dot = np.gradient(s2, t, axis=0)
    P = L["Xi"].shape[1] // nominal.n_active if "Xi" in L else 0
    LtH = np.zeros((N, r))
    LtXi = np.zeros((N, r, P))
    M_bar0 = np.zeros((r, r))
    x1i = list(con.x1_index)
    for k in range(N):
        try:
            td = nominal.task_dynamics(L["q"][k, :nominal.nq], L["v"][k, :nominal.nv])
            p_a = L["p"][k, n_u:]
            rom = reduced_order_model(td, con, p_a[x1i], L["pdot"][k, n_u:][x1i], p_a)
        except PinDemError:  # the nominal model is singular where the run failed: stop there
            return t[:k], LtH[:k], LtXi[:k], M_bar0
        if k == 0:
            M_bar0 = rom.M_bar
        LtH[k] = rom.L.T @ (td.J_bar_aa @ L["tau"][k]) - rom.M_bar @ s2dot[k] \
            - rom.C_bar @ s2[k]
        if P:
            LtXi[k] = rom.L.T @ L["Xi"][k].reshape(nominal.n_active, P)
    return t, LtH, LtXi, M_bar0


def _finite_prefix(res: RunResult) -> dict[str, Array]:
    """The logs up to the last sample whose state, torque and s~ are all finite (a failed run
    ends on the offending sample)."""
    L = res.log.trimmed()
    ok = (np.isfinite(L["q"]).all(axis=1) & np.isfinite(L["v"]).all(axis=1)
          & np.isfinite(L["tau"]).all(axis=1) & np.isfinite(L["s_tilde"]).all(axis=1))
    n = int(np.argmin(ok)) if not ok.all() else ok.size
    return {k: v[:n] for k, v in L.items()}


def hinf_criterion(res: RunResult) -> dict[str, float | bool | str]:
    """``hinf_criterion_lhs`` / ``_rhs`` (and parts) of (21), a wiring check evaluated on every
    run (failed ones up to the failure); NaN with a reason where the run does not allow it
    (SM plant: its coordinates are not the DEM's; runs shorter than 5 samples)."""
    nan: dict[str, float | bool | str] = {"hinf_criterion_lhs": float("nan"),
                                          "hinf_criterion_rhs": float("nan")}
    sc = res.scenario
    if sc.plant_kind != "dem":
        return {**nan, "hinf_criterion_note": "evaluated on the DEM plant only"}
    L = _finite_prefix(res)
    N = L["t"].shape[0]
    if N < 5:
        return {**nan, "hinf_criterion_note": "run too short"}
    t, LtH, LtXi, M_bar0 = identify_unknown_term(res)
    N, r, P = LtXi.shape
    if N < 5:
        return {**nan, "hinf_criterion_note": "run too short"}
    has_net = P > 0
    s = L["s_tilde"][:N]
    s2 = s[:, r:]
    c = sc.controller
    Q, R = weights_from_gains(c.gamma, c.p, c.k0, r=r)
    g = design_gains(c.gamma, Q, R)
    if has_net:
        theta0 = np.full(P, c.theta0)
        Z0 = float(g.T11[0, 0]) / c.Z_inv
        w = np.zeros(N)  # trapezoid weights of int dt
        dt = np.diff(t)
        w[:-1] += 0.5 * dt
        w[1:] += 0.5 * dt
        A = np.einsum("t,tip,tiq->pq", w, LtXi, LtXi)
        b = np.einsum("t,tip,ti->p", w, LtXi, LtH)
        g2 = c.gamma**2
        theta_star = np.linalg.solve(Z0 * np.eye(P) + g2 * A, Z0 * theta0 + g2 * b)
        nrm = float(np.linalg.norm(theta_star))
        if nrm > c.M_theta:
            theta_star *= c.M_theta / nrm
        omega = LtH - np.einsum("tip,p->ti", LtXi, theta_star)
    else:
        theta_star = np.zeros(0)
        omega = LtH
        theta0 = np.zeros(0)
        Z0 = 0.0
    u_tilde = c.k0 * s2
    rep = performance_criterion(t, s, u_tilde, g.Q_paper(), g.R, c.gamma, g.P0(M_bar0), Z0,
                                theta0, theta_star, omega=omega)
    # Theorem 3.1 is proved for the literal law (input map J_bar_aa) only: for the coupled
    # variant and the baselines both sides are reported for information, not as a guarantee.
    covered = c.kind in ("adaptive_hinf", "hinf_no_nn") and c.variant == "paper"
    return {
        "hinf_criterion_lhs": rep.lhs,
        "hinf_criterion_rhs": rep.rhs,
        "hinf_criterion_holds": bool(rep.satisfied),
        "hinf_criterion_covered_by_theorem": covered,
        "hinf_criterion_kind": "wiring identity check (omega identified from the run)",
        "hinf_criterion_samples": int(N),
        "hinf_rhs_initial_state": rep.initial_state_term,
        "hinf_rhs_initial_weights": rep.initial_weight_term,
        "hinf_rhs_disturbance": rep.disturbance_term,
    }
