"""Literal ("paper") vs coupled input map, with and without fast adaptation
(``pin-dem study variants``): the numbers behind the discussion in
:mod:`control.hinf_controller`.

Two start configurations (A: q0 = [0, 1.6, 1.2], +0.1 m along x; B: q0 = [0, -1.2, -1.6],
-0.1 m), the nominal and the disturbed plant (section-4 delta and tau_d), both variants, and
Theta = 0 (network off), Z = 1 (paper) and Z^{-1} = 100; every run of the paper task with its
status and reason, tracking and force errors, and the literal loop gains at q0
(``summary.json``, ``variants.md``, ``variants.png/svg``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pin_dem.sim.reporting.figures import plt
from pin_dem.sim.setup.build import build
from pin_dem.sim.setup.scenario import load_scenario
from pin_dem.sim.studies.common import STUDY_ROOT, progress, run_row, simulate, write_study
from pin_dem.sim.studies.workspace import gains_at

CONFIGS = {"A": ((0.0, 1.6, 1.2), 0.1), "B": ((0.0, -1.2, -1.6), -0.1)}
LAWS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("Theta=0", {"kind": "hinf_no_nn"}), ("Z=1", {}), ("Z^-1=100", {"Z_inv": 100.0}))


def run_study(out: Path = STUDY_ROOT / "variants", duration: float | None = 3.0,
              show_progress: bool = True) -> dict[str, Any]:
    """Run the table, write ``summary.json`` and ``variants.md``."""
    rows: list[dict[str, Any]] = []
    grid = [(c, case, v, lab, ctl) for c in CONFIGS for case in ("nominal", "disturbed")
            for v in ("paper", "coupled") for lab, ctl in LAWS]
    gains: dict[str, tuple[float, float]] = {}
    for i, (cname, case, variant, lab, ctl) in enumerate(grid):
        q0, dx = CONFIGS[cname]
        progress(show_progress, i, len(grid), f"variants {cname} {case} {variant} {lab}")
        sc = load_scenario(f"paper_{case}").replace(
            initial={"q": q0}, reference={"distance": (dx,)},
            controller={"variant": variant, **ctl})
        if duration is not None:
            sc = sc.replace(sim={"duration": duration})
        if cname not in gains:
            a, b, _ = gains_at(build(sc).nominal, np.array(q0),
                               np.asarray(sc.constraint.normal, dtype=float))
            gains[cname] = (a, b)
        res = simulate(sc)
        rows.append({"config": cname, "q0": list(q0), "travel_m": dx, "case": case,
                     "variant": variant, "law": lab, **run_row(res)})
    summary = {"configs": {k: {"q0": list(v[0]), "travel_m": v[1],
                               "literal_position_gain_q0": gains[k][0],
                               "literal_k_lambda_force_gain_q0": 0.5 * gains[k][1]}
                           for k, v in CONFIGS.items()}, "rows": rows}
    write_study(Path(out), "variants", summary, lambda: _figure(rows), table(rows))
    return summary


def _figure(rows: list[dict[str, Any]]) -> plt.Figure:
    """RMS error along the line per run (log scale), status written on each bar."""
    fig, axes = plt.subplots(1, 2, figsize=(14, 4.5), sharey=True)
    for ax, cname in zip(axes, CONFIGS, strict=True):
        sel = [r for r in rows if r["config"] == cname]
        y = [1e3 * r["rms_tracking_error_m"] for r in sel]
        col = ["tab:green" if r["status"] == "ok" else "tab:orange"
               if r["status"] == "degraded" else "tab:red" for r in sel]
        ax.bar(range(len(sel)), y, color=col)
        ax.set_xticks(range(len(sel)), [f"{r['case'][:4]} {r['variant']} {r['law']}"
                                        for r in sel], rotation=70, fontsize=7)
        for i, r in enumerate(sel):
            ax.text(i, y[i], r["status"][:4], ha="center", va="bottom", fontsize=6)
        ax.set_yscale("log")
        ax.set_title(f"config {cname}: q0 = {CONFIGS[cname][0]}, travel "
                     f"{CONFIGS[cname][1]:+g} m")
        ax.grid(alpha=0.3, axis="y")
    axes[0].set_ylabel("RMS error along the line [mm] (until the run stopped)")
    fig.suptitle("literal vs coupled input map (green ok, orange degraded, red diverged)")
    fig.tight_layout()
    return fig


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table (mm, multiplier units, status and reason)."""
    lines = ["| config | case | variant | law | status | rms e along [mm] | rms lam-lam_d | "
             "reason |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        why = (r["reason"] or "-").replace("|", "")
        lines.append(f"| {r['config']} | {r['case']} | {r['variant']} | {r['law']} | "
                     f"{r['status']} | {1e3 * r['rms_tracking_error_m']:.4f} | "
                     f"{r['rms_force_error']:.2e} | {why} |")
    return "\n".join(lines) + "\n"
