"""Paired comparisons of a campaign over *all* its trials: failures count.

Every trial gives each controller one run on the same draw. Three endpoints, in priority:

1. **success** (status ``ok``): the difference of success rates main - baseline with Tango's
   paired score interval, and the exact McNemar test (a binomial test on the discordant
   trials);
2. **time to failure** [s]: the simulated time a run reached (its ``sim_time_s``; a run that
   finished has the whole duration, a trial that raised before running 0): the paired
   differences main - baseline with their Hodges-Lehmann estimate and interval, and the
   Wilcoxon signed-rank test;
3. **composite rank**: the runs of both controllers over the shared trials are ordered by
   (a) ``ok`` before every other status, (b) among runs that are not ``ok``, the longer time
   to failure first, (c) then the lower RMS tracking error along the constraint, and ranked
   1 (best) to 2 n, ties averaged. Per trial, main wins when its run is ordered before the
   baseline's; the effect is the net benefit (wins - losses) / n with Tango's interval (the
   win/loss counts are paired like the success pairs), tested by a sign test on the wins and
   losses and by a Wilcoxon signed-rank test on the per-trial rank differences.

Positive effects favour the main controller throughout. Every p-value of the summary is then
Holm-corrected as one family (:func:`adjust_family`). The **verdict** of main against a
baseline is the first of the three endpoints, in that order, whose Holm-adjusted p is below
``ALPHA``: ``better`` or ``worse`` by the direction of its test statistic; else no difference
was detected at this number of trials. A controller that fails significantly more is therefore
worse whatever its ``ok`` runs track; the composite decides only when success and time to
failure do not. The **leaderboard** orders the controllers the same way on their own numbers:
the highest success rate, then the longer median time to failure, then the lower median RMS
tracking error of the ``ok`` runs.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
from scipy import stats

from pin_dem.sim.campaign.stats import hodges_lehmann, holm, tango_interval

#: family-wise error rate of the verdicts
ALPHA = 0.05
#: confidence level of every interval
LEVEL = 0.95
#: the endpoints of a verdict, in priority order: (name, its p-value key)
VERDICT_ORDER = (("success", "mcnemar_exact_p"), ("time_to_failure", "wilcoxon_p"),
                 ("composite", "wilcoxon_p"))


def time_reached(row: dict[str, Any]) -> float:
    """Simulated time a run reached [s] (0 for a trial that raised before running)."""
    t = row.get("sim_time_s")
    return float(t) if t is not None and math.isfinite(t) else 0.0


def composite_key(row: dict[str, Any]) -> tuple[int, float, float]:
    """Sort key of a run, smaller is better: (not ok, -time to failure, RMS tracking error).
    ``ok`` runs all share the middle entry, so they are ordered by tracking alone."""
    e = row.get("rms_tracking_error_m")
    e = float(e) if e is not None and math.isfinite(e) else math.inf
    if row["status"] == "ok":
        return (0, 0.0, e)
    return (1, -time_reached(row), e)


def composite_ranks(keys: list[tuple[int, float, float]]) -> np.ndarray:
    """Ranks 1 (best) .. len(keys) of composite keys, ties averaged."""
    dense = {k: i for i, k in enumerate(sorted(set(keys)))}
    return np.asarray(stats.rankdata([dense[k] for k in keys]), dtype=float)


def _wilcoxon_p(d: np.ndarray) -> float:
    nz = d[np.isfinite(d) & (d != 0)]
    return float(stats.wilcoxon(nz).pvalue) if nz.size >= 1 else float("nan")


def _signed_rank_direction(d: np.ndarray) -> int:
    """Sign of T+ - T- of the nonzero differences (the direction the Wilcoxon test sees)."""
    nz = d[np.isfinite(d) & (d != 0)]
    r = stats.rankdata(np.abs(nz))
    return int(np.sign(r[nz > 0].sum() - r[nz < 0].sum())) if nz.size else 0


def _sign_p(wins: int, losses: int) -> float:
    return float(stats.binomtest(wins, wins + losses).pvalue) if wins + losses else 1.0


def compare_all(by_key: dict[tuple[int, str], dict[str, Any]], trials: list[int], main: str,
                base: str) -> dict[str, Any]:
    """The three endpoints of ``main`` against ``base`` over every trial both ran."""
    both = [t for t in trials if (t, main) in by_key and (t, base) in by_key]
    n = len(both)
    out: dict[str, Any] = {"trials": n}
    if n == 0:
        return out
    rm, rb = [by_key[(t, main)] for t in both], [by_key[(t, base)] for t in both]
    ok_m = np.array([r["status"] == "ok" for r in rm])
    ok_b = np.array([r["status"] == "ok" for r in rb])
    only_m, only_b = int((ok_m & ~ok_b).sum()), int((ok_b & ~ok_m).sum())
    est, lo, hi = tango_interval(only_m, only_b, n, LEVEL)
    out["success"] = {"main_ok": int(ok_m.sum()), "baseline_ok": int(ok_b.sum()),
                      "both_ok": int((ok_m & ok_b).sum()), "main_only_ok": only_m,
                      "baseline_only_ok": only_b, "difference": est, "ci": [lo, hi],
                      "mcnemar_exact_p": _sign_p(only_m, only_b),
                      "direction": int(np.sign(only_m - only_b))}
    dt = np.array([time_reached(a) - time_reached(b) for a, b in zip(rm, rb, strict=True)])
    hl = hodges_lehmann(dt, LEVEL)
    out["time_to_failure"] = {"main_median_s": float(np.median([time_reached(r) for r in rm])),
                              "baseline_median_s": float(np.median([time_reached(r)
                                                                    for r in rb])),
                              "main_longer": int((dt > 0).sum()),
                              "baseline_longer": int((dt < 0).sum()),
                              "difference": hl["estimate"], "ci": [hl["low"], hl["high"]],
                              "estimator": hl["estimator"], "wilcoxon_p": _wilcoxon_p(dt),
                              "direction": _signed_rank_direction(dt)}
    km, kb = [composite_key(r) for r in rm], [composite_key(r) for r in rb]
    ranks = composite_ranks(km + kb)
    d_rank = ranks[n:] - ranks[:n]  # baseline's rank - main's: positive, main better
    wins = sum(a < b for a, b in zip(km, kb, strict=True))
    losses = sum(a > b for a, b in zip(km, kb, strict=True))
    est, lo, hi = tango_interval(wins, losses, n, LEVEL)
    out["composite"] = {"main_wins": wins, "baseline_wins": losses, "ties": n - wins - losses,
                        "net_benefit": est, "ci": [lo, hi],
                        "mean_rank_main": float(ranks[:n].mean()),
                        "mean_rank_baseline": float(ranks[n:].mean()),
                        "sign_test_p": _sign_p(wins, losses),
                        "wilcoxon_p": _wilcoxon_p(d_rank),
                        "direction": _signed_rank_direction(d_rank)}
    return out


def _p_slots(summary: dict[str, Any]) -> Iterator[tuple[dict[str, Any], str]]:
    """Every (entry, p-value key) of a summary's comparisons, in a fixed order."""
    for comp in summary["all_trials"].values():
        for endpoint in ("success", "time_to_failure", "composite"):
            entry = comp.get(endpoint)
            for key in ("mcnemar_exact_p", "wilcoxon_p", "sign_test_p"):
                if entry is not None and key in entry:
                    yield entry, key
    for comp in summary["paired"].values():
        for entry in comp.values():
            if isinstance(entry, dict):
                for key in ("sign_test_p", "wilcoxon_p"):
                    if key in entry:
                        yield entry, key
    # (the McNemar p of ``paired`` is the success test above: counted once)


def adjust_family(summary: dict[str, Any]) -> int:
    """Holm-adjust every p-value of ``summary`` as one family: each ``X_p`` gets an
    ``X_p_holm`` beside it. Returns the size of the family (the finite p-values)."""
    slots = list(_p_slots(summary))
    adjusted = holm([e[k] for e, k in slots])
    for (entry, key), p in zip(slots, adjusted, strict=True):
        entry[f"{key}_holm"] = float(p)
    return int(np.isfinite(adjusted).sum())


def verdict(comp: dict[str, Any]) -> dict[str, Any]:
    """``better`` / ``worse`` / ``no difference detected`` of main against one baseline and
    the endpoint that decided it (see the module docstring). The direction is that of the
    tested statistic (discordant successes; the signed-rank sum), which the effect's point
    estimate may not show (a Hodges-Lehmann median of mostly tied trials is 0)."""
    for endpoint, key in VERDICT_ORDER:
        entry = comp.get(endpoint)
        if entry is None:
            continue
        p = entry.get(f"{key}_holm", math.nan)
        if math.isfinite(p) and p < ALPHA and entry["direction"] != 0:
            return {"verdict": "better" if entry["direction"] > 0 else "worse",
                    "by": endpoint, "p_holm": p}
    return {"verdict": "no difference detected", "by": "", "p_holm": math.nan}


def leaderboard(per: dict[str, Any], rows: list[dict[str, Any]]) -> list[str]:
    """Controllers best first: the highest success rate, then the longer median time to failure,
    then the lower median RMS tracking error of the ``ok`` runs."""
    def key(c: str) -> tuple[float, float, float]:
        times = [time_reached(r) for r in rows if r["controller"] == c]
        med = per[c]["rms_tracking_error_m"].get("median", math.inf)
        return (-per[c]["success_rate"], -float(np.median(times)) if times else 0.0,
                med if med is not None and math.isfinite(med) else math.inf)

    return sorted(per, key=key)


def _f(x: Any, spec: str = ".3g") -> str:
    return "nan" if x is None or (isinstance(x, float) and not math.isfinite(x)) else \
        format(x, spec)


def _p(entry: dict[str, Any], key: str) -> str:
    return f"{_f(entry.get(key))} ({_f(entry.get(key + '_holm'))})"


def _ci(entry: dict[str, Any], key: str, spec: str = "+.3g") -> str:
    lo, hi = entry["ci"]
    return f"{_f(entry[key], spec)} [{_f(lo, spec)}, {_f(hi, spec)}]"


def all_trials_md(summary: dict[str, Any]) -> list[str]:
    """The table of :func:`compare_all` and the verdicts (Markdown lines)."""
    main = summary["main"]
    lines = [f"| {main} vs | trials | verdict (decided by) | success: {main} / baseline ok, "
             "difference [95% CI], McNemar p (Holm) | time to failure: longer / shorter, "
             "difference [s] [95% CI], Wilcoxon p (Holm) | composite: wins / losses / ties, "
             "net benefit [95% CI], sign p (Holm), Wilcoxon p (Holm) |",
             "|---|---|---|---|---|---|"]
    for b, c in summary["all_trials"].items():
        if not c.get("trials"):
            lines.append(f"| {b} | 0 | - | - | - | - |")
            continue
        s, t, k, v = c["success"], c["time_to_failure"], c["composite"], c["verdict"]
        by = f" ({v['by'].replace('_', ' ')}, p {_f(v['p_holm'])})" if v["by"] else ""
        lines.append(
            f"| {b} | {c['trials']} | {v['verdict']}{by} | {s['main_ok']} / "
            f"{s['baseline_ok']}, {_ci(s, 'difference')}, {_p(s, 'mcnemar_exact_p')} | "
            f"{t['main_longer']} / {t['baseline_longer']}, {_ci(t, 'difference')}, "
            f"{_p(t, 'wilcoxon_p')} | {k['main_wins']} / {k['baseline_wins']} / {k['ties']}, "
            f"{_ci(k, 'net_benefit')}, {_p(k, 'sign_test_p')}, {_p(k, 'wilcoxon_p')} |")
    return lines
