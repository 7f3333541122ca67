"""Scalar metrics of a run (``metrics.json``), in the quantities a reviewer quotes.

Tracking (see :mod:`sim.evaluation.tracking`): ``*_tracking_error_m`` is the error *along* the
constraint, the arc length between the end-effector and its reference point (on the paper's
line ``sqrt(2) |x1 - x1^d|``); ``*_x1_error_m`` is the coordinate error ``x1 - x1^d`` the
controller's s~1 uses. ``max_distance_across_m`` is the distance to the constraint
``|phi| / |J_c|``: the plants enforce phi = 0 (Baumgarte), so it measures the simulator, not the
controller (``max_constraint_violation_m`` is the same number, older name).

Force: ``*_force_error`` is ``|lambda - lambda^d|`` in multiplier units (those of the
``[tolerances] max_force_error`` key and of ``lambda_d``); the contact force in N is
``lambda |J_c|`` (signed: positive pushes), reported as ``min_/max_contact_force_n``. With
``lambda_d = 0`` the force error is the whole contact force. ``pull_fraction`` is the fraction
of samples with lambda < 0 (a surface cannot pull), ``longest_pull_s`` the longest such
interval.

Passive coordinates (left free by the controller): ``base_attitude_drift_rad`` (largest
|q_b(t) - q_b(0)|) and ``ee_orientation_drift_rad`` (largest |phi_ef(t) - phi_ef(0)|).
``max_orientation_error_rad``: the largest rotation angle of the end-effector from its start
orientation (the rotation's angle, not per Euler angle); with more than three joints the
orientation is held by the controller and this is its error (only the controlled angles when
``[task] controlled`` names some of them).
The measures the ``[tolerances]`` judge (:mod:`sim.evaluation.outcome`):
``base_attitude_excursion_rad``
(the base's largest rotation from its start: the angle of ``R(0)^T R(t)``; planar the
unwrapped angle), ``final_max_tracking_error_m`` and ``final_max_force_error`` (largest over the
final window: the last seconds after the reference stops moving; NaN if the run ends before),
``final_tracking_trend_m_per_s`` and ``final_force_trend_per_s`` (slope of a least-squares line
through the error's size there), ``separations_after_touch`` and
``separation_time_after_touch_s`` (one-sided contacts only, else NaN: intervals with
lambda <= 0 after the first sample with lambda > 0).
Disturbance: ``peak_disturbance_nm`` (largest |tau_d,i|) and ``peak_disturbance_t_s`` (where).

Free floating (:func:`com_and_reach`): ``com_drift_m`` is the largest distance [m] of the
system's centre of mass c(t) from c(0), inertial frame (the contact impulse moves it:
``m c'' = J_c^T lambda``); ``reach_margin_m`` the smallest remaining reach [m],
``sum_i |W_i| - |p_a(t) - c(t)|`` (the DEM's link lengths from the passive joint to the
end-effector, minus the end-effector's distance from the CoM): at 0 the arm is stretched out
and cannot follow the surface any further.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pin_dem.sim.evaluation.columns import (
    abs_columns,
    drift_max,
    nanargmax,
    nanmax,
    nanmean,
    nanmin,
    row_dist,
    row_max,
    row_sumsq,
    trace_cosines,
)
from pin_dem.sim.evaluation.outcome import measures_of
from pin_dem.sim.evaluation.tracking import (
    all_finite,
    along_error,
    contact_force_n,
    distance_across,
    pulling_stats,
    tracking_constraint,
)
from pin_dem.sim.loop.runlog import RunResult


def _rms(x: np.ndarray) -> float:
    x = x.reshape(x.shape[0], -1) if x.size else x
    return float(np.sqrt(np.nanmean(np.sum(x * x, axis=1)))) if x.size else float("nan")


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


def orientation_error(res: RunResult, L: dict[str, np.ndarray] | None = None
                      ) -> np.ndarray:
    """The end-effector's rotation from its start [rad] per sample: the angle of
    ``R(0)^T R(t)`` from the logged ZYX angles (planar: |phi_ef(t) - phi_ef(0)|); the held
    angles' largest error when only some are controlled. ``L``: the run's trimmed logs,
    when the caller has them."""
    L = res.log.trimmed() if L is None else L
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
            return row_max(np.abs(ang - ang[:1])) if ang.shape[1] else np.zeros(len(P))
    else:
        ang = P[:, :3]
    return _angles_from_start_nan_as_pi(ang)


def _angles_from_start_nan_as_pi(ang: np.ndarray) -> np.ndarray:
    """:func:`~sim.evaluation.columns.angles_from_start` as the sample loop this metric was
    first written with computes it: ``acos(min(1, max(-1, c)))``, which turns a NaN cosine
    (a non-finite logged angle) into -1, i.e. a rotation of pi (the base attitude's measure
    gives NaN there instead)."""
    c = trace_cosines(ang)
    c[np.isnan(c)] = -1.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def reach_length(res: RunResult) -> float:
    """sum_i |W_i| [m]: the plant's DEM link vectors (joint origins, then the end-effector
    origin) from the passive joint to the end-effector (uncertainty applied)."""
    chain = res.setup.plant_chain
    return float(sum(_length(j.translation) for j in chain.joints)
                 + _length(chain.ee_translation))


def _length(x: np.ndarray) -> float:
    """|x| of a vector (``np.linalg.norm``'s ``sqrt(x . x)``)."""
    x = np.asarray(x, dtype=float).ravel()
    return math.sqrt(float(x @ x))


def com_and_reach(res: RunResult, L: dict[str, np.ndarray] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, |c(t) - c(0)|, sum_i |W_i| - |p_a(t) - c(t)|) [s, m, m] along the run: the CoM
    from the logged plant states (:meth:`ConstrainedPlant.com_positions`: the SM state through
    ``pinocchio.centerOfMass`` on the SM and MuJoCo plants, the c states of the DEM plant with
    ``com_translation``, zero on the pinned DEM plant), p_a the logged inertial end-effector.
    ``L``: the run's trimmed logs, when the caller has them."""
    L = res.log.trimmed() if L is None else L
    t = L["t"][:, 0]
    if not t.size:
        return t, np.zeros(0), np.zeros(0)
    c = res.setup.plant.com_positions(L["q"])
    drift = row_dist(c, c[0])
    reach = reach_length(res) - row_dist(L["p"][:, position_rows(res)], c)
    return t, drift, reach


def compute_metrics(res: RunResult, criterion: dict[str, float | bool | str] | None = None
                    ) -> dict[str, Any]:
    """Metrics of a run; ``criterion`` adds the wiring check (21) (see sim.evaluation.criterion).

    Each per-sample quantity is formed once: the verdict's (``res.measures``, when it judged
    this log: the tracking error along the constraint, ``|lambda - lambda^d|``, the largest
    torque) are reused, the log blocks reduced one column at a time
    (:mod:`sim.evaluation.columns`); ``tests/test_evaluation_twin.py`` holds the values to
    the implementation written as plain numpy expressions."""
    L = res.log.trimmed()
    setup = res.setup
    t = L["t"][:, 0]
    N = t.size
    judged = res.measures  # what the verdict measured, when it did, else measured now
    v: dict[str, float] = ((judged[1] if judged is not None and judged[0] == res.log.count
                            else measures_of(setup, L)) if N else {})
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
    }
    out.update(_sample_metrics(res, L, v) if N else dict.fromkeys(_SAMPLE_KEYS, math.nan))
    sim_time = float(t[-1] - t[0]) if N else 0.0
    out.update({
        "sim_time_s": sim_time,
        "wall_time_s": float(res.wall_time),
        "real_time_factor": sim_time / res.wall_time if res.wall_time > 0 else float("nan"),
        "us_per_control_period": 1e6 * res.wall_time / max(res.log.count, 1),
        "hinf_criterion_lhs": float("nan"),
        "hinf_criterion_rhs": float("nan"),
    })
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


_SAMPLE_KEYS = (
    "rms_tracking_error_m", "rms_tracking_error_nominal_m", "max_tracking_error_m",
    "final_tracking_error_m", "rms_x1_error_m", "max_x1_error_m", "max_distance_across_m",
    "max_constraint_violation_m", "rms_force_error", "max_force_error", "min_lambda",
    "min_contact_force_n", "max_contact_force_n", "pull_fraction", "longest_pull_s",
    "max_torque_nm", "base_attitude_drift_rad", "ee_orientation_drift_rad",
    "max_orientation_error_rad", "com_drift_m", "reach_margin_m", "peak_disturbance_nm",
    "peak_disturbance_t_s", "min_abs_det_j", "final_theta_norm")


def _sample_metrics(res: RunResult, L: dict[str, np.ndarray], v: dict[str, float]
                    ) -> dict[str, float]:
    """The metrics of :data:`_SAMPLE_KEYS` of a log with at least one sample, from the
    verdict's measures ``v`` (a :class:`~sim.evaluation.outcome.Measures` carries its
    per-sample arrays too) and the logs ``L``."""
    setup = res.setup
    con, n_u = setup.constraint, setup.nominal.n_u
    p_a, x1d, lam, t = L["p"][:, n_u:], L["x1d"], L["lam"], L["t"][:, 0]
    tracked = tracking_constraint(setup)
    along = getattr(v, "along", None)
    # whether p_a and x1^d are finite (the verdict's check, made once): the helpers below
    # skip theirs when they are
    finite = getattr(v, "finite", None)
    if finite is None:
        finite = all_finite(p_a) and all_finite(x1d)
    fin = finite or None
    if along is None:
        along = along_error(tracked, p_a, x1d, fin)
    # along the controller's surface: differs from `along` only on a plant surface it does
    # not know (there it counts the surfaces' geometry, see sim.evaluation.tracking)
    along_nominal = along if tracked is con else along_error(con, p_a, x1d, fin)
    # from the plant's phi (the true surface)
    across = distance_across(con, p_a, L["phi"], fin)
    e1 = L["x1"] - x1d
    if setup.nominal.base_rooted:  # the in-plane rows (the held angles: below)
        e1 = e1[:, : con.r - (con.n - 3)]
    e1_sq = row_sumsq(e1)
    f_sq = getattr(v, "force_sq", None)
    if f_sq is None:
        f_sq = row_sumsq(lam - L["lamd"])
    fc = contact_force_n(con, p_a, lam, fin)
    pull_frac, pull_long = pulling_stats(t, lam)
    nb = setup.nominal.n_base
    dqb, dpu = L["q_dem"][:, :nb], L["p"][:, :n_u]  # passive_drift's, from their start
    taud = abs_columns(L["taud"])  # |tau_d,i| per column
    peak = taud[0].copy()  # the largest |tau_d,i| per sample (NaN where one is)
    for col in taud[1:]:
        np.maximum(peak, col, out=peak)
    _, com_drift, reach = com_and_reach(res, L)
    rms_along = v["rms_tracking_m"] if "rms_tracking_m" in v else _rms(along)
    abs_along = getattr(v, "abs_along", None)  # |along|, the verdict's when it has it
    if abs_along is None or abs_along.shape != along.shape:
        abs_along = np.abs(along)
    across_max = nanmax(across)
    return {
        # sqrt(nanmean(along^2)): the verdict's RMS tracking error, the same number
        "rms_tracking_error_m": rms_along,
        "rms_tracking_error_nominal_m": (rms_along if along_nominal is along else
                                         math.sqrt(nanmean(along_nominal * along_nominal))),
        "max_tracking_error_m": nanmax(abs_along),
        "final_tracking_error_m": float(abs(along[-1])),
        "rms_x1_error_m": math.sqrt(nanmean(e1_sq)) if e1.size else float("nan"),
        "max_x1_error_m": nanmax(np.sqrt(e1_sq)) if e1.size else float("nan"),
        "max_distance_across_m": across_max,
        "max_constraint_violation_m": across_max,
        "rms_force_error": math.sqrt(nanmean(f_sq)),
        "max_force_error": v["force_error"] if "force_error" in v
        else nanmax(np.sqrt(f_sq)),
        "min_lambda": nanmin(lam),
        "min_contact_force_n": nanmin(fc),
        "max_contact_force_n": nanmax(fc),
        "pull_fraction": pull_frac,
        "longest_pull_s": pull_long,
        "max_torque_nm": v["max_torque_nm"] if "max_torque_nm" in v
        else float(np.abs(L["tau"]).max()),
        "base_attitude_drift_rad": drift_max(dqb) if dqb.size else float("nan"),
        "ee_orientation_drift_rad": drift_max(dpu) if dpu.size else float("nan"),
        "max_orientation_error_rad": _nan_if_empty(nanmax, orientation_error(res, L)),
        "com_drift_m": nanmax(com_drift),
        "reach_margin_m": nanmin(reach),
        "peak_disturbance_nm": float(np.fmax.reduce([nanmax(col) for col in taud]))
        if taud else float("nan"),
        "peak_disturbance_t_s": float(t[nanargmax(peak)]) if taud else float("nan"),
        "min_abs_det_j": _nan_if_empty(lambda a: np.abs(a).min(), L["det_j"]),
        "final_theta_norm": float(L["theta_norm"][-1, 0]),
    }
