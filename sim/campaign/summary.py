"""Summary of a campaign table: ``summary.md``, ``summary.json`` and figures (PNG + SVG).

Success is ``status == "ok"`` (statuses are taken as the run reports them). Success rates carry
a 95 % Wilson score interval (``scipy.stats.binomtest(...).proportion_ci("wilson")``). The
headline compares the main controller (the first listed) with each baseline over *every*
trial both ran, failures included (:mod:`.compare`: success, time to failure, a composite
rank; effects with 95 % intervals, a verdict per baseline). A secondary table keeps the
tracking and force quality on the trials both finished ``ok`` (per-trial differences
main - baseline, Hodges-Lehmann intervals, sign and Wilcoxon signed-rank tests): it cannot
see failures. Every p-value of the summary is Holm-corrected as one family.
"""

from __future__ import annotations

import math
import shlex
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from pin_dem.sim.campaign.compare import (
    adjust_family,
    all_trials_md,
    compare_all,
    leaderboard,
    time_reached,
    verdict,
)
from pin_dem.sim.campaign.errors import CampaignError, DuplicateRowsError
from pin_dem.sim.campaign.sampling import draw_trial, trial_scenario
from pin_dem.sim.campaign.spec import CampaignSpec, check_record, recorded_spec, rerun_command
from pin_dem.sim.campaign.stats import hodges_lehmann
from pin_dem.sim.campaign.table import duplicate_keys, read_table, rows_of
from pin_dem.sim.campaign.trial import chain_sizes
from pin_dem.sim.reporting.io import atomic_write_json, atomic_write_text
from pin_dem.sim.setup.scenario import scenario_to_toml

#: metrics compared per trial (lower is better) and shown as distributions
PAIRED_METRICS = ("rms_tracking_error_m", "rms_force_error")
N_WORST = 5


def wilson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a success rate k / n."""
    if n == 0:
        return float("nan"), float("nan")
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=level, method="wilson")
    return float(ci.low), float(ci.high)


def _finite(values: list[Any]) -> np.ndarray:
    a = np.asarray([np.nan if v is None else v for v in values], dtype=float)
    return a[np.isfinite(a)]


def _quantiles(a: np.ndarray) -> dict[str, float]:
    if a.size == 0:
        return {"n": 0}
    q = np.quantile(a, [0.5, 0.9])
    return {"n": int(a.size), "median": float(q[0]), "p90": float(q[1]),
            "max": float(a.max()), "mean": float(a.mean())}


def paired(by_key: dict[tuple[int, str], dict[str, Any]], trials: list[int], main: str,
           base: str) -> dict[str, Any]:
    """Paired comparison of ``main`` against ``base`` over the trials both ran."""
    both = [t for t in trials if (t, main) in by_key and (t, base) in by_key]
    ok_m = [by_key[(t, main)]["status"] == "ok" for t in both]
    ok_b = [by_key[(t, base)]["status"] == "ok" for t in both]
    only_m = sum(a and not b for a, b in zip(ok_m, ok_b, strict=True))
    only_b = sum(b and not a for a, b in zip(ok_m, ok_b, strict=True))
    out: dict[str, Any] = {
        "trials": len(both), "both_ok": sum(a and b for a, b in zip(ok_m, ok_b, strict=True)),
        "main_only_ok": only_m, "baseline_only_ok": only_b,
        "mcnemar_exact_p": (float(stats.binomtest(only_m, only_m + only_b).pvalue)
                            if only_m + only_b else 1.0),
    }
    both_ok = [t for t, a, b in zip(both, ok_m, ok_b, strict=True) if a and b]
    for metric in PAIRED_METRICS:
        d = np.array([by_key[(t, main)].get(metric, np.nan) - by_key[(t, base)].get(
            metric, np.nan) for t in both_ok], dtype=float)
        d = d[np.isfinite(d)]
        entry: dict[str, Any] = {"n": int(d.size)}
        if d.size:
            pos, neg = int((d > 0).sum()), int((d < 0).sum())
            hl = hodges_lehmann(d)
            entry.update(median_difference=float(np.median(d)), mean_difference=float(d.mean()),
                         hodges_lehmann=hl["estimate"], ci=[hl["low"], hl["high"]],
                         main_better=neg, baseline_better=pos,
                         sign_test_p=(float(stats.binomtest(neg, pos + neg).pvalue)
                                      if pos + neg else 1.0))
            nz = d[d != 0]
            entry["wilcoxon_p"] = float(stats.wilcoxon(nz).pvalue) if nz.size >= 2 else \
                float("nan")
        out[metric] = entry
    return out


def _worst(rows: list[dict[str, Any]], controller: str, k: int) -> list[dict[str, Any]]:
    mine = [r for r in rows if r["controller"] == controller]

    def badness(r: dict[str, Any]) -> tuple[int, float]:
        e = r.get("rms_tracking_error_m")
        e = float("inf") if e is None or not math.isfinite(e) else e
        return (0 if r["status"] == "ok" else 1, e)

    return sorted(mine, key=badness, reverse=True)[:k]


def write_summary(out: Path, spec: CampaignSpec, record: CampaignSpec | None = None
                  ) -> dict[str, Any]:
    """Write ``summary.md``, ``summary.json``, ``figures/`` and ``worst/`` of the trials and
    controllers ``spec`` names (a subset of the directory's ``record`` is summarised as such;
    the record itself is never shrunk)."""
    out = Path(out)
    record = record or recorded_spec(spec, check_record(out, spec))
    table = read_table(out)
    all_rows = rows_of(table)
    dups = duplicate_keys((r["trial"], r["controller"]) for r in all_rows)
    if dups:
        repair = shlex.join([*rerun_command(out, record), "--summary-only", "--repair"])
        raise DuplicateRowsError(out / "table", dups[0], len(dups), repair)
    rows = [r for r in all_rows if r["trial"] < spec.trials and r["controller"] in
            spec.controllers]
    if not rows:
        raise CampaignError(f"{out / 'table'} holds no rows of this campaign yet")
    by_key = {(r["trial"], r["controller"]): r for r in rows}
    trials = sorted({r["trial"] for r in rows})
    per: dict[str, Any] = {}
    for c in spec.controllers:
        mine = [r for r in rows if r["controller"] == c]
        n, k = len(mine), sum(r["status"] == "ok" for r in mine)
        lo, hi = wilson(k, n)
        reasons = Counter(r["reason"].split(":")[0] for r in mine if r["status"] != "ok")
        ok_rows = [r for r in mine if r["status"] == "ok"]
        per[c] = {"runs": n, "ok": k, "success_rate": k / n if n else float("nan"),
                  "wilson95": [lo, hi],
                  "time_to_failure_s": _quantiles(np.array([time_reached(r) for r in mine])),
                  "outcomes": dict(Counter(r["status"] for r in mine)),
                  "reasons": dict(reasons.most_common(5)),
                  **{m: _quantiles(_finite([r.get(m) for r in ok_rows]))
                     for m in PAIRED_METRICS}}
    main = spec.controllers[0]
    comparisons = {b: paired(by_key, trials, main, b) for b in spec.controllers[1:]}
    all_trials = {b: compare_all(by_key, trials, main, b) for b in spec.controllers[1:]}
    worst = _write_worst(out, spec, rows, main)
    applied = {f: sorted({bool(r.get(f)) for r in rows}) for f in
               ("applied_disturbance", "applied_surface", "applied_sensor",
                "applied_friction")}
    summary: dict[str, Any] = {
        "scenario": spec.base.name, "seed": spec.seed, "trials_requested": spec.trials,
        "trials_in_table": len(trials), "rows": len(rows), "backend": spec.backend,
        "duration_s": spec.base.sim.duration, "controllers": per, "main": main,
        "all_trials": all_trials, "paired": comparisons, "worst": worst, "applied": applied,
        "montecarlo": spec.base.montecarlo.__dict__,
        "record": {"trials": record.trials, "controllers": list(record.controllers)},
    }
    summary["holm_family"] = adjust_family(summary)
    for comp in all_trials.values():
        comp["verdict"] = verdict(comp) if comp.get("trials") else {
            "verdict": "no shared trials", "by": "", "p_holm": float("nan")}
    summary["leaderboard"] = leaderboard(per, rows)
    summary["table_md"] = "\n".join([_table_md(per, summary["leaderboard"]), "",
                                     *all_trials_md(summary)])
    _figures(out, spec, rows, per, comparisons)
    atomic_write_json(out / "summary.json", summary)
    atomic_write_text(out / "summary.md", _markdown(summary, spec))
    return summary


def _write_worst(out: Path, spec: CampaignSpec, rows: list[dict[str, Any]], main: str
                 ) -> list[dict[str, Any]]:
    n_links, nq = chain_sizes(spec.base)
    folder = out / "worst"
    result = []
    for stale in folder.glob("trial_*.toml") if folder.is_dir() else []:
        stale.unlink()  # of an earlier summary (another subset, other rows)
    for r in _worst(rows, main, N_WORST):
        draw = draw_trial(spec.base.montecarlo, spec.seed, r["trial"], n_links, nq)
        sc, _ = trial_scenario(spec.base, draw, r["controller"])
        path = folder / f"trial_{r['trial']:05d}_{r['controller']}.toml"
        atomic_write_text(path, scenario_to_toml(sc, header=(
            f"trial {r['trial']} ({r['controller']}) of the campaign in {out}, seed "
            f"{spec.seed}: status {r['status']}\nreplay: pin-dem run {path}")))
        result.append({"trial": r["trial"], "controller": r["controller"],
                       "status": r["status"], "reason": r["reason"],
                       "rms_tracking_error_m": r.get("rms_tracking_error_m"),
                       "rms_force_error": r.get("rms_force_error"),
                       "parameters": {k: v for k, v in r.items() if k.startswith("p_")},
                       "scenario_toml": str(path),
                       "replay": f"pin-dem run {path} --out {out / 'replay' / path.stem}"})
    return result


def _subset_note(s: dict[str, Any]) -> list[str]:
    rec, names = s["record"], list(s["controllers"])
    if rec["trials"] == s["trials_requested"] and rec["controllers"] == names:
        return []
    return [f"This summary covers trials 0-{s['trials_requested'] - 1} of "
            f"{', '.join(names)}; the directory records {rec['trials']} trials of "
            f"{', '.join(rec['controllers'])} (`--summary-only` with those summarises all).",
            ""]


def _fmt(x: Any, spec: str = ".3g") -> str:
    return "nan" if x is None or (isinstance(x, float) and not math.isfinite(x)) else \
        format(x, spec)


def _table_md(per: dict[str, Any], order: list[str]) -> str:
    lines = ["| rank | controller | runs | ok | success rate [95% Wilson] | outcomes | median "
             "time to failure [s] | median rms tracking [m] (ok runs) | median rms lam-lam_d "
             "[mult.] (ok runs) |", "|---|---|---|---|---|---|---|---|---|"]
    for i, c in enumerate(order, 1):
        p = per[c]
        lo, hi = p["wilson95"]
        outc = ", ".join(f"{k} {v}" for k, v in sorted(p["outcomes"].items()))
        lines.append(f"| {i} | {c} | {p['runs']} | {p['ok']} | {p['success_rate']:.3f} "
                     f"[{lo:.3f}, {hi:.3f}] | {outc} | "
                     f"{_fmt(p['time_to_failure_s'].get('median'))} | "
                     f"{_fmt(p['rms_tracking_error_m'].get('median'))} | "
                     f"{_fmt(p['rms_force_error'].get('median'))} |")
    return "\n".join(lines)


def _markdown(s: dict[str, Any], spec: CampaignSpec) -> str:
    L = [f"# Monte Carlo campaign: {s['scenario']}", "",
         f"{s['trials_in_table']} of {s['trials_requested']} trials in the table, "
         f"{s['rows']} rows, seed {s['seed']}, backend {s['backend']}, "
         f"{s['duration_s']:g} s per run. Success = status `ok`; rates with a 95 % Wilson "
         "interval; error distributions over the `ok` runs.", "",
         *_subset_note(s),
         "Applied draw groups (values seen in the rows): " + ", ".join(
             f"{k} {v}" for k, v in s["applied"].items()) + " (surface False: the MuJoCo plant, "
         "whose surface is the controller's, records the draw without applying it).", "",
         _table_md(s["controllers"], s["leaderboard"]), "",
         "Rank: the highest success rate first, then the longer median time to failure, then "
         "the lower median rms tracking error of the `ok` runs (the order of the verdicts "
         "below, on each controller's own numbers).", ""]
    for c, p in s["controllers"].items():
        if p["reasons"]:
            L.append(f"- {c}, reasons of the runs not ok: " + "; ".join(
                f"{k} ({v})" for k, v in p["reasons"].items()))
    L += ["", f"## Paired over every trial: {s['main']} against each baseline (failures "
          "count)", "", *all_trials_md(s), "",
          "Positive differences favour the main controller. Success: the difference of "
          "success rates with Tango's paired score interval, exact McNemar test. Time to "
          "failure: the simulated time each run reached (the whole duration when it "
          "finished), Hodges-Lehmann estimate and interval of the paired differences, "
          "Wilcoxon signed-rank test. Composite: per trial, the better run is the `ok` one; "
          "if neither or both are, the one that ran longer; then the lower rms tracking error; "
          "net benefit (wins - losses) / trials with Tango's interval, sign test, and the "
          "Wilcoxon signed-rank test on the runs' ranks pooled over both controllers. "
          "Verdict: the first of success, time to failure, composite (Wilcoxon) whose "
          f"Holm-adjusted p is below 0.05. p-values: raw (Holm over all {s['holm_family']} "
          "p-values of this summary).", "",
          "## Quality on the trials both finished `ok` (cannot see failures)", "",
          "| baseline | both ok | tracking: median diff [m], Hodges-Lehmann [95% CI] (main "
          "better / worse), sign p (Holm), Wilcoxon p (Holm) | force: the same [mult.] |",
          "|---|---|---|---|"]
    for b, c in s["paired"].items():
        cells = []
        for m in PAIRED_METRICS:
            e = c[m]
            cells.append("n = 0" if not e["n"] else (
                f"{_fmt(e['median_difference'])}, {_fmt(e['hodges_lehmann'])} "
                f"[{_fmt(e['ci'][0])}, {_fmt(e['ci'][1])}] ({e['main_better']} / "
                f"{e['baseline_better']}), {_fmt(e['sign_test_p'])} "
                f"({_fmt(e.get('sign_test_p_holm'))}), {_fmt(e['wilcoxon_p'])} "
                f"({_fmt(e.get('wilcoxon_p_holm'))})"))
        L.append(f"| {b} | {c['both_ok']} | {cells[0]} | {cells[1]} |")
    L += ["", "Differences are main - baseline on the trials both finished `ok` (negative: "
          "the main controller is better).", "", f"## Worst trials of {s['main']}", ""]
    for w in s["worst"]:
        params = ", ".join(f"{k[2:]} {v:.4g}" for k, v in w["parameters"].items()
                           if v is not None)
        L += [f"- trial {w['trial']}: {w['status']} {w['reason']} (rms tracking "
              f"{_fmt(w['rms_tracking_error_m'])} m, rms force "
              f"{_fmt(w['rms_force_error'])} multiplier units)", f"  - parameters: {params}",
              f"  - replay: `{w['replay']}`"]
    L += ["", "Figures: `figures/success_rate`, `figures/errors`, `figures/outcomes`, "
          "`figures/paired` (PNG + SVG)."]
    return "\n".join(L) + "\n"


def _figures(out: Path, spec: CampaignSpec, rows: list[dict[str, Any]], per: dict[str, Any],
             comparisons: dict[str, Any]) -> None:
    import matplotlib.pyplot as plt

    from pin_dem.sim.reporting.figures import save

    names = list(per)
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    rate = np.array([per[c]["success_rate"] for c in names])
    lo = np.array([per[c]["wilson95"][0] for c in names])
    hi = np.array([per[c]["wilson95"][1] for c in names])
    ax.bar(x, rate, color="tab:blue", alpha=0.7)
    ax.errorbar(x, rate, yerr=[rate - lo, hi - rate], fmt="none", ecolor="k", capsize=4)
    ax.set_xticks(x, names)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate (status ok)")
    ax.set_title(f"{spec.base.name}: {per[names[0]]['runs']} trials, 95% Wilson interval")
    save(fig, out / "figures" / "success_rate")

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, metric, label in zip(axes, PAIRED_METRICS, ("rms tracking error [m]",
                                                        "rms lambda - lambda_d [multiplier units]"),
                                 strict=True):
        data = [_finite([r.get(metric) for r in rows if r["controller"] == c and
                         r["status"] == "ok"]) for c in names]
        data = [d[d > 0] if d.size else d for d in data]
        pos = [i for i, d in enumerate(data) if d.size]
        if pos:
            ax.boxplot([data[i] for i in pos], positions=pos, showfliers=True)
            ax.set_yscale("log")
        ax.set_xticks(x, names)
        ax.set_ylabel(label)
        ax.set_title(f"{label.split(' [')[0]} (runs with status ok)")
    save(fig, out / "figures" / "errors")

    statuses = sorted({r["status"] for r in rows})
    fig, ax = plt.subplots(figsize=(6, 3.5))
    bottom = np.zeros(len(names))
    for s in statuses:
        h = np.array([per[c]["outcomes"].get(s, 0) for c in names], dtype=float)
        ax.bar(x, h, bottom=bottom, label=s)
        bottom += h
    ax.set_xticks(x, names)
    ax.set_ylabel("runs")
    ax.set_title("outcome per controller")
    ax.legend(fontsize=8)
    save(fig, out / "figures" / "outcomes")

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    by_key = {(r["trial"], r["controller"]): r for r in rows}
    main = names[0]
    trials = sorted({r["trial"] for r in rows})
    for ax, metric, label in zip(axes, PAIRED_METRICS, ("rms tracking error",
                                                        "rms contact-force error"),
                                 strict=True):
        series = []
        for b in names[1:]:
            pairs = [(by_key[(t, main)].get(metric), by_key[(t, b)].get(metric))
                     for t in trials if (t, main) in by_key and (t, b) in by_key
                     and by_key[(t, main)]["status"] == "ok"
                     and by_key[(t, b)]["status"] == "ok"]
            rel = np.array([100.0 * (m - v) / v for m, v in pairs
                            if m is not None and v is not None and v > 0], dtype=float)
            rel = rel[np.isfinite(rel)]
            if rel.size:
                series.append((b, rel))
        if series:
            allv = np.concatenate([r for _, r in series])
            bins = np.linspace(allv.min(), allv.max(), 41) if np.ptp(allv) > 0 else 10
            for b, rel in series:
                ax.hist(rel, bins=bins, histtype="step", lw=1.5,
                        label=f"vs {b} (n = {rel.size})")
            ax.legend(fontsize=8)
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel(f"({main} - baseline) / baseline of the {label} [%]")
        ax.set_ylabel("trials")
        ax.set_title(f"paired, per trial: {label} (negative: {main} better)", fontsize=10)
    save(fig, out / "figures" / "paired")
