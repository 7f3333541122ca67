"""Both sides of the H-infinity criterion (21) on a simulated run (DEM plant).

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

from control import design_gains, performance_criterion, weights_from_gains
from control.reduced_model import reduced_order_model

from .run import RunResult

Array = NDArray[np.float64]


def identify_unknown_term(res: RunResult) -> tuple[Array, Array, Array, Array]:
    """(t, L^T H_bar, L^T Xi, M_bar(0)) along a DEM-plant run, from the nominal model at the
    logged true state: ``L^T H_bar = L^T J_bar_aa tau - M_bar s~2dot - C_bar s~2``."""
    L = res.log.trimmed()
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
        td = nominal.task_dynamics(L["q"][k], L["v"][k])
        p_a = L["p"][k, n_u:]
        rom = reduced_order_model(td, con, p_a[x1i], L["pdot"][k, n_u:][x1i], p_a)
        if k == 0:
            M_bar0 = rom.M_bar
        LtH[k] = rom.L.T @ (td.J_bar_aa @ L["tau"][k]) - rom.M_bar @ s2dot[k] \
            - rom.C_bar @ s2[k]
        if P:
            LtXi[k] = rom.L.T @ L["Xi"][k].reshape(nominal.n_active, P)
    return t, LtH, LtXi, M_bar0


def hinf_criterion(res: RunResult) -> dict[str, float | bool | str]:
    """``hinf_criterion_lhs`` / ``_rhs`` (and parts) of (21); NaN with a reason where the run
    does not allow it (SM plant: its coordinates are not the DEM's; failed or short runs)."""
    nan: dict[str, float | bool | str] = {"hinf_criterion_lhs": float("nan"),
                                          "hinf_criterion_rhs": float("nan")}
    sc = res.scenario
    if sc.plant_kind != "dem":
        return {**nan, "hinf_criterion_note": "evaluated on the DEM plant only"}
    L = res.log.trimmed()
    N = L["t"].shape[0]
    if N < 5:
        return {**nan, "hinf_criterion_note": "run too short"}
    if res.status != "ok":
        return {**nan, "hinf_criterion_note": f"run {res.status}: not evaluated"}
    t, LtH, LtXi, M_bar0 = identify_unknown_term(res)
    N, r, P = LtXi.shape
    has_net = P > 0
    s = L["s_tilde"]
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
        "hinf_rhs_initial_state": rep.initial_state_term,
        "hinf_rhs_initial_weights": rep.initial_weight_term,
        "hinf_rhs_disturbance": rep.disturbance_term,
    }
