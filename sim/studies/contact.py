"""Which controller holds a real surface: ``pin-dem study contact``.

Every controller kind on the plants that model the contact's physics, from a touch at zero
force (lambda^d ramped in over 0.5 s), the paper's uncertainty delta and disturbance tau_d:

* MuJoCo (``contact_mujoco``): one-sided, compliant, Coulomb friction mu in ``frictions``,
  pyramidal and elliptic cones (one run for mu = 0, where the cone does not matter);
* the rigid free-floating SM (``contact_sm``): frictionless, strictly one-sided
  (pull_tolerance 1e-9);
* the spatial three-joint arm on a plane (``contact_spatial``, SM plant, strictly one-sided);

for lambda^d in ``lambda_d`` and travel +-0.1 m along the surface (the planar cases). The
controllers: the contact controller, the paper's law (literal input map), its coupled variant,
the model-based law and the PD baseline. Then an ablation of the contact controller on one
MuJoCo case (the most friction) and the strict SM case: each of its additions switched off
in turn (:mod:`control.contact_controller`).

Writes ``summary.json`` (every run's status, reason and metrics), ``contact.md`` (the tables)
and ``contact.png/svg`` (statuses per case, the force and tracking error of the ablation).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from pin_dem.sim.loop.run import simulate
from pin_dem.sim.reporting.figures import plt
from pin_dem.sim.setup.scenario import Scenario, load_scenario
from pin_dem.sim.studies.common import STUDY_ROOT, progress, run_row, write_study

FRICTIONS = (0.0, 0.25, 0.5, 1.0)
CONES = ("pyramidal", "elliptic")
LAMBDA_D = (0.01, 0.02)
DISTANCES = (0.1, -0.1)
#: label -> [controller] keys
CONTROLLERS: dict[str, dict[str, Any]] = {
    "contact": {"kind": "contact"},
    "paper": {"kind": "adaptive_hinf", "variant": "paper"},
    "coupled": {"kind": "adaptive_hinf", "variant": "coupled"},
    "model_based": {"kind": "model_based"},
    "pd_force": {"kind": "pd_force"},
}
#: label -> [controller.contact] keys switched off (the full controller first)
ABLATION: dict[str, dict[str, Any]] = {
    "full": {},
    "paper input map, no model term": {"coupled": False},
    "T s~2 instead of the consistent projection": {"consistent": False},
    "no force integral": {"k_i": 0.0},
    "no push floor": {"lambda_min": 0.0},
    "no friction compensation": {"gamma_mu": 0.0, "mu0": 0.0},
    "no CoM prediction": {"com": False},
    "no network": {"network": False},
}


def _with(sc: Scenario, controller: dict[str, Any]) -> Scenario:
    c = dict(controller)
    contact = c.pop("contact", None)
    ctrl = replace(sc.controller, **c)
    if contact:
        ctrl = replace(ctrl, contact=replace(ctrl.contact, **contact))
    return sc.replace(controller=ctrl)


def cases(frictions: tuple[float, ...] = FRICTIONS, cones: tuple[str, ...] = CONES,
          lambda_d: tuple[float, ...] = LAMBDA_D, distances: tuple[float, ...] = DISTANCES,
          spatial: bool = True) -> list[tuple[str, Scenario]]:
    """(case label, scenario) of the grid (the contact controller; see :func:`_with`)."""
    mj, sm = load_scenario("contact_mujoco"), load_scenario("contact_sm")
    out: list[tuple[str, Scenario]] = []
    for ld in lambda_d:
        for d in distances:
            ref = {"lambda_d": (ld,), "distance": (d,)}
            for mu in frictions:
                for cone in (cones[:1] if mu == 0.0 else cones):
                    cfg = replace(mj.plant.mujoco, friction=mu, cone=cone)
                    label = (f"mujoco mu={mu:g} {cone if mu else '-'} lambda_d={ld:g} "
                             f"d={d:+g}")
                    out.append((label, mj.replace(plant=replace(mj.plant, mujoco=cfg),
                                                  reference=ref)))
            out.append((f"sm strict lambda_d={ld:g} d={d:+g}", sm.replace(reference=ref)))
    if spatial:
        out.append(("spatial sm strict", load_scenario("contact_spatial")))
    return out


def _row(label: str, ctrl: str, res: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"case": label, "controller": ctrl, **run_row(res)}
    plant = res.setup.plant
    if hasattr(plant, "contact_summary"):
        cs = plant.contact_summary()
        row["separations"] = cs["contact_separation_count"]
        row["separated_s"] = cs["contact_separation_time_s"]
    sc = res.scenario
    row["plant"] = sc.plant_kind
    row["duration_s"] = sc.sim.duration
    return row


def run_study(out: Path = STUDY_ROOT / "contact", frictions: tuple[float, ...] = FRICTIONS,
              cones: tuple[str, ...] = CONES, lambda_d: tuple[float, ...] = LAMBDA_D,
              distances: tuple[float, ...] = DISTANCES,
              controllers: tuple[str, ...] = tuple(CONTROLLERS), spatial: bool = True,
              ablation: bool = True, duration: float | None = None,
              show_progress: bool = True, workers: int = 1) -> dict[str, Any]:
    """Run the grid and the ablation (in ``workers`` processes); write the summary, tables
    and figure; return the summary."""
    grid = cases(frictions, cones, lambda_d, distances, spatial)
    if duration is not None:
        grid = [(lab, sc.replace(sim={"duration": duration})) for lab, sc in grid]
    jobs = [(lab, c, _with(sc, CONTROLLERS[c])) for lab, sc in grid for c in controllers]
    abl: list[tuple[str, Scenario]] = []
    if ablation:  # the frictional MuJoCo case with the most friction, the strict SM case
        tail = f"lambda_d={max(lambda_d):g} d={distances[0]:+g}"
        want = (f"mujoco mu={max(frictions):g} {cones[-1] if max(frictions) else '-'} {tail}",
                f"sm strict {tail}")
        bases = [sc for lab, sc in grid if lab in want]
        abl = [(name, _with(base, {"kind": "contact", "contact": keys}))
               for base in (bases or grid[:1][0][1:]) for name, keys in ABLATION.items()]
    tasks: list[tuple[str, str, Scenario, str | None]] = [
        (lab, ctrl, sc, None) for lab, ctrl, sc in jobs]
    tasks += [(abl_case(sc), "contact", sc, name) for name, sc in abl]
    results = _run_all(tasks, workers, show_progress)
    rows = [r for r, _ in results[:len(jobs)]]
    ablation_rows: list[dict[str, Any]] = []
    traces: dict[str, dict[str, np.ndarray]] = {}
    for (name, _), (row, trace) in zip(abl, results[len(jobs):], strict=True):
        ablation_rows.append({"variant": name, **row})
        if row["case"] == ablation_rows[0]["case"]:  # the first case's traces
            traces[name] = trace
    summary: dict[str, Any] = {
        "question": "which controller holds a one-sided, frictional surface on the "
                    "free-floating plants",
        "controllers": list(controllers), "rows": rows, "ablation": ablation_rows,
        "ok": {c: sum(r["status"] == "ok" for r in rows if r["controller"] == c)
               for c in controllers},
        "cases": len(grid)}
    write_study(Path(out), "contact", summary,
                lambda: _figure(rows, list(controllers), [lab for lab, _ in grid], traces),
                tables(summary))
    return summary


def _task(task: tuple[str, str, Scenario, str | None]) -> tuple[dict[str, Any],
                                                               dict[str, np.ndarray]]:
    """One run: its table row and its traces (multiplier, lambda^d, error along x1)."""
    lab, ctrl, sc, _ = task
    res = simulate(sc)
    L = res.log.trimmed()
    trace = {"t": L["t"][:, 0], "lam": L["lam"][:, 0], "lamd": L["lamd"][:, 0],
             "e": L["x1"][:, 0] - L["x1d"][:, 0]}
    return _row(lab, ctrl, res), trace


def _run_all(tasks: list[tuple[str, str, Scenario, str | None]], workers: int,
             show_progress: bool) -> list[tuple[dict[str, Any], dict[str, np.ndarray]]]:
    """Every task, in order; ``workers`` > 1 runs them in that many processes."""
    def label(i: int) -> str:
        lab, ctrl, _, name = tasks[i]
        return f"contact ablation: {name}" if name else f"contact {ctrl}: {lab}"

    if workers <= 1:
        out = []
        for i, t in enumerate(tasks):
            progress(show_progress, i, len(tasks), label(i))
            out.append(_task(t))
        return out
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(_task, t) for t in tasks]
        out = []
        for i, f in enumerate(futures):
            out.append(f.result())
            progress(show_progress, i, len(tasks), label(i))
        return out


def abl_case(sc: Scenario) -> str:
    """The label of an ablation case."""
    m, ref = sc.plant.mujoco, sc.reference
    where = f"mujoco mu={m.friction:g} {m.cone}" if sc.plant_kind == "mujoco" else "sm strict"
    return f"{where} lambda_d={ref.lambda_d[0]:g} d={ref.distance[0]:+g}"


def _fmt(v: Any, scale: float = 1.0, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return f"{v * scale:.{digits}g}"


def tables(summary: dict[str, Any]) -> str:
    """The study's tables in Markdown (statuses per case and controller; the ablation)."""
    ctrls = summary["controllers"]
    rows = summary["rows"]
    labels = list(dict.fromkeys(r["case"] for r in rows))
    by = {(r["case"], r["controller"]): r for r in rows}
    lines = ["| case | " + " | ".join(ctrls) + " |", "|---|" + "---|" * len(ctrls)]
    for lab in labels:
        cells = []
        for c in ctrls:
            r = by.get((lab, c))
            if r is None:
                cells.append("")
            elif r["status"] == "ok":
                cells.append(f"ok {_fmt(r['rms_tracking_error_m'], 1e3, 2)} mm")
            else:
                cells.append(f"{r['status']} at {r['sim_time_s']:.2f} s")
        lines.append(f"| {lab} | " + " | ".join(cells) + " |")
    ok = summary["ok"]
    lines.append("| **ok** | " + " | ".join(f"**{ok[c]}/{len(labels)}**" for c in ctrls) + " |")
    out = "\n".join(lines) + "\n"
    contact = [r for r in rows if r["controller"] == "contact"]
    if contact:
        out += ("\nThe contact controller, every case: RMS tracking along the surface, largest "
                "force error, smallest multiplier, base attitude drift.\n\n"
                "| case | status | RMS tracking [mm] | max force error | min lambda | "
                "base drift [rad] | separations | reason |\n|---|---|---|---|---|---|---|---|\n")
        for r in contact:
            out += (f"| {r['case']} | {r['status']} | {_fmt(r['rms_tracking_error_m'], 1e3)} | "
                    f"{_fmt(r['max_force_error'])} | {_fmt(r['min_lambda'])} | "
                    f"{_fmt(r['base_attitude_drift_rad'])} | {r.get('separations', '-')} | "
                    f"{r['reason'] or ''} |\n")
    if summary["ablation"]:
        out += ("\nAblation: the contact controller with one addition switched off.\n\n"
                "| case | variant | status | RMS tracking [mm] | max force error | "
                "separations | reason |\n|---|---|---|---|---|---|---|\n")
        for r in summary["ablation"]:
            out += (f"| {r['case']} | {r['variant']} | {r['status']} at {r['sim_time_s']:.2f} s | "
                    f"{_fmt(r['rms_tracking_error_m'], 1e3)} | {_fmt(r['max_force_error'])} | "
                    f"{r.get('separations', '-')} | {r['reason'] or ''} |\n")
    return out


_STATUS_CODE = {"ok": 0, "degraded": 1, "contact_lost": 2, "diverged": 3, "failed": 3,
                "interrupted": 3}


def _figure(rows: list[dict[str, Any]], ctrls: list[str], labels: list[str],
            traces: dict[str, dict[str, np.ndarray]]) -> plt.Figure:
    fig, axes = plt.subplots(1, 3, figsize=(17, max(4.0, 0.22 * len(labels) + 1.5)),
                             gridspec_kw={"width_ratios": [1.3, 1, 1]})
    by = {(r["case"], r["controller"]): r for r in rows}
    grid = np.full((len(labels), len(ctrls)), np.nan)
    for i, lab in enumerate(labels):
        for j, c in enumerate(ctrls):
            r = by.get((lab, c))
            if r is not None:
                grid[i, j] = _STATUS_CODE.get(r["status"], 3)
    cmap = plt.matplotlib.colors.ListedColormap(["#4caf50", "#ffc107", "#f44336", "#616161"])
    ax = axes[0]
    ax.imshow(grid, cmap=cmap, vmin=-0.5, vmax=3.5, aspect="auto")
    ax.set_xticks(range(len(ctrls)), ctrls, rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(labels)), labels, fontsize=6)
    ax.set_title("status (green ok, amber degraded, red contact lost, grey diverged)",
                 fontsize=8)
    for name, tr in traces.items():
        axes[1].plot(tr["t"], tr["lam"], lw=0.8, label=name)
        axes[2].plot(tr["t"], 1e3 * tr["e"], lw=0.8, label=name)
    if traces:
        first = next(iter(traces.values()))
        axes[1].plot(first["t"], first["lamd"], "k--", lw=1.0, label="lambda_d")
    axes[1].set_ylabel("lambda [multiplier units]")
    axes[1].set_title("ablation (frictional MuJoCo case): measured multiplier", fontsize=9)
    axes[2].set_ylabel("x1 - x1^d [mm]")
    axes[2].set_title("ablation: tracking error along the surface", fontsize=9)
    for a in axes[1:]:
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
    axes[1].set_ylim(bottom=-0.002, top=0.08)
    if traces:
        axes[2].legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2)
    fig.tight_layout()
    return fig
