r"""Common interface of every controller and the shared machinery of the constrained laws.

A :class:`Controller` is reset with a first measurement, then stepped once per controller
period ``dt`` [s] with a :class:`~control.measurement.Measurement` and a
:class:`~control.reference.Reference`; it returns the active-joint torques tau [N m] and keeps
its internal state (network weights Theta, errors s~, lambda_c) readable for logging.

:class:`ConstrainedController` computes, from the measurement only, the quantities every law
of section 3 needs:

.. math::
    x_1 = p_a[\text{x1}], \quad \tilde s = [x_1 - x_1^d;\ \dot x_1 - \dot x_1^d
      + p (x_1 - x_1^d)] \ (9), \quad
    \lambda_c = \lambda^d - k_\lambda (\lambda - \lambda^d) \ (20)

with L, J_c from the *nominal* constraint at the point [x1; sigma(x1)].
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pin_dem.control import hinf_law
from pin_dem.control.constraints import Constraint
from pin_dem.control.measurement import Measurement, check_measurement, is_trusted
from pin_dem.control.reference import Reference
from pin_dem.control.xp import NUMPY
from pin_dem.errors import ControllerError, DimensionError, PinDemError
from pin_dem.memo import remember

Array = NDArray[np.float64]


def _ro_view(a: Array) -> Array:
    v = a.view()
    v.setflags(write=False)
    return v


@dataclass(frozen=True)
class LawGains:
    """Gains of eqs. (9), (19), (20): p > 0 [1/s], k0 > 0 [N s/m], k_lambda >= 0 [-].

    ``k0_held`` > 0 [N m s/rad] is k0 on the held rows of x1 (the orientation angles and
    extra joints of a base-rooted p_a, :class:`~control.constraints.PositionConstraint`), one
    value for all or one per held row: their reduced inertia is the wrist's, two to five
    orders below the arm's mass, so a single k0 of 55 makes the sampled loop k0 dt / M_bar
    unstable there. None: k0 (eq. 19 with k0 = R^{-1} T11 diagonal, see :mod:`control.gains`).
    """

    p: float = 1.5
    k0: float = 55.0
    k_lambda: float = 0.5
    k0_held: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("p", "k0", "k_lambda"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise PinDemError(f"gain {name} must be a real number, got {v!r}")
        for name in ("p", "k0"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise PinDemError(f"gain {name} must be positive, got {v}")
        if not (np.isfinite(self.k_lambda) and self.k_lambda >= 0):
            raise PinDemError(f"gain k_lambda must be >= 0, got {self.k_lambda}")
        if self.k0_held is not None:
            held = np.atleast_1d(np.asarray(self.k0_held, dtype=float))
            if held.ndim != 1 or not held.size or not (np.all(np.isfinite(held))
                                                       and np.all(held > 0)):
                raise PinDemError(f"gain k0_held must be positive, got {self.k0_held}")

    def k0_rows(self, constraint: Constraint) -> Array:
        """k0 per x1 row (r,): k0, and ``k0_held`` on the held rows of a
        :class:`~control.constraints.PositionConstraint`."""
        k = np.full(constraint.r, float(self.k0))
        pos = getattr(constraint, "k", None)
        if pos is not None and self.k0_held is not None:
            rows = np.array(constraint.x1_index) >= pos
            held = np.atleast_1d(np.asarray(self.k0_held, dtype=float))
            if held.size not in (1, int(rows.sum())):
                raise PinDemError(f"gain k0_held needs 1 or {int(rows.sum())} values (one per "
                                  f"held row), got {held.size}")
            k[rows] = held
        return k


#: T (and for an affine constraint its constant L and J_c) by constraint (frozen): the
#: controllers of every setup that shares one (a gain sweep, a campaign) compute them once
_CONSTANTS: dict[int, tuple[Constraint, Array, Array | None, Array | None]] = {}


def _constraint_constants(constraint: Constraint) -> tuple[Array, Array | None, Array | None]:
    """(T, L, J_c) of ``constraint`` as read-only arrays (L, J_c: None unless affine, where
    they are constant: computed, and J_c's rank checked, at x1 = 0), once per constraint."""
    got = _CONSTANTS.get(id(constraint))
    if got is None or got[0] is not constraint:
        T = constraint.T
        T.setflags(write=False)
        L = Jc = None
        if constraint.is_affine:
            r, n = constraint.r, constraint.n
            L = _ro_view(constraint.L(np.zeros(r), np.zeros(n)))
            Jc = _ro_view(constraint.J_c(np.zeros(n)))
        # the constraint kept: its id names no other object while it is here
        got = remember(_CONSTANTS, id(constraint), (constraint, T, L, Jc))
    return got[1], got[2], got[3]


class Controller(ABC):
    """Abstract controller: ``reset(meas0)``, ``step(meas, ref) -> tau``, read-only state."""

    dt: float

    @abstractmethod
    def reset(self, meas0: Measurement, ref: Reference | None = None) -> None:
        """Start (or restart) from the first measurement: weights to their initial value;
        ``ref``, if given, is checked against the law's sizes."""

    @abstractmethod
    def step(self, meas: Measurement, ref: Reference) -> Array:
        """Torques tau [N m] (n_active,) for this sample; advances internal state by dt."""

    @property
    @abstractmethod
    def Theta(self) -> Array:
        """Network weights (read-only view; empty for laws without a network)."""

    @property
    @abstractmethod
    def s_tilde(self) -> Array:
        """Last error s~ = [s~1; s~2] (read-only view), eq. (9)."""

    @property
    @abstractmethod
    def lambda_c(self) -> Array:
        """Last commanded multiplier lambda_c (read-only view), eq. (20)."""


class ConstrainedController(Controller):
    """Shared sensing of the constrained laws (see module doc).

    Args:
        model: nominal pin_dem DEMModel (J, J_bar_aa, M_ef blocks).
        constraint: nominal constraint model (J_c, L, T).
        gains: p, k0, k_lambda.
        dt: controller period [s].
    """

    def __init__(self, model: Any, constraint: Constraint, gains: LawGains, dt: float) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise PinDemError(f"controller period dt must be positive, got {dt}")
        na = int(model.n_active)
        if constraint.n != na:
            raise ControllerError(
                f"constraint acts on n = {constraint.n} task variables but the model controls "
                f"{model.task_dim - model.n_u} (n_active = {na})")
        self.model = model
        self.constraint = constraint
        self.gains = gains
        self.dt = float(dt)
        self.n, self.m, self.r = na, constraint.m, constraint.r
        self.n_u = int(model.n_u)
        self._x1i = np.array(constraint.x1_index)
        self._x2i = np.array(constraint.x2_index)
        consts = _constraint_constants(constraint)
        self._T = consts[0]
        # buffers
        r, m, n = self.r, self.m, self.n
        #: x1^d, its rate and acceleration as the rows of one (3, r) buffer
        self._x1ref = np.zeros((3, r))
        self._x1d, self._x1d_dot, self._x1d_ddot = self._x1ref
        self._lam_d, self._lam_c = np.zeros(m), np.zeros(m)
        self._s = np.zeros(2 * r)
        self._s1, self._s2 = self._s[:r], self._s[r:]
        self._tau = np.zeros(n)
        self._bracket = np.zeros(n)
        self._ready = False
        self._ref_ok: Reference | None = None        # last reference whose sizes were checked
        self._s_ro, self._lam_c_ro, self._tau_ro = (_ro_view(self._s), _ro_view(self._lam_c),
                                                    _ro_view(self._tau))
        self._x1d_ro, self._lam_d_ro = _ro_view(self._x1d), _ro_view(self._lam_d)
        # per-step quantities (set by _sense)
        self.x1 = np.zeros(r)
        self.x1dot = np.zeros(r)
        self._p_on: Array | None = np.zeros(n)
        self.L = np.zeros((n, r))
        self.J_c = np.zeros((m, n))
        #: affine constraint: L and J_c are constant, computed (and checked) once here
        self._affine = bool(constraint.is_affine)
        if self._affine:
            L, Jc = consts[1], consts[2]
            assert L is not None and Jc is not None  # given for every affine constraint
            self._L_const, self._Jc_const = L, Jc
        #: x1 and x1dot read from p and pdot in one index each
        self._x1p = self.n_u + self._x1i
        #: k0 per x1 row (k0_held on the held orientation rows)
        self._k0: Array = gains.k0_rows(constraint)
        #: k0 T (n, r): the position gain of eq. (19) on s~2
        self._k0T = hinf_law.gain_matrix(self._T, self._k0)
        #: the numbers of the laws of :mod:`control.hinf_law` (no network here)
        self._num = hinf_law.HinfNumbers(p=gains.p, k0T=self._k0T, k_lambda=gains.k_lambda,
                                         dt=self.dt, W=None, b=None, offsets=(), Z_inv=0.0,
                                         M_theta=0.0)

    # ---- accessors ---------------------------------------------------------------------
    @property
    def s_tilde(self) -> Array:
        """[s~1; s~2] of the last step (read-only view)."""
        return self._s_ro

    @property
    def lambda_c(self) -> Array:
        """lambda_c of the last step (read-only view)."""
        return self._lam_c_ro

    @property
    def p_on(self) -> Array:
        """The point [x1; sigma(x1)] on the nominal constraint at the last step (an affine
        constraint evaluates it on demand: the fast step does not need it)."""
        if self._p_on is None:
            self._p_on = self.constraint._lift(self.x1)
        return self._p_on

    @p_on.setter
    def p_on(self, value: Array) -> None:
        self._p_on = value

    @property
    def x1d(self) -> Array:
        """x1^d of the last step's reference sample (read-only view) [m]."""
        return self._x1d_ro

    @property
    def lambda_d(self) -> Array:
        """lambda^d of the last step's reference sample (read-only view)."""
        return self._lam_d_ro

    @property
    def tau(self) -> Array:
        """Torques of the last step [N m] (read-only view)."""
        return self._tau_ro

    @property
    def Theta(self) -> Array:
        """No network: empty."""
        return np.zeros(0)

    @property
    def s1(self) -> Array:
        """s~1 (view)."""
        return self._s_ro[: self.r]

    @property
    def s2(self) -> Array:
        """s~2 (view)."""
        return self._s_ro[self.r:]

    # ---- shared steps ------------------------------------------------------------------
    def reset(self, meas0: Measurement, ref: Reference | None = None) -> None:
        """Check the measurement shapes (and ``ref``'s sizes, if given) and clear the state."""
        check_measurement(meas0, self.model.nq, self.n, self.model.task_dim, self.m)
        self._ref_ok = None
        if ref is not None:
            self._check_reference(ref)
        self._s[:] = 0.0
        self._lam_c[:] = 0.0
        self._tau[:] = 0.0
        self._ready = True

    def _check_reference(self, ref: Reference) -> None:
        """Ref's r (x1^d) and m (lambda^d) against the constraint's, once per reference."""
        if ref is self._ref_ok:
            return
        if not isinstance(ref, Reference):
            raise ControllerError(f"reference must be a control.Reference, got {type(ref)}")
        if (ref.r, ref.m) != (self.r, self.m):
            raise DimensionError("reference (r, m)", (self.r, self.m), (ref.r, ref.m))
        self._ref_ok = ref

    def _check_inputs(self, meas: Measurement, ref: Reference) -> None:
        """Shapes of a user-built measurement (skipped for :meth:`Measurement.trusted`) and
        the reference's sizes (on its first use)."""
        if not self._ready:
            raise ControllerError("step() called before reset()")
        if not is_trusted(meas):
            check_measurement(meas, self.model.nq, self.n, self.model.task_dim, self.m)
        if ref is not self._ref_ok:
            self._check_reference(ref)

    def _sense(self, meas: Measurement, ref: Reference) -> None:
        """x1, x1dot, references, L, J_c (:meth:`_read`), then s~ (eq. 9) and lambda_c
        (eq. 20) from :mod:`control.hinf_law`."""
        self._read(meas, ref)
        self._errors(meas.lam)

    def _sense_reference(self, meas: Measurement, ref: Reference) -> None:
        """The clear twin of :meth:`_sense` (checked constraint calls at every step)."""
        self._read_reference(meas, ref)
        self._errors(meas.lam)

    def _errors(self, lam: Array) -> None:
        """s~ (eq. 9) and lambda_c (eq. 20) into their buffers."""
        g = self.gains
        self._s1[:], self._s2[:] = hinf_law.sliding_error(self.x1, self.x1dot, self._x1d,
                                                     self._x1d_dot, g.p)       # eq. (9)
        self._lam_c[:] = hinf_law.commanded_multiplier(lam, self._lam_d, g.k_lambda)  # eq. (20)

    def _read(self, meas: Measurement, ref: Reference) -> None:
        """x1, x1dot, the reference sample, L and J_c from ``meas`` and ``ref``.

        For an affine constraint L and J_c are the constants of ``__init__`` and p_on comes
        from the closed-form lift; otherwise this is :meth:`_read_reference`.
        """
        if not (self._affine and self._ready):
            self._read_reference(meas, ref)
            return
        if not (is_trusted(meas) and ref is self._ref_ok):
            self._check_inputs(meas, ref)
        self.x1 = meas.p[self._x1p]
        self.x1dot = meas.pdot[self._x1p]
        ref.fill(meas.t, self._x1d, self._x1d_dot, self._x1d_ddot, self._lam_d)
        self._p_on = None
        self.L = self._L_const
        self.J_c = self._Jc_const

    def _read_reference(self, meas: Measurement, ref: Reference) -> None:
        """The clear twin of :meth:`_read` (checked constraint calls at every step)."""
        self._check_inputs(meas, ref)
        p, pdot = meas.p, meas.pdot
        nu = self.n_u
        p_a = p[nu:]
        self.x1 = p_a[self._x1i]
        self.x1dot = pdot[nu:][self._x1i]
        ref.fill(meas.t, self._x1d, self._x1d_dot, self._x1d_ddot, self._lam_d)
        c = self.constraint
        self.p_on = c.lift(self.x1, p_a[self._x2i])
        self.L = c.L(self.x1, self.p_on)
        self.J_c = c.J_c(self.p_on)

    def _hinf_bracket(self, h: Array) -> Array:
        """H - k0 T s~2 - J_c^T lambda_c (n,), the bracket of eq. (23)
        (:func:`control.hinf_law.hinf_bracket`)."""
        b = self._bracket
        b[:] = hinf_law.hinf_bracket(NUMPY, h, self._k0T, self.s2, self.J_c, self._lam_c)
        return b

    def _store(self, sample: hinf_law.LawSample) -> Array:
        """Keep a law sample's s~ and lambda_c; its checked torque (:meth:`_finish`)."""
        self._s1[:] = sample.s1
        self._s2[:] = sample.s2
        self._lam_c[:] = sample.lam_c
        return self._finish(sample.tau)

    def step_reference(self, meas: Measurement, ref: Reference) -> Array:
        """The slow, clear twin of :meth:`step` where a law has a fast path (regression tests,
        benchmarks); by default :meth:`step` itself."""
        return self.step(meas, ref)

    def _finish(self, tau: Array) -> Array:
        if not math.isfinite(sum(tau.tolist())):  # NaN and inf propagate through the sum
            raise ControllerError(f"non-finite torque {tau}")
        self._tau[:] = tau
        return tau
