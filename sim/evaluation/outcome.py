"""The outcome of a run: one status string and the reason for it.

``RunResult.status`` is one of :data:`STATUSES`:

- ``ok``: finished, within every tolerance of the scenario's ``[tolerances]``
  (:class:`~sim.setup.tolerances.TolerancesConfig`): the tracking error along the constraint (RMS
  over the run; largest and trend over the final window), the multiplier error relative to
  lambda^d with an absolute floor (over the run and the final window; trend there), the base
  attitude's excursion, the separations of a one-sided contact after the first touch (count
  and time), the largest torque;
- ``degraded``: finished, but beyond one of those tolerances (``reason`` names each one, the
  measured value and the limit);
- ``contact_lost``: :class:`~pin_dem.errors.ContactLost` (a unilateral contact would have had
  to pull, see ``[contact]``; or a compliant plant separated);
- ``diverged``: :class:`~pin_dem.errors.SimulationDiverged` (non-finite state, constraint
  drift, near-singular J), the reason kept;
- ``interrupted``: Ctrl-C;
- ``failed``: any other error (a pin-dem error or a backend exception).

``RunResult.reason`` is ``None`` for ``ok`` and a one-line text otherwise.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pin_dem.control import Constraint
from pin_dem.errors import ContactLost, SimulationDiverged, SingularConfigurationError
from pin_dem.sim.evaluation.columns import (
    abs_max,
    angles_from_start,
    nanmax,
    nanmean,
    row_min,
    row_norm,
    row_sumsq,
)
from pin_dem.sim.evaluation.tracking import all_finite, along_error, tracking_constraint
from pin_dem.sim.setup.scenario import TolerancesConfig

Array = NDArray[np.float64]

STATUSES = ("ok", "degraded", "contact_lost", "diverged", "interrupted", "failed")
#: statuses of a run that reached its end
FINISHED = ("ok", "degraded")


def status_of_exception(exc: BaseException) -> tuple[str, str]:
    """(status, reason) of a run stopped by ``exc``."""
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", "KeyboardInterrupt"
    if isinstance(exc, ContactLost):
        return "contact_lost", str(exc)
    if isinstance(exc, SimulationDiverged):
        return "diverged", str(exc)
    if isinstance(exc, SingularConfigurationError) and not np.isfinite(exc.q).all():
        # a NaN state is not a singular configuration: the step before it blew up
        return "diverged", (f"simulation diverged: non-finite state q = "
                            f"{np.array2string(exc.q, precision=4)} within a plant step "
                            "(a torque, disturbance or gain too large for the model)")
    return "failed", f"{type(exc).__name__}: {exc}"


class Measures(dict[str, float]):
    """The measures a verdict judged, by name (:func:`outcome_measures`), with the per-sample
    arrays they came from, for the metrics to reuse (:func:`sim.evaluation.metrics.compute_metrics`:
    not computed twice): ``along`` the tracking error along the constraint [m] (N,),
    ``abs_along`` its size, ``force_sq`` ``|lambda - lambda^d|^2`` per sample (N,) (None when
    not measured), ``finite`` whether every entry of p_a and x1^d is (None when not
    checked)."""

    along: Array | None = None
    abs_along: Array | None = None
    force_sq: Array | None = None
    finite: bool | None = None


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
    return angles_from_start(q_b)


def slope(t: Array, y: Array) -> float:
    """Slope of the least-squares line through (t, y) [unit of y per s] (0 below 2 points)."""
    if not (np.isfinite(t).all() and np.isfinite(y).all()):  # else: no copies
        ok = np.isfinite(t) & np.isfinite(y)
        t, y = t[ok], y[ok]
    if t.size < 2:
        return 0.0
    t_min, t_max = float(t.min()), float(t.max())
    if t_max - t_min == 0.0:  # np.ptp(t)
        return 0.0
    tc = t - t.mean()
    return float(tc @ (y - y.mean()) / (tc @ tc))


def slopes(t: Array, *ys: Array) -> list[float]:
    """:func:`slope` of each ``y`` over the same ``t``, the centred times formed once when
    every value is finite (the same arithmetic)."""
    if not (np.isfinite(t).all() and all(np.isfinite(y).all() for y in ys)):
        return [slope(t, y) for y in ys]
    if t.size < 2 or float(t.max()) - float(t.min()) == 0.0:
        return [0.0] * len(ys)
    tc = t - t.mean()
    tt = tc @ tc
    return [float(tc @ (y - y.mean()) / tt) for y in ys]


def separations(t: Array, lam: Array, touching: NDArray[np.bool_] | None = None
                ) -> tuple[int, float]:
    """(count, total time [s]) of the intervals out of contact after the first sample in
    contact: in contact where every multiplier is positive (the surface pushes; MuJoCo's
    normal force is positive), out of it elsewhere (:mod:`sim.evaluation.contact_events` counts the
    same on MuJoCo's own contact log). The time of a sample is the median sample period.
    ``touching``: the samples in contact, when the caller has them."""
    if not t.size:
        return 0, 0.0
    if touching is None:
        touching = _touching(lam)
    if not touching.any():  # never touched: one separation, the whole run
        dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        return 1, float(t.size * dt)
    apart = ~touching[int(np.argmax(touching)):]
    if not apart.any():
        return 0, 0.0
    dt = float(np.median(np.diff(t)))
    starts = int(np.count_nonzero(np.diff(apart.astype(np.int8)) == 1)) + int(apart[0])
    return starts, round(float(np.count_nonzero(apart)) * dt, 9)


def _touching(lam: Array) -> NDArray[np.bool_]:
    """Samples where every multiplier is positive (``lam.min(axis=1) > 0``: a NaN is not)."""
    return (lam[:, 0] if lam.shape[1] == 1 else row_min(lam)) > 0.0


def _final_part(x: Array, i0: int, final: NDArray[np.bool_] | None) -> Array:
    return x[i0:] if final is None else x[final]


def outcome_measures(tol: TolerancesConfig, con: Constraint, t: Array, p_a: Array,
                     x1d: Array, lam: Array, lamd: Array, tau: Array, q_b: Array,
                     planar: bool, one_sided: bool, t_hold: float = 0.0) -> Measures:
    """The measures the tolerances judge, by name (see :func:`classify_finished`); the
    ``final_*`` ones only when the run has samples after ``t_hold``. Each quantity is
    computed once, a log block one column at a time (:mod:`sim.evaluation.columns`); the
    values are those of the plain numpy expressions (``tests/test_evaluation_twin.py`` holds
    them to the implementation written that way)."""
    N = t.size
    out = Measures()
    if not N:
        out.update(rms_tracking_m=0.0, force_error=0.0, lambda_d_max=0.0, base_attitude=0.0,
                   max_torque_nm=0.0)
        if one_sided:
            out.update(separations=0.0, separation_time=0.0, touched=0.0)
        return out
    finite = all_finite(p_a) and all_finite(x1d)  # once: the metrics reuse it
    along = along_error(con, p_a, x1d, finite or None)
    e = np.abs(along)
    f_sq = row_sumsq(lam - lamd) if lam.size else np.zeros(N)
    f = np.sqrt(f_sq)  # |lambda - lambda_d| per sample
    att = attitude_excursion(q_b, planar)
    out.along, out.abs_along, out.force_sq, out.finite = along, e, f_sq, finite
    out.update({
        "rms_tracking_m": math.sqrt(nanmean(e * e)),
        "force_error": nanmax(f),
        "lambda_d_max": nanmax(row_norm(lamd)) if lamd.size else math.nan,
        "base_attitude": nanmax(att),
        "max_torque_nm": abs_max(tau) if tau.size else 0.0,
    })
    final = t >= max(t[-1] - tol.final_window - 1e-9, t_hold)
    n_final = int(np.count_nonzero(final))
    i0 = N - n_final  # the final window is the end of the run (t rises): a slice
    mask = None if n_final == 0 or final[i0:].all() else final
    if n_final >= 2:  # the hold after the motion: the end of the run
        tf, ef, ff = (_final_part(x, i0, mask) for x in (t, e, f))
        trend_e, trend_f = slopes(tf, ef, ff)
        out.update(final_tracking=nanmax(ef), final_tracking_trend=trend_e,
                   final_force=nanmax(ff), final_force_trend=trend_f,
                   final_window=float(tf[-1] - tf[0]))
    if one_sided:
        touching = _touching(lam)
        n_sep, t_sep = separations(t, lam, touching)
        out.update(separations=float(n_sep), separation_time=t_sep,
                   touched=float(bool(touching.any())))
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
        if isinstance(measured, Measures):  # with the per-sample arrays, for the metrics
            measured.along, measured.force_sq = m.along, m.force_sq
            measured.abs_along, measured.finite = m.abs_along, m.finite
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
    """:func:`classify_finished` of a run's trimmed logs ``L`` (the Python and the compiled
    loop both call this: one verdict). ``one_sided``: whether the contact can separate
    (default: ``contact.unilateral`` or the MuJoCo plant); ``measured``: filled with the
    measures judged."""
    args, kw = _log_args(setup, L, one_sided)
    kw["measured"] = measured
    return classify_finished(*args, **kw)


def measures_of(setup: Any, L: dict[str, Array], one_sided: bool | None = None
                ) -> Measures:
    """:func:`outcome_measures` of a run's trimmed logs (what :func:`classify_log` judges)."""
    args, kw = _log_args(setup, L, one_sided)
    return outcome_measures(*args, **kw)


def with_outcome(res: Any) -> Any:
    """A run that stopped with a bare ``failed`` / ``ok`` (the compiled loop) given the
    statuses above: a ``SimulationDiverged`` failure becomes ``diverged`` and a
    ``ContactLost`` one ``contact_lost`` (reason kept), a finished run ``ok`` or ``degraded``
    by the scenario's tolerances."""
    for prefix, status in (("SimulationDiverged: ", "diverged"),
                           ("ContactLost: ", "contact_lost")):
        if res.status == "failed" and res.reason and res.reason.startswith(prefix):
            res.status, res.reason = status, res.reason[len(prefix):]
            return res
    if res.status == "ok":
        measured = Measures()
        res.status, res.reason = classify_log(res.setup, res.log.trimmed(),
                                              measured=measured)
        res.measures = (res.log.count, measured)
    return res
