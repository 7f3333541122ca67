r"""Reduced-order model of the constrained DEM (eq. 8), error coordinates (eq. 9), the terms of
the error dynamics (eq. 10), and the passive-row elimination used by the coupled variant.

From the active rows (7) of eq. (3), with pdot_a = L x1dot, pddot_a = L x1ddot + Ldot x1dot
and L^T J_c^T = 0:

.. math::
    \bar M_{ef} \ddot x_1 + \bar C_{ef} \dot x_1 + L^T E_u
        = L^T \bar J_{aa} \tau + L^T J_c^T \lambda + L^T \omega_x          \quad (8)

    \bar M_{ef} = L^T M_{efaa} L, \quad
    \bar C_{ef} = L^T (C_{efaa} L + M_{efaa} \dot L) = L^T C^L_{efaa}, \quad
    E_u = M_{efau} \ddot p_u + C_{efau} \dot p_u

Error coordinates s~1 = x1 - x1^d, s~2 = x1dot - x1dot^d + p s~1 (9) and

.. math::
    F_a = M_{efaa} L (\ddot x_1^d - p \dot{\tilde s}_1) + C^L_{efaa}(\dot x_1^d - p\tilde s_1)
                                                                             \quad (10)

so that M_bar s~2dot = -C_bar s~2 - L^T (F_a + E_u - J_bar_aa tau - omega_x).

(Sign of omega_x: eq. (8) has + L^T omega_x on the right, so it enters the bracket with a
minus; the paper prints "+ omega_x" there. No bound changes since omega_x is unknown and
enters only through its norm; the network's target is H_bar = F_a + E_u - omega_x.)

``td`` arguments are pin_dem ``TaskSpaceMass`` / ``TaskSpaceDynamics`` objects (any object
with the blocks M_efaa, C_efaa, ... as attributes works).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pin_dem.control import hinf_law
from pin_dem.control.constraints import Constraint
from pin_dem.control.xp import NUMPY_REFERENCE, ArrayNamespace

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ReducedOrderModel:
    """The matrices of eq. (8) at one state.

    Attributes:
        L, Ldot: constraint map and its rate (n x r), eq. (6).
        M_bar: L^T M_efaa L (r x r) [kg], symmetric positive definite.
        C_L: C_efaa^L = C_efaa L + M_efaa Ldot (n x r) [kg/s].
        C_bar: L^T C_efaa^L (r x r) [kg/s].
    """

    L: Array
    Ldot: Array
    M_bar: Array
    C_L: Array
    C_bar: Array


def reduced_order_model(td: Any, constraint: Constraint, x1: ArrayLike, x1dot: ArrayLike,
                        p_a: ArrayLike | None = None) -> ReducedOrderModel:
    """M_bar, C_bar of eq. (8) from the task-space blocks ``td.M_efaa``, ``td.C_efaa``."""
    L = constraint.L(x1, p_a)
    Ld = constraint.Ldot(x1, x1dot, p_a)
    Maa, Caa = np.asarray(td.M_efaa), np.asarray(td.C_efaa)
    M_bar = L.T @ Maa @ L
    C_L = Caa @ L + Maa @ Ld
    return ReducedOrderModel(L=L, Ldot=Ld, M_bar=0.5 * (M_bar + M_bar.T), C_L=C_L,
                             C_bar=L.T @ C_L)


def E_u(td: Any, pdot_u: ArrayLike, pddot_u: ArrayLike) -> Array:
    """E_u = M_efau pddot_u + C_efau pdot_u (n,), the passive coupling of eq. (7)."""
    return np.asarray(td.M_efau) @ np.asarray(pddot_u) + np.asarray(td.C_efau) @ np.asarray(
        pdot_u)


def tracking_errors(x1: Array, x1dot: Array, x1d: Array, x1d_dot: Array,
                    p: float) -> tuple[Array, Array]:
    """(s~1, s~2) of eq. (9): s~1 = x1 - x1^d [m], s~2 = s~1dot + p s~1 [m/s]
    (:func:`control.hinf_law.sliding_error`)."""
    return cast(tuple[Array, Array], hinf_law.sliding_error(x1, x1dot, x1d, x1d_dot, p))


def F_a(rom: ReducedOrderModel, M_efaa: ArrayLike, x1d_dot: Array, x1d_ddot: Array, s1: Array,
        s1dot: Array, p: float) -> Array:
    """F_a = M_efaa L (x1ddot^d - p s~1dot) + C_efaa^L (x1dot^d - p s~1) [N], eq. (10)."""
    return np.asarray(M_efaa) @ (rom.L @ (x1d_ddot - p * s1dot)) + rom.C_L @ (x1d_dot - p * s1)


@dataclass(frozen=True)
class PassiveElimination:
    r"""Passive rows of eq. (3) solved for pddot_u and substituted in the active rows.

    Passive rows (B_cu = 0): M_uu pddot_u + M_ua pddot_a + C_uu pdot_u + C_ua pdot_a =
    J_bar_ua tau + omega_u. Hence pddot_u = M_uu^{-1}(J_bar_ua tau - M_ua pddot_a - C_uu pdot_u
    - C_ua pdot_a + omega_u), and the active rows become

    .. math::
        \tilde M \ddot p_a + \tilde C_a \dot p_a + \tilde C_u \dot p_u
          = \tilde J \tau + J_c^T \lambda + \omega_a - M_{au} M_{uu}^{-1} \omega_u

    with the Schur-complement mass M~ = M_aa - M_au M_uu^{-1} M_ua, the effective input map
    J~ = J_bar_aa - M_au M_uu^{-1} J_bar_ua, C~_a = C_aa - M_au M_uu^{-1} C_ua and
    C~_u = C_au - M_au M_uu^{-1} C_uu. (C~ needs velocities: ``C_a``/``C_u`` are None when
    ``td`` is a TaskSpaceMass.)
    """

    J_tilde: Array
    M_tilde: Array
    C_a: Array | None
    C_u: Array | None


def passive_elimination(xp: ArrayNamespace, M_ef: Any, J_bar: Any, n_u: int, nb: int,
                        C_ef: Any = None) -> tuple[Any, Any, Any, Any]:
    """(J~, M~, C~_a, C~_u) of :class:`PassiveElimination` from the full M_ef, J_bar = J^{-T}
    (its active-joint columns from ``nb`` on) and C_ef (None: C~ not formed), over the array
    namespace ``xp`` (:mod:`control.xp`): the one source of the numpy and CasADi paths."""
    Muu, Mau = M_ef[:n_u, :n_u], M_ef[n_u:, :n_u]
    G = xp.solve(Muu, xp.hstack([M_ef[:n_u, n_u:], J_bar[:n_u, nb:]]))
    na = Mau.shape[0]
    Mt = M_ef[n_u:, n_u:] - Mau @ G[:, :na]
    Jt = J_bar[n_u:, nb:] - Mau @ G[:, na:]
    Ca = Cu = None
    if C_ef is not None:
        H = xp.solve(Muu, xp.hstack([C_ef[:n_u, n_u:], C_ef[:n_u, :n_u]]))
        Ca = C_ef[n_u:, n_u:] - Mau @ H[:, :na]
        Cu = C_ef[n_u:, :n_u] - Mau @ H[:, na:]
    return Jt, 0.5 * (Mt + Mt.T), Ca, Cu


def eliminate_passive(td: Any) -> PassiveElimination:
    """Schur-complement reduction of eq. (3) onto the controlled rows (see class doc) of a
    TaskSpaceMass or TaskSpaceDynamics (:func:`passive_elimination` on numpy)."""
    J = np.asarray(td.J)
    nb = J.shape[1] - (J.shape[0] - td.n_u)
    C_ef = getattr(td, "C_ef", None)
    Jt, Mt, Ca, Cu = passive_elimination(NUMPY_REFERENCE, np.asarray(td.M_ef),
                                         np.asarray(td.J_inv_T), td.n_u, nb,
                                         None if C_ef is None else np.asarray(C_ef))
    return PassiveElimination(J_tilde=Jt, M_tilde=Mt, C_a=Ca, C_u=Cu)
