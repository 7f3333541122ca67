"""``pin-dem mujoco``: the paper's controller on three plants, and how much of its
performance survives a real surface.

Comparison: each case (the paper's nominal and disturbed cases with lambda_d = 0, and both
pressing with the lambda_d of ``paper_force_mujoco``, 0.03) on the constrained DEM plant, the
constrained free-floating SM plant and the MuJoCo plant (one-sided compliant contact). One
table (``comparison.md``) and one figure (``comparison.png``/``.svg``), every number from the
runs.

Sweep: the pressing nominal case on the MuJoCo plant over the friction coefficient
(0, 0.1, 0.5, 1) and the contact stiffness (``solref`` time constant), reported as a figure
(``sweep.png``) and a table (``sweep.md``): tracking and force errors, and how long the
contact held.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from pin_dem.sim.loop.runlog import RunResult
from pin_dem.sim.reporting.figures import plt
from pin_dem.sim.reporting.outputs import write_run
from pin_dem.sim.setup.scenario import Scenario, load_scenario
from pin_dem.sim.studies.common import simulate, write_study

PLANTS = ("dem", "sm", "mujoco")
#: the sweep: Coulomb coefficients and contact time constants [s] (stiffer: smaller)
FRICTIONS = (0.0, 0.1, 0.5, 1.0)
TIMECONSTS = (0.005, 0.01, 0.02, 0.05)


def cases(duration: float | None = None) -> dict[str, Scenario]:
    """The compared cases (MuJoCo scenarios; the other plants by ``plant.kind``)."""
    press = load_scenario("paper_force_mujoco")
    dist = load_scenario("paper_disturbed_mujoco")
    out = {
        "nominal": load_scenario("paper_nominal_mujoco"),
        "disturbed": dist,
        "pressing": press,
        "pressing_disturbed": dist.replace(
            name="paper_force_disturbed_mujoco", reference=press.reference.__dict__,
            plant=press.plant.__dict__ | {"mujoco": press.plant.mujoco.__dict__}),
    }
    if duration is not None:
        out = {k: sc.replace(sim={"duration": duration}) for k, sc in out.items()}
    return out


def on_plant(sc: Scenario, kind: str) -> Scenario:
    """``sc`` on the plant ``kind`` (same task, start, uncertainty and disturbance)."""
    return sc.replace(name=f"{sc.name.removesuffix('_mujoco')}_{kind}",
                      plant={"kind": kind, "mujoco": sc.plant.mujoco.__dict__})


def _end(m: dict[str, Any]) -> str:
    if m["status"] == "ok":
        return "ok"
    err = str(m.get("error") or "")
    if "ContactLost" in err or m["status"] == "contact_lost":
        return f"contact lost at {m['sim_time_s']:.3f} s"
    return f"{m['status']} at {m['sim_time_s']:.3f} s"


COLUMNS = (("rms_tracking_error_m", "rms e along [mm]", 1e3, "{:.4f}"),
           ("max_tracking_error_m", "max e along [mm]", 1e3, "{:.4f}"),
           ("rms_force_error", "rms lam-lam_d", 1.0, "{:.2e}"),
           ("max_force_error", "max lam-lam_d", 1.0, "{:.2e}"),
           ("max_constraint_violation_m", "max dist [mm]", 1e3, "{:.4f}"))


def comparison_table(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """Markdown: one row per (case, plant), errors up to the end of each run."""
    head = ("| case | plant | outcome | " + " | ".join(h for _, h, _, _ in COLUMNS)
            + " | min f_n [N] | separations | us/period |")
    lines = [head, "|---" * (len(COLUMNS) + 6) + "|"]
    for case, per_plant in results.items():
        for kind, m in per_plant.items():
            cells = [f.format(s * m[k]) if m.get(k) is not None and np.isfinite(m[k]) else "-"
                     for k, _, s, f in COLUMNS]
            fmin = m.get("contact_min_normal_force_n")
            seps = m.get("contact_separation_count")
            lines.append(f"| {case} | {kind} | {_end(m)} | " + " | ".join(cells)
                         + f" | {'-' if fmin is None else f'{fmin:.3g}'} | "
                         f"{'-' if seps is None else seps} | "
                         f"{m['us_per_control_period']:.0f} |")
    return "\n".join(lines) + "\n"


def comparison_figure(runs: dict[str, dict[str, RunResult]]) -> plt.Figure:
    """Per case: tracking error x1 - x1^d and contact multiplier lambda (dashed: lambda^d) on
    the three plants."""
    fig, axes = plt.subplots(len(runs), 2, figsize=(12, 2.8 * len(runs)), squeeze=False)
    colors = {"dem": "tab:blue", "sm": "tab:orange", "mujoco": "tab:green"}
    for row, (case, per_plant) in enumerate(runs.items()):
        for kind, res in per_plant.items():
            L = res.log.trimmed()
            t = L["t"][:, 0]
            axes[row, 0].plot(t, 1e3 * (L["x1"] - L["x1d"])[:, 0], color=colors[kind],
                              label=kind)
            axes[row, 1].plot(t, L["lam"][:, 0], color=colors[kind], label=kind)
            if kind == "dem":
                axes[row, 1].plot(t, L["lamd"][:, 0], "k--", lw=0.8, label="lambda_d")
        axes[row, 0].set_ylabel("x1 - x1d [mm]")
        axes[row, 1].set_ylabel("lambda [multiplier units]")
        axes[row, 0].set_title(f"{case}: tracking error")
        axes[row, 1].set_title(f"{case}: contact multiplier (MuJoCo: f_n / |J_c| >= 0)")
        for ax in axes[row]:
            ax.grid(alpha=0.3)
            ax.axhline(0.0, color="0.5", lw=0.6)
        axes[row, 1].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("paper controller on the DEM, SM and MuJoCo plants")
    fig.tight_layout()
    return fig


def run_comparison(out: Path, duration: float | None = None, progress: bool = True
                   ) -> dict[str, Any]:
    """Every case on every plant; run directories, table and figure under ``out``."""
    out = Path(out)
    results: dict[str, dict[str, dict[str, Any]]] = {}
    runs: dict[str, dict[str, RunResult]] = {}
    for case, sc in cases(duration).items():
        for kind in PLANTS:
            if progress:
                print(f"[compare] {case} on {kind}", file=sys.stderr)
            res = simulate(on_plant(sc, kind), progress=progress)
            m = write_run(res, out / case / kind, f"{case} on the {kind} plant",
                          criterion=kind == "dem")
            results.setdefault(case, {})[kind] = m
            runs.setdefault(case, {})[kind] = res
    table = comparison_table(results)
    write_study(out, "comparison", results, lambda: comparison_figure(runs), table,
                data_name="comparison")
    return {"table": table, "results": results}


def sweep_scenario(mu: float, timeconst: float, duration: float | None = None) -> Scenario:
    """The pressing nominal case on MuJoCo with friction ``mu`` and time constant
    ``timeconst`` [s] (elliptic cone)."""
    sc = load_scenario("paper_force_mujoco")
    cfg = sc.plant.mujoco.__dict__ | {"friction": mu, "solref": (timeconst, 1.0),
                                      "cone": "elliptic"}
    sc = sc.replace(name=f"sweep_mu{mu:g}_tc{timeconst:g}", plant={"kind": "mujoco",
                                                                   "mujoco": cfg})
    return sc.replace(sim={"duration": duration}) if duration is not None else sc


def run_sweep(out: Path, duration: float | None = None, progress: bool = True
              ) -> dict[str, Any]:
    """The friction x stiffness sweep; figure, table and metrics under ``out``."""
    out = Path(out)
    rows: list[dict[str, Any]] = []
    ref = simulate(on_plant(load_scenario("paper_force_mujoco").replace(
        **({"sim": {"duration": duration}} if duration is not None else {})), "dem"))
    from pin_dem.sim.evaluation.metrics import compute_metrics

    ref_m = compute_metrics(ref)
    for tc in TIMECONSTS:
        for mu in FRICTIONS:
            sc = sweep_scenario(mu, tc, duration)
            if progress:
                print(f"[sweep] mu = {mu:g}, timeconst = {tc:g} s", file=sys.stderr)
            res = simulate(sc)
            m = compute_metrics(res)
            in_contact = (m.get("contact_sliding_time_s") or 0.0) + (
                m.get("contact_sticking_time_s") or 0.0)
            rows.append({"in_contact_s": in_contact, "friction": mu, "timeconst_s": tc,
                         "status": m["status"],
                         "error": m["error"], "held_s": m["sim_time_s"],
                         "rms_tracking_error_m": m["rms_tracking_error_m"],
                         "rms_force_error": m["rms_force_error"],
                         "max_penetration_m": m.get("contact_max_penetration_m"),
                         "sliding_time_s": m.get("contact_sliding_time_s"),
                         "separation_count": m.get("contact_separation_count"),
                         "separation_time_s": m.get("contact_separation_time_s"),
                         "sticking_time_s": m.get("contact_sticking_time_s"),
                         "stick_slip_count": m.get("contact_stick_slip_count")})
    lines = ["| timeconst [s] | mu | outcome | run [s] | rms e along [mm] | rms lam-lam_d "
             "| max penetration [um] | separations (total [s]) | sliding [s] | sticking [s] "
             "| stick-slip |", "|---" * 11 + "|"]
    for r in rows:
        outcome = "ok" if r["status"] == "ok" else ("contact lost" if "ContactLost" in str(
            r["error"]) else r["status"])
        lines.append(f"| {r['timeconst_s']:g} | {r['friction']:g} | {outcome} | "
                     f"{r['held_s']:.3f} | {1e3 * r['rms_tracking_error_m']:.4f} | "
                     f"{r['rms_force_error']:.2e} | {1e6 * r['max_penetration_m']:.1f} | "
                     f"{r['separation_count']} ({r['separation_time_s']:.3f}) | "
                     f"{r['sliding_time_s']:.3f} | {r['sticking_time_s']:.3f} | "
                     f"{r['stick_slip_count']} |")
    lines.append(f"| DEM plant (bilateral) | - | {ref_m['status']} | - | "
                 f"{1e3 * ref_m['rms_tracking_error_m']:.4f} | "
                 f"{ref_m['rms_force_error']:.2e} | - | - | - | - | - |")
    table = "\n".join(lines) + "\n"
    write_study(out, "sweep", {"rows": rows, "dem_reference": ref_m},
                lambda: sweep_figure(rows, ref_m), table, data_name="sweep")
    return {"table": table, "rows": rows}


def sweep_figure(rows: list[dict[str, Any]], ref: dict[str, Any]) -> plt.Figure:
    """Errors and time in contact against the friction coefficient, one line per stiffness;
    dotted: the DEM plant (bilateral, frictionless); hollow markers: runs that lost contact or
    failed (errors up to that instant, not joined by the lines)."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for tc in TIMECONSTS:
        sel = [r for r in rows if r["timeconst_s"] == tc]
        for ax, key, scale in ((axes[0], "rms_tracking_error_m", 1e3),
                               (axes[1], "rms_force_error", 1.0),
                               (axes[2], "in_contact_s", 1.0)):
            full = key == "in_contact_s"  # errors: the line joins completed runs only
            pts = [r for r in sel if full or r["status"] == "ok"]
            line, = ax.plot([r["friction"] for r in pts], [scale * r[key] for r in pts], "-",
                            label=f"timeconst {tc:g} s")
            for r in sel:
                ax.plot(r["friction"], scale * r[key], "o", color=line.get_color(),
                        mfc=line.get_color() if r["status"] == "ok" else "none")
    axes[0].axhline(1e3 * ref["rms_tracking_error_m"], color="k", ls=":", label="DEM plant")
    axes[1].axhline(ref["rms_force_error"], color="k", ls=":", label="DEM plant")
    axes[0].set_ylabel("rms error along the constraint [mm]")
    axes[1].set_ylabel("rms lambda - lambda_d [multiplier units]")
    axes[2].set_ylabel("time in contact (f_n > 0) [s]")
    axes[0].set_yscale("log")
    axes[1].set_yscale("log")
    for ax in axes:
        ax.set_xlabel("friction coefficient mu")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    lam_d = load_scenario("paper_force_mujoco").reference.lambda_d[0]
    fig.suptitle(f"pressing (lambda_d = {lam_d:g}, 4 s) on MuJoCo: friction and contact "
                 "stiffness (hollow: not ok: degraded, or contact lost with errors up to then)")
    fig.tight_layout()
    return fig


def run_mujoco_study(out: Path, duration: float | None = None, sweep: bool = True,
                     progress: bool = True) -> dict[str, Any]:
    """Comparison (and sweep) under ``out``."""
    summary = run_comparison(Path(out), duration, progress)
    if sweep:
        summary["sweep"] = run_sweep(Path(out), duration, progress)
    return summary
