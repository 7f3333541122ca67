r"""The contact controller's law, written once over the array namespace of :mod:`control.xp`.

:class:`~control.contact_controller.ContactController` evaluates :func:`step` on numpy; the
compiled path traces it on CasADi (:func:`sim.loop.compiled.contact.contact_function`). The
derivation of every term is in :mod:`control.contact_controller` (items 1-5); one sample:

.. math::
    \ddot c = J_c^T \lambda / m, \quad
    \dot p_r = L \dot x_{1r} - \dot c, \quad
    \ddot p_r = L \ddot x_{1r} + \dot L \dot x_{1r} - \ddot c                 \quad (5)

    b = \tilde M \ddot p_r + \tilde C_a \dot p_r + \tilde C_u \dot p_u
        + P (L^T H - k_0 \tilde s_2) + \hat\mu\,\varphi_f - J_c^T \lambda_c,
    \quad \tau = \tilde J^{-1} b                                          \quad (1, 2, 4; 23)

    \lambda_c = \max(0,\ \lambda_r + k_\lambda (\lambda_r - \lambda) + \xi
                 + k_n \max(\phi, 0) + d_n \dot\phi)                       \quad (3; 20)

with x1dot_r = x1dot^d - p s~1 (eq. 9), P = M~ L (L^T M~ L)^{-1} (``consistent``), the
state (Theta, xi, mu_hat, c') advanced by dt: Theta by eq. (22) (:mod:`control.hinf_law`),
xi by k_i (lambda_r - lambda) with anti-windup and the bound, mu_hat by the gradient law of
item 4 clipped to [0, mu_max], c' by c''. Units: x1 [m], lambda [multiplier units], tau
[N m], dt [s], m [kg].
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from pin_dem.control import baseline_law, hinf_law
from pin_dem.control.hinf_law import HinfNumbers
from pin_dem.control.xp import ArrayNamespace


class ContactNumbers(NamedTuple):
    """The contact law's numbers (:class:`~control.contact_controller.ContactGains` and the
    controller's; floats and numpy arrays, or CasADi symbols of the same shapes)."""

    hinf: HinfNumbers           # p, k0 T, k_lambda, dt, the network and eq. (22)'s numbers
    k0: Any                     # [N s/m], one per x1 row (r,) or one for all
    k_i: Any                    # force integral gain [1/s]
    integral_max: Any           # bound on xi [multiplier units]
    lambda_min: Any             # push floor [multiplier units]
    k_n: Any                    # push per unit of phi off the surface
    d_n: Any                    # push per unit of phidot
    gamma_mu: Any               # friction adaptation rate
    mu_max: Any                 # friction estimate's bound [-]
    slip_speed: Any             # v_epsilon of the sliding direction [m/s]
    total_mass: Any             # the SM's total mass m [kg] (the CoM prediction)
    slides: Any                 # (n,) 1 on the rows of p_a that slide, 0 elsewhere
    coupled: bool = True        # J~ and the nominal model term (False: J_bar_aa, none)
    consistent: bool = True     # tangential terms through P (False: T, as eq. 19)
    com: bool = True            # predict the CoM's motion (False: c'' = 0)


class ContactState(NamedTuple):
    """What the law carries from one sample to the next."""

    Theta: Any      # (P,) network weights, eq. (22)
    xi: Any         # (m,) force integral [multiplier units]
    mu_hat: Any     # friction estimate [-] (a float in numpy, 1 x 1 in CasADi)
    cdot: Any       # (n,) predicted CoM velocity, p_a rows [m/s]


class ContactSample(NamedTuple):
    """One sample of the contact law."""

    tau: Any            # (n,) [N m]
    state: ContactState  # after dt
    s1: Any             # (r,) [m], eq. (9)
    s2: Any             # (r,) [m/s]
    lam_c: Any          # (m,) commanded multiplier
    lam_r: Any          # (m,) max(lambda^d, lambda_min)
    cddot: Any          # (n,) predicted CoM acceleration [m/s^2]
    projected: Any      # did the projection of eq. (22) act


#: (J~ or J_bar_aa, M~, C~_a, C~_u) of the nominal model: ``reduced(pdot_rel)`` with the
#: task rates relative to the CoM (the velocity estimate J^{-1} pdot_rel, "coupled"), or
#: ``reduced(None)`` for (J_bar_aa, M~, None, None) ("paper" map, no velocities)
Reduced = Callable[[Any], tuple[Any, Any, Any, Any]]


def step(xp: ArrayNamespace, num: ContactNumbers, x1: Any, x1dot: Any, x1d: Any,
         x1d_dot: Any, x1d_ddot: Any, lam: Any, lam_d: Any, L: Any, Ldot: Any, J_c: Any,
         phi: Any, pdot: Any, state: ContactState, Xi: Any, h: Any, reduced: Reduced,
         project: Callable[[Any], tuple[Any, Any]] | None = None) -> ContactSample:
    """tau and the state after dt (module doc, :mod:`control.contact_controller`).

    Args:
        xp: the array namespace.
        num: the law's numbers.
        x1: measured constrained coordinates [m] (eq. 5).
        x1dot: their rate [m/s].
        x1d: the reference x1^d [m].
        x1d_dot: its rate [m/s].
        x1d_ddot: its acceleration [m/s^2].
        lam: the measured multiplier.
        lam_d: the reference multiplier.
        L: (n, r) at the measured point on the nominal constraint (eq. 6).
        Ldot: (n, r) its rate along x1dot.
        J_c: (m, n) the constraint's Jacobian there.
        phi: (m,) the nominal constraint's value at the measured p_a (> 0 off the surface).
        pdot: (task_dim,) the measured task rates [pdot_u; pdot_a].
        state: the law's state now.
        Xi: (n, P) the network's regressor (:func:`control.hinf_law.network_term`).
        h: (n,) its output H = Xi Theta.
        reduced: the nominal model's reduced terms (:data:`Reduced`).
        project: the Z-metric projection for a matrix Z (numpy only; None: radial).
    """
    hn = num.hinf
    n = L.shape[0]
    nu = pdot.shape[0] - n
    s1, s2 = hinf_law.sliding_error(x1, x1dot, x1d, x1d_dot, hn.p)          # eq. (9)
    JcT = xp.asarray(J_c).T
    # 5. the CoM: m c'' = J_c^T lambda (position rows), predicted from the measured lambda
    cddot = (JcT @ lam) / num.total_mass if num.com else xp.zeros(n)
    cdot = state.cdot
    # 1. the model term on the Schur-reduced nominal model, relative to the CoM
    _, xr_dot, xr_ddot = baseline_law.reference_rates(x1dot, x1d_dot, x1d_ddot, s1, hn.p)
    if num.coupled:
        pdot_rel = xp.concat([pdot[:nu], pdot[nu:] - cdot])
        G, Mt, C_a, C_u = reduced(pdot_rel)
        b = baseline_law.model_term(Mt, C_a, C_u, L @ xr_dot - cdot,
                                    L @ xr_ddot + Ldot @ xr_dot - cddot, pdot[:nu])
    else:
        G, Mt, _, _ = reduced(None)
        b = xp.zeros(n)
    # 2. network and position feedback along the surface (eqs. 19, 22)
    if num.consistent:
        ML = Mt @ L
        b = b + ML @ xp.solve(L.T @ ML, L.T @ h - num.k0 * s2)
    else:
        b = b + (h - xp.asarray(hn.k0T) @ s2)
    # 4. friction compensation with the adapted mu_hat, the measured normal force
    lam_r = xp.maximum(lam_d, num.lambda_min)
    vt = (L @ xr_dot) * num.slides  # the sliding velocity: position rows only
    fc = JcT @ lam
    f_n = xp.sqrt(xp.dot(fc, fc))
    phi_f = (f_n / xp.sqrt(xp.dot(vt, vt) + num.slip_speed**2)) * vt
    b = b + state.mu_hat * phi_f
    # 3. force loop: floor, P + I, normal impedance (eq. 20 extended)
    phidot = xp.asarray(J_c) @ pdot[nu:]
    err = lam_r - lam
    lam_c0 = lam_r + hn.k_lambda * err + state.xi + num.k_n * xp.maximum(phi, 0.0) \
        + num.d_n * phidot
    lam_c = xp.maximum(lam_c0, 0.0)
    b = b - JcT @ lam_c
    tau = xp.solve(G, b)                                                    # eq. (23)
    # the state after dt: integral (anti-windup: frozen while clamped and still falling),
    # friction estimate, CoM rate, weights (eq. 22)
    grow = xp.where(xp.logical_and(lam_c0 < 0.0, err < 0.0), 0.0, err)
    xi = xp.minimum(xp.maximum(state.xi + (hn.dt * num.k_i) * grow, -num.integral_max),
                    num.integral_max)
    mu = state.mu_hat - hn.dt * num.gamma_mu * xp.dot(phi_f, L @ s2)
    mu_hat = xp.minimum(xp.maximum(mu, 0.0), num.mu_max)
    cdot_next = cdot + hn.dt * cddot
    if hn.W is None:
        Theta, projected = state.Theta, False
    else:
        Theta, projected = hinf_law.adaptive_step(xp, state.Theta, Xi, L, s2, hn.dt,
                                                  hn.Z_inv, hn.M_theta, hn.Z_matrix, project)
    return ContactSample(tau, ContactState(Theta, xi, mu_hat, cdot_next), s1, s2, lam_c, lam_r,
                         cddot, projected)
