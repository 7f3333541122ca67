r"""Baselines with the controller interface of :class:`~control.controller.Controller`.

* :class:`~control.hinf_controller.HinfController` (in ``hinf_controller``): eq. (23) with
  Theta = 0.
* :class:`ModelBasedHinfController`: the nominal reduced-order model supplies H_bar instead of
  the network. The passive accelerations in E_u depend on tau, so they are eliminated with
  the nominal passive rows of eq. (3) (see :class:`~control.reduced_model.PassiveElimination`):

  .. math::
      \tau = \tilde J^{-1}\,[\tilde M \ddot p_a^r + \tilde C_a \dot p_a^r
          + \tilde C_u \dot p_u - k_0 T \tilde s_2 - J_c^T \lambda_c],
      \quad \dot p_a^r = L(\dot x_1^d - p\tilde s_1),
      \quad \ddot p_a^r = L(\ddot x_1^d - p\dot{\tilde s}_1) + \dot L(\dot x_1^d - p\tilde s_1)

  i.e. J_bar_aa tau = F_a + E_u(tau) - k0 T s~2 - J_c^T lambda_c with F_a of eq. (10) and
  E_u = M_au pddot_u + C_au pdot_u evaluated with the pddot_u that this tau produces on the
  nominal model. C_ef needs the joint rates: qdot is estimated as J^{-1}(q) pdot with the
  nominal J (pdot measured); the base rates are never read.
* :class:`PDForceController`: plain task-space PD along the constraint plus the force term,
  mapped by the nominal Jacobian transpose of the arm:
  tau = J_am^T [-L (k_p s~1 + k_d s~1dot) - J_c^T lambda_c], J_am = d p_a / d q_m.

Both laws are written once in :mod:`control.baseline_law` (over the array namespace of
:mod:`control.xp`), which the compiled period evaluates too.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from pin_dem.control import baseline_law, hinf_law
from pin_dem.control.constraints import Constraint
from pin_dem.control.controller import ConstrainedController, LawGains
from pin_dem.control.measurement import Measurement
from pin_dem.control.reduced_model import eliminate_passive
from pin_dem.control.reference import Reference
from pin_dem.control.xp import NUMPY, NUMPY_REFERENCE
from pin_dem.errors import PinDemError

Array = NDArray[np.float64]


class ModelBasedHinfController(ConstrainedController):
    """Nominal-model H_bar + the H-infinity terms (see module doc)."""

    def __init__(self, model: Any, constraint: Constraint, gains: LawGains | None = None,
                 dt: float = 1e-3) -> None:
        super().__init__(model, constraint, gains or LawGains(), dt)

    def step(self, meas: Measurement, ref: Reference) -> Array:
        """Computed-torque term on the Schur-reduced nominal model + H-infinity terms
        (:func:`control.baseline_law.model_based`)."""
        self._read(meas, ref)
        v_est = self.model.joint_velocity_from_task(meas.q, meas.pdot)     # J^{-1} pdot
        el = eliminate_passive(self.model.task_dynamics(meas.q, v_est))
        assert el.C_a is not None and el.C_u is not None  # td carries velocities
        Ld = self.constraint.Ldot(self.x1, self.x1dot, self.p_on)
        tau, s1, s2, lam_c = baseline_law.model_based(
            NUMPY_REFERENCE, self._num, self.x1, self.x1dot, self._x1d, self._x1d_dot,
            self._x1d_ddot, meas.lam, self._lam_d, self.L, Ld, self.J_c,
            meas.pdot[: self.n_u], (el.J_tilde, el.M_tilde, el.C_a, el.C_u))
        return self._store(hinf_law.LawSample(tau, None, None, s1, s2, lam_c, False))


class PDForceController(ConstrainedController):
    """tau = J_am^T [-L (k_p s~1 + k_d s~1dot) - J_c^T lambda_c] (see module doc).

    Args:
        k_p: stiffness along the constraint [N/m]; k_d: damping [N s/m];
        k_lambda: force feedback gain (eq. 20).
    """

    def __init__(self, model: Any, constraint: Constraint, k_p: float = 200.0,
                 k_d: float = 40.0, k_lambda: float = 0.5, dt: float = 1e-3) -> None:
        if not (k_p > 0 and k_d > 0):
            raise PinDemError(f"PD gains must be positive, got k_p = {k_p}, k_d = {k_d}")
        # p is irrelevant to the PD law but s~2 is still logged with p = k_p / k_d
        super().__init__(model, constraint, LawGains(p=k_p / k_d, k0=k_d, k_lambda=k_lambda),
                         dt)
        self.k_p, self.k_d = float(k_p), float(k_d)
        self._nb = int(model.nv) - self.n

    def step(self, meas: Measurement, ref: Reference) -> Array:
        """Jacobian-transpose PD + force feedback (:func:`control.baseline_law.pd_force`)."""
        self._read(meas, ref)
        J = self.model.task_jacobian(meas.q)
        tau, s1, s2, lam_c = baseline_law.pd_force(
            NUMPY, self._num, self.k_p, self.k_d, self.x1, self.x1dot, self._x1d,
            self._x1d_dot, meas.lam, self._lam_d, self.L, self.J_c, J[self.n_u:, self._nb:])
        return self._store(hinf_law.LawSample(tau, None, None, s1, s2, lam_c, False))
