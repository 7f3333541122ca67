r"""The controllers of :mod:`control` on CasADi symbols, for the compiled period.

The adaptive neural-network H-infinity law (:class:`AdaptiveNNHinfController` in both
variants, with or without network, scalar adaptation weight) is not re-expressed here: its
one source, :mod:`control.hinf_law`, is evaluated on the CasADi namespace
(:mod:`control.xp_casadi`) by :func:`step`, the same functions the controller's ``step`` and
``step_reference`` evaluate on numpy: s~ (eq. 9), lambda_c (eq. 20), x_e, Xi and H = Xi
Theta (eqs. 11-14), the input map G (J_bar_aa, or the passive rows eliminated: "coupled"),
tau (eq. 23) and Theta after one period (eq. 22). This module supplies what that law reads:
the numbers of a built controller (:class:`LawConstants`), the nominal model's J^{-1} and
M_ef at the measured q, and the CasADi twins of the constraints (line, plane, circle) and of
:class:`control.QuinticReference`; and the baselines :class:`ModelBasedHinfController` and
:class:`PDForceController` (their model and PD terms here, their s~, lambda_c and bracket
from :mod:`control.hinf_law`). ``tests/test_compiled.py`` holds the period to
``simulate(reference=True)`` to 1e-10.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from pin_dem.control import (
    CircleConstraint,
    LineConstraint,
    PlaneConstraint,
    PositionConstraint,
    baseline_law,
    hinf_law,
    reduced_model,
    xp,
    xp_casadi,
)
from pin_dem.control.hinf_law import HinfNumbers
from pin_dem.control.reduced_model import passive_elimination
from pin_dem.control.xp_casadi import CASADI
from pin_dem.dem import SINGULAR_TOL
from pin_dem.memo import remember
from pin_dem.sim.setup.build import Setup

#: the files of :mod:`control` this module evaluates (the compiled cache's key hashes them)
SOURCES = tuple(Path(m.__file__) for m in (hinf_law, baseline_law, reduced_model, xp,
                                           xp_casadi) if m.__file__)


@dataclass(frozen=True)
class LawConstants:
    """Numbers of the law, the constraint and the reference, read from a built setup."""

    law: str               # "adaptive_hinf" (with or without network), "pd_force",
    #                        "model_based"
    variant: str
    n: int
    n_u: int
    nb: int
    p: float
    k0: Any                # [N s/m] one for all, or one per x1 row (r,): k0_held
    k_lambda: float
    dt: float
    kind: str              # "hyperplane" (line, plane) or "circle"
    L: np.ndarray          # hyperplane: constant L, J_c
    T: np.ndarray
    Jc: np.ndarray
    normal: np.ndarray
    point: np.ndarray
    center: np.ndarray     # circle: centre [m], radius [m], branch +-1
    radius: float
    branch: int
    i1: tuple[int, ...]
    i2: int
    W: np.ndarray          # stacked hidden weights (sum p_k, 5 n), empty without network
    b: np.ndarray
    offsets: tuple[int, ...]
    Z_inv: float
    M_theta: float
    x1_start: np.ndarray
    x1_end: np.ndarray
    t0: float
    tf: float
    lam_d: np.ndarray
    lam_ramp: float
    singular_tol: float
    k_p: float = 0.0       # pd_force only
    k_d: float = 0.0
    ramped: bool = False   # lambda^d ramps in (lam_ramp > 0)

    @property
    def n_theta(self) -> int:
        return int(self.offsets[-1]) if self.offsets else 0

    @classmethod
    def from_setup(cls, setup: Setup) -> LawConstants:
        ctrl: Any = setup.controller
        con: Any = setup.constraint
        ref: Any = setup.reference
        sc = setup.scenario
        net, lw = getattr(ctrl, "network", None), getattr(ctrl, "law", None)
        r = con.r
        W = np.asarray(net._W) if net is not None else np.zeros((0, 5 * ctrl.n))
        b = np.asarray(net._b) if net is not None else np.zeros(0)
        offsets = tuple(net.offsets) if net is not None else ()
        lam_ramp = float(sc.reference.lambda_ramp)
        lam_d = np.asarray(sc.reference.lambda_d if lam_ramp > 0 else ref.lambda_d, float)
        kind = sc.controller.kind
        # k0 per x1 row (k0_held on the held rows of a base-rooted p_a), else one for all
        k0 = np.asarray(ctrl._k0, float) if isinstance(con, PositionConstraint) \
            else ctrl.gains.k0
        return cls(
            law=kind if kind in ("pd_force", "model_based") else "adaptive_hinf",
            k_p=float(getattr(ctrl, "k_p", 0.0)), k_d=float(getattr(ctrl, "k_d", 0.0)),
            variant=getattr(ctrl, "variant", "paper"), n=ctrl.n, n_u=ctrl.n_u,
            nb=int(ctrl.model.nv) - ctrl.n, p=ctrl.gains.p,
            k0=k0, k_lambda=ctrl.gains.k_lambda, dt=ctrl.dt,
            **_constraint_fields(con, r),
            W=W, b=b, offsets=offsets, Z_inv=float(lw.Z_inv) if lw is not None else 0.0,
            M_theta=float(lw.M_theta) if lw is not None else 0.0,
            x1_start=np.asarray(ref.x1_start), x1_end=np.asarray(ref.x1_end),
            t0=float(ref.t0), tf=float(ref.tf), lam_d=lam_d, lam_ramp=lam_ramp,
            ramped=lam_ramp > 0,
            singular_tol=float(getattr(setup.nominal, "singular_tol", SINGULAR_TOL)))

    def with_constraint(self, con: Any) -> LawConstants:
        """These constants with another constraint's numbers (e.g. the plant's real surface,
        tilted or offset from the one the controller knows: ``Setup.plant_constraint``)."""
        return dataclasses.replace(self, **_constraint_fields(con, con.r))

    def structure(self, fields: tuple[str, ...] | None = None) -> tuple[Any, ...]:
        """What shapes the law's graph: the structural fields and the shapes of the numeric
        ones (``fields``: :data:`NUMERIC` by default)."""
        fields = NUMERIC if fields is None else fields
        st = tuple((name, getattr(self, name)) for name in _structural())
        return st + tuple((k, np.shape(getattr(self, k))) for k in fields)

    def values(self, fields: tuple[str, ...] | None = None) -> np.ndarray:
        """The numeric fields (:data:`NUMERIC` by default) flattened in CasADi's
        column-major order (the inputs of :meth:`symbolic`)."""
        fields = NUMERIC if fields is None else fields
        return np.concatenate([np.asarray(getattr(self, k), dtype=float).ravel(order="F")
                               for k in fields])

    def symbolic(self, prefix: str = "",
                 fields: tuple[str, ...] | None = None) -> tuple[LawConstants, Any]:
        """(these constants with every numeric field a CasADi symbol of its shape, the
        vector of those symbols in :meth:`values` order): one graph for every gain,
        reference, constraint and network of this structure."""
        fields = NUMERIC if fields is None else fields
        syms: dict[str, Any] = {}
        for k in fields:
            shape = np.shape(getattr(self, k))
            rows, cols = (shape + (1, 1))[:2] if len(shape) < 2 else shape
            syms[k] = ca.SX.sym(prefix + k, rows, cols)
        vec = ca.vertcat(*[ca.vec(syms[k]) for k in fields])
        return dataclasses.replace(self, **syms), vec


#: the law's numbers that are inputs of the compiled period (the rest shapes its graph)
NUMERIC = ("p", "k0", "k_lambda", "dt", "L", "T", "Jc", "normal", "point", "center", "radius",
           "branch", "W", "b", "Z_inv", "M_theta", "x1_start", "x1_end", "t0", "tf", "lam_d",
           "lam_ramp", "k_p", "k_d")
#: the constraint's numbers among them (:meth:`LawConstants.with_constraint`)
CONSTRAINT_NUMERIC = ("L", "T", "Jc", "normal", "point", "center", "radius", "branch")


@functools.cache
def _structural() -> tuple[str, ...]:
    """The fields of :class:`LawConstants` that shape the graph (in field order)."""
    return tuple(f.name for f in dataclasses.fields(LawConstants)
                 if f.name not in NUMERIC and f.name != "singular_tol")


#: (L, T, J_c) of the line and plane constraints by (kind, normal, x1_index): the three are
#: constant on a hyperplane, functions of its normal and partition alone (not of its point:
#: ``control.constraints.hyperplane``), so a campaign's trials, whose surfaces differ by
#: their point, share them
_HYPERPLANE: dict[tuple[Any, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _c(a: Any) -> Any:
    """A numeric constant as a CasADi DM, a symbol as itself."""
    return ca.DM(a) if isinstance(a, np.ndarray) else a


def constraint_unsupported(con: Any) -> str | None:
    """Why the compiled law cannot trace ``con`` (None when it can): a line, plane or
    circle, or a line or plane inside :class:`~control.constraints.PositionConstraint` (the
    base-rooted task coordinates)."""
    if isinstance(con, PositionConstraint):
        if not isinstance(con.inner, (LineConstraint, PlaneConstraint)):
            return f"constraint {type(con.inner).__name__} inside the base-rooted task " \
                   "coordinates (compiled there: a line or a plane)"
        return None
    if not isinstance(con, (LineConstraint, PlaneConstraint, CircleConstraint)):
        return f"constraint {type(con).__name__}"
    return None


def _padded(con: Any, name: str, nc: int) -> np.ndarray:
    """A vector of the surface (normal, point, centre) in p_a's rows: a
    :class:`~control.constraints.PositionConstraint`'s inner one on the position rows, zero
    on the held ones (its phi, J_c and x2 = sigma(x1) keep their values: the zero rows add
    exact zeros)."""
    inner = con.inner if isinstance(con, PositionConstraint) else con
    out = np.zeros(nc)
    val = getattr(inner, name, None)
    if val is not None:
        val = np.asarray(val, float)
        out[:val.size] = val
    return out


def _constraint_fields(con: Any, r: int) -> dict[str, Any]:
    """The constraint's fields of :class:`LawConstants` (line, plane or circle; a line or
    plane in a base-rooted p_a, :func:`_padded`)."""
    nc = con.n
    affine = bool(con.is_affine)
    z = np.zeros(nc)
    key = (type(con), con.normal.tobytes(), tuple(con.x1_index), nc, r) \
        if type(con) in (LineConstraint, PlaneConstraint) else None
    got = None if key is None else _HYPERPLANE.get(key)
    if got is None:
        got = (np.asarray(con.L(np.zeros(r), z)) if affine else np.zeros((nc, r)),
               np.asarray(con.T), np.asarray(con.J_c(z)) if affine else np.zeros((1, nc)))
        if key is not None:
            for a in got:
                a.setflags(write=False)  # shared by every trial's constants
            remember(_HYPERPLANE, key, got)
    L, T, Jc = got
    return {"kind": "hyperplane" if affine else "circle", "L": L, "T": T, "Jc": Jc,
            "normal": _padded(con, "normal", nc),
            "point": _padded(con, "point", nc),
            "center": _padded(con, "center", nc),
            "radius": float(getattr(con, "radius", 0.0)),
            "branch": int(getattr(con, "branch", 1)),
            "i1": tuple(con.x1_index), "i2": int(con.x2_index[0])}


@dataclass
class LawOutput:
    """Symbols of one controller sample."""

    tau: Any
    Theta_next: Any
    Xi: Any
    s_tilde: Any
    x1: Any
    x1d: Any
    lam_d: Any
    ratio_nominal: Any
    det_nominal: Any


def quintic(K: LawConstants, t: Any) -> tuple[Any, Any, Any]:
    """(s, s', s'') of :func:`control.reference.quintic` on symbols."""
    T = K.tf - K.t0
    tau = ca.fmin(ca.fmax((t - K.t0) / T, 0.0), 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    inside = ca.logic_and(tau > 0.0, tau < 1.0)
    ds = ca.if_else(inside, 30.0 * tau**2 * (1.0 - tau) ** 2 / T, 0.0)
    dds = ca.if_else(inside, 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T**2, 0.0)
    return s, ds, dds


def reference(K: LawConstants, t: Any) -> tuple[Any, Any, Any, Any]:
    """x1^d, x1dot^d, x1ddot^d and lambda^d at t (the setup's QuinticReference)."""
    s, ds, dds = quintic(K, t)
    d = _c(K.x1_end) - _c(K.x1_start)
    x1d = d * s + _c(K.x1_start)
    if K.ramped:
        u = ca.fmin(ca.fmax(t / K.lam_ramp, 0.0), 1.0)
        lam_d = _c(K.lam_d) * (u * u * (3.0 - 2.0 * u))
    else:
        lam_d = _c(K.lam_d)
    return x1d, d * ds, d * dds, lam_d


def _join(K: LawConstants, x1: Any, x2: Any) -> Any:
    parts: list[Any] = [None] * (len(K.i1) + 1)
    for j, i in enumerate(K.i1):
        parts[i] = x1[j]
    parts[K.i2] = x2
    return ca.vertcat(*parts)


def lift(K: LawConstants, x1: Any) -> Any:
    """[x1; sigma(x1)] in p_a ordering: the hyperplane's closed form
    (``_Hyperplane._lift``) or the circle's branch (:meth:`CircleConstraint.sigma`)."""
    i1 = list(K.i1)
    if K.kind == "circle":
        c, i, j = K.center, K.i1[0], K.i2
        h2 = K.radius**2 - (x1[0] - c[i]) ** 2
        return _join(K, x1, c[j] + K.branch * ca.sqrt(h2))
    nu, p0 = K.normal, K.point
    x2 = p0[K.i2] - ca.dot(_c(nu[i1]), x1 - _c(p0[i1])) / nu[K.i2]
    return _join(K, x1, x2)


def constraint_phi(K: LawConstants, p_a: Any) -> Any:
    """phi(p_a), eq. (4): nu^T (p_a - p_0), or (|p_a - c|^2 - rho^2) / (2 rho)."""
    if K.kind == "circle":
        d = p_a - _c(K.center)
        return (ca.dot(d, d) - K.radius**2) / (2.0 * K.radius)
    return ca.dot(_c(K.normal), p_a - _c(K.point))


def constraint_jacobian(K: LawConstants, p_a: Any) -> Any:
    """J_c(p_a) (1, n): nu^T, or (p_a - c)^T / rho."""
    if K.kind == "circle":
        return ((p_a - _c(K.center)) / K.radius).T
    return _c(K.Jc)


def constraint_curvature(K: LawConstants, pdot_a: Any) -> Any:
    """H[pdot_a, pdot_a]: zero for a hyperplane, |pdot_a|^2 / rho for the circle."""
    if K.kind == "circle":
        return ca.dot(pdot_a, pdot_a) / K.radius
    return 0.0


def constraint_L(K: LawConstants, p_a: Any) -> Any:
    """L = [I; Gamma] (n, r) at a point of the constraint, Gamma = -A2^{-1} A1 (eq. 6)."""
    if K.kind != "circle":
        return _c(K.L)
    Jc = constraint_jacobian(K, p_a)
    gamma = -(Jc[0, K.i1[0]] / Jc[0, K.i2])
    return _join(K, ca.DM([1.0]), gamma)


def constraint_Ldot(K: LawConstants, x1dot: Any, p_a: Any) -> Any:
    """dL/dt along x1dot (n, r): A2 Gamma_dot = -(H . (L x1dot)) L (circle; zero for a
    hyperplane)."""
    if K.kind != "circle":
        return ca.DM.zeros(*K.L.shape)
    Jc = constraint_jacobian(K, p_a)
    L = constraint_L(K, p_a)
    Jcd = (ca.mtimes(L, x1dot) / K.radius).T
    gd = -(ca.mtimes(Jcd, L) / Jc[0, K.i2])
    return _join(K, ca.DM([0.0]), gd)


def _eliminate_passive(K: LawConstants, M_ef: Any, J_inv_T: Any,
                       C_ef: Any | None = None) -> tuple[Any, Any, Any, Any]:
    """(J~, M~, C~_a, C~_u): :func:`control.reduced_model.passive_elimination` on CasADi."""
    return passive_elimination(CASADI, M_ef, J_inv_T, K.n_u, K.nb, C_ef)


def numbers(K: LawConstants) -> HinfNumbers:
    """The numbers of :func:`control.hinf_law.step` from ``K`` (symbols or floats)."""
    net = K.n_theta > 0
    k0 = _c(K.k0)
    if getattr(k0, "numel", lambda: 1)() > 1:  # one k0 per x1 row: the columns of T
        k0T = ca.mtimes(_c(K.T), ca.diag(k0))
    else:
        k0T = hinf_law.gain_matrix(_c(K.T), k0)
    return HinfNumbers(p=K.p, k0T=k0T, k_lambda=K.k_lambda,
                       dt=K.dt, W=K.W if net else None, b=K.b if net else None,
                       offsets=K.offsets, Z_inv=K.Z_inv, M_theta=K.M_theta)


def step(K: LawConstants, t: Any, q: Any, qdot_m: Any, p: Any, pdot: Any, lam: Any,
         Theta: Any, J_nom: Any, M_nom: Any, rates: Any = None) -> LawOutput:
    """tau (eq. 23) and Theta after one period (eq. 22) from one measurement: the law of
    :func:`control.hinf_law.step` on CasADi symbols, with the constraint and the reference
    above; or a baseline (:mod:`control.baselines`)."""
    nu_, nb = K.n_u, K.nb
    i1 = list(K.i1)
    x1 = p[nu_:][i1]
    x1dot = pdot[nu_:][i1]
    x1d, x1d_dot, x1d_ddot, lam_d = reference(K, t)
    num = numbers(K)
    p_on = lift(K, x1)
    L = constraint_L(K, p_on)
    Jc = constraint_jacobian(K, p_on)
    network_in = None
    if K.n_theta:  # the reference on the constraint, for x_e (eq. 14)
        pad = lift(K, x1d)
        Ld = constraint_L(K, pad)
        pddd = ca.mtimes(Ld, x1d_ddot) + ca.mtimes(constraint_Ldot(K, x1d_dot, pad), x1d_dot)
        network_in = (q[nb:], qdot_m, pad, ca.mtimes(Ld, x1d_dot), pddd)
    _, Xi, h = hinf_law.network_term(CASADI, num, network_in, Theta)       # eqs. (11)-(14)
    J_inv = ca.inv(J_nom)
    det = ca.det(J_nom)
    norms = 1
    for i in range(J_nom.shape[0]):
        norms = norms * ca.norm_2(J_nom[i, :])
    ratio_nominal = ca.fabs(det) / norms
    if K.law == "model_based":  # control.baselines.ModelBasedHinfController
        v_est = ca.solve(J_nom, pdot)                                   # J^{-1} pdot
        C_nom, Jdot = rates(v_est)
        J_inv_T = J_inv.T
        M_ef = ca.mtimes([J_inv_T, M_nom, J_inv])
        M_ef = 0.5 * (M_ef + M_ef.T)
        C_ef = ca.mtimes([J_inv_T, C_nom - ca.mtimes([M_nom, J_inv, Jdot]), J_inv])  # eq. (3)
        tau, s1, s2, _ = baseline_law.model_based(
            CASADI, num, x1, x1dot, x1d, x1d_dot, x1d_ddot, lam, lam_d, L,
            constraint_Ldot(K, x1dot, p_on), Jc, pdot[:nu_],
            _eliminate_passive(K, M_ef, J_inv_T, C_ef))
        return LawOutput(tau, Theta, Xi, ca.vertcat(s1, s2), x1, x1d, lam_d, ratio_nominal,
                         det)
    if K.law == "pd_force":  # control.baselines.PDForceController
        tau, s1, s2, _ = baseline_law.pd_force(CASADI, num, K.k_p, K.k_d, x1, x1dot, x1d,
                                               x1d_dot, lam, lam_d, L, Jc, J_nom[nu_:, nb:])
        # the baseline inverts nothing: no singularity stop of its own (ratio 1)
        return LawOutput(tau, Theta, Xi, ca.vertcat(s1, s2), x1, x1d, lam_d, ca.SX(1.0),
                         det)
    J_inv_T = J_inv.T
    J_bar_aa = J_inv_T[nu_:, nb:]
    if K.variant == "paper":
        G = hinf_law.input_map(CASADI, J_bar_aa)
    else:  # coupled: the passive rows eliminated with the nominal M_ef = J^{-T} M J^{-1}
        M_ef = ca.mtimes([J_inv_T, M_nom, J_inv])
        M_ef = 0.5 * (M_ef + M_ef.T)
        G = hinf_law.input_map(CASADI, J_bar_aa, J_inv_T[:nu_, nb:], M_ef[nu_:, :nu_],
                               M_ef[:nu_, :nu_])
    out = hinf_law.step(CASADI, num, x1, x1dot, x1d, x1d_dot, lam, lam_d, L, Jc, G, Theta,
                        Xi, h)                                          # eqs. (9)-(23)
    return LawOutput(out.tau, out.Theta_next, Xi, ca.vertcat(out.s1, out.s2), x1, x1d, lam_d,
                     ratio_nominal, det)
