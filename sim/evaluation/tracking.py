"""Per-sample errors of a run in the quantities a reviewer quotes (arrays in, arrays out).

- Tracking error *along* the constraint: the arc length between the end-effector and its
  reference point ``p_a^d = (x1^d, sigma(x1^d))`` on the constraint (line: distance along the
  line, a factor ``|L| = sqrt(2)`` larger than ``x1 - x1^d`` on the paper's line; circle:
  ``rho`` times the angle; plane and other surfaces: the in-plane (tangent) part of
  ``p_a - p_a^d``).
  When the plant's surface is not the controller's (``[constraint] plant_tilt_rad`` /
  ``plant_offset_m``: a surface the controller does not know), the end-effector lies on the
  plant's surface and the reference point is the point of that surface with the commanded
  coordinates x1^d (:func:`tracking_constraint`): measured along the controller's surface
  instead, the error would count the surface's tilt over the travel and its offset, the same
  for every gain and every controller (0.95 mm RMS against 0.106 mm for ``paper_disturbed``
  on a surface tilted 0.017 rad and offset 1.9 mm).
- Error *across* the constraint: the distance ``|phi| / |J_c|`` [m] (first order). The plants
  hold phi = 0 by Baumgarte stabilisation: this is the simulator's doing, reported, not a
  control result.
- Contact: the multiplier lambda (positive = the surface pushes, eq. 5 with the plant's sign),
  its error ``lambda - lambda^d`` in multiplier units, and the contact force in N, signed
  (``lambda_i |J_c,i|``, the size of ``J_c^T lambda`` for one constraint).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pin_dem.control import CircleConstraint, Constraint, PositionConstraint
from pin_dem.control.constraints.hyperplane import _Hyperplane
from pin_dem.memo import remember
from pin_dem.sim.evaluation.columns import row_max, rows_finite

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


def along_error(con: Constraint, p_a: Array, x1d: Array, finite: bool | None = None
                ) -> Array:
    """The along part of :func:`along_across` alone (what the verdict and the metrics use:
    the distance across is not computed). ``finite``: True when the caller knows every
    entry of ``p_a`` and ``x1d`` finite (:func:`all_finite` of both: not checked again),
    None to check."""
    if isinstance(con, PositionConstraint):
        return along_error(con.inner, p_a[:, : con.k], x1d[:, : con.inner.r], finite)
    if _hyperplane(con):
        return _along_across_affine(con, p_a, x1d, across=False, finite=finite)[0]
    return along_across_per_sample(con, p_a, x1d)[0]


def _hyperplane(con: Constraint) -> bool:
    """Whether ``con`` has a constant J_c and a straight tangent space (line, plane): the
    vectorised paths below apply."""
    return bool(con.is_affine) and not isinstance(con, CircleConstraint)


def all_finite(a: Array) -> bool:
    """Whether every entry of a log block (N, k) is finite (one column at a time: faster than
    one pass over a strided block)."""
    return all(bool(np.isfinite(a[:, j]).all()) for j in range(a.shape[1]))


def _along_across_affine(con: Constraint, p_a: Array, x1d: Array, across: bool = True,
                         finite: bool | None = None) -> tuple[Array, Array]:
    """:func:`along_across` for phi(p_a) = J_c p_a + b: constant J_c, the tangent projector
    ``P = I - J_c^T (J_c J_c^T)^{-1} J_c`` and the lift ``p_a^d = sigma-lift(x1^d)`` affine in
    x1^d (built from r + 1 evaluations); the tangent part ``d = P (p_a - p_a^d)`` formed one
    column at a time (n and r are at most 3: short sums, no matrix products over the run).
    ``across=False``: the distance across is not computed (NaN); ``finite``: as
    :func:`along_error`."""
    N, n = p_a.shape
    if finite or (all_finite(p_a) and all_finite(x1d)):  # the usual case: no masking
        ok = None
        pa, xd = p_a, x1d
    else:
        ok = rows_finite(p_a) & rows_finite(x1d)
        if not ok.any():
            return np.full(N, np.nan), np.full(N, np.nan)
        pa, xd = p_a[ok], x1d[ok]
    x1i, Jc, P, pd0, G = _affine_parts(con, pa[0], x1d.shape[1])
    r = G.shape[1]
    e = []  # the columns of p_a - G x1^d - pd0 (p_a^d = pd0 + G x1^d), in that order
    for j in range(n):
        gx = None
        for k in range(r):
            g = float(G[j, k])
            if g != 0.0:
                # x * 1.0 is x, bit for bit: that product is not formed
                gk = xd[:, k] if g == 1.0 else xd[:, k] * g
                gx = gk if gx is None else gx + gk
        ej = pa[:, j] - gx if gx is not None else pa[:, j].copy()
        if pd0[j] != 0.0 or math.copysign(1.0, pd0[j]) < 0.0:
            ej -= pd0[j]  # (x - (+0.0) is x, bit for bit, -0.0 too: not formed)
        e.append(ej)
    sq = None  # |d|^2, d_i = sum_j P_ij e_j
    for i in range(n):
        di = None
        for j in range(n):
            if P[i, j] != 0.0:
                di = P[i, j] * e[j] if di is None else di + P[i, j] * e[j]
        if di is not None:
            sq = di * di if sq is None else sq + di * di
    dist = np.sqrt(sq) if sq is not None else np.zeros(pa.shape[0])
    if con.r == 1:
        i = x1i[0]
        # x1 - x1^d: the column e_i itself when it is p_a,i - 1 x1^d - 0 (the lift puts
        # x1^d at x1: G[i] = (1, 0..), pd0[i] = 0), the same floats
        same = G[i, 0] == 1.0 and not G[i, 1:].any() and pd0[i] == 0.0
        e1 = e[i] if same else pa[:, i] - xd[:, 0]
        dist = np.where(e1 >= 0, dist, -dist)
    if across:
        b = np.asarray(con._phi(np.zeros(n)), dtype=float)
        if Jc.shape[0] == 1:  # one row: |phi| / |J_c| without the (N, 1) temporaries
            across_ok = np.abs(pa @ Jc[0] + b[0]) / math.sqrt(float(Jc[0] @ Jc[0]))
        else:
            across_ok = np.abs(pa @ Jc.T + b).max(axis=1) / float(np.linalg.norm(Jc, 2))
    else:
        across_ok = None
    if ok is None:
        return dist, np.full(N, np.nan) if across_ok is None else across_ok
    along = np.full(N, np.nan)
    across_out = np.full(N, np.nan)
    along[ok] = dist
    if across_ok is not None:
        across_out[ok] = across_ok
    return along, across_out


#: the constant parts of a hyperplane's affine maps (:func:`_affine_parts`), by its
#: numbers: a campaign's trials share the controller's surface
_AFFINE: dict[tuple[Any, ...], tuple[list[int], Array, Array, Array, Array]] = {}


def _affine_parts(con: Constraint, pa0: Array, r: int
                  ) -> tuple[list[int], Array, Array, Array, Array]:
    """(x1 index, J_c, tangent projector P, lift offset pd0, lift matrix G (n, r)) of an
    affine constraint (the lift evaluated from the first sample's x2 as guess, which a
    line or plane's closed-form lift does not use: cached by its numbers then)."""
    key = None
    if isinstance(con, _Hyperplane):
        key = (type(con), con.point.tobytes(), con.normal.tobytes(), con.x1_index, r)
        hit = _AFFINE.get(key)
        if hit is not None:
            return hit
    n = pa0.shape[0]
    x2i, x1i = list(con.x2_index), list(con.x1_index)
    x2_guess = pa0[x2i]
    Jc = np.asarray(con._jacobian(pa0), dtype=float)
    P = np.eye(n) - Jc.T @ np.linalg.solve(Jc @ Jc.T, Jc)
    pd0 = np.asarray(con._lift(np.zeros(r), x2_guess), dtype=float)
    G = np.stack([np.asarray(con._lift(np.eye(r)[j], x2_guess), dtype=float) - pd0
                  for j in range(r)], axis=1)  # (n, r)
    parts = (x1i, Jc, P, pd0, G)
    if key is not None:
        for a in parts[1:]:
            a.setflags(write=False)  # shared by every later call
        remember(_AFFINE, key, parts, limit=256)
    return parts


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


def _affine_rows(con: Constraint, p_a: Array, finite: bool | None = None
                 ) -> tuple[Array | None, NDArray[np.bool_] | None]:
    """(constant J_c, mask of finite p_a rows or None when all are) for an affine constraint
    with at least one finite row; (None, None) otherwise (the per-sample paths).
    ``finite``: True when the caller knows every entry of ``p_a`` finite, None to check."""
    if not _hyperplane(con) or not p_a.shape[0]:
        return None, None
    if finite or all_finite(p_a):
        return np.asarray(con._jacobian(p_a[0]), dtype=float), None
    mask = rows_finite(p_a)
    if not mask.any():
        return None, None
    return np.asarray(con._jacobian(p_a[int(np.argmax(mask))]), dtype=float), mask


def contact_force_n(con: Constraint, p_a: Array, lam: Array, finite: bool | None = None
                    ) -> Array:
    """Signed contact force per constraint [N] (N, m): ``lambda_i |row i of J_c|``; NaN where
    p_a is not finite. Affine constraints take one product (constant J_c), equal to
    :func:`contact_force_n_per_sample` (tested). ``finite``: as :func:`_affine_rows`."""
    Jc, mask = _affine_rows(con, p_a, finite)
    if Jc is None:
        return contact_force_n_per_sample(con, p_a, lam)
    out = lam * np.sqrt((Jc * Jc).sum(axis=1))
    if mask is not None:
        out[~mask] = np.nan
    return out


def contact_force_n_per_sample(con: Constraint, p_a: Array, lam: Array) -> Array:
    """:func:`contact_force_n` one sample at a time (any constraint)."""
    out = np.full(lam.shape, np.nan)
    for k in range(lam.shape[0]):
        if np.all(np.isfinite(p_a[k])):
            out[k] = lam[k] * np.linalg.norm(con._jacobian(p_a[k]), axis=1)
    return out


def distance_across(con: Constraint, p_a: Array, phi: Array, finite: bool | None = None
                    ) -> Array:
    """Distance to a constraint whose value ``phi`` (N, m) was logged (the plant's, the true
    surface): ``max_i |phi_i| / |J_c(p_a)|_2`` [m] per sample, NaN where p_a is not finite.
    Affine constraints take a vectorised path equal to
    :func:`distance_across_per_sample` (tested). ``finite``: as :func:`_affine_rows`."""
    Jc, mask = _affine_rows(con, p_a, finite)
    if Jc is None:
        return distance_across_per_sample(con, p_a, phi)
    # |J_c|_2: of one row its length (the largest singular value of a row vector)
    nJ = math.sqrt(float(Jc[0] @ Jc[0])) if Jc.shape[0] == 1 else float(np.linalg.norm(Jc, 2))
    out = (np.abs(phi[:, 0]) if phi.shape[1] == 1 else row_max(np.abs(phi))) / nJ
    if mask is not None:
        out[~mask] = np.nan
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
    pull = lam[:, 0] < 0.0  # some lambda_i < 0 (np.any over the row, a column at a time)
    for j in range(1, lam.shape[1]):
        pull |= lam[:, j] < 0.0
    if not pull.any():  # no pulling sample: no interval
        return 0.0, 0.0
    # the runs of pulling samples: first and last index of each (vectorised; one value per
    # run, reduced in order as a sample-by-sample scan would)
    padded = np.zeros(pull.size + 2, dtype=np.int8)  # [0, pull, 0]
    padded[1:-1] = pull
    # the edges alternate, a run's start (+1) then the sample after its end (-1)
    idx = np.flatnonzero(np.diff(padded))
    starts, ends = idx[0::2], idx[1::2] - 1
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    d = (t[ends] - t[starts]) + dt  # each run's length [s]
    # the largest (and 0): with no NaN among them, numpy's max is the same float as the
    # pairwise scan (one per noisy sign change of lambda: a long list)
    longest = max(0.0, float(d.max())) if not np.isnan(d).any() \
        else functools.reduce(max, d.tolist(), 0.0)
    # the mean of the flags: their count (a sum of ones, exact) over N, the same float
    return np.count_nonzero(pull) / pull.size, float(longest)
