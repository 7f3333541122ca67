r"""The contact controller: the paper's structure, made to hold a real (one-sided, frictional)
surface on a free-floating system.

It keeps what the paper builds (section 3): the reduced model's errors s~ (eq. 9), the
network H = Xi Theta (eqs. 11-14) with the projected adaptive law (eq. 22), the H-infinity
position term k0 s~2 (eq. 19) and a force term J_c^T lambda_c (eq. 20) in a bracket mapped to
the joints by an input map (eq. 23). What it changes, each derived below and switchable for
the ablation of ``pin-dem study contact``:

1. **Input map and model term** (``coupled``). The bracket is mapped by
   J~ = J_bar_aa - M_au M_uu^{-1} J_bar_ua, the true instantaneous gain from tau to the
   controlled accelerations (the Schur reduction of eq. 3, :mod:`control.hinf_controller`),
   and the nominal Schur-reduced model supplies the known part of H_bar:
   h = M~ pddot_r + C~_a pdot_r + C~_u pdot_u (as :class:`~control.baselines.
   ModelBasedHinfController`); the network learns the rest. With the paper's map J_bar_aa a
   push command first pulls (the force-loop gain is -0.27 at the shipped start).

2. **Dynamically consistent tangential terms.** The paper applies u_P = k0 T s~2 along the x1
   task axes. On the constrained system every bracket term b moves the multiplier by
   -(J_c M~^{-1} J_c^T)^{-1} J_c M~^{-1} b; for the paper's line T = [1; 0] has a normal
   component, so a 1 mm/s velocity error moves lambda by about 0.05: more than the whole
   pressing force. Here the position feedback and the network act through
   P = M~ L (L^T M~ L)^{-1} (acceleration-level along the surface, J_c M~^{-1} P = 0 since
   J_c L = 0, eq. 6): the reduced dynamics see the same L^T b = -k0 s~2 + L^T H (L^T T = I),
   the normal force sees nothing.

3. **Force loop with integral action, a floor and a normal impedance.** With J~ the sampled
   force loop has gain 1: lambda_{k+1} = lambda_c,k + e_k, e the leak of the model error. The
   command is

   .. math::
       \lambda_r = \max(\lambda^d, \lambda_{min}), \quad
       \lambda_c = \max(0,\ \lambda_r + k_\lambda (\lambda_r - \lambda) + \xi
                    + k_n \max(\phi, 0) + d_n \dot\phi), \quad
       \dot\xi = k_i (\lambda_r - \lambda)

   (eq. 20 plus an integral xi, clamped to +-``integral_max`` and frozen while lambda_c is
   clamped at 0: anti-windup). The floor lambda_min is the contact's preload: from a touch
   at zero force the leak of the first periods (the tangential model error times the
   reference acceleration) is of order 1e-4 while a smoothstep lambda^d is of order 1e-7, so
   a reference from zero cannot keep lambda >= 0 by feedback alone; the floor is applied from
   the first sample. phi (> 0 off the surface) and phidot = J_c pdot_a come from the camera
   and the nominal surface: if the end-effector lifts off, the push grows with the gap, and
   d_n damps the normal motion of a compliant contact.

4. **Friction.** The tangential force f_t = -mu |f_n| v_t / |v_t| survives the projection L^T
   of eq. (8) and, through M~^{-1}, also moves lambda. It is compensated in the bracket with
   an adapted mu_hat,

   .. math::
       b \mathrel{+}= \hat\mu\,\varphi_f, \quad
       \varphi_f = |J_c^T \lambda|\ \frac{L \dot x_{1r}}{\sqrt{|L \dot x_{1r}|^2 + v_\epsilon^2}},
       \quad \dot{\hat\mu} = -\gamma_\mu\, \varphi_f^T L \tilde s_2,
       \ \hat\mu \in [0, \mu_{max}]

   (the gradient law of eq. 22 for a one-parameter regressor entering the bracket as
   Xi Theta does; lambda is the measured multiplier, the sliding direction that of the
   reference rate xdot_1r = xdot_1^d - p s~1). The normal force is the measured one, not
   lambda_r: Coulomb's friction follows the force the surface carries, and on a compliant
   surface that one oscillates about lambda_r; compensated with lambda_r, the difference
   mu (lambda - lambda_r) reaches the normal direction through M~^{-1} and feeds the
   oscillation (UR5 on MuJoCo, mu = 0.3, elliptic cone, lambda_d = 0.2, 5 s: rms
   |lambda - lambda_d| 0.040 with lambda_r, growing to 0.16 while sliding; 0.018 with the
   measured lambda). Only the position rows of p_a slide: with more than three joints the
   held angles and the extra joints are left out of the sliding direction (with them, at
   the end of the travel, where the in-plane speed vanishes, phi_f pointed along the held
   wrist angles with the whole f_n and the xArm7 on the frictionless SM plant lost the
   contact at 2.88 s).

5. **The moving centre of mass.** The DEM's origin is the system's CoM, which the contact
   force accelerates: m c'' = f = J_c^T lambda (the barycentric split: the motion relative to
   the CoM obeys the DEM exactly). The surface is fixed in the inertial frame, so relative to
   the CoM the end-effector must accelerate by -c''. The controller predicts c'' from the
   measured lambda and the SM's total mass m (``total_mass``; None switches it off), integrates
   c' and uses relative velocities and accelerations in the model term and in the velocity
   estimate qdot = J^{-1}(pdot - [0; c']). No base rate is read.

6. **Arms with more than three joints** (:mod:`pin_dem.task_coords`). p_u is then the base
   attitude q_b and p_a = [position; held angles; extra joints], the surface a
   :class:`~control.constraints.PositionConstraint`: every term above keeps its form with
   these shapes. J_c^T lambda is zero on the held rows, so the CoM prediction moves the
   position rows only; pdot_u = qdot_b comes with the measured p (the camera's angular rate
   and the encoders); the held rows take their own gain ``LawGains.k0_held`` in the
   position feedback (the wrist's reduced inertia is far below the arm's mass).

The multiplier convention is the paper's (eq. 5): lambda > 0 is the surface pushing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pin_dem.control import contact_law
from pin_dem.control.constraints import Constraint
from pin_dem.control.controller import LawGains, _ro_view
from pin_dem.control.hinf_controller import AdaptiveNNHinfController
from pin_dem.control.measurement import Measurement
from pin_dem.control.network import NeuralNetwork
from pin_dem.control.reduced_model import eliminate_passive
from pin_dem.control.reference import Reference
from pin_dem.control.xp import NUMPY
from pin_dem.errors import ControllerError, PinDemError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ContactGains:
    """Gains of the additions of :mod:`control.contact_controller` (see its doc).

    Attributes:
        k_i: force integral gain [1/s].
        integral_max: bound on the force integral xi [multiplier units].
        lambda_min: push floor (preload) [multiplier units].
        k_n: push per unit of phi when off the surface [multiplier units / unit of phi].
        d_n: push per unit of phidot [multiplier units s / unit of phi].
        mu0: initial friction estimate [-]; gamma_mu: its adaptation rate; mu_max: its bound.
        slip_speed: v_epsilon of the smoothed sliding direction [m/s].
        coupled: use J~ and the nominal model term (False: the paper's J_bar_aa, no model).
        consistent: tangential terms through P = M~ L (L^T M~ L)^{-1} (False: T, as eq. 19).
        com: predict the CoM's motion from lambda (needs the controller's ``total_mass``).
    """

    k_i: float = 20.0
    integral_max: float = 0.05
    lambda_min: float = 2e-3
    k_n: float = 100.0
    d_n: float = 10.0
    mu0: float = 0.0
    gamma_mu: float = 2.0e4
    mu_max: float = 1.5
    slip_speed: float = 2e-3
    coupled: bool = True
    consistent: bool = True
    com: bool = True

    def __post_init__(self) -> None:
        for name in ("k_i", "integral_max", "lambda_min", "k_n", "d_n", "mu0", "gamma_mu",
                     "mu_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(v) or v < 0:
                raise PinDemError(f"contact gain {name} must be a finite number >= 0, got {v!r}")
        if not (math.isfinite(self.slip_speed) and self.slip_speed > 0):
            raise PinDemError(f"contact gain slip_speed must be positive, got {self.slip_speed}")
        if self.mu0 > self.mu_max:
            raise PinDemError(f"contact gain mu0 = {self.mu0} exceeds mu_max = {self.mu_max}")


class ContactController(AdaptiveNNHinfController):
    """The contact controller (see module doc).

    Args:
        model: nominal pin_dem DEMModel.
        constraint: nominal constraint (the surface the controller believes in).
        network: the network of eqs. (11)-(14), or None (no learned term).
        gains: p [1/s], k0 [N s/m], k_lambda [-] (eqs. 9, 19, 20).
        contact: the additions' gains (:class:`ContactGains`).
        total_mass: the SM's total mass m [kg] (CoM prediction; None: off).
        Z: adaptation weight, as :class:`~control.hinf_controller.AdaptiveNNHinfController`.
        M_theta: bound on ||Theta||, as there.
        dt: controller period [s], as there.
        Theta0: initial weights, as there.
    """

    def __init__(self, model: Any, constraint: Constraint, network: NeuralNetwork | None,
                 gains: LawGains | None = None, contact: ContactGains | None = None,
                 total_mass: float | None = None, Z: float | ArrayLike = 1.0,
                 M_theta: float = 100.0, dt: float = 1e-3,
                 Theta0: ArrayLike | None = None) -> None:
        cg = contact or ContactGains()
        super().__init__(model, constraint, network, gains, Z=Z, M_theta=M_theta, dt=dt,
                         variant="coupled" if cg.coupled else "paper", Theta0=Theta0)
        if total_mass is not None and not (math.isfinite(total_mass) and total_mass > 0):
            raise ControllerError(f"total_mass must be positive [kg], got {total_mass}")
        if cg.com and total_mass is None:
            raise ControllerError("the CoM prediction (contact.com) needs the SM's total mass")
        self.contact = cg
        self.total_mass = total_mass
        m, n = self.m, self.n
        self._xi = np.zeros(m)  # force integral [multiplier units]
        self.mu_hat = float(cg.mu0)
        self._cdot = np.zeros(n)  # predicted CoM velocity, p_a rows [m/s]
        self._cddot = np.zeros(n)
        self._lam_r = np.zeros(m)
        # the rows of p_a that slide on the surface (item 4): its position rows; with more
        # than three joints p_a also holds angles and joints, which do not slide
        self._slides = np.zeros(n)
        self._slides[: 3 if getattr(model, "base_rooted", False) else n] = 1.0
        self._cdot_ro = _ro_view(self._cdot)
        self._xi_ro = _ro_view(self._xi)
        #: the numbers of :func:`control.contact_law.step`
        self._cnum = contact_law.ContactNumbers(
            hinf=self._num, k0=self._k0, k_i=cg.k_i, integral_max=cg.integral_max,
            lambda_min=cg.lambda_min, k_n=cg.k_n, d_n=cg.d_n, gamma_mu=cg.gamma_mu,
            mu_max=cg.mu_max, slip_speed=cg.slip_speed,
            total_mass=total_mass if total_mass is not None else 1.0, slides=self._slides,
            coupled=cg.coupled, consistent=cg.consistent,
            com=cg.com and total_mass is not None)

    @property
    def com_velocity(self) -> Array:
        """Predicted CoM velocity c' (position rows of p_a) [m/s] (read-only view)."""
        return self._cdot_ro

    @property
    def force_integral(self) -> Array:
        """The force integral xi [multiplier units] (read-only view)."""
        return self._xi_ro

    def reset(self, meas0: Measurement, ref: Reference | None = None) -> None:
        """Clear the state: weights to Theta0, xi = 0, mu_hat = mu0, c' = 0."""
        super().reset(meas0, ref)
        self._xi[:] = 0.0
        self._cdot[:] = 0.0
        self._cddot[:] = 0.0
        self.mu_hat = float(self.contact.mu0)

    def _reduced(self, q: Array) -> contact_law.Reduced:
        """The nominal model's reduced terms at the measured q (:data:`contact_law.Reduced`):
        J~, M~, C~_a, C~_u at the velocity estimate qdot = J^{-1} pdot_rel, or J_bar_aa and
        M~ without velocities."""
        def reduced(pdot_rel: Array | None) -> tuple[Any, Any, Any, Any]:
            if pdot_rel is None:
                tm = self.model.task_mass(q)
                return np.asarray(tm.J_bar_aa), eliminate_passive(tm).M_tilde, None, None
            _, J_inv = self.model._task_jacobian_inverse(q)  # trusted q (a measurement)
            el = eliminate_passive(self.model.task_dynamics(q, J_inv @ pdot_rel))
            return el.J_tilde, el.M_tilde, el.C_a, el.C_u
        return reduced

    def step(self, meas: Measurement, ref: Reference) -> Array:
        """Tau for this sample (module doc, items 1-5), then Theta (eq. 22), xi, mu_hat and
        c' advanced by dt: :func:`control.contact_law.step` on numpy."""
        self._read(meas, ref)
        h = self._network_term(meas)
        c = self.constraint
        p_a = meas.p[self.n_u:]
        Ldot = c.Ldot(self.x1, self.x1dot, self.p_on) if self.contact.coupled else None
        phi = c._phi(p_a) if self._affine else c.phi(p_a)
        state = contact_law.ContactState(self._Theta, self._xi, self.mu_hat, self._cdot)
        out = contact_law.step(NUMPY, self._cnum, self.x1, self.x1dot, self._x1d,
                               self._x1d_dot, self._x1d_ddot, meas.lam, self._lam_d, self.L,
                               Ldot, self.J_c, phi, meas.pdot, state, self._Xi, h,
                               self._reduced(meas.q), self._project)
        nxt = out.state
        self._s1[:], self._s2[:] = out.s1, out.s2
        self._lam_c[:] = out.lam_c
        self._lam_r[:] = out.lam_r
        self._cddot[:] = out.cddot
        self._xi[:] = nxt.xi
        self.mu_hat = float(nxt.mu_hat)
        self._cdot[:] = nxt.cdot
        if self.law is not None:
            self._Theta[:] = nxt.Theta
            self.projected = bool(out.projected)
        return self._finish(out.tau)

    def step_reference(self, meas: Measurement, ref: Reference) -> Array:
        """The law has one path (no fast copy): :meth:`step`."""
        return self.step(meas, ref)
