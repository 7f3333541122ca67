"""Figures mirroring the paper's Figures 2 and 3, plus force, weights and comparisons.

Every figure is drawn from a run's logs only, saved as PNG and SVG.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

# Files only, no window: Agg, unless the caller chose a backend (MPLBACKEND, or pyplot already
# imported, as in a notebook whose inline backend would otherwise stop showing figures).
if not os.environ.get("MPLBACKEND") and "matplotlib.pyplot" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pin_dem.sim.loop.runlog import RunResult  # noqa: E402


def save(fig: plt.Figure, path: Path, tight: bool = True) -> list[Path]:
    """Save ``fig`` as ``path``.png and ``path``.svg, then close it.

    ``tight`` crops the files to the drawn area (``bbox_inches="tight"``: one more draw per
    file); the per-run figures have a fixed layout and are saved without it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    out = []
    for ext in ("png", "svg"):
        p = path.with_suffix(f".{ext}")
        tmp = p.with_name(f".{p.name}.tmp.{ext}")
        fig.savefig(tmp, dpi=130, bbox_inches="tight" if tight else None)
        tmp.replace(p)
        out.append(p)
    plt.close(fig)
    return out


def _onset(ax: plt.Axes, res: RunResult) -> None:
    d = res.scenario.disturbance
    if d.kind != "none":
        ax.axvline(d.t_on, color="tab:green", lw=1.2, ls="--", label="disturbance on")


#: fixed margins of the per-run figures (the envelope of what ``tight_layout`` chose on the
#: paper's runs, diverged and short ones included): a tight layout costs a draw per figure
#: and a tight bounding box one more per file
PAPER_LAYOUT = {"left": 0.085, "right": 0.985, "bottom": 0.08, "top": 0.905, "wspace": 0.23,
                "hspace": 0.3}
FORCE_LAYOUT = {"left": 0.06, "right": 0.99, "bottom": 0.165, "top": 0.765, "wspace": 0.3}


def lift_all(con: Any, x1: np.ndarray, x2_guess: np.ndarray) -> np.ndarray:
    """The points p_a = [x1; sigma(x1)] on the constraint for every row of ``x1`` (N, r):
    affine in x1 on an affine constraint (phi linear in p_a, so sigma is: built from r + 1
    lifts, as :func:`sim.evaluation.tracking.along_across`), else one lift per row with row k
    of ``x2_guess`` as its start."""
    if con.is_affine and x1.shape[0] and np.isfinite(x1).all():
        r = x1.shape[1]
        p0 = np.asarray(con.lift(np.zeros(r), x2_guess[0]), dtype=float)
        G = np.stack([np.asarray(con.lift(np.eye(r)[j], x2_guess[0]), dtype=float) - p0
                      for j in range(r)], axis=1)
        return x1 @ G.T + p0
    return np.array([con.lift(x, x2_guess[k]) for k, x in enumerate(x1)]).reshape(
        x1.shape[0], con.n)


def _xy(res: RunResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    L = res.log.trimmed()
    n_u = res.setup.nominal.n_u
    pa = L["p"][:, n_u:]
    con = res.setup.constraint
    pad = lift_all(con, L["x1d"], pa[:, list(con.x2_index)])
    return L["t"][:, 0], pa, pad


def _series(ax: plt.Axes, res: RunResult, t: np.ndarray, curves: list[tuple[str, np.ndarray]],
            ylabel: str, title: str, refs: list[np.ndarray] | None = None) -> None:
    """Time series with optional dashed references, the disturbance onset and a legend."""
    for k, (label, y) in enumerate(curves):
        ax.plot(t, y, label=label)
        if refs is not None:
            ax.plot(t, refs[k], "k--", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    _onset(ax, res)
    ax.legend(fontsize=8)


def paper_figure(res: RunResult, title: str) -> plt.Figure:
    """End-effector trajectory, position, velocities and applied torques (Figures 2 and 3).

    The trajectory panel is the x-y plane (a top view for spatial arms); the constraint is
    drawn when it is a curve in that plane.
    """
    L = res.log.trimmed()
    t, pa, pad = _xy(res)
    n_u = res.setup.nominal.n_u
    names = ("x_ef", "y_ef", "z_ef")[: pa.shape[1]]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    ax = axes[0, 0]
    ax.plot(pa[:, 0], pa[:, 1], lw=2, label="end-effector")
    ax.plot(pad[:, 0], pad[:, 1], "k--", lw=1, label="reference")
    con = res.setup.constraint
    if con.n == 2 and con.r == 1:
        ext = np.ptp(pa[:, con.x1_index[0]]) * 0.3 + 0.01
        x1 = pa[:, con.x1_index[0]]
        xs = np.linspace(x1.min() - ext, x1.max() + ext, 50)
        curve = np.array([con.lift(np.array([x]), pa[0, list(con.x2_index)]) for x in xs])
        ax.plot(curve[:, 0], curve[:, 1], color="0.6", lw=6, alpha=0.4, label="constraint")
    ax.plot(pa[0, 0], pa[0, 1], "go", label="start")
    ax.set_xlabel("x_ef [m]")
    ax.set_ylabel("y_ef [m]")
    ax.set_title("end-effector trajectory" + (" (top view)" if pa.shape[1] == 3 else ""))
    ax.axis("equal")
    ax.legend(fontsize=8)
    _series(axes[0, 1], res, t, [(nm, pa[:, i]) for i, nm in enumerate(names)],
            "position [m]", "end-effector position (dashed: reference)",
            refs=[pad[:, i] for i in range(len(names))])
    _series(axes[1, 0], res, t,
            [(f"{nm[0]}dot_ef", L["pdot"][:, n_u + i]) for i, nm in enumerate(names)],
            "velocity [m/s]", "end-effector velocities")
    _series(axes[1, 1], res, t,
            [(f"tau_{i + 2}", L["tau"][:, i]) for i in range(L["tau"].shape[1])],
            "torque [N m]", "applied torques")
    fig.suptitle(title)
    fig.subplots_adjust(**PAPER_LAYOUT)
    return fig


def _along(res: RunResult) -> np.ndarray:
    """Signed arc-length tracking error along the constraint [m] (as the metrics)."""
    from pin_dem.sim.evaluation.tracking import along_across

    L = res.log.trimmed()
    return along_across(res.setup.constraint, L["p"][:, res.setup.nominal.n_u:], L["x1d"])[0]


def force_figure(res: RunResult, title: str) -> plt.Figure:
    """Contact multiplier against its reference (multiplier units, as the metrics), tracking
    error along the constraint, drift of the passive coordinates, network weight norm."""
    from pin_dem.sim.evaluation.metrics import passive_drift

    L = res.log.trimmed()
    t = L["t"][:, 0]
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.6))
    for i in range(L["lam"].shape[1]):
        axes[0].plot(t, L["lam"][:, i], label=f"lambda_{i}")
        axes[0].plot(t, L["lamd"][:, i], "k--", lw=0.8, label=f"lambda_d_{i}")
    axes[0].axhline(0.0, color="tab:red", lw=0.8, alpha=0.6)
    axes[0].fill_between(t, 0.0, np.minimum(L["lam"].min(axis=1), 0.0), color="tab:red",
                         alpha=0.25, label="pulling (lambda < 0)")
    axes[0].set_ylabel("lambda [multiplier units]")
    axes[0].set_title("contact multiplier (force = lambda |J_c| N)")
    axes[1].plot(t, 1e3 * _along(res))
    axes[1].set_ylabel("arc-length error [mm]")
    axes[1].set_title("tracking error along the constraint")
    _, dqb, dpu = passive_drift(res)
    for i in range(dqb.shape[1]):
        axes[2].plot(t, dqb[:, i], label=f"q_b{i} - q_b{i}(0)")
    for i in range(dpu.shape[1]):
        axes[2].plot(t, dpu[:, i], "--", label=f"p_u{i} - p_u{i}(0) (EE angle)")
    axes[2].set_ylabel("drift [rad]")
    axes[2].set_title("passive coordinates")
    axes[2].legend(fontsize=7)
    axes[3].plot(t, L["theta_norm"][:, 0])
    axes[3].set_ylabel("||Theta||")
    axes[3].set_title("network weight norm")
    for ax in axes:
        ax.set_xlabel("t [s]")
        _onset(ax, res)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{title} [{res.status}]")
    fig.subplots_adjust(**FORCE_LAYOUT)
    return fig


def comparison_figure(runs: Sequence[tuple[str, RunResult]], title: str) -> plt.Figure:
    """Tracking and force errors of several runs on common axes."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    for label, res in runs:
        L = res.log.trimmed()
        t = L["t"][:, 0]
        axes[0].plot(t, 1e3 * _along(res), label=f"{label} [{res.status}]")
        axes[1].plot(t, (L["lam"] - L["lamd"])[:, 0], label=label)
    axes[0].set_ylabel("arc-length error along the constraint [mm]")
    axes[1].set_ylabel("lambda - lambda_d [multiplier units]")
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    if runs:
        _onset(axes[0], runs[0][1])
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig
