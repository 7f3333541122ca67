"""Statistics of a campaign summary: Holm, Hodges-Lehmann, Tango, and the comparisons over
every trial (failures count). Synthetic tables only: no simulation, no dask."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from pin_dem.sim.campaign.compare import (
    adjust_family,
    compare_all,
    composite_key,
    leaderboard,
    verdict,
)
from pin_dem.sim.campaign.stats import (
    hodges_lehmann,
    holm,
    signed_rank_null,
    tango_interval,
    tango_statistic,
)


def test_holm_against_the_closed_form():
    """p = (0.01, 0.04, 0.03, 0.005): sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 gives
    0.02, 0.03, 0.06, 0.04, made monotone 0.02, 0.03, 0.06, 0.06, back in the given order."""
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02],
                               rtol=0, atol=1e-15)
    # capped at 1; NaN stays NaN and is not counted (m = 2 here)
    np.testing.assert_allclose(holm([0.6, math.nan, 0.2]), [0.6, math.nan, 0.4], rtol=0,
                               atol=1e-15)
    # ties keep their order; one p-value is its own adjustment
    np.testing.assert_allclose(holm([0.01, 0.01]), [0.02, 0.02], rtol=0, atol=1e-15)
    assert holm([0.3])[0] == 0.3
    with pytest.raises(ValueError, match="p-values must lie in"):
        holm([1.2])


def test_holm_is_at_least_as_strict_as_each_bonferroni_step():
    """Holm's adjusted p lies between the raw p and Bonferroni's m p (capped at 1)."""
    p = np.random.default_rng(3).uniform(0, 0.2, 17)
    h = holm(p)
    assert np.all(h >= p - 1e-15) and np.all(h <= np.minimum(1.0, 17 * p) + 1e-15)


@pytest.mark.parametrize("n", [1, 5, 10, 23])
def test_signed_rank_null_matches_scipy_exact_p(n):
    """2 P(T+ <= t) of the generating function is scipy's exact two-sided p for T = t."""
    p = signed_rank_null(n)
    assert p.size == n * (n + 1) // 2 + 1 and abs(p.sum() - 1.0) < 1e-12
    np.testing.assert_allclose(p, p[::-1], rtol=0, atol=1e-15)  # symmetric about n(n+1)/4
    rng = np.random.default_rng(n)
    for _ in range(5):
        d = rng.permutation(np.arange(1, n + 1)) * rng.choice([-1.0, 1.0], n)
        t_plus = float(np.abs(d)[d > 0].sum())  # |d| are the ranks 1 .. n
        t = min(t_plus, n * (n + 1) / 2 - t_plus)
        ours = min(1.0, 2 * float(np.cumsum(p)[int(t)]))
        assert ours == pytest.approx(stats.wilcoxon(d, method="exact").pvalue, rel=1e-12)


def test_hodges_lehmann_interval_uses_the_tabulated_critical_value():
    """n = 10 at 95 %: P(T+ <= 8) = 25 / 1024 <= 0.025 < P(T+ <= 9) = 33 / 1024, so the
    interval is the 9th smallest and 9th largest of the 55 Walsh averages."""
    p = signed_rank_null(10)
    assert np.cumsum(p)[8] * 1024 == pytest.approx(25) and np.cumsum(p)[9] * 1024 == \
        pytest.approx(33)
    d = np.array([0.3, -1.2, 2.5, 0.7, 1.9, -0.4, 3.1, 0.2, 1.1, 0.05])
    w = np.sort([(d[i] + d[j]) / 2 for i in range(10) for j in range(i, 10)])
    hl = hodges_lehmann(d)
    assert (hl["estimate"], hl["low"], hl["high"]) == (np.median(w), w[8], w[55 - 9])
    assert math.isnan(hodges_lehmann([1.0, 2.0, 3.0, 4.0, 5.0])["low"])  # too few for 95 %


def test_hodges_lehmann_interval_covers_a_known_shift():
    """Paired differences 0.3 + t_3 noise, n = 25: the 95 % interval covers 0.3 in about
    95 % of 400 seeded tables (binomial sd 1.1 %), and so does the large-n median form."""
    rng = np.random.default_rng(11)
    cover = [(lambda h: h["low"] <= 0.3 <= h["high"])(hodges_lehmann(0.3 + rng.standard_t(3, 25)))
             for _ in range(400)]
    assert 0.92 <= np.mean(cover) <= 0.985
    big = hodges_lehmann(0.3 + rng.standard_t(3, 2500))
    assert big["estimator"] == "median" and big["low"] < 0.3 < big["high"]
    assert big["high"] - big["low"] < 0.15


def test_tango_statistic_is_mcnemar_at_zero_and_bounds_the_interval():
    for b, c, n in [(3, 9, 30), (10, 2, 40), (6, 16, 161)]:
        assert tango_statistic(b, c, n, 0.0) == pytest.approx((b - c) / math.sqrt(b + c),
                                                              rel=1e-14)
        est, lo, hi = tango_interval(b, c, n)
        z = stats.norm.ppf(0.975)
        assert est == (b - c) / n and lo < est < hi
        assert tango_statistic(b, c, n, lo) == pytest.approx(z, abs=1e-8)
        assert tango_statistic(b, c, n, hi) == pytest.approx(-z, abs=1e-8)
    # all pairs discordant one way: the bound at +1 (never beyond)
    est, lo, hi = tango_interval(10, 0, 10)
    assert (est, hi) == (1.0, 1.0) and 0 < lo < 1
    assert tango_interval(0, 0, 10)[0] == 0.0
    with pytest.raises(ValueError, match="b \\+ c <= n"):
        tango_interval(5, 6, 10)


def test_tango_interval_covers_a_known_paired_difference():
    """Cells (both, only first, only second, neither) with probabilities (0.5, 0.25, 0.1,
    0.15): the true difference 0.15 lies in the 95 % interval in about 95 % of 1000 tables."""
    rng = np.random.default_rng(5)
    hits = 0
    for _ in range(1000):
        _, b, c, _ = rng.multinomial(40, [0.5, 0.25, 0.1, 0.15])
        _, lo, hi = tango_interval(int(b), int(c), 40)
        hits += lo <= 0.15 <= hi
    assert 0.93 <= hits / 1000 <= 0.97


def _row(status: str, t: float, rms: float) -> dict:
    return {"status": status, "sim_time_s": t, "rms_tracking_error_m": rms}


def test_composite_orders_ok_first_then_time_to_failure_then_tracking():
    order = [_row("ok", 3.0, 1e-4), _row("ok", 3.0, 1e-3), _row("degraded", 3.0, 1e-5),
             _row("contact_lost", 2.0, 1e-6), _row("contact_lost", 0.5, 1e-6),
             {"status": "failed", "reason": "raised before running"}]
    keys = [composite_key(r) for r in order]
    assert keys == sorted(keys) and len(set(keys)) == len(keys)


def _table(n: int, fails_a: int, rms_a: float, rms_b: float, t_fail: float = 1.0) -> dict:
    rows = {}
    for t in range(n):
        fa = t < fails_a
        rows[(t, "A")] = _row("contact_lost" if fa else "ok", t_fail if fa else 3.0, rms_a)
        rows[(t, "B")] = _row("ok", 3.0, rms_b)
    return rows


def _summary(rows: dict, n: int) -> dict:
    s = {"all_trials": {"B": compare_all(rows, list(range(n)), "A", "B")}, "paired": {}}
    adjust_family(s)
    return s


def test_a_controller_that_fails_more_is_worse_even_if_its_ok_runs_track_better():
    """A loses contact in 10 of 40 trials and tracks 10x better in the other 30. The old
    both-ok table would call A better in every trial it kept; over all trials A is worse."""
    rows = _table(40, 10, 1e-4, 1e-3)
    s = _summary(rows, 40)
    c = s["all_trials"]["B"]
    assert c["success"]["difference"] == -0.25 and c["success"]["ci"][1] < 0
    assert c["success"]["mcnemar_exact_p"] == pytest.approx(2 * 0.5**10)
    assert c["time_to_failure"]["baseline_longer"] == 10 and c["time_to_failure"]["direction"] < 0
    # per trial, each failure is a loss: the composite counts it
    assert (c["composite"]["main_wins"], c["composite"]["baseline_wins"]) == (30, 10)
    v = verdict(c)
    assert v == {"verdict": "worse", "by": "success", "p_holm": pytest.approx(
        c["success"]["mcnemar_exact_p_holm"])}
    per = {"A": {"success_rate": 0.75, "rms_tracking_error_m": {"median": 1e-4}},
           "B": {"success_rate": 1.0, "rms_tracking_error_m": {"median": 1e-3}}}
    assert leaderboard(per, [dict(r, controller=k[1]) for k, r in rows.items()]) == ["B", "A"]


def test_equal_success_the_composite_decides_by_time_and_tracking():
    """Both ok in every trial, A tracks better in all 30: success and time to failure see no
    difference, the composite gives A every trial."""
    rows = _table(30, 0, 1e-4, 1e-3)
    c = _summary(rows, 30)["all_trials"]["B"]
    assert c["success"]["difference"] == 0 and math.isnan(c["time_to_failure"]["wilcoxon_p"])
    # b = n, c = 0: q = (1 - delta) / 2, Z = sqrt(n (1 - delta) / (1 + delta)), so the lower
    # bound solves Z = z in closed form: (n - z^2) / (n + z^2)
    z2 = stats.norm.ppf(0.975) ** 2
    assert c["composite"]["net_benefit"] == 1.0
    assert c["composite"]["ci"] == [pytest.approx((30 - z2) / (30 + z2), abs=1e-9), 1.0]
    assert verdict(c)["verdict"] == "better" and verdict(c)["by"] == "composite"
    # both fail in every trial, A later: time to failure decides
    rows = {(t, k): _row("contact_lost", 2.0 if k == "A" else 1.0, 1e-3) for t in range(12)
            for k in "AB"}
    c = _summary(rows, 12)["all_trials"]["B"]
    assert c["time_to_failure"]["difference"] == pytest.approx(1.0)
    assert c["time_to_failure"]["ci"] == [pytest.approx(1.0), pytest.approx(1.0)]
    assert verdict(c) == {"verdict": "better", "by": "time_to_failure", "p_holm": c[
        "time_to_failure"]["wilcoxon_p_holm"]}


def test_no_difference_when_the_table_cannot_tell():
    """3 trials, A fails once: nothing reaches p < 0.05 after Holm."""
    c = _summary(_table(3, 1, 1e-4, 1e-3), 3)["all_trials"]["B"]
    assert verdict(c)["verdict"] == "no difference detected"


def test_synthetic_effects_are_covered_by_their_intervals():
    """A table with a known effect: success 0.9 against 0.6 independently per trial (true
    difference 0.3): the 95 % intervals of the success difference cover 0.3 in about 95 % of
    200 tables (binomial sd 1.5 %)."""
    rng = np.random.default_rng(2)
    cover = []
    for _ in range(200):
        rows = {}
        for t in range(50):
            a_ok, b_ok = rng.uniform() < 0.9, rng.uniform() < 0.6
            rows[(t, "A")] = _row("ok" if a_ok else "diverged", 3.0 if a_ok else 2.0, 1e-3)
            rows[(t, "B")] = _row("ok" if b_ok else "diverged", 3.0 if b_ok else 1.0, 1e-3)
        lo, hi = compare_all(rows, list(range(50)), "A", "B")["success"]["ci"]
        cover.append(lo <= 0.3 <= hi)
    assert 0.91 <= np.mean(cover) <= 0.99


def test_holm_family_spans_every_comparison_of_the_summary():
    rows = {**_table(40, 10, 1e-4, 1e-3)}
    rows.update({(t, "C"): _row("ok", 3.0, 2e-3) for t in range(40)})
    s = {"all_trials": {b: compare_all(rows, list(range(40)), "A", b) for b in "BC"},
         "paired": {"B": {"rms_tracking_error_m": {"sign_test_p": 0.01, "wilcoxon_p": 0.02},
                          "mcnemar_exact_p": 0.5}}}
    m = adjust_family(s)
    raw = [e[k] for b in "BC" for e in (s["all_trials"][b][x] for x in
                                        ("success", "time_to_failure", "composite"))
           for k in ("mcnemar_exact_p", "wilcoxon_p", "sign_test_p") if k in e]
    raw += [0.01, 0.02]
    finite = [p for p in raw if math.isfinite(p)]
    assert m == len(finite) == 10  # 4 per baseline, 2 both-ok; the McNemar p counted once
    adjusted = holm(raw)
    got = [e[f"{k}_holm"] for b in "BC" for e in (s["all_trials"][b][x] for x in
                                                  ("success", "time_to_failure", "composite"))
           for k in ("mcnemar_exact_p", "wilcoxon_p", "sign_test_p") if k in e]
    got += [s["paired"]["B"]["rms_tracking_error_m"][k] for k in ("sign_test_p_holm",
                                                                  "wilcoxon_p_holm")]
    np.testing.assert_allclose(got, adjusted, rtol=0, atol=0)
