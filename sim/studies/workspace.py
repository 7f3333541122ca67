"""Where the paper-literal law is stable: ``pin-dem study workspace``.

The literal law (23) inverts ``J_bar_aa`` while the torque reaches the task through the true
(coupled) map ``J~``: :func:`control.hinf_controller.literal_loop_gains` gives the resulting
position gain ``L^T G T`` (design: 1; a negative value reverses the k0 feedback) and force-loop
gain ``g_f`` (design: 1; the sampled force loop
``lambda_{k+1} = g_f (lambda^d - k_lambda (lambda_k - lambda^d))`` diverges for
``|k_lambda g_f| >= 1``, and ``g_f < 0`` turns a pushing command into a pull).

This study maps both over start configurations ``q0 = [q_b, q2, q3]`` (q_b of the shipped
scenarios, the paper's line through the start point), marks the region where the static
conditions hold (position gain > 0 and ``|k_lambda g_f| < 1``), and checks the map against
closed-loop runs of the paper task (travel +-0.1 m) on a coarse sub-grid: their outcome and the
range of both gains along each run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pin_dem import DEMModel
from pin_dem.control import LineConstraint
from pin_dem.control.hinf_controller import literal_loop_gains
from pin_dem.errors import PinDemError
from pin_dem.sim.loop.runlog import RunResult
from pin_dem.sim.reporting.figures import plt
from pin_dem.sim.setup.build import resolve_urdf
from pin_dem.sim.setup.scenario import load_scenario
from pin_dem.sim.studies.common import STUDY_ROOT, progress, simulate, write_study
from pin_dem.task_space import hadamard_ratio

K_LAMBDA = 0.5


def gains_at(dem: DEMModel, q: np.ndarray, normal: np.ndarray) -> tuple[float, float, float]:
    """(position gain (smallest real eigenvalue), force gain g_f, Hadamard ratio of J) at q
    with the line of ``normal`` through the end-effector."""
    J = dem.task_jacobian(q)
    _, ratio = hadamard_ratio(J)
    tm = dem.task_mass(q)
    p_a = tm.p[dem.n_u:]
    con = LineConstraint(point=p_a, normal=normal)
    gp, gf = literal_loop_gains(tm, con, p_a)
    return float(np.linalg.eigvals(gp).real.min()), float(gf[0, 0]), float(ratio)


def gains_along(res: RunResult, every: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Both gains along a run (every ``every``-th sample)."""
    dem = res.setup.nominal
    normal = np.asarray(res.scenario.constraint.normal, dtype=float)
    L = res.log.trimmed()
    gp, gf = [], []
    for q in L["q_dem"][::every]:
        try:
            a, b, _ = gains_at(dem, q, normal)
        except PinDemError:
            break
        gp.append(a)
        gf.append(b)
    return np.array(gp), np.array(gf)


def stable(gp: float, gf: float, k_lambda: float = K_LAMBDA) -> bool:
    """The static conditions: position gain > 0 and |k_lambda g_f| < 1."""
    return bool(gp > 0.0 and abs(k_lambda * gf) < 1.0)


def summarize(grid: np.ndarray, GP: np.ndarray, GF: np.ndarray, runs: list[dict[str, Any]],
              qb: float, k_lambda: float) -> dict[str, Any]:
    """Fractions of the map and how the static prediction at q0 compares with the runs."""
    S = (GP > 0) & (np.abs(k_lambda * GF) < 1)
    valid = np.isfinite(GP)
    sim_runs = [r for r in runs if "predicted_stable" in r and r["status"] != "rejected"]
    pred_bad = [r for r in sim_runs if not r["predicted_stable"]]
    pred_ok = [r for r in sim_runs if r["predicted_stable"]]
    along_ok = [r for r in sim_runs if r.get("gain_position_min") is not None
                and r["gain_position_min"] > 0 and r["k_lambda_gain_force_max"] < 1]
    counts: dict[str, int] = {}
    for r in sim_runs:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return {
        "q_b": qb, "k_lambda": k_lambda,
        "grid_q2_q3": [float(grid[0]), float(grid[-1]), int(grid.size)],
        "fraction_of_valid_starts_stable": float(S[valid].mean()) if valid.any() else None,
        "fraction_position_gain_positive": float((GP[valid] > 0).mean()),
        "fraction_force_gain_negative": float((GF[valid] < 0).mean()),
        "fraction_force_loop_unstable": float((np.abs(k_lambda * GF[valid]) >= 1).mean()),
        "position_gain_range": [float(np.nanmin(GP)), float(np.nanmax(GP))],
        "force_gain_range": [float(np.nanmin(GF)), float(np.nanmax(GF))],
        "runs": runs,
        "run_status_counts": counts,
        "prediction_agrees_with_runs":
            f"{sum(r['predicted_stable'] == (r['status'] == 'ok') for r in sim_runs)}/"
            f"{len(sim_runs)}",
        "predicted_unstable_not_ok":
            f"{sum(r['status'] != 'ok' for r in pred_bad)}/{len(pred_bad)}",
        "predicted_stable_ok": f"{sum(r['status'] == 'ok' for r in pred_ok)}/{len(pred_ok)}",
        "stable_along_run_ok": f"{sum(r['status'] == 'ok' for r in along_ok)}/{len(along_ok)}",
        "diverged_by_singular_J": sum(1 for r in sim_runs if r["status"] == "diverged"
                                      and "singular" in (r["reason"] or "")),
    }


def gain_map(dem: DEMModel, qb: float, normal: np.ndarray, points: int, min_ratio: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(grid, position gain, force gain) over (q2, q3) in [-pi, pi]^2 (NaN where J is within
    10 x ``min_ratio`` of singular); arrays indexed [q3, q2]."""
    grid = np.linspace(-np.pi, np.pi, points)
    GP = np.full((points, points), np.nan)
    GF = np.full((points, points), np.nan)
    for i, q2 in enumerate(grid):
        for j, q3 in enumerate(grid):
            try:
                a, b, ratio = gains_at(dem, np.array([qb, q2, q3]), normal)
            except PinDemError:
                continue
            if ratio >= 10 * min_ratio:
                GP[j, i], GF[j, i] = a, b
    return grid, GP, GF


def run_study(out: Path = STUDY_ROOT / "workspace", points: int = 41, run_points: int = 6,
              travel: tuple[float, ...] = (0.1, -0.1), duration: float | None = None,
              show_progress: bool = True) -> dict[str, Any]:
    """Map the gains on a ``points`` x ``points`` grid of (q2, q3), simulate the paper task
    from a ``run_points`` x ``run_points`` sub-grid, write ``summary.json`` and
    ``workspace.png/svg``."""
    base = load_scenario("paper_nominal")
    if duration is not None:
        base = base.replace(sim={"duration": duration})
    dem = DEMModel.from_urdf(resolve_urdf(base.robot.dem))
    normal = np.asarray(base.constraint.normal, dtype=float)
    qb = float(base.initial.q[0])
    k_lambda = base.controller.k_lambda
    grid, GP, GF = gain_map(dem, qb, normal, points, base.sim.min_hadamard)
    runs: list[dict[str, Any]] = []
    sub = np.linspace(-np.pi, np.pi, run_points + 2)[1:-1]
    starts = [(float(a), float(b)) for a in sub for b in sub]
    starts += [(1.6, 1.2), (-1.2, -1.6)]  # the shipped start and the config B
    n_runs = len(starts) * len(travel)
    for q2, q3 in starts:
        for d in travel:
            k = len(runs)
            progress(show_progress, k, n_runs, f"workspace q0 = [{qb:g}, {q2:.2f}, {q3:.2f}] "
                     f"travel {d:+g} m")
            row: dict[str, Any] = {"q0": [qb, q2, q3], "travel_m": d}
            try:
                a, b, ratio = gains_at(dem, np.array([qb, q2, q3]), normal)
                row.update(gain_position_q0=a, gain_force_q0=b, hadamard_q0=ratio,
                           predicted_stable=stable(a, b, k_lambda))
                sc = base.replace(initial={"q": (qb, q2, q3)}, reference={"distance": (d,)})
                res = simulate(sc)
                gp, gf = gains_along(res)
                row.update(status=res.status, reason=res.reason,
                           gain_position_min=float(gp.min()) if gp.size else None,
                           gain_position_max=float(gp.max()) if gp.size else None,
                           k_lambda_gain_force_max=float(np.abs(k_lambda * gf).max())
                           if gf.size else None,
                           gain_force_min=float(gf.min()) if gf.size else None)
            except PinDemError as exc:  # singular start, partition not solvable: say so
                row.update(status="rejected", reason=f"{type(exc).__name__}: {exc}")
            runs.append(row)
    summary = summarize(grid, GP, GF, runs, qb, k_lambda)
    write_study(Path(out), "workspace", summary, lambda: _figure(grid, GP, GF, runs, k_lambda))
    return summary


def _figure(grid: np.ndarray, GP: np.ndarray, GF: np.ndarray, runs: list[dict[str, Any]],
            k_lambda: float) -> plt.Figure:
    S = (GP > 0) & (np.abs(k_lambda * GF) < 1)
    fig, axes = plt.subplots(1, 3, figsize=(17, 5))
    ext = (grid[0], grid[-1], grid[0], grid[-1])
    im = axes[0].imshow(np.clip(GP, -3, 3), origin="lower", extent=ext, cmap="RdBu",
                        vmin=-3, vmax=3)
    fig.colorbar(im, ax=axes[0], label="position gain (design 1)")
    axes[0].set_title("literal law: position gain L^T G T")
    im = axes[1].imshow(np.clip(k_lambda * GF, -1.5, 1.5), origin="lower", extent=ext,
                        cmap="RdBu", vmin=-1.5, vmax=1.5)
    fig.colorbar(im, ax=axes[1], label="k_lambda g_f (design k_lambda = 0.5)")
    axes[1].set_title("force-loop gain k_lambda g_f (|.| >= 1: unstable)")
    axes[2].imshow(np.where(np.isfinite(GP), S.astype(float), np.nan), origin="lower",
                   extent=ext, cmap="Greens", vmin=0, vmax=1.4)
    axes[2].set_title("static conditions hold (green); runs: o ok, x not ok")
    for r in runs:
        if "status" not in r or r["status"] == "rejected":
            continue
        q2, q3 = r["q0"][1], r["q0"][2]
        mk = "o" if r["status"] == "ok" else "x"
        col = "k" if r["travel_m"] > 0 else "tab:purple"
        axes[2].plot(q2 + (0.04 if r["travel_m"] > 0 else -0.04), q3, mk, color=col, ms=7,
                     mfc="none" if mk == "o" else col)
    axes[2].plot([], [], "ko", mfc="none", label="travel +0.1 m")
    axes[2].plot([], [], "o", color="tab:purple", mfc="none", label="travel -0.1 m")
    axes[2].legend(fontsize=7, loc="lower left")
    for ax in axes:
        ax.set_xlabel("q2 [rad]")
        ax.set_ylabel("q3 [rad]")
        ax.contour(grid, grid, S.astype(float), levels=[0.5], colors="k", linewidths=0.8)
    fig.suptitle("paper-literal law over start configurations (q_b fixed; white: near-singular J)")
    fig.tight_layout()
    return fig
