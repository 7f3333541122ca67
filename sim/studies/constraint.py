"""Constraint uncertainty: the real surface tilted and offset from the nominal one
(``pin-dem study constraint``).

The paper folds Delta phi and Delta J_c into Delta f (section 2.2) and never varies them. Here
the disturbed case (delta, tau_d, paper gains) is run with the plant's line turned by
``plant_tilt_rad`` about the start point and shifted by ``plant_offset_m`` along its normal
(:class:`sim.setup.sections.ConstraintConfig`), over a grid of both. The controller keeps the
nominal
J_c, L and sigma. Reported per run: status and reason, RMS tracking error along the line
(measured from the nominal reference point's projection onto the real line), the multiplier
error and the pulling fraction.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pin_dem.sim.reporting.figures import plt
from pin_dem.sim.setup.scenario import load_scenario
from pin_dem.sim.studies.common import STUDY_ROOT, progress, run_row, simulate, write_study

TILTS = (-0.2, -0.05, 0.0, 0.05, 0.2)  # [rad]
OFFSETS = (-0.02, -0.005, 0.0, 0.005, 0.02)  # [m]


def run_study(out: Path = STUDY_ROOT / "constraint", tilts: tuple[float, ...] = TILTS,
              offsets: tuple[float, ...] = OFFSETS, duration: float | None = None,
              show_progress: bool = True) -> dict[str, Any]:
    """Run the grid, write ``summary.json`` and ``constraint.png/svg``."""
    base = load_scenario("paper_disturbed")
    if duration is not None:
        base = base.replace(sim={"duration": duration})
    rows: list[dict[str, Any]] = []
    grid = [(a, o) for a in tilts for o in offsets]
    for i, (tilt, off) in enumerate(grid):
        progress(show_progress, i, len(grid), f"constraint tilt {tilt:+g} rad offset "
                 f"{off:+g} m")
        res = simulate(base.replace(constraint={"plant_tilt_rad": tilt,
                                                "plant_offset_m": off}))
        rows.append({"plant_tilt_rad": tilt, "plant_offset_m": off, **run_row(res)})
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    summary = {"scenario": "paper_disturbed", "rows": rows, "status_counts": counts,
               "ok": [(r["plant_tilt_rad"], r["plant_offset_m"]) for r in rows
                      if r["status"] == "ok"]}
    write_study(Path(out), "constraint", summary, lambda: _figure(rows, tilts, offsets))
    return summary


def _figure(rows: list[dict[str, Any]], tilts: tuple[float, ...],
            offsets: tuple[float, ...]) -> plt.Figure:
    E = np.full((len(offsets), len(tilts)), np.nan)
    F = np.full_like(E, np.nan)
    for r in rows:
        i, j = offsets.index(r["plant_offset_m"]), tilts.index(r["plant_tilt_rad"])
        E[i, j] = 1e3 * r["rms_tracking_error_m"]
        F[i, j] = r["max_force_error"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, Z, lab in ((axes[0], E, "RMS error along the line [mm]"),
                       (axes[1], F, "max |lambda - lambda_d| [multiplier units]")):
        im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis")
        fig.colorbar(im, ax=ax, label=lab)
        ax.set_xticks(range(len(tilts)), [f"{t:g}" for t in tilts])
        ax.set_yticks(range(len(offsets)), [f"{o:g}" for o in offsets])
        ax.set_xlabel("plant_tilt_rad")
        ax.set_ylabel("plant_offset_m")
        for r in rows:
            i, j = offsets.index(r["plant_offset_m"]), tilts.index(r["plant_tilt_rad"])
            ax.text(j, i, r["status"][:4], ha="center", va="center", fontsize=7, color="w")
    axes[0].set_title("tracking (text: status)")
    axes[1].set_title("force")
    fig.suptitle("real line tilted / offset from the controller's nominal one (disturbed case)")
    fig.tight_layout()
    return fig
