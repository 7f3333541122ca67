"""The main job: reproduce section 4 of the paper (Figures 2 and 3) and go past it.

``--case nominal`` / ``uncertain_only`` / ``disturbance_only`` / ``disturbed`` run the paper's
controller (literal eqs. 18-23, Z = I) on one case: ``uncertain_only`` changes the plant (delta)
without tau_d, ``disturbance_only`` adds tau_d to the nominal plant, so the two causes of the
disturbed case are seen apart. ``--case all`` runs the four, then adds, for both controller
variants (paper-literal and coupled) on the nominal and disturbed cases, the fast-adaptation
run (Z^{-1} = 100 I) and the network-off baseline; the model-based and PD baselines on the
disturbed case; the pressing cases (unilateral contact; on the DEM plant they check the model, the
contact verdict is ``sm_pressing`` on the free-floating SM plant, see ``contact_verdicts`` in
``summary.json``); the DEM-vs-SM runs; an
adaptation-rate sweep; and the comparison figures. Every table row shows the run's status
and its reason (:mod:`sim.evaluation.outcome`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pin_dem.sim.evaluation.outcome import FINISHED
from pin_dem.sim.loop.run import RunResult, simulate
from pin_dem.sim.reporting.figures import comparison_figure, save
from pin_dem.sim.reporting.io import atomic_write_json, atomic_write_text
from pin_dem.sim.reporting.parallel import write_runs
from pin_dem.sim.setup.scenario import Scenario, load_scenario

#: adaptation rates Z^{-1} of the sweep (disturbed case, both variants)
#: the paper cases, in table order (causes separated: plant change, disturbance, both)
CASES = ("nominal", "uncertain_only", "disturbance_only", "disturbed")
SWEEP = (1.0, 10.0, 100.0, 1e3, 1e4, 1e5, 1e6)
FAST = 100.0


@dataclass(frozen=True)
class Job:
    """One run of the paper job: a label (its folder), a scenario and a figure title."""

    label: str
    scenario: Scenario
    title: str


def _sc(case: str, plant: str, duration: float | None, **controller: Any) -> Scenario:
    sc = load_scenario(f"paper_{case}")
    sc = sc.replace(robot={"plant": plant}, controller=controller) if controller else \
        sc.replace(robot={"plant": plant})
    if duration is not None:
        sc = sc.replace(sim={"duration": duration})
    return sc


def jobs(case: str, plant: str = "dem", duration: float | None = None) -> list[Job]:
    """The runs of ``pin-dem paper --case CASE``."""
    cases = CASES if case == "all" else (case,)
    out = [Job(c, _sc(c, plant, duration), f"{c} case: adaptive NN H-infinity (paper, Z = I)")
           for c in cases]
    if case != "all":
        return out
    for variant in ("paper", "coupled"):
        tag = "" if variant == "paper" else "_coupled"
        for c in ("nominal", "disturbed"):
            if variant == "coupled":
                out.append(Job(f"{c}{tag}", _sc(c, plant, duration, variant=variant),
                               f"{c} case: adaptive NN H-infinity (coupled, Z = I)"))
            out.append(Job(f"{c}{tag}_fast", _sc(c, plant, duration, variant=variant,
                                                  Z_inv=FAST),
                           f"{c} case: adaptive NN H-infinity ({variant}, Z^-1 = {FAST:g})"))
            out.append(Job(f"{c}{tag}_hinf_no_nn", _sc(c, plant, duration, variant=variant,
                                                        kind="hinf_no_nn"),
                           f"{c} case: H-infinity, network off ({variant})"))
    for kind in ("model_based", "pd_force"):
        out.append(Job(f"disturbed_{kind}", _sc("disturbed", plant, duration, kind=kind),
                       f"disturbed case: {kind} baseline"))
    if plant == "dem":  # the same tasks on the free-floating SM: how exact is the DEM?
        # pressing on the DEM plant pins the CoM, which the contact force moves: these two
        # runs check the model (against sm_pressing), the contact verdict is the SM plant's
        out.append(Job("force", _sc("force", "dem", duration),
                       "pressing (lambda_d = 0.02, unilateral), DEM plant: a model check, not "
                       "a contact verdict"))
        out.append(Job("pressing", _sc("pressing", "dem", duration),
                       "pressing under delta and tau_d (unilateral), DEM plant: a model check, "
                       "not a contact verdict (see sm_pressing)"))
        for c in ("nominal", "disturbed", "pressing"):
            out.append(Job(f"sm_{c}", _sc(c, "sm", duration),
                           f"{c} case on the free-floating SM plant (paper, Z = I)"))
    return out


def open_loop_plant_difference(dem_run: RunResult) -> float:
    """Largest end-effector difference [m] between a DEM-plant run and the free-floating SM
    plant driven open loop by the same torque history (same start, disturbance, constraint):
    the modelling error of the DEM alone, without the controller's reaction to it."""
    from pin_dem.sim.setup.build import build

    sc = dem_run.scenario
    sm_plant = build(sc.replace(robot={"plant": "sm"})).plant
    L = dem_run.log.trimmed()
    n_u, dt = dem_run.setup.nominal.n_u, sc.sim.dt_control
    worst = 0.0
    for k in range(L["t"].shape[0]):
        p_a = sm_plant.output().p[n_u:]
        worst = max(worst, float(np.linalg.norm(p_a - L["p"][k, n_u:])))
        if k + 1 < L["t"].shape[0]:
            sm_plant.step(L["tau"][k], dt, sc.sim.substeps)
    return worst


def plant_difference(a: RunResult, b: RunResult) -> float:
    """Largest end-effector position difference [m] between two runs of the same task on
    different plants (samples in common)."""
    La, Lb = a.log.trimmed(), b.log.trimmed()
    n = min(La["t"].shape[0], Lb["t"].shape[0])
    n_u = a.setup.nominal.n_u
    return float(np.max(np.linalg.norm(La["p"][:n, n_u:] - Lb["p"][:n, n_u:], axis=1)))


def sweep_jobs(plant: str = "dem", duration: float | None = None) -> list[Job]:
    """Adaptation-rate sweep on the disturbed case, both variants."""
    return [Job(f"sweep/{variant}_zinv_{z:g}",
                _sc("disturbed", plant, duration, variant=variant, Z_inv=z),
                f"disturbed, {variant}, Z^-1 = {z:g}")
            for variant in ("paper", "coupled") for z in SWEEP]


#: (metric, column header, format); tracking errors are printed in mm
TABLE_KEYS = (
    ("status", "status", "{}"),
    ("plant", "plant", "{}"),
    ("rms_tracking_error_m", "rms e along [mm]", "{:.4f}"),
    ("max_tracking_error_m", "max e along [mm]", "{:.4f}"),
    ("rms_force_error", "rms lam-lam_d", "{:.2e}"),
    ("min_contact_force_n", "min force [N]", "{:+.2e}"),
    ("pull_fraction", "pulling", "{:.0%}"),
    ("longest_pull_s", "longest pull [s]", "{:.3f}"),
    ("max_torque_nm", "max abs tau [Nm]", "{:.4f}"),
    ("base_attitude_drift_rad", "q_b drift [rad]", "{:.3f}"),
    ("max_distance_across_m", "across (sim) [m]", "{:.0e}"),
    ("hinf_criterion_lhs", "(21) wiring lhs", "{:.2e}"),
    ("hinf_criterion_rhs", "(21) wiring rhs", "{:.2e}"),
    ("us_per_control_period", "us/period", "{:.0f}"),
    ("reason", "reason", "{}"),
)


def _cell(key: str, fmt: str, value: Any) -> str:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return "-"
    if key.endswith("tracking_error_m"):
        value = 1e3 * value
    return fmt.format(value).replace("|", "/")


def metrics_table(rows: list[tuple[str, dict[str, Any]]]) -> str:
    """A Markdown table of the metrics of each run."""
    head = "| run | " + " | ".join(h for _, h, _ in TABLE_KEYS) + " |"
    sep = "|---" * (len(TABLE_KEYS) + 1) + "|"
    lines = [head, sep]
    for label, m in rows:
        lines.append(f"| {label} | " + " | ".join(_cell(k, f, m.get(k)) for k, _, f in
                                                    TABLE_KEYS) + " |")
    return "\n".join(lines) + "\n"


def _ratio(results: dict[str, dict[str, Any]], a: str, b: str) -> float | None:
    if a in results and b in results:
        ra, rb = results[a]["rms_tracking_error_m"], results[b]["rms_tracking_error_m"]
        if results[a]["status"] in FINISHED and results[b]["status"] in FINISHED and rb > 0:
            return float(ra / rb)
    return None


def _comparisons(case: str, runs: dict[str, RunResult], out: Path) -> dict[str, Any]:
    """The comparison figures (``--case all``) and the DEM-vs-SM differences of the summary
    (run in this process while the workers write the run directories)."""
    if case == "all":
        save(comparison_figure([(c, runs[c]) for c in CASES],
                               "causes separated: nominal, uncertain only, disturbance only, "
                               "both (paper controller, Z = I)"),
             out / "nominal_vs_disturbed")
        base = [(lbl, runs[lbl]) for lbl in ("disturbed", "disturbed_fast",
                                             "disturbed_hinf_no_nn", "disturbed_coupled_fast",
                                             "disturbed_model_based", "disturbed_pd_force")
                if lbl in runs]
        save(comparison_figure(base, "disturbed case: controller vs baselines"),
             out / "controller_vs_baselines")
    extra: dict[str, Any] = {}
    for c in ("nominal", "disturbed", "pressing"):
        if c in runs and f"sm_{c}" in runs:
            extra.setdefault("dem_vs_sm_max_ee_difference_m", {})[c] = plant_difference(
                runs[c], runs[f"sm_{c}"])
            extra.setdefault("dem_vs_sm_open_loop_max_ee_difference_m", {})[c] = \
                open_loop_plant_difference(runs[c])
    return extra


def run_paper(case: str = "all", plant: str = "dem", out: Path = Path("results/paper"),
              duration: float | None = None, sweep: bool = True,
              progress: bool = True, backend: str = "auto",
              workers: int | None = None) -> dict[str, Any]:
    """Run the paper job, write every run directory, the comparison figures and a summary
    (``backend`` as in :func:`sim.loop.run.simulate`). Every closed loop runs first, alone,
    then the run directories are written over ``workers`` processes
    (:func:`sim.reporting.parallel.write_runs`; default: the CPUs available, 1 writes them
    one after the other here)."""
    out = Path(out)
    todo = jobs(case, plant, duration) + (sweep_jobs(plant, duration)
                                          if case == "all" and sweep else [])
    out.mkdir(parents=True, exist_ok=True)  # after the scenarios are validated
    runs: dict[str, RunResult] = {}
    interrupted = False
    for i, job in enumerate(todo):
        if progress:
            print(f"[{i + 1}/{len(todo)}] {job.label}", file=sys.stderr)
        # failures come back as a status
        res = simulate(job.scenario, progress=progress, backend=backend)
        runs[job.label] = res
        if res.status != "ok" and progress:
            print(f"  {res.status}: {res.reason}", file=sys.stderr)
        if res.status == "interrupted":
            interrupted = True
            break
    items = [(job.label, runs[job.label], out / job.label, job.title) for job in todo
             if job.label in runs]
    extra: dict[str, Any] = {}
    if progress:
        print(f"writing {len(items)} run directories", file=sys.stderr)
    try:
        results = write_runs(items, workers,
                             meanwhile=None if interrupted else
                             (lambda: extra.update(_comparisons(case, runs, out))))
    except KeyboardInterrupt as exc:
        results = getattr(exc, "done", {})
        interrupted = True
    if interrupted:  # keep what was done, then stop as the user asked
        atomic_write_text(out / "metrics_table.md", metrics_table(list(results.items())))
        atomic_write_json(out / "summary.json", {"runs": results, "interrupted": True})
        raise KeyboardInterrupt
    summary: dict[str, Any] = {"runs": results, "ratios": {}, "pull_fraction": {
        k: m.get("pull_fraction") for k, m in results.items() if not k.startswith("sweep/")}}
    if "sm_pressing" in results:  # the pressing verdict: the free-floating SM plant's
        summary["contact_verdicts"] = {
            "pressing": {"run": "sm_pressing", "plant": "sm",
                         "status": results["sm_pressing"].get("status"),
                         "reason": results["sm_pressing"].get("reason")},
            "not_contact_verdicts": {"force": "DEM plant (CoM pinned)",
                                     "pressing": "DEM plant (CoM pinned)"}}
    summary.update(extra)
    for variant, tag in (("paper", ""), ("coupled", "_coupled")):
        for c in ("nominal", "disturbed"):
            for speed, suffix in (("Z=I", ""), (f"Z^-1={FAST:g}", "_fast")):
                r = _ratio(results, f"{c}{tag}{suffix}", f"{c}{tag}_hinf_no_nn")
                if r is not None:
                    summary["ratios"][f"{variant}/{c}/{speed}"] = r
    if case == "all" and sweep:
        for variant in ("paper", "coupled"):
            ok = [z for z in SWEEP if results[f"sweep/{variant}_zinv_{z:g}"]["status"] == "ok"]
            summary.setdefault("fastest_stable_Z_inv", {})[variant] = max(ok) if ok else None
    table = metrics_table(list(results.items()))
    atomic_write_text(out / "metrics_table.md", table)
    atomic_write_json(out / "summary.json", summary)
    return {"table": table, **summary}
