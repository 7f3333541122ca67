"""Which pressing force keeps a one-sided contact: ``pin-dem study pressing``.

The paper's lambda^d = 0 leaves the contact to a bilateral guide: the multiplier pulls in a
large part of the run. Here the paper's disturbed case (uncertainty delta and tau_d, paper
gains) is run with lambda^d > 0, ramped in over ``lambda_ramp``, on the free-floating SM plant
(``paper_disturbed_sm``: the contact force moves the system's centre of mass, which the pinned
DEM plant leaves out, so a contact verdict is made there), held bilateral (so the whole
trajectory is seen; a unilateral run is the same trajectory up to its first pulling sample,
see tests/test_sim_outcome.py), for a grid of lambda^d, ramp times and both input maps. For
each run: the smallest multiplier, where it occurs, the pulling fraction, and the outcome a
unilateral contact with zero tolerance and with ``pull_tolerance`` would have had
(``contact_lost`` at the first sample below -tolerance, else the run's verdict as a one-sided
contact: the ``[tolerances]`` with the separations after the first touch counted).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pin_dem.sim.evaluation.outcome import FINISHED, classify_log
from pin_dem.sim.reporting.figures import plt
from pin_dem.sim.setup.scenario import load_scenario
from pin_dem.sim.studies.common import STUDY_ROOT, progress, run_row, simulate, write_study

LAMBDA_D = (0.01, 0.02, 0.03, 0.05, 0.07, 0.08, 0.1, 0.12)
RAMPS = (0.1, 0.5)
VARIANTS = ("paper", "coupled")


#: the plant of the study's verdicts
PLANT = "sm"


def _unilateral_outcome(lam: np.ndarray, t: np.ndarray, status: str, tol: float
                        ) -> tuple[str, float | None]:
    """(status a unilateral contact with ``tol`` would have had, time it would stop);
    ``status``: the run's verdict as a one-sided contact."""
    bad = np.flatnonzero(lam.min(axis=1) < -tol)
    if bad.size:
        return "contact_lost", float(t[bad[0]])
    return status, None


def run_study(out: Path = STUDY_ROOT / "pressing", lambda_d: tuple[float, ...] = LAMBDA_D,
              ramps: tuple[float, ...] = RAMPS, variants: tuple[str, ...] = VARIANTS,
              pull_tolerance: float = 1e-3, duration: float | None = None,
              show_progress: bool = True) -> dict[str, Any]:
    """Run the sweep, write ``summary.json`` and ``pressing.png/svg``; return the summary."""
    base = load_scenario("paper_disturbed_sm").replace(contact={"unilateral": False})
    assert base.plant_kind == PLANT
    if duration is not None:
        base = base.replace(sim={"duration": duration})
    rows: list[dict[str, Any]] = []
    grid = [(v, r, ld) for v in variants for r in ramps for ld in lambda_d]
    for i, (variant, ramp, ld) in enumerate(grid):
        progress(show_progress, i, len(grid), f"pressing {variant} ramp {ramp:g} s "
                 f"lambda_d {ld:g}")
        sc = base.replace(reference={"lambda_d": (ld,), "lambda_ramp": ramp},
                          controller={"variant": variant})
        res = simulate(sc)
        L = res.log.trimmed()
        t, lam = L["t"][:, 0], L["lam"]
        row = {"variant": variant, "lambda_ramp_s": ramp, "lambda_d": ld, **run_row(res)}
        one_sided = res.status
        if res.status in FINISHED:  # the verdict of a one-sided contact: separations count
            one_sided, row["one_sided_reason"] = classify_log(res.setup, L, one_sided=True)
        k = int(np.argmin(lam.min(axis=1)))
        row["min_lambda_t_s"] = float(t[k])
        row["unilateral_strict"], row["unilateral_strict_stop_s"] = _unilateral_outcome(
            lam, t, one_sided, 0.0)
        row["unilateral_tol"], row["unilateral_tol_stop_s"] = _unilateral_outcome(
            lam, t, one_sided, pull_tolerance)
        rows.append(row)
    summary: dict[str, Any] = {
        "question": "which lambda_d keeps a one-sided contact in the disturbed case",
        "scenario": "paper_disturbed_sm with lambda_d > 0 ramped in (free-floating SM "
                    "plant held bilateral, outcomes of a unilateral contact derived from the "
                    "multiplier)", "plant": PLANT,
        "pull_tolerance": pull_tolerance, "rows": rows, "keeps_contact": {}}
    for variant in variants:
        for ramp in ramps:
            sel = [r for r in rows if r["variant"] == variant and r["lambda_ramp_s"] == ramp]
            key = f"{variant}/ramp_{ramp:g}s"
            summary["keeps_contact"][key] = {
                "strict_ok": [r["lambda_d"] for r in sel if r["unilateral_strict"] == "ok"],
                "within_tolerance_ok": [r["lambda_d"] for r in sel
                                        if r["unilateral_tol"] == "ok"],
            }
    write_study(Path(out), "pressing", summary,
                lambda: _figure(rows, variants, ramps, pull_tolerance))
    return summary


def _figure(rows: list[dict[str, Any]], variants: tuple[str, ...], ramps: tuple[float, ...],
            tol: float) -> plt.Figure:
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    for variant in variants:
        for ramp in ramps:
            sel = [r for r in rows if r["variant"] == variant and r["lambda_ramp_s"] == ramp]
            ld = [r["lambda_d"] for r in sel]
            ls = "-" if variant == "paper" else "--"
            lab = f"{variant}, ramp {ramp:g} s"
            axes[0].plot(ld, [r["min_lambda"] for r in sel], ls, marker="o", label=lab)
            axes[1].plot(ld, [100 * r["pull_fraction"] for r in sel], ls, marker="o",
                         label=lab)
            bad = [r for r in sel if r["status"] != "ok"]
            axes[0].plot([r["lambda_d"] for r in bad], [r["min_lambda"] for r in bad], "kx",
                         ms=9)
    axes[0].axhline(0.0, color="k", lw=0.8)
    axes[0].axhline(-tol, color="tab:red", lw=0.8, ls=":", label=f"-pull_tolerance ({tol:g})")
    axes[0].set_yscale("symlog", linthresh=1e-4)
    axes[0].set_ylabel("min lambda over the run [multiplier units]")
    axes[0].set_title("smallest multiplier (x: run not ok: degraded/diverged)")
    axes[1].set_ylabel("samples pulling [%]")
    axes[1].set_title("fraction of the run the surface pulls")
    for ax in axes:
        ax.set_xlabel("lambda_d [multiplier units]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("pressing under the paper's delta and tau_d (paper gains)")
    fig.tight_layout()
    return fig
