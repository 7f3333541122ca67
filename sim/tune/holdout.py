"""The tuned gains against the scenario's own on held-out draws (never seen by the study).

The held-out draws are trials 0..H-1 of a campaign seeded ``tune.holdout_seed`` (the tuning
draws: trials 0..K-1 of ``tune.seed``; :func:`draws_disjoint` checks no draw is shared). Both
controllers run on every draw (paired). Reported: the success rate (status ``ok``) of each
with a 95 % Wilson interval, the exact McNemar test on the discordant pairs; per draw the cost
difference tuned - own (negative: tuned better), its mean with a 95 % Student-t interval, a
Wilcoxon signed-rank p, the count of draws each is better on; the ratio of mean costs with a
95 % percentile bootstrap interval (2000 resamples of the draws, seeded); per-term mean
differences with their t intervals.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

from pin_dem.sim.campaign.summary import wilson
from pin_dem.sim.setup.scenario import Scenario
from pin_dem.sim.tune.objective import TERMS, evaluate_draw

BOOTSTRAP = 2000


def draws_disjoint(base: Scenario, n_links: int) -> bool:
    """Whether no held-out draw equals a tuning draw (every drawn parameter compared)."""
    from pin_dem.sim.campaign.sampling import draw_trial

    cfg, mc, nq = base.tune, base.montecarlo, len(base.initial.q)
    tune = {tuple(draw_trial(mc, cfg.seed, t, n_links, nq).columns().items())
            for t in range(cfg.draws)}
    held = {tuple(draw_trial(mc, cfg.holdout_seed, t, n_links, nq).columns().items())
            for t in range(cfg.holdout)}
    return not (tune & held)


def _t_interval(d: np.ndarray) -> tuple[float, float, float]:
    """Mean and 95 % Student-t interval of ``d``."""
    m = float(d.mean())
    if d.size < 2 or float(d.std(ddof=1)) == 0.0:
        return m, m, m
    half = float(stats.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size))
    return m, m - half, m + half


def compare(own: Sequence[Mapping[str, Any]], tuned: Sequence[Mapping[str, Any]]
            ) -> dict[str, Any]:
    """The paired statistics of two lists of runs on the same draws (see the module doc)."""
    n = len(own)
    ok_o = np.array([r["status"] == "ok" for r in own])
    ok_t = np.array([r["status"] == "ok" for r in tuned])
    only_t, only_o = int((ok_t & ~ok_o).sum()), int((ok_o & ~ok_t).sum())
    out: dict[str, Any] = {"draws": n}
    for name, ok in (("own", ok_o), ("tuned", ok_t)):
        out[name] = {"ok": int(ok.sum()), "success_rate": float(ok.mean()) if n else 0.0,
                     "wilson95": list(wilson(int(ok.sum()), n)),
                     "mean_cost": float(np.mean([r["cost"] for r in
                                                 (own if name == "own" else tuned)]))}
    out["mcnemar_exact_p"] = float(stats.binomtest(only_t, only_t + only_o).pvalue) \
        if only_t + only_o else 1.0
    out["only_tuned_ok"], out["only_own_ok"] = only_t, only_o
    c_o = np.array([r["cost"] for r in own], dtype=float)
    c_t = np.array([r["cost"] for r in tuned], dtype=float)
    d = c_t - c_o
    mean, lo, hi = _t_interval(d)
    nz = d[d != 0]
    out["cost_difference"] = {
        "mean": mean, "t95": [lo, hi], "median": float(np.median(d)),
        "tuned_better": int((d < 0).sum()), "own_better": int((d > 0).sum()),
        "wilcoxon_p": float(stats.wilcoxon(nz).pvalue) if nz.size >= 2 else float("nan")}
    rng = np.random.default_rng(0)
    idx = rng.integers(0, n, size=(BOOTSTRAP, n))
    ratios = c_t[idx].mean(axis=1) / np.maximum(c_o[idx].mean(axis=1), 1e-300)
    out["cost_ratio"] = {"value": float(c_t.mean() / max(c_o.mean(), 1e-300)),
                         "bootstrap95": [float(np.quantile(ratios, 0.025)),
                                         float(np.quantile(ratios, 0.975))]}
    out["terms"] = {}
    for term in TERMS:
        dt = np.array([t[term] - o[term] for t, o in zip(tuned, own, strict=True)])
        m, a, b = _t_interval(dt)
        out["terms"][term] = {"mean_difference": m, "t95": [a, b],
                              "own_mean": float(np.mean([o[term] for o in own])),
                              "tuned_mean": float(np.mean([t[term] for t in tuned]))}
    out["costs_own"], out["costs_tuned"] = c_o.tolist(), c_t.tolist()
    return out


def holdout(base: Scenario, own: Mapping[str, float], tuned: Mapping[str, float], ev: Any,
            backend: str, n_links: int) -> dict[str, Any]:
    """Run both gain sets on the held-out draws (paired) and compare them."""
    cfg = base.tune
    args = [(base, dict(g), cfg.holdout_seed, t, backend, n_links)
            for g in (own, tuned) for t in range(cfg.holdout)]
    rows = ev.map(evaluate_draw, args)
    H = cfg.holdout
    out = compare(rows[:H], rows[H:])
    out.update(seed=cfg.holdout_seed, own_gains=dict(own), tuned_gains=dict(tuned))
    for name, part in (("own", rows[:H]), ("tuned", rows[H:])):
        reasons: dict[str, int] = {}
        for r in part:
            if r["status"] != "ok":  # grouped by the reason's words, numbers left out
                key = f"{r['status']}: " + re.sub(r"[-+]?\d[\d.e+-]*", "#", str(r["reason"]))[:70]
                reasons[key] = reasons.get(key, 0) + 1
        out[name]["not_ok"] = reasons
    return out
