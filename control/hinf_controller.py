r"""The adaptive neural-network nonlinear H-infinity controller, eqs. (16)-(23).

.. math::
    \tau = G^{-1}\,[\,\Xi\Theta - k_0 T \tilde s_2 - J_c^T \lambda_c\,]      \quad (23)

    \dot\Theta = -Z^{-T}\Xi^T L \tilde s_2 \ (+\ projection)                     \quad (22)

with the error dynamics of eq. (10) (sign of omega_x corrected, see
:mod:`control.reduced_model`): M_bar s~2dot = -C_bar s~2 - L^T (F_a + E_u - J_bar_aa tau
- omega_x).

Two variants of the input map G, both kept:

``"paper"``: G = J_bar_aa, literally eqs. (18)-(23). The network is asked to learn
H_bar = F_a + E_u - omega_x (paper: + omega_x, see above), but E_u = M_efau pddot_u +
C_efau pdot_u is *not* independent of tau: the passive accelerations pddot_u follow from tau
through the passive rows of eq. (3).

``"coupled"``: G = J~ = J_bar_aa - M_efau M_efuu^{-1} J_bar_ua. Derivation: the passive rows
of eq. (3) (B_cu = 0) read M_uu pddot_u + M_ua pddot_a + C_uu pdot_u + C_ua pdot_a =
J_bar_ua tau + omega_u; solving for pddot_u and substituting into the active rows (7) gives

.. math::
    \tilde M \ddot p_a + \tilde C_a \dot p_a + \tilde C_u \dot p_u
      = (\bar J_{aa} - M_{au} M_{uu}^{-1} \bar J_{ua})\,\tau + J_c^T\lambda + \tilde\omega,
    \qquad \tilde M = M_{aa} - M_{au} M_{uu}^{-1} M_{ua}

(the Schur-complement reduction used for underactuated arms). In this form the coupling
term no longer contains tau, so the unknown term the network learns is a function of the
state and reference only, and J~ is the true instantaneous gain from tau to the controlled
accelerations. The law keeps the same s~, lambda_c and eq. (22); J~ and M_ef come from the
*nominal* model at the measured q (no velocities needed).

**The coupled variant is an engineering correction without the paper's proof.** Theorem 3.1
and criterion (21) are proved for the literal reduced model (8) only: the proof and the gain
design use the skew symmetry of Mdot_bar - 2 C_bar (r = 1: Mdot_bar = 2 C_bar), which holds
for M_bar = L^T M_efaa L, C_bar = L^T C^L_efaa but *not* for the Schur-reduced pair
(L^T M~ L, L^T (C~_a L + M~ Ldot)), and the Schur form keeps the extra term C~_u pdot_u
(``tests/test_control_reduced_model.py::test_schur_form_is_not_skew``). Its stability is
shown by simulation only (``pin-dem study variants``, ``pin-dem study workspace``).

With ``network=None`` the same law runs with Theta = 0 (the H-infinity baseline).
"""

from __future__ import annotations

from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pin_dem.control import hinf_law
from pin_dem.control.adaptive_law import AdaptiveLaw
from pin_dem.control.constraints import Constraint
from pin_dem.control.controller import ConstrainedController, LawGains, _ro_view
from pin_dem.control.measurement import Measurement
from pin_dem.control.network import NeuralNetwork
from pin_dem.control.reduced_model import eliminate_passive
from pin_dem.control.reference import Reference
from pin_dem.control.xp import NUMPY, NUMPY_REFERENCE, ArrayNamespace
from pin_dem.errors import ControllerError, DimensionError

Array = NDArray[np.float64]
Variant = Literal["paper", "coupled"]
VARIANTS = ("paper", "coupled")


def input_map(tm: Any, variant: str) -> Array:
    """G of eq. (23) on a task-space mass ``tm``: J_bar_aa ("paper") or J_bar_aa - M_au
    M_uu^{-1} J_bar_ua ("coupled"), :func:`control.hinf_law.input_map`."""
    if variant == "paper":
        return np.asarray(tm.J_bar_aa)
    if variant == "coupled":
        return cast(Array, hinf_law.input_map(NUMPY_REFERENCE, np.asarray(tm.J_bar_aa),
                                         tm.J_bar_ua, tm.M_efau, tm.M_efuu))
    raise ControllerError(f"unknown variant '{variant}', expected one of {VARIANTS}")


class AdaptiveNNHinfController(ConstrainedController):
    """Eqs. (22)-(23) with the network of eqs. (11)-(14).

    Args:
        model: nominal pin_dem DEMModel.
        constraint: nominal constraint (J_c, L, T).
        network: the network (input size 5 n, n outputs), or None for Theta = 0.
        gains: p, k0, k_lambda (paper: 1.5, 55, 0.5).
        Z: adaptation weight (paper: 1); M_theta: weight bound.
        dt: controller period [s]; variant: "paper" or "coupled"; Theta0: initial weights.
    """

    def __init__(self, model: Any, constraint: Constraint, network: NeuralNetwork | None,
                 gains: LawGains | None = None, Z: float | ArrayLike = 1.0,
                 M_theta: float = 100.0, dt: float = 1e-3, variant: Variant = "paper",
                 Theta0: ArrayLike | None = None) -> None:
        super().__init__(model, constraint, gains or LawGains(), dt)
        if variant not in VARIANTS:
            raise ControllerError(f"unknown variant '{variant}', expected one of {VARIANTS}")
        self.variant = variant
        self.network = network
        n = self.n
        if network is not None:
            if network.n != n or network.q != 5 * n:
                raise DimensionError("network (outputs, inputs)", (n, 5 * n),
                                     (network.n, network.q))
            self.law: AdaptiveLaw | None = AdaptiveLaw(network.n_params,
                                                       np.asarray(Z, dtype=float), M_theta)
            self._Theta0 = self.law.initial(Theta0)
            self._Theta = self._Theta0.copy()
            self._Xi = network.new_Xi()
            self._work = np.empty(network.n_params)
        else:
            self.law = None
            self._Theta0 = self._Theta = np.zeros(0)
            self._Xi = np.zeros((n, 0))
            self._work = np.zeros(0)
        self._Theta_ro = _ro_view(self._Theta)
        self._Xi_ro = _ro_view(self._Xi)  # Xi is written in place: one view serves
        self._x_e = np.zeros(5 * n)
        if self._affine:
            self._LT = np.ascontiguousarray(self._L_const.T)
            self._lift_c = constraint._lift(np.zeros(self.r))  # p_a^d at x1^d = 0
        self._h = np.zeros(n)
        self._nb = int(model.nq) - n
        self.projected = False
        #: the numbers of :func:`control.hinf_law.step`
        lw = self.law
        self._num = hinf_law.HinfNumbers(
            p=self.gains.p, k0T=self._k0T, k_lambda=self.gains.k_lambda, dt=self.dt,
            W=network._W if network is not None else None,
            b=network._b if network is not None else None,
            offsets=network.offsets if network is not None else (),
            Z_inv=lw.Z_inv if lw is not None else 0.0,
            M_theta=lw.M_theta if lw is not None else 0.0,
            Z_matrix=lw is not None and not lw._scalar)
        #: the Z-metric projection of a matrix Z (a scalar Z: the law's radial map)
        self._project = lw.projected_copy if lw is not None and not lw._scalar else None

    @property
    def Theta(self) -> Array:
        """Network weights (read-only view, updated in place)."""
        return self._Theta_ro

    @property
    def Xi(self) -> Array:
        """Regressor of the last step (read-only view)."""
        return self._Xi_ro

    @property
    def x_e(self) -> Array:
        """Network input of the last step, eq. (14) (read-only view)."""
        return _ro_view(self._x_e)

    def reset(self, meas0: Measurement, ref: Reference | None = None) -> None:
        """Clear the state; weights back to Theta0."""
        super().reset(meas0, ref)
        self._Theta[:] = self._Theta0
        self.projected = False

    def _network_input(self, meas: Measurement, reference: bool = False) -> tuple[Array, ...]:
        """(q_m, qdot_m, p_a^d, pdot_a^d, pddot_a^d), the parts of x_e (eq. 14): the
        reference lifted onto the nominal constraint, p_a^d = [x1^d; sigma(x1^d)],
        pdot_a^d = L x1dot^d, pddot_a^d = L x1ddot^d + Ldot x1dot^d (eqs. 5-6)."""
        c = self.constraint
        x1d, x1dd, x1ddd = self._x1d, self._x1d_dot, self._x1d_ddot
        q_m = meas.q[self._nb:]
        if self._affine and not reference:
            # constant L, Ldot = 0: [p_a^d - c; pdot_a^d; pddot_a^d] = [x1d; ..] L^T in one
            # product, with the lift p_a^d = L x1^d + c
            ref_a = self._x1ref @ self._LT
            return q_m, meas.qdot_m, ref_a[0] + self._lift_c, ref_a[1], ref_a[2]
        pad = c.lift(x1d, self.p_on[self._x2i])
        Ld = c.L(x1d, pad)
        return (q_m, meas.qdot_m, pad, Ld @ x1dd,
                Ld @ x1ddd + c.Ldot(x1d, x1dd, pad) @ x1dd)

    def _network_term(self, meas: Measurement, reference: bool = False) -> Array:
        """H = Xi(x_e) Theta with x_e = [q_m, qdot_m, p_a^d, pdot_a^d, pddot_a^d]
        (eqs. 11-14, :func:`control.hinf_law.network_term`); Xi and x_e kept."""
        if self.network is None:
            self._h[:] = 0.0
            return self._h
        self._x_e, Xi, self._h = hinf_law.network_term(
            NUMPY, self._num, self._network_input(meas, reference), self._Theta)
        self._Xi[:] = Xi  # the Xi property is a view of this buffer
        return self._h

    def _input_map(self, meas: Measurement) -> Array:
        """G of eq. (23) at the measured q from the fewest model terms: "paper" J_bar_aa =
        (J^{-T})[a, active] = (J^{-1})[active, a]^T; "coupled" from the task-space mass."""
        nu, nb = self.n_u, self._nb
        if self.variant == "paper":
            _, J_inv = self.model._task_jacobian_inverse(meas.q)  # trusted q (a measurement)
            return hinf_law.input_map(NUMPY, J_inv[nb:, nu:].T)
        tm = self.model.task_mass(meas.q)
        return hinf_law.input_map(NUMPY, tm.J_bar_aa, tm.J_bar_ua, tm.M_efau, tm.M_efuu)

    def _law(self, xp: ArrayNamespace, lam: Array, G: Array, h: Array) -> Array:
        """Eqs. (9), (20), (22), (23) of :func:`control.hinf_law.step` on the sensed
        quantities; weights advanced by dt, s~ and lambda_c kept."""
        out = hinf_law.step(xp, self._num, self.x1, self.x1dot, self._x1d, self._x1d_dot,
                           lam, self._lam_d, self.L, self.J_c, G, self._Theta,
                           self._Xi, h, self._project)
        if self.law is not None:
            self._Theta[:] = out.Theta_next
            self.projected = bool(out.projected)
        return self._store(out)

    def step(self, meas: Measurement, ref: Reference) -> Array:
        """Tau of eq. (23) for this sample, then Theta advanced by dt with eq. (22)."""
        self._read(meas, ref)
        h = self._network_term(meas)
        return self._law(NUMPY, meas.lam, self._input_map(meas), h)

    def step_reference(self, meas: Measurement, ref: Reference) -> Array:
        """The clear twin of :meth:`step`: checked constraint calls, :func:`input_map` on
        the task-space mass, ``numpy.linalg.solve``; the same law."""
        self._read_reference(meas, ref)
        tm = self.model.task_mass(meas.q)
        h = self._network_term(meas, reference=True)
        return self._law(NUMPY_REFERENCE, meas.lam, input_map(tm, self.variant), h)


class HinfController(AdaptiveNNHinfController):
    """Baseline: the same H-infinity law with the network switched off (Theta = 0)."""

    def __init__(self, model: Any, constraint: Constraint, gains: LawGains | None = None,
                 dt: float = 1e-3, variant: Variant = "paper") -> None:
        super().__init__(model, constraint, None, gains, dt=dt, variant=variant)


def literal_loop_gains(tm: Any, constraint: Constraint, p_a: ArrayLike) -> tuple[Array, Array]:
    """How the literal law's commands reach the plant, relative to their design (= I).

    With the true input map J~ the literal law applies G = J~ J_bar_aa^{-1} to its bracket.
    Returns (position gain L^T G T (r x r), force gain
    (J_c M~^{-1} J_c^T)^{-1} J_c M~^{-1} G J_c^T (m x m)). The coupled law has both = I. A
    position gain with an eigenvalue of negative real part reverses the k0 T s~2 feedback;
    k_lambda times a force gain above 1 makes the sampled force loop
    lambda_{k+1} = g_f (lambda^d - k_lambda (lambda_k - lambda^d)) + ... oscillate and diverge.
    """
    el = eliminate_passive(tm)
    G = el.J_tilde @ np.linalg.inv(np.asarray(tm.J_bar_aa))
    pa = np.asarray(p_a, dtype=float)
    x1 = pa[list(constraint.x1_index)]
    L, Jc, T = constraint.L(x1, pa), constraint.J_c(pa), constraint.T
    Mi = np.linalg.inv(el.M_tilde)
    gf = np.linalg.solve(Jc @ Mi @ Jc.T, Jc @ Mi @ G @ Jc.T)
    return L.T @ G @ T, gf
