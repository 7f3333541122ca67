"""Figures of a tuning run (PNG + SVG): the history of the study, the Pareto front of its
candidates (tracking vs force vs torque, each aggregated over the draws as the objective is),
and the held-out comparison."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pin_dem.sim.tune.objective import TERMS


def pareto_mask(points: np.ndarray) -> np.ndarray:
    """Rows of ``points`` (lower is better in every column) that no other row dominates."""
    n = points.shape[0]
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        better_eq = np.all(points <= points[i], axis=1)
        strictly = np.any(points < points[i], axis=1)
        if np.any(better_eq & strictly):
            keep[i] = False
    return keep


def _save(fig: Any, path: Path) -> None:
    from pin_dem.sim.reporting.figures import save

    save(fig, path)


def history_figure(trials: list[Any], baseline: float | None, out: Path, title: str) -> None:
    """Objective of every finished candidate and the running best."""
    import matplotlib.pyplot as plt

    x = np.array([t.number for t in trials])
    y = np.array([t.value for t in trials])
    fig, ax = plt.subplots(figsize=(7, 3.8))
    ax.plot(x, y, ".", color="tab:blue", alpha=0.6, label="candidate")
    ax.step(x, np.minimum.accumulate(y), where="post", color="k", label="best so far")
    if baseline is not None:
        ax.axhline(baseline, color="tab:red", ls="--", lw=1, label="the scenario's own gains")
    ax.set_yscale("log")
    ax.set_xlabel("candidate (Optuna trial number)")
    ax.set_ylabel("objective (cost over the tuning draws)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, out / "history")


def pareto_figure(trials: list[Any], best: int, baseline: int | None, out: Path) -> int:
    """The three pairs of cost terms, the 3-D Pareto front highlighted; returns its size."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    names = list(TERMS)
    P = np.array([[t.user_attrs[k] for k in names] for t in trials], dtype=float)
    front = pareto_mask(P)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, (i, j) in zip(axes, ((0, 1), (0, 2), (1, 2)), strict=True):
        ax.scatter(P[~front, i], P[~front, j], s=10, color="0.7", label="dominated")
        ax.scatter(P[front, i], P[front, j], s=16, color="tab:blue", label="Pareto front")
        for num, style, label in ((best, "r*", "best objective"),
                                  (baseline, "ks", "own gains")):
            if num is None:
                continue
            k = [t.number for t in trials].index(num)
            ax.plot(P[k, i], P[k, j], style, ms=10, mfc="none" if style == "ks" else None,
                    label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            # labels at 1, 2, 5 x 10^k on a narrow range, at 10^k on a wide one
            subs = (1.0, 2.0, 5.0) if hi < 100 * lo else (1.0,)
            axis.set_major_locator(LogLocator(subs=subs))
            axis.set_major_formatter(FormatStrFormatter("%.3g"))
            axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(f"{names[i]} term")
        ax.set_ylabel(f"{names[j]} term")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("candidates' cost terms over the tuning draws (scaled by the tolerances); "
                 f"{int(front.sum())} of {len(trials)} on the 3-D Pareto front", fontsize=10)
    fig.tight_layout()
    _save(fig, out / "pareto")
    return int(front.sum())


def holdout_figure(h: dict[str, Any], out: Path) -> None:
    """Success rates with Wilson intervals, and the paired costs of every held-out draw."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    ax = axes[0]
    names = ("own", "tuned")
    rate = np.array([h[n]["success_rate"] for n in names])
    lo = np.array([h[n]["wilson95"][0] for n in names])
    hi = np.array([h[n]["wilson95"][1] for n in names])
    ax.bar([0, 1], rate, color=["tab:gray", "tab:blue"], alpha=0.8)
    ax.errorbar([0, 1], rate, yerr=[rate - lo, hi - rate], fmt="none", ecolor="k", capsize=4)
    ax.set_xticks([0, 1], ["own gains", "tuned gains"])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate (status ok)")
    ax.set_title(f"{h['draws']} held-out draws, 95% Wilson interval", fontsize=10)
    ax = axes[1]
    c_o, c_t = np.array(h["costs_own"]), np.array(h["costs_tuned"])
    ax.loglog(c_o, c_t, ".", color="tab:blue", alpha=0.6)
    lim = [min(c_o.min(), c_t.min()) * 0.8, max(c_o.max(), c_t.max()) * 1.25]
    ax.plot(lim, lim, "k-", lw=0.8, label="equal cost")
    ax.set_xlim(lim)
    ax.set_ylim(lim)
    cd = h["cost_difference"]
    ax.set_xlabel("cost with the own gains, per held-out draw")
    ax.set_ylabel("cost with the tuned gains")
    ax.set_title(f"below the line: tuned better ({cd['tuned_better']} of {h['draws']}); mean "
                 f"difference {cd['mean']:.3g} [{cd['t95'][0]:.3g}, {cd['t95'][1]:.3g}]",
                 fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, out / "holdout")
