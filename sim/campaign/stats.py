"""Paired statistics of a campaign: Holm's correction, Hodges-Lehmann intervals, Tango's
score interval. Plain functions of numbers (no campaign table), each tested against a closed
form or a coverage simulation in ``tests/test_campaign_stats.py``.

- :func:`holm`: Holm's step-down adjustment of a family of p-values (controls the
  family-wise error rate; ``scipy.stats.false_discovery_control`` is Benjamini-Hochberg, a
  false-discovery rate, not this).
- :func:`hodges_lehmann`: the median of the Walsh averages of paired differences with the
  distribution-free interval that inverts the Wilcoxon signed-rank test (exact null
  distribution of the signed-rank statistic).
- :func:`tango_interval`: Tango's (1998) asymptotic score interval for a difference of
  paired proportions ``(b - c) / n``; at a difference of 0 its statistic is McNemar's.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize, stats

#: above this many differences the Hodges-Lehmann estimate (n (n + 1) / 2 Walsh averages)
#: gives way to the median with its binomial order-statistic interval
HL_MAX_N = 2000


def holm(pvalues: ArrayLike) -> np.ndarray:
    """Holm-adjusted p-values, in the order given.

    With the m finite p-values sorted, p_(1) <= ... <= p_(m), the adjusted value of p_(i) is
    ``max_{j <= i} min(1, (m - j + 1) p_(j))``; rejecting where it is below alpha keeps the
    family-wise error rate at alpha. NaN entries stay NaN and do not count in m.
    """
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.shape, np.nan)
    idx = np.flatnonzero(np.isfinite(p))
    if idx.size == 0:
        return out
    if np.any((p[idx] < 0) | (p[idx] > 1)):
        raise ValueError(f"p-values must lie in [0, 1], got {p[idx].min()} .. {p[idx].max()}")
    m = idx.size
    order = idx[np.argsort(p[idx], kind="stable")]
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(scaled)
    return out


def signed_rank_null(n: int) -> np.ndarray:
    """P(T+ = t), t = 0 .. n (n + 1) / 2, for the Wilcoxon signed-rank statistic of n
    differences without ties or zeros under the null (each sign + or - with probability 1/2):
    the generating function prod_k (1 + x^k) / 2, built one rank at a time."""
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    p = np.zeros(n * (n + 1) // 2 + 1)
    p[0] = 1.0
    for k in range(1, n + 1):
        top = k * (k + 1) // 2
        shifted = np.zeros(top + 1)
        shifted[k:] = p[:top + 1 - k]
        p[:top + 1] = 0.5 * (p[:top + 1] + shifted)
    return p


def _signed_rank_k(n: int, level: float) -> int:
    """The largest k with P(T+ <= k - 1) <= (1 - level) / 2 (exact up to 1000 differences,
    normal approximation beyond): the interval is the k-th smallest and the k-th largest
    Walsh average. 0 when no k reaches the level (too few differences)."""
    alpha = 1.0 - level
    if n <= 1000:
        cdf = np.cumsum(signed_rank_null(n))
        return int(np.searchsorted(cdf, alpha / 2 * (1 + 1e-12), side="right"))
    mean, sd = n * (n + 1) / 4, math.sqrt(n * (n + 1) * (2 * n + 1) / 24)
    return max(0, int(math.floor(mean - stats.norm.ppf(1 - alpha / 2) * sd)))


def hodges_lehmann(d: ArrayLike, level: float = 0.95) -> dict[str, float | int | str]:
    """Location of paired differences ``d`` with a ``level`` interval.

    Up to :data:`HL_MAX_N` differences: the Hodges-Lehmann estimate (median of the Walsh
    averages (d_i + d_j) / 2, i <= j) and the interval [W_(k), W_(M + 1 - k)] of the sorted
    Walsh averages, k from the exact signed-rank null (coverage >= level for continuous
    differences; ties and zeros make it approximate). Above: the median and its
    distribution-free interval [d_(k), d_(n + 1 - k)], k from Binomial(n, 1/2).
    Returns ``estimate``, ``low``, ``high``, ``n`` and ``estimator``; the bounds are NaN when
    n is too small for the level (fewer than 6 differences at 95 %).
    """
    a = np.asarray(d, dtype=float)
    a = np.sort(a[np.isfinite(a)])
    n = int(a.size)
    if n == 0:
        return {"estimate": math.nan, "low": math.nan, "high": math.nan, "n": 0,
                "estimator": "hodges-lehmann"}
    if n <= HL_MAX_N:
        i, j = np.triu_indices(n)
        w = np.sort(0.5 * (a[i] + a[j]))
        k = _signed_rank_k(n, level)
        lo, hi = (float(w[k - 1]), float(w[w.size - k])) if k >= 1 else (math.nan, math.nan)
        return {"estimate": float(np.median(w)), "low": lo, "high": hi, "n": n,
                "estimator": "hodges-lehmann"}
    k = int(stats.binom.ppf((1 - level) / 2, n, 0.5))  # P(X <= k - 1) <= alpha / 2
    k = k if stats.binom.cdf(k - 1, n, 0.5) <= (1 - level) / 2 else k - 1
    lo, hi = (float(a[k - 1]), float(a[n - k])) if k >= 1 else (math.nan, math.nan)
    return {"estimate": float(np.median(a)), "low": lo, "high": hi, "n": n,
            "estimator": "median"}


def tango_statistic(b: int, c: int, n: int, delta: float) -> float:
    """Tango's score statistic for H: p_b - p_c = ``delta`` from the paired counts b, c of n.

    Z = (b - c - n delta) / sqrt(n (2 q + delta (1 - delta))), q the restricted maximum
    likelihood estimate of p_c under H: the root of 2 n q^2 + W q - c delta (1 - delta) = 0,
    W = -b - c + (2 n - b + c) delta [Tango 1998, Stat. Med. 17:891]. At delta = 0 it is
    McNemar's (b - c) / sqrt(b + c)."""
    w = -b - c + (2 * n - b + c) * delta
    q = (math.sqrt(max(w * w + 8.0 * n * c * delta * (1.0 - delta), 0.0)) - w) / (4.0 * n)
    var = n * (2.0 * q + delta * (1.0 - delta))
    num = b - c - n * delta
    if var <= 0.0:
        return 0.0 if num == 0 else math.copysign(math.inf, num)
    return num / math.sqrt(var)


def tango_interval(b: int, c: int, n: int, level: float = 0.95) -> tuple[float, float, float]:
    """(estimate, low, high) of the paired difference ``(b - c) / n``: b pairs where the first
    member has the event and the second not, c the reverse, n pairs in all (the other n - b - c
    pairs agree). Tango's score interval: every delta with |Z(delta)| <= z_(1 - alpha/2)."""
    if not (0 <= b and 0 <= c and b + c <= n and n >= 1):
        raise ValueError(f"need 0 <= b, c and b + c <= n >= 1, got b={b}, c={c}, n={n}")
    z = float(stats.norm.ppf(0.5 + level / 2))
    est = (b - c) / n
    eps = 1e-12

    def f(delta: float, target: float) -> float:
        return tango_statistic(b, c, n, delta) - target

    lo = -1.0 if f(-1.0 + eps, z) <= 0 or est == -1 else float(
        optimize.brentq(f, -1.0 + eps, est, args=(z,), xtol=1e-12))
    hi = 1.0 if f(1.0 - eps, -z) >= 0 or est == 1 else float(
        optimize.brentq(f, est, 1.0 - eps, args=(-z,), xtol=1e-12))
    return est, lo, hi
