"""The evaluation before it was made cheap, frozen (a verbatim copy of
``sim/evaluation/tracking.py`` and of ``first_failure`` from ``sim/loop/compiled/checks.py``
as of commit 9db8c10): the slow twin :mod:`tests.test_evaluation_twin` holds the current code
to. Do not optimise this file: it is the reference."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pin_dem.control import CircleConstraint, Constraint, PositionConstraint
from pin_dem.errors import (
    ContactLost,
    ControllerError,
    SimulationDiverged,
    SingularConfigurationError,
)
from pin_dem.sim.evaluation.outcome import status_of_exception

Array = NDArray[np.float64]


def tracking_constraint(setup: Any) -> Constraint:
    """The constraint a run's tracking error is measured along: the plant's own surface when
    it differs from the controller's (``Setup.plant_constraint``, embedded in p_a as the
    controller's is), the controller's otherwise."""
    con, real = setup.constraint, getattr(setup, "plant_constraint", None)
    if real is None:
        return con  # type: ignore[no-any-return]
    if isinstance(con, PositionConstraint):
        return PositionConstraint(real, con.n)
    return real  # type: ignore[no-any-return]


def along_across(con: Constraint, p_a: Array, x1d: Array) -> tuple[Array, Array]:
    """(signed arc-length error along the constraint [m] (N,), distance across it [m] (N,)).

    The sign (r = 1) is that of ``x1 - x1^d``; for r > 1 the along error is a norm.
    Affine constraints (line, plane) take a vectorised path, equal to the per-sample loop
    (:func:`along_across_per_sample`, tested). A surface inside a larger p_a
    (:class:`~control.constraints.PositionConstraint`) is measured on the position rows: the
    held orientation is reported apart (``max_orientation_error_rad``)."""
    if isinstance(con, PositionConstraint):
        return along_across(con.inner, p_a[:, : con.k], x1d[:, : con.inner.r])
    if _hyperplane(con):
        return _along_across_affine(con, p_a, x1d)
    return along_across_per_sample(con, p_a, x1d)


def _hyperplane(con: Constraint) -> bool:
    """Whether ``con`` has a constant J_c and a straight tangent space (line, plane): the
    vectorised paths below apply."""
    return bool(con.is_affine) and not isinstance(con, CircleConstraint)


def _along_across_affine(con: Constraint, p_a: Array, x1d: Array) -> tuple[Array, Array]:
    """:func:`along_across` for phi(p_a) = J_c p_a + b: constant J_c, the tangent projector
    ``P = I - J_c^T (J_c J_c^T)^{-1} J_c`` and the lift ``p_a^d = sigma-lift(x1^d)`` affine in
    x1^d (built from r + 1 evaluations)."""
    N, n = p_a.shape
    if np.isfinite(p_a).all() and np.isfinite(x1d).all():  # the usual case: no masking
        ok = None
        pa, xd = p_a, x1d
    else:
        ok = np.isfinite(p_a).all(axis=1) & np.isfinite(x1d).all(axis=1)
        if not ok.any():
            return np.full(N, np.nan), np.full(N, np.nan)
        pa, xd = p_a[ok], x1d[ok]
    x2i, x1i = list(con.x2_index), list(con.x1_index)
    x2_guess = pa[0][x2i]
    Jc = np.asarray(con._jacobian(pa[0]), dtype=float)
    b = np.asarray(con._phi(np.zeros(n)), dtype=float)
    P = np.eye(n) - Jc.T @ np.linalg.solve(Jc @ Jc.T, Jc)
    r = x1d.shape[1]
    pd0 = np.asarray(con._lift(np.zeros(r), x2_guess), dtype=float)
    G = np.stack([np.asarray(con._lift(np.eye(r)[j], x2_guess), dtype=float) - pd0
                  for j in range(r)], axis=1)  # (n, r)
    if Jc.shape[0] == 1:  # one row: |phi| / |J_c| without the (N, 1) temporaries
        across_ok = np.abs(pa @ Jc[0] + b[0]) / math.sqrt(float(Jc[0] @ Jc[0]))
    else:
        across_ok = np.abs(pa @ Jc.T + b).max(axis=1) / float(np.linalg.norm(Jc, 2))
    d = (pa - xd @ G.T - pd0) @ P.T
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    if con.r == 1:
        dist = np.where(pa[:, x1i[0]] - xd[:, 0] >= 0, dist, -dist)
    if ok is None:
        return dist, across_ok
    along = np.full(N, np.nan)
    across = np.full(N, np.nan)
    along[ok] = dist
    across[ok] = across_ok
    return along, across


def along_across_per_sample(con: Constraint, p_a: Array, x1d: Array
                            ) -> tuple[Array, Array]:
    """:func:`along_across` one sample at a time (any constraint: the general path)."""
    N = p_a.shape[0]
    along = np.full(N, np.nan)
    across = np.full(N, np.nan)
    x2i = list(con.x2_index)
    x1i = list(con.x1_index)
    for k in range(N):
        pa = p_a[k]
        if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(x1d[k]))):
            continue
        Jc = con._jacobian(pa)
        across[k] = float(np.abs(con._phi(pa)).max()) / float(np.linalg.norm(Jc, 2))
        try:
            pd = con._lift(x1d[k], pa[x2i])
        except Exception:  # reference point off the constraint's chart: leave NaN
            continue
        if isinstance(con, CircleConstraint):
            a, b = pa - con.center, pd - con.center
            ang = float(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b))
            dist = con.radius * abs(ang)
        else:  # tangent part of p_a - p_a^d at p_a^d (exact for a line or plane)
            Jd = con._jacobian(pd)
            d = pa - pd
            d = d - Jd.T @ np.linalg.solve(Jd @ Jd.T, Jd @ d)
            dist = float(np.linalg.norm(d))
        if con.r == 1:
            e1 = float(pa[x1i][0] - x1d[k][0])
            dist = dist if e1 >= 0 else -dist
        along[k] = dist
    return along, across


def _affine_rows(con: Constraint, p_a: Array
                 ) -> tuple[Array | None, NDArray[np.bool_] | None]:
    """(constant J_c, mask of finite p_a rows or None when all are) for an affine constraint
    with at least one finite row; (None, None) otherwise (the per-sample paths)."""
    if not _hyperplane(con):
        return None, None
    finite = np.asarray(np.isfinite(p_a).all(axis=1), dtype=bool)
    if not finite.any():
        return None, None
    Jc = np.asarray(con._jacobian(p_a[int(np.argmax(finite))]), dtype=float)
    return Jc, (None if finite.all() else finite)


def contact_force_n(con: Constraint, p_a: Array, lam: Array) -> Array:
    """Signed contact force per constraint [N] (N, m): ``lambda_i |row i of J_c|``; NaN where
    p_a is not finite. Affine constraints take one product (constant J_c), equal to
    :func:`contact_force_n_per_sample` (tested)."""
    Jc, finite = _affine_rows(con, p_a)
    if Jc is None:
        return contact_force_n_per_sample(con, p_a, lam)
    out = lam * np.sqrt((Jc * Jc).sum(axis=1))
    if finite is not None:
        out[~finite] = np.nan
    return out


def contact_force_n_per_sample(con: Constraint, p_a: Array, lam: Array) -> Array:
    """:func:`contact_force_n` one sample at a time (any constraint)."""
    out = np.full(lam.shape, np.nan)
    for k in range(lam.shape[0]):
        if np.all(np.isfinite(p_a[k])):
            out[k] = lam[k] * np.linalg.norm(con._jacobian(p_a[k]), axis=1)
    return out


def distance_across(con: Constraint, p_a: Array, phi: Array) -> Array:
    """Distance to a constraint whose value ``phi`` (N, m) was logged (the plant's, the true
    surface): ``max_i |phi_i| / |J_c(p_a)|_2`` [m] per sample, NaN where p_a is not finite.
    Affine constraints take a vectorised path equal to
    :func:`distance_across_per_sample` (tested)."""
    Jc, finite = _affine_rows(con, p_a)
    if Jc is None:
        return distance_across_per_sample(con, p_a, phi)
    out = np.abs(phi).max(axis=1) / float(np.linalg.norm(Jc, 2))
    if finite is not None:
        out[~finite] = np.nan
    return out


def distance_across_per_sample(con: Constraint, p_a: Array, phi: Array) -> Array:
    """:func:`distance_across` one sample at a time (any constraint)."""
    out = np.full(p_a.shape[0], np.nan)
    for k in range(p_a.shape[0]):
        if np.all(np.isfinite(p_a[k])):
            Jc = con._jacobian(p_a[k])
            out[k] = float(np.abs(phi[k]).max()) / float(np.linalg.norm(Jc, 2))
    return out


def pulling_stats(t: Array, lam: Array) -> tuple[float, float]:
    """(fraction of samples where some multiplier pulls (lambda_i < 0), longest pulling
    interval [s], from the first pulling sample to the last of a consecutive run)."""
    if lam.shape[0] == 0:
        return float("nan"), float("nan")
    pull = np.any(lam < 0.0, axis=1)
    # the runs of pulling samples: first and last index of each (vectorised; one value per
    # run, reduced in order as a sample-by-sample scan would)
    edges = np.diff(np.concatenate(([0], pull.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    longest = functools.reduce(max, ((t[ends] - t[starts]) + dt).tolist(), 0.0)
    return float(pull.mean()), float(longest)


def first_failure(Y: np.ndarray, sl: dict[str, slice], sc: Any,
                   setup: Any) -> tuple[int, str] | None:
    """(number of samples to keep, error) at the first failing sample of a chunk, or None.

    As :func:`sim.loop.run.simulate`: a singular nominal Jacobian or a non-finite torque stops the
    controller before the sample is logged; non-finite state, drift and a near-singular plant
    Jacobian stop after it is logged, and so does a one-sided contact that would pull
    (``[contact] unilateral``: lambda below ``-pull_tolerance``, :class:`ContactLost`), in
    the Python loop's order (non-finite, drift, pull, singular)."""
    tol = setup.nominal.singular_tol
    pull_tol = -sc.contact.pull_tolerance if sc.contact.unilateral else -math.inf
    # the usual chunk passes every check: one reduction per check on the (samples, ny) rows
    # (a NaN fails each comparison, so it always takes the exact search below)
    Yc = Y.T
    if (np.isfinite(Yc[:, sl["tau"]]).all() and np.isfinite(Yc[:, sl["q"]]).all()
            and np.abs(Yc[:, sl["phi"]]).max() <= sc.sim.max_constraint_violation
            and Yc[:, sl["lam"]].min() >= pull_tol
            and Yc[:, sl["ratio_nominal"].start].min() >= tol
            and Yc[:, sl["ratio"].start].min() >= sc.sim.min_hadamard):
        return None
    tau, q, phi, lam = Y[sl["tau"]], Y[sl["q"]], Y[sl["phi"]], Y[sl["lam"]]
    rn, rp = Y[sl["ratio_nominal"]][0], Y[sl["ratio"]][0]
    det_nom = Y[sl["det_nominal"]][0]
    t = Y[sl["t"]][0]
    bad_ctrl = ~(np.isfinite(rn) & (rn >= tol)) | ~np.isfinite(tau).all(axis=0)
    bad_after = (~np.isfinite(q).all(axis=0) | (np.abs(phi).max(axis=0)
                 > sc.sim.max_constraint_violation) | (lam.min(axis=0) < pull_tol)
                 | (rp < sc.sim.min_hadamard))
    i_c = int(np.argmax(bad_ctrl)) if bad_ctrl.any() else Y.shape[1]
    i_a = int(np.argmax(bad_after)) if bad_after.any() else Y.shape[1]
    if i_c >= Y.shape[1] and i_a >= Y.shape[1]:
        return None
    exc: Exception
    if i_c <= i_a:
        k = i_c
        if not (np.isfinite(rn[k]) and rn[k] >= tol):
            # the coordinates the controller measured (the DEM's: on the SM plant they are
            # not the plant's q; sensor noise is not in the log)
            q_meas = Y[sl["q_dem"]][:, k]
            exc = SingularConfigurationError(q_meas, float(det_nom[k]), float(rn[k]), tol)
            if not np.isfinite(q[:, k]).all():  # a NaN state is not a singular one: the
                _, reason = status_of_exception(exc)  # step before it blew up (as
                return k, f"SimulationDiverged: {reason}"  # as sim.evaluation.outcome
        else:
            exc = ControllerError(f"non-finite torque {tau[:, k]}")
        return k, f"{type(exc).__name__}: {exc}"
    k = i_a
    if not np.isfinite(q[:, k]).all():
        why = "non-finite state or torque"
    elif np.abs(phi[:, k]).max() > sc.sim.max_constraint_violation:
        why = (f"constraint drift |phi| = {np.abs(phi[:, k]).max():.3e} m beyond "
               f"{sc.sim.max_constraint_violation:g} m")
    elif lam[:, k].min() < pull_tol:  # Assumption 3 broken (the message of sim.loop.run)
        lost = ContactLost(float(t[k]), f"the surface would pull: lambda = "
                           f"{np.array2string(lam[:, k], precision=4)} < "
                           f"-{sc.contact.pull_tolerance:g}", lam[:, k])
        return k + 1, f"ContactLost: {lost}"
    else:
        why = f"task Jacobian near singular (Hadamard ratio {rp[k]:.2e})"
    exc = SimulationDiverged(float(t[k]), why, q[:, k])
    return k + 1, f"{type(exc).__name__}: {exc}"
