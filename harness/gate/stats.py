"""The gate's statistics: exact one-sided Mann-Whitney floors and p-values, Holm's step-down, the
bootstrap of the median for larger samples, robust location and scale."""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.stats import binom, mannwhitneyu

#: Above this many seeds in all, Mann-Whitney uses its normal approximation (exact gets slow).
_EXACT_MW_MAX_SEEDS = 60


def mannwhitney_floor(n_candidate: int, n_baseline: int) -> float:
    """Smallest p-value an exact one-sided Mann–Whitney U test can give: ``1 / C(n_c + n_b, n_c)``."""
    return 1.0 / math.comb(n_candidate + n_baseline, n_candidate)


def holm(p_values) -> np.ndarray:
    """Holm's step-down adjusted p-values (reject where ``adjusted <= α``), in input order."""
    p = np.asarray(p_values, dtype=float)
    m = p.size
    if m == 0:
        return p
    order = np.argsort(p, kind="stable")
    adj = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adj
    return out


@lru_cache(maxsize=256)
def _median_law_positions(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Law of a bootstrap resample's median over positions of the sorted sample: ``(i, j, prob)``.

    The resample median is ``(x_(i) + x_(j)) / 2`` with probability ``prob`` (``i == j`` for odd
    ``n``). With ``C_a`` the number of draws at positions ``<= a`` (binomial(n, a/n)),
    ``X*_(k) <= x_(a)`` exactly when ``C_a >= k``. Odd ``n``: the median is ``X*_((n+1)/2)``. Even
    ``n``: the mean of ``X*_(k)`` and ``X*_(k+1)``, ``k = n/2``, whose joint law follows from
    ``P(X*_(k) <= x_(a), X*_(k+1) > x_(b)) = C(n, k) (a/n)^k ((n-b)/n)^(n-k)`` for ``a <= b``.
    Only the positions matter, so the law is computed once per sample size.
    """
    frac = np.arange(n + 1) / n
    if n % 2:
        prob = np.diff(binom.sf((n + 1) // 2 - 1, n, frac))     # P(C_a >= k), a = 0..n, differenced
        idx = np.arange(n)
        return idx, idx, prob
    k = n // 2
    a = np.arange(n + 1)[:, None]
    b = np.arange(n + 1)[None, :]
    upper = math.comb(n, k) * frac[a] ** k * (1.0 - frac[b]) ** (n - k)
    p_k = binom.sf(k - 1, n, frac)                              # P(X*_(k) <= x_(a))
    p_k1 = binom.sf(k, n, frac)                                 # P(X*_(k+1) <= x_(b))
    joint_cdf = np.where(a <= b, p_k[:, None] - upper, np.broadcast_to(p_k1[None, :], upper.shape))
    pmf = joint_cdf[1:, 1:] - joint_cdf[:-1, 1:] - joint_cdf[1:, :-1] + joint_cdf[:-1, :-1]
    i, j = np.nonzero(pmf > 1e-300)
    return i, j, pmf[i, j]


def _bootstrap_median_law(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values and probabilities of the median of a bootstrap resample of ``x`` (exact)."""
    xs = np.sort(x)
    i, j, prob = _median_law_positions(xs.size)
    return 0.5 * (xs[i] + xs[j]), prob


def bootstrap_p_worse(candidate, baseline) -> float:
    """Exact percentile-bootstrap p-value that ``candidate`` is larger: ``P*(med(c*) - med(b*) <= 0)``.

    Larger means worse (orient the samples first). The limit of the Monte-Carlo bootstrap with
    infinitely many resamples of each sample independently; 0 when every candidate value exceeds
    every baseline value by enough that no resample median pair can cross.
    """
    vc, pc = _bootstrap_median_law(np.asarray(candidate, dtype=float))
    vb, pb = _bootstrap_median_law(np.asarray(baseline, dtype=float))
    order = np.argsort(vb)
    vb, pb = vb[order], pb[order]
    tail = np.concatenate([np.cumsum(pb[::-1])[::-1], [0.0]])   # P(b* median >= vb[i])
    idx = np.searchsorted(vb, vc, side="left")                   # first baseline median >= vc
    return float(min(1.0, np.sum(pc * tail[idx])))


def p_greater(candidate: np.ndarray, baseline: np.ndarray, test: str) -> np.ndarray:
    """One-sided p-values that ``candidate`` rows are larger than ``baseline`` rows (2-D, one row each)."""
    if test == "bootstrap":
        return np.array([bootstrap_p_worse(c, b) for c, b in zip(candidate, baseline)])
    n = candidate.shape[1] + baseline.shape[1]
    method = "exact" if n <= _EXACT_MW_MAX_SEEDS else "asymptotic"
    # one vectorised call per sample-size group: a suite of hundreds of comparisons stays fast
    return np.atleast_1d(mannwhitneyu(candidate, baseline, axis=1, alternative="greater", method=method).pvalue)


def median(x: np.ndarray) -> float:
    """Median of a small 1-D sample (np.median's overhead dominates a suite of hundreds of these)."""
    xs = np.sort(x)
    n = xs.size
    return float(0.5 * (xs[(n - 1) // 2] + xs[n // 2])) if n else math.nan


def robust_sigma(x: np.ndarray) -> float:
    """Seed-to-seed σ from the median absolute deviation (1.4826 MAD), the SD where MAD is 0."""
    mad = median(np.abs(x - median(x)))
    return 1.4826 * mad if mad > 0 else float(np.std(x, ddof=1)) if x.size > 1 else math.nan
