r"""The baselines' laws (:mod:`control.baselines`), written once over the array namespace of
:mod:`control.xp`: the numpy controllers and the compiled period
(:mod:`sim.loop.compiled.law`) evaluate these functions.

Model-based H-infinity (:class:`~control.baselines.ModelBasedHinfController`): the nominal
Schur-reduced model supplies H_bar,

.. math::
    \tau = \tilde J^{-1}\,[\tilde M \ddot p_r + \tilde C_a \dot p_r + \tilde C_u \dot p_u
        - k_0 T \tilde s_2 - J_c^T \lambda_c],
    \quad \dot p_r = L \dot x_{1r}, \quad \ddot p_r = L \ddot x_{1r} + \dot L \dot x_{1r}

with the reference rates of eq. (9), x1dot_r = x1dot^d - p s~1, x1ddot_r = x1ddot^d - p
s~1dot. PD + force (:class:`~control.baselines.PDForceController`):
tau = J_am^T [-L (k_p s~1 + k_d s~1dot) - J_c^T lambda_c]. s~ (eq. 9), lambda_c (eq. 20) and
the bracket (eq. 23) are :mod:`control.hinf_law`'s.
"""

from __future__ import annotations

from typing import Any

from pin_dem.control import hinf_law
from pin_dem.control.hinf_law import HinfNumbers
from pin_dem.control.xp import ArrayNamespace


def reference_rates(x1dot: Any, x1d_dot: Any, x1d_ddot: Any, s1: Any,
                    p: Any) -> tuple[Any, Any, Any]:
    """(s~1dot [m/s], x1dot_r = x1dot^d - p s~1 [m/s], x1ddot_r = x1ddot^d - p s~1dot
    [m/s^2]): the reference rates that make s~2 = x1dot - x1dot_r (eq. 9)."""
    s1dot = x1dot - x1d_dot
    return s1dot, x1d_dot - p * s1, x1d_ddot - p * s1dot


def model_term(Mt: Any, C_a: Any, C_u: Any, pr_dot: Any, pr_ddot: Any, pdot_u: Any) -> Any:
    """M~ pddot_r + C~_a pdot_r + C~_u pdot_u (n,): H_bar of the nominal Schur-reduced model
    (:class:`~control.reduced_model.PassiveElimination`) along the reference rates."""
    return Mt @ pr_ddot + C_a @ pr_dot + C_u @ pdot_u


def model_based(xp: ArrayNamespace, num: HinfNumbers, x1: Any, x1dot: Any, x1d: Any,
                x1d_dot: Any, x1d_ddot: Any, lam: Any, lam_d: Any, L: Any, Ldot: Any,
                J_c: Any, pdot_u: Any, reduced: tuple[Any, Any, Any, Any]
                ) -> tuple[Any, Any, Any, Any]:
    """(tau [N m], s~1, s~2, lambda_c) of the model-based H-infinity baseline (module doc);
    ``reduced`` = (J~, M~, C~_a, C~_u) of the nominal model at the estimated rates, ``Ldot``
    L's rate along x1dot at the measured point."""
    s1, s2 = hinf_law.sliding_error(x1, x1dot, x1d, x1d_dot, num.p)          # eq. (9)
    lam_c = hinf_law.commanded_multiplier(lam, lam_d, num.k_lambda)          # eq. (20)
    _, xr_dot, xr_ddot = reference_rates(x1dot, x1d_dot, x1d_ddot, s1, num.p)
    Jt, Mt, C_a, C_u = reduced
    L = xp.asarray(L)
    h = model_term(Mt, C_a, C_u, L @ xr_dot, L @ xr_ddot + xp.asarray(Ldot) @ xr_dot, pdot_u)
    bracket = hinf_law.hinf_bracket(xp, h, num.k0T, s2, J_c, lam_c)
    return hinf_law.torque(xp, Jt, bracket), s1, s2, lam_c                   # eq. (23)


def pd_force(xp: ArrayNamespace, num: HinfNumbers, k_p: Any, k_d: Any, x1: Any, x1dot: Any,
             x1d: Any, x1d_dot: Any, lam: Any, lam_d: Any, L: Any, J_c: Any,
             J_am: Any) -> tuple[Any, Any, Any, Any]:
    """(tau [N m], s~1, s~2, lambda_c) of the PD + force baseline: k_p [N/m], k_d [N s/m],
    J_am = d p_a / d q_m (n, n) of the nominal model (``num.p`` = k_p / k_d, s~2 logged)."""
    s1, s2 = hinf_law.sliding_error(x1, x1dot, x1d, x1d_dot, num.p)          # eq. (9)
    lam_c = hinf_law.commanded_multiplier(lam, lam_d, num.k_lambda)          # eq. (20)
    s1dot = x1dot - x1d_dot
    f = -(xp.asarray(L) @ (k_p * s1 + k_d * s1dot)) - xp.asarray(J_c).T @ lam_c
    return J_am.T @ f, s1, s2, lam_c
