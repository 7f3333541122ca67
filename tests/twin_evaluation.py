"""The verdict and the metrics before they were made cheap, frozen (a verbatim copy of
``sim/evaluation/outcome.py`` (the measures and the verdict) and ``sim/evaluation/metrics.py``
as of commit 9db8c10, on the frozen tracking of :mod:`twin_tracking`): the slow twin
:mod:`tests.test_evaluation_twin` holds the current code to. Do not optimise this file."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from twin_tracking import (
    along_across,
    contact_force_n,
    distance_across,
    pulling_stats,
    tracking_constraint,
)

from pin_dem.control import Constraint
from pin_dem.euler import zyx_to_rotation
from pin_dem.sim.loop.runlog import RunResult
from pin_dem.sim.setup.scenario import TolerancesConfig

Array = NDArray[np.float64]


def attitude_excursion(q_b: Array, planar: bool) -> Array:
    """The base's rotation from its start [rad] per sample, from the DEM's passive
    coordinates q_b (the base attitude on every plant: the passive joint angle(s) of the DEM
    plant, the free-flyer orientation of the SM and MuJoCo plants mapped to them): planar
    ``|q_b(t) - q_b(0)|`` (unwrapped: a full turn counts 2 pi), spatial the angle of
    ``R(q_b(0))^T R(q_b(t))`` (q_b the ZYX angles)."""
    if not q_b.shape[0]:
        return np.zeros(0)
    if planar:
        return np.abs(q_b[:, 0] - q_b[0, 0])
    R0 = zyx_to_rotation(q_b[0])
    out = np.empty(q_b.shape[0])
    for k, a in enumerate(q_b):
        c = (np.trace(R0.T @ zyx_to_rotation(a)) - 1.0) / 2.0
        out[k] = math.acos(min(1.0, max(-1.0, float(c)))) if np.isfinite(c) else np.nan
    return out


def slope(t: Array, y: Array) -> float:
    """Slope of the least-squares line through (t, y) [unit of y per s] (0 below 2 points)."""
    ok = np.isfinite(t) & np.isfinite(y)
    t, y = t[ok], y[ok]
    if t.size < 2 or float(np.ptp(t)) == 0.0:
        return 0.0
    tc = t - t.mean()
    return float(tc @ (y - y.mean()) / (tc @ tc))


def separations(t: Array, lam: Array) -> tuple[int, float]:
    """(count, total time [s]) of the intervals out of contact after the first sample in
    contact: in contact where every multiplier is positive (the surface pushes; MuJoCo's
    normal force is positive), out of it elsewhere (:mod:`sim.evaluation.contact_events` counts the
    same on MuJoCo's own contact log). The time of a sample is the median sample period."""
    if not t.size:
        return 0, 0.0
    touching = lam.min(axis=1) > 0.0
    if not touching.any():  # never touched: one separation, the whole run
        dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        return 1, float(t.size * dt)
    apart = ~touching[int(np.argmax(touching)):]
    if not apart.any():
        return 0, 0.0
    dt = float(np.median(np.diff(t)))
    starts = int(np.count_nonzero(np.diff(apart.astype(np.int8)) == 1)) + int(apart[0])
    return starts, round(float(np.count_nonzero(apart)) * dt, 9)


def outcome_measures(tol: TolerancesConfig, con: Constraint, t: Array, p_a: Array,
                     x1d: Array, lam: Array, lamd: Array, tau: Array, q_b: Array,
                     planar: bool, one_sided: bool, t_hold: float = 0.0) -> dict[str, float]:
    """The measures the tolerances judge, by name (see :func:`classify_finished`); the
    ``final_*`` ones only when the run has samples after ``t_hold``."""
    along, _ = along_across(con, p_a, x1d)
    e = np.abs(along)
    f = np.linalg.norm(lam - lamd, axis=1) if lam.size else np.zeros(0)
    N = t.size
    final = (t >= max(t[-1] - tol.final_window - 1e-9, t_hold)) if N else \
        np.zeros(0, dtype=bool)
    att = attitude_excursion(q_b, planar)
    out = {
        "rms_tracking_m": float(np.sqrt(np.nanmean(e**2))) if N else 0.0,
        "force_error": float(np.nanmax(f)) if N else 0.0,
        "lambda_d_max": float(np.nanmax(np.linalg.norm(lamd, axis=1))) if N else 0.0,
        "base_attitude": float(np.nanmax(att)) if N else 0.0,
        "max_torque_nm": float(np.max(np.abs(tau))) if tau.size else 0.0,
    }
    if np.count_nonzero(final) >= 2:  # the hold after the motion: the end of the run
        out.update(final_tracking=float(np.nanmax(e[final])),
                   final_tracking_trend=slope(t[final], e[final]),
                   final_force=float(np.nanmax(f[final])),
                   final_force_trend=slope(t[final], f[final]),
                   final_window=float(t[final][-1] - t[final][0]))
    if one_sided:
        n_sep, t_sep = separations(t, lam)
        out.update(separations=float(n_sep), separation_time=t_sep,
                   touched=float(bool(N) and bool((lam.min(axis=1) > 0.0).any())))
    return out


def classify_finished(tol: TolerancesConfig, con: Constraint, t: Array, p_a: Array,
                      x1d: Array, lam: Array, lamd: Array, tau: Array, q_b: Array,
                      planar: bool = True, one_sided: bool = False, t_hold: float = 0.0,
                      measured: dict[str, float] | None = None) -> tuple[str, str | None]:
    """``ok`` or ``degraded`` (with the reason) for a run that reached its end.

    Each tolerance of ``tol`` is checked (:class:`~sim.setup.tolerances.TolerancesConfig`); the
    reason names every one exceeded, with the measured value and the limit.

    Args:
        tol: the scenario's tolerances.
        con: the constraint the tracking error is measured along
            (:func:`~.tracking.tracking_constraint`: the plant's surface when it is not the
            controller's).
        t: sample times (N,) [s].
        p_a: controlled end-effector coordinates per sample (N, n) [m].
        x1d: reference x1^d per sample (N, r) [m].
        lam: multiplier per sample (N, m) (positive: the surface pushes).
        lamd: its reference lambda^d per sample (N, m).
        tau: applied joint torques per sample (N, n) [N m].
        q_b: the base attitude in DEM coordinates per sample (N, 1 or 3) [rad].
        planar: whether q_b is one angle (else ZYX angles).
        one_sided: whether the contact can separate (unilateral or the MuJoCo plant): the
            separation tolerances apply.
        t_hold: when the reference stops moving [s] (``reference.t_f``, or the end of the
            lambda^d ramp if later): the final window is the last ``final_window`` seconds
            of the run after it (shorter if the run holds for less; none if the run ends
            before it: a run cut short in its motion has no end to judge).
        measured: a dict filled with the measures judged (:func:`outcome_measures`), for a
            caller that reports them too (the metrics: not computed twice).
    """
    m = outcome_measures(tol, con, t, p_a, x1d, lam, lamd, tau, q_b, planar, one_sided,
                         t_hold)
    if measured is not None:
        measured.update(m)
    ld = m["lambda_d_max"]
    checks: list[tuple[str, str, float, float, str]] = [
        ("rms_tracking_m", "RMS tracking error", m["rms_tracking_m"], tol.rms_tracking_m,
         " m"),
        ("force_relative", "max |lambda - lambda_d|", m["force_error"],
         tol.force_allowed(ld), ""),
        ("base_attitude", "base attitude excursion", m["base_attitude"], tol.base_attitude,
         " rad"),
    ]
    if "final_window" in m:
        w = f"over the last {m['final_window']:.3g} s"
        checks += [
            ("final_tracking", f"tracking error {w}", m["final_tracking"], tol.final_tracking,
             " m"),
            ("final_tracking_trend", f"tracking error growth {w}", m["final_tracking_trend"],
             tol.final_tracking_trend, " m/s"),
            ("final_force", f"max |lambda - lambda_d| {w}", m["final_force"],
             tol.force_allowed(ld, final=True), ""),
            ("final_force_trend", f"force error growth {w}", m["final_force_trend"],
             tol.final_force_trend, " /s"),
        ]
    checks.append(("max_torque_nm", "max |tau|", m["max_torque_nm"], tol.max_torque_nm,
                   " N m"))
    if one_sided:
        checks += [
            ("separations", "separations after the first touch", m["separations"],
             float(tol.separations), ""),
            ("separation_time", "time out of contact after the first touch",
             m["separation_time"], tol.separation_time, " s"),
        ]
    why = []
    for key, what, value, limit, unit in checks:
        if not value <= limit:
            if key in ("force_relative", "final_force"):
                bound = (f"max(tolerances.force_floor = {tol.force_floor:g}, "
                         f"tolerances.force_relative = {tol.force_relative:g} x max "
                         f"|lambda_d| {ld:.3g})")
                if key == "final_force":
                    bound = f"tolerances.final_force = {tol.final_force:g} x {bound}"
                bound += f" = {limit:.3g}"
            elif key == "separations":
                what = what if m["touched"] else "no sample in contact (lambda > 0): " \
                    "separations"
                why.append(f"{what} {int(value)} > tolerances.separations = "
                           f"{tol.separations}")
                continue
            else:
                bound = f"tolerances.{key} = {limit:g}{unit}"
            why.append(f"{what} {value:.3e}{unit} > {bound}")
    return ("degraded", "; ".join(why)) if why else ("ok", None)


def _log_args(setup: Any, L: dict[str, Array], one_sided: bool | None
              ) -> tuple[tuple[Any, ...], dict[str, Any]]:
    sc, nominal = setup.scenario, setup.nominal
    n_u, nb = nominal.n_u, nominal.n_base
    if one_sided is None:
        one_sided = bool(sc.contact.unilateral or sc.plant_kind == "mujoco")
    return ((sc.tolerances, tracking_constraint(setup), L["t"][:, 0], L["p"][:, n_u:], L["x1d"],
             L["lam"], L["lamd"], L["tau"], L["q_dem"][:, :nb]),
            {"planar": nb == 1, "one_sided": one_sided,
             "t_hold": max(sc.reference.t_f, sc.reference.lambda_ramp)})


def classify_log(setup: Any, L: dict[str, Array], one_sided: bool | None = None,
                 measured: dict[str, float] | None = None) -> tuple[str, str | None]:
    args, kw = _log_args(setup, L, one_sided)
    kw["measured"] = measured
    return classify_finished(*args, **kw)


def measures_of(setup: Any, L: dict[str, Array], one_sided: bool | None = None
                ) -> dict[str, float]:
    args, kw = _log_args(setup, L, one_sided)
    return outcome_measures(*args, **kw)


def _rms(x: np.ndarray) -> float:
    x = x.reshape(x.shape[0], -1) if x.size else x
    return float(np.sqrt(np.nanmean(np.sum(x * x, axis=1)))) if x.size else float("nan")


def _max(x: np.ndarray) -> float:
    x = x.reshape(x.shape[0], -1) if x.size else x
    return float(np.nanmax(np.linalg.norm(x, axis=1))) if x.size else float("nan")


def _nan_if_empty(f: Any, a: np.ndarray) -> float:
    return float(f(a)) if a.size else float("nan")


def passive_drift(res: RunResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, q_b(t) - q_b(0), p_u(t) - p_u(0)) [rad]: the coordinates the controller leaves
    free (base attitude in DEM coordinates, end-effector orientation; with more than three
    joints p_u is q_b)."""
    L = res.log.trimmed()
    nb, n_u = res.setup.nominal.n_base, res.setup.nominal.n_u
    qb, pu = L["q_dem"][:, :nb], L["p"][:, :n_u]
    return L["t"][:, 0], qb - qb[:1], pu - pu[:1]


def position_rows(res: RunResult) -> slice:
    """Columns of the logged p holding the end-effector position."""
    dem = res.setup.nominal
    return slice(dem.n_u, dem.n_u + 3) if dem.base_rooted else slice(dem.n_u, None)


def orientation_error(res: RunResult) -> np.ndarray:
    """The end-effector's rotation from its start [rad] per sample: the angle of
    ``R(0)^T R(t)`` from the logged ZYX angles (planar: |phi_ef(t) - phi_ef(0)|); the held
    angles' largest error when only some are controlled."""
    L = res.log.trimmed()
    dem, P = res.setup.nominal, L["p"]
    if not P.shape[0]:
        return np.zeros(0)
    if dem.planar:
        return np.abs(P[:, 0] - P[0, 0])
    if dem.base_rooted:
        lay = dem.layout
        assert lay is not None
        k, no = 3 + dem.n_u, int(lay.orientation.size)
        ang = P[:, k:k + no]
        if no < 3:
            return np.abs(ang - ang[:1]).max(axis=1) if ang.shape[1] else np.zeros(len(P))
    else:
        ang = P[:, :3]
    R0 = zyx_to_rotation(ang[0])
    out = np.empty(len(P))
    for i, a in enumerate(ang):
        c = (np.trace(R0.T @ zyx_to_rotation(a)) - 1.0) / 2.0
        out[i] = math.acos(min(1.0, max(-1.0, c)))
    return out


def reach_length(res: RunResult) -> float:
    """sum_i |W_i| [m]: the plant's DEM link vectors (joint origins, then the end-effector
    origin) from the passive joint to the end-effector (uncertainty applied)."""
    chain = res.setup.plant_chain
    return float(sum(np.linalg.norm(j.translation) for j in chain.joints)
                 + np.linalg.norm(chain.ee_translation))


def com_and_reach(res: RunResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, |c(t) - c(0)|, sum_i |W_i| - |p_a(t) - c(t)|) [s, m, m] along the run: the CoM
    from the logged plant states (:meth:`ConstrainedPlant.com_positions`: the SM state through
    ``pinocchio.centerOfMass`` on the SM and MuJoCo plants, the c states of the DEM plant with
    ``com_translation``, zero on the pinned DEM plant), p_a the logged inertial end-effector."""
    L = res.log.trimmed()
    t = L["t"][:, 0]
    if not t.size:
        return t, np.zeros(0), np.zeros(0)
    c = res.setup.plant.com_positions(L["q"])
    drift = np.linalg.norm(c - c[:1], axis=1)
    reach = reach_length(res) - np.linalg.norm(L["p"][:, position_rows(res)] - c, axis=1)
    return t, drift, reach


def compute_metrics(res: RunResult, criterion: dict[str, float | bool | str] | None = None
                    ) -> dict[str, Any]:
    """Metrics of a run; ``criterion`` adds the wiring check (21) (see sim.evaluation.criterion)."""
    L = res.log.trimmed()
    con, n_u = res.setup.constraint, res.setup.nominal.n_u
    p_a = L["p"][:, n_u:]
    tracked = tracking_constraint(res.setup)
    along, _ = along_across(tracked, p_a, L["x1d"])
    # along the controller's surface: differs from `along` only on a plant surface it does
    # not know (there it counts the surfaces' geometry, see sim.evaluation.tracking)
    along_nominal = along if tracked is con else along_across(con, p_a, L["x1d"])[0]
    across = distance_across(con, p_a, L["phi"])  # from the plant's phi (the true surface)
    e1 = L["x1"] - L["x1d"]
    if res.setup.nominal.base_rooted:  # the in-plane rows (the held angles: below)
        e1 = e1[:, : con.r - (con.n - 3)]
    orient = orientation_error(res)
    fc = contact_force_n(con, p_a, L["lam"])
    t = L["t"][:, 0]
    pull_frac, pull_long = pulling_stats(t, L["lam"])
    _, dqb, dpu = passive_drift(res)
    taud = np.abs(L["taud"])
    k_peak = int(np.nanargmax(taud.max(axis=1))) if t.size else 0
    sim_time = float(t[-1] - t[0]) if t.size else 0.0
    _, com_drift, reach = com_and_reach(res)
    out: dict[str, Any] = {
        "scenario": res.scenario.name,
        "controller": res.scenario.controller.kind,
        "variant": res.scenario.controller.variant,
        "plant": res.scenario.plant_kind,
        "status": res.status,
        "reason": res.reason,
        "error": res.reason,
        "samples": int(res.log.count),
        "unilateral_contact": bool(res.scenario.contact.unilateral),
        "rms_tracking_error_m": _rms(along),
        "rms_tracking_error_nominal_m": _rms(along_nominal),
        "max_tracking_error_m": _nan_if_empty(lambda a: np.nanmax(np.abs(a)), along),
        "final_tracking_error_m": float(abs(along[-1])) if along.size else float("nan"),
        "rms_x1_error_m": _rms(e1),
        "max_x1_error_m": _max(e1),
        "max_distance_across_m": _nan_if_empty(np.nanmax, across),
        "max_constraint_violation_m": _nan_if_empty(np.nanmax, across),
        "rms_force_error": _rms(L["lam"] - L["lamd"]),
        "max_force_error": _max(L["lam"] - L["lamd"]),
        "min_lambda": _nan_if_empty(np.nanmin, L["lam"]),
        "min_contact_force_n": _nan_if_empty(np.nanmin, fc),
        "max_contact_force_n": _nan_if_empty(np.nanmax, fc),
        "pull_fraction": pull_frac,
        "longest_pull_s": pull_long,
        "max_torque_nm": _nan_if_empty(lambda a: np.abs(a).max(), L["tau"]),
        "base_attitude_drift_rad": _nan_if_empty(lambda a: np.nanmax(np.abs(a)), dqb),
        "ee_orientation_drift_rad": _nan_if_empty(lambda a: np.nanmax(np.abs(a)), dpu),
        "max_orientation_error_rad": _nan_if_empty(np.nanmax, orient),
        "com_drift_m": _nan_if_empty(np.nanmax, com_drift),
        "reach_margin_m": _nan_if_empty(np.nanmin, reach),
        "peak_disturbance_nm": _nan_if_empty(np.nanmax, taud),
        "peak_disturbance_t_s": float(t[k_peak]) if t.size else float("nan"),
        "min_abs_det_j": _nan_if_empty(lambda a: np.abs(a).min(), L["det_j"]),
        "final_theta_norm": float(L["theta_norm"][-1, 0]) if t.size else float("nan"),
        "sim_time_s": sim_time,
        "wall_time_s": float(res.wall_time),
        "real_time_factor": sim_time / res.wall_time if res.wall_time > 0 else float("nan"),
        "us_per_control_period": 1e6 * res.wall_time / max(res.log.count, 1),
        "hinf_criterion_lhs": float("nan"),
        "hinf_criterion_rhs": float("nan"),
    }
    v = measures_of(res.setup, L) if t.size else {}  # the twin measures itself
    out.update({  # the measures the [tolerances] judge (sim.evaluation.outcome), by their own names
        "base_attitude_excursion_rad": v.get("base_attitude", float("nan")),
        "final_max_tracking_error_m": v.get("final_tracking", float("nan")),
        "final_tracking_trend_m_per_s": v.get("final_tracking_trend", float("nan")),
        "final_max_force_error": v.get("final_force", float("nan")),
        "final_force_trend_per_s": v.get("final_force_trend", float("nan")),
        "separations_after_touch": v.get("separations", float("nan")),
        "separation_time_after_touch_s": v.get("separation_time", float("nan")),
    })
    contact = getattr(res.setup.plant, "contact_summary", None)
    if contact is not None:  # a one-sided surface (MuJoCo plant): its contact events
        out.update(contact())
    if criterion:
        out.update(criterion)
    return out
