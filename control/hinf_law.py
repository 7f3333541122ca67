r"""The adaptive neural-network nonlinear H-infinity law of the paper, written once.

Every evaluation of the law runs this source: the controller's fast step and its clear twin
(:class:`~control.hinf_controller.AdaptiveNNHinfController`, ``step`` and ``step_reference``,
on the numpy namespaces of :mod:`control.xp`) and the compiled period
(:mod:`sim.loop.compiled.law`, on the CasADi namespace of :mod:`control.xp_casadi`). Each
function takes the namespace ``xp`` first; arithmetic, ``@``, ``.T`` and slicing are the
arrays' own. One controller sample, from the measured constrained coordinates to the torque
and the next weights:

.. math::
    \tilde s_1 = x_1 - x_1^d, \quad
    \tilde s_2 = \dot x_1 - \dot x_1^d + p\,\tilde s_1                        \quad (9)

    x_e = [q_m;\ \dot q_m;\ p_a^d;\ \dot p_a^d;\ \ddot p_a^d]                \quad (14)

    \Xi = \mathrm{blockdiag}\big(\tanh(W_k x_e + b_k)^T\big), \quad
    H = \Xi\,\Theta                                                         \quad (11, 12)

    \lambda_c = \lambda^d - k_\lambda (\lambda - \lambda^d)                   \quad (20)

    \tau = G^{-1}\,[\,\Xi\Theta - k_0 T \tilde s_2 - J_c^T \lambda_c\,]      \quad (23)

    \dot\Theta = -Z^{-1}\Xi^T L \tilde s_2 \ (+\ \text{projection})           \quad (22)

with G = J_bar_aa ("paper") or J_bar_aa - M_efau M_efuu^{-1} J_bar_ua ("coupled",
:func:`input_map`), L and J_c of the nominal constraint at the measured point, and Theta
advanced by explicit Euler over the controller period dt, projected on the ball ||Theta|| <=
M_theta (:mod:`control.adaptive_law` derives the projection). Units: x1 [m], x1dot [m/s],
lambda [multiplier units, N for a unit-normal surface], tau [N m], dt [s].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from pin_dem.control.xp import ArrayNamespace

#: "on the boundary" of the weight ball: ||Theta|| >= (1 - 1e-12) M_theta (eq. 22)
BOUNDARY = 1.0 - 1e-12


class HinfNumbers(NamedTuple):
    """The law's numbers (floats and numpy arrays, or CasADi symbols of the same shapes)."""

    p: Any                      # [1/s], eq. (9)
    k0T: Any                    # k0 T (n, r) [N s/m]: T of eq. (19) times k0, one k0 per
    #                             x1 row (its columns) or one for all (k0_rows)
    k_lambda: Any               # [-], eq. (20)
    dt: Any                     # controller period [s]
    W: Any                      # stacked hidden weights (sum p_k, 5 n); None: no network
    b: Any                      # stacked hidden biases (sum p_k,)
    offsets: tuple[int, ...]    # block k of Theta is Theta[offsets[k]:offsets[k + 1]]
    Z_inv: Any                  # learning rate Z^{-1}: scalar, or (P, P) with Z_matrix
    M_theta: Any                # radius of the weight ball
    Z_matrix: bool = False


class LawSample(NamedTuple):
    """One sample of the law (vectors 1-D in numpy, columns in CasADi)."""

    tau: Any            # (n,) [N m], eq. (23)
    Theta_next: Any     # (P,), eq. (22)
    Xi: Any             # (n, P), eq. (12)
    s1: Any             # (r,) [m], eq. (9)
    s2: Any             # (r,) [m/s]
    lam_c: Any          # (m,), eq. (20)
    projected: Any      # did the projection of eq. (22) act (numpy: bool)


def sliding_error(x1: Any, x1dot: Any, x1d: Any, x1d_dot: Any, p: Any) -> tuple[Any, Any]:
    """(s~1 [m], s~2 [m/s]) of eq. (9)."""
    s1 = x1 - x1d
    s2 = (x1dot - x1d_dot) + p * s1                                         # eq. (9)
    return s1, s2


def commanded_multiplier(lam: Any, lam_d: Any, k_lambda: Any) -> Any:
    """lambda_c = lambda^d - k_lambda (lambda - lambda^d), eq. (20)."""
    return lam_d - k_lambda * (lam - lam_d)                                 # eq. (20)


def network_input(xp: ArrayNamespace, q_m: Any, qdot_m: Any, p_ad: Any, pdot_ad: Any,
                  pddot_ad: Any) -> Any:
    """x_e = [q_m [rad], qdot_m [rad/s], p_a^d [m], pdot_a^d, pddot_a^d], eq. (14)."""
    return xp.concat([q_m, qdot_m, p_ad, pdot_ad, pddot_ad])                # eq. (14)


def regressor(xp: ArrayNamespace, W: Any, b: Any, offsets: Sequence[int], x_e: Any) -> Any:
    """Xi(x_e) = blockdiag(xi_1^T, ..., xi_n^T), xi_k = tanh(W_k x_e + b_k), eqs. (11)-(12)."""
    hidden = xp.tanh(xp.asarray(W) @ x_e + xp.asarray(b))                  # eq. (11)
    return xp.blockdiag_rows(hidden, offsets)                               # eq. (12)


def gain_matrix(T: Any, k0: Any) -> Any:
    """k0 T (n, r) [N s/m]: the position gain of eq. (19) on s~2, k0 a scalar or one per
    x1 row (r,) (the columns of T)."""
    return T * k0


def hinf_bracket(xp: ArrayNamespace, h: Any, k0T: Any, s2: Any, J_c: Any, lam_c: Any) -> Any:
    """H - k0 T s~2 - J_c^T lambda_c (n,), the bracket of eq. (23) (k0 T s~2: eq. 19)."""
    return h - xp.asarray(k0T) @ s2 - xp.asarray(J_c).T @ lam_c            # eq. (23)


def input_map(xp: ArrayNamespace, J_bar_aa: Any, J_bar_ua: Any = None, M_efau: Any = None,
              M_efuu: Any = None) -> Any:
    """G of eq. (23): J_bar_aa ("paper", the blocks of M_ef not given) or the passive rows
    eliminated, J_bar_aa - M_efau M_efuu^{-1} J_bar_ua ("coupled",
    :mod:`control.hinf_controller`)."""
    if M_efau is None:
        return J_bar_aa
    return J_bar_aa - M_efau @ xp.solve(M_efuu, J_bar_ua)


def torque(xp: ArrayNamespace, G: Any, bracket: Any) -> Any:
    """tau = G^{-1} bracket [N m], eq. (23)."""
    return xp.solve(G, bracket)                                             # eq. (23)


def adaptive_rate(xp: ArrayNamespace, Theta: Any, y: Any, Z_inv: Any, M_theta: Any,
                  Z_matrix: bool = False, dt: Any = 1.0) -> tuple[Any, Any]:
    """(dt Thetadot, projected?) of eq. (22) for the gradient y = Xi^T L s~2: -dt Z^{-1} y,
    made tangent to the sphere ||Theta|| = M_theta when it points outward there (the
    tangent map is linear: scaling by dt [s] before or after it is the same)."""
    d0 = (-dt) * (Z_inv @ y) if Z_matrix else (-dt * Z_inv) * y            # eq. (22)
    nrm2 = xp.dot(Theta, Theta)
    return xp.cond(nrm2 >= BOUNDARY**2 * M_theta**2,
                   lambda: _tangent_if_outward(xp, Theta, d0, Z_inv, Z_matrix),
                   lambda: (d0, False))


def _tangent_if_outward(xp: ArrayNamespace, Theta: Any, d0: Any, Z_inv: Any,
                        Z_matrix: bool) -> tuple[Any, Any]:
    """On the sphere: d0 - (Theta^T d0 / Theta^T Z^{-1} Theta) Z^{-1} Theta when d0 points
    outward (Theta^T d0 > 0), else d0 (eq. 22, :mod:`control.adaptive_law`)."""
    out = xp.dot(Theta, d0)

    def tangent() -> tuple[Any, Any]:
        ZiT = Z_inv @ Theta if Z_matrix else Z_inv * Theta
        return d0 - (out / xp.dot(Theta, ZiT)) * ZiT, True

    return xp.cond(out > 0.0, tangent, lambda: (d0, False))


def project_radial(xp: ArrayNamespace, Theta: Any, M_theta: Any) -> tuple[Any, Any]:
    """(Theta mapped onto ||Theta|| <= M_theta, moved?): the radial map, which is the
    projection in the Z metric for a scalar Z (:mod:`control.adaptive_law`)."""
    nrm = xp.sqrt(xp.dot(Theta, Theta))
    return xp.cond(nrm > M_theta, lambda: (Theta * (M_theta / nrm), True),
                   lambda: (Theta, False))


def adaptive_step(xp: ArrayNamespace, Theta: Any, Xi: Any, L: Any, s2: Any, dt: Any,
                  Z_inv: Any, M_theta: Any, Z_matrix: bool = False,
                  project: Callable[[Any], tuple[Any, Any]] | None = None) -> tuple[Any, Any]:
    """(Theta after one period dt [s], projected?): explicit Euler of eq. (22), then the
    projection onto the ball (radial, or ``project`` for a matrix Z: the Z-metric
    projection of :meth:`control.adaptive_law.AdaptiveLaw.project`, numpy only)."""
    y = Xi.T @ (xp.asarray(L) @ s2)                                         # Xi^T L s~2
    step, tangent = adaptive_rate(xp, Theta, y, Z_inv, M_theta, Z_matrix, dt)
    Th = Theta + step                                                       # Euler
    Th, moved = project_radial(xp, Th, M_theta) if project is None else project(Th)
    return Th, (tangent + moved) > 0


def network_term(xp: ArrayNamespace, num: HinfNumbers, network_in: Any,
                 Theta: Any) -> tuple[Any, Any, Any]:
    """(x_e, Xi, H = Xi Theta) of eqs. (11)-(14); ``network_in`` = (q_m [rad], qdot_m
    [rad/s], p_a^d [m], pdot_a^d, pddot_a^d). Without network (``num.W`` None): (None, an
    (n, 0) Xi, H = 0), the H-infinity baseline."""
    n = num.k0T.shape[0]
    if num.W is None:
        return None, xp.zeros(n, 0), xp.zeros(n)
    x_e = network_input(xp, *network_in)                                    # eq. (14)
    Xi = regressor(xp, num.W, num.b, num.offsets, x_e)                      # eqs. (11)-(12)
    return x_e, Xi, Xi @ Theta                                              # eq. (12)


def step(xp: ArrayNamespace, num: HinfNumbers, x1: Any, x1dot: Any, x1d: Any,
         x1d_dot: Any, lam: Any, lam_d: Any, L: Any, J_c: Any, G: Any, Theta: Any,
         Xi: Any, h: Any,
         project: Callable[[Any], tuple[Any, Any]] | None = None) -> LawSample:
    """One sample of the law (module doc): tau (eq. 23) and Theta after dt (eq. 22).

    Args:
        xp: the array namespace (:data:`control.xp.NUMPY`, ``xp_casadi.CASADI``...).
        num: gains, network and adaptation numbers.
        x1: measured constrained coordinates [m] (eq. 5).
        x1dot: their rate [m/s].
        x1d: the reference x1^d [m] at this sample.
        x1d_dot: its rate [m/s].
        lam: the measured multiplier lambda.
        lam_d: the reference multiplier lambda^d.
        L: (n, r), the nominal constraint's L at the measured point (eq. 6).
        J_c: (m, n), its Jacobian there.
        G: (n, n), the input map (:func:`input_map`).
        Theta: (P,), the weights now.
        Xi: (n, P), the network's regressor (:func:`network_term`).
        h: (n,), the network's output H = Xi Theta.
        project: the Z-metric projection for a matrix Z (numpy only; None: radial).
    """
    s1, s2 = sliding_error(x1, x1dot, x1d, x1d_dot, num.p)                 # eq. (9)
    lam_c = commanded_multiplier(lam, lam_d, num.k_lambda)                  # eq. (20)
    bracket = hinf_bracket(xp, h, num.k0T, s2, J_c, lam_c)
    tau = torque(xp, G, bracket)                                            # eq. (23)
    if num.W is None:  # no network: Theta stays (empty)
        Theta_next, projected = Theta, False
    else:                                                                   # eq. (22)
        Theta_next, projected = adaptive_step(xp, Theta, Xi, L, s2, num.dt, num.Z_inv,
                                              num.M_theta, num.Z_matrix, project)
    return LawSample(tau, Theta_next, Xi, s1, s2, lam_c, projected)
