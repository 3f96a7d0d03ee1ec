"""The paired Wilcoxon signed-rank test of Section IV-C, as scipy computes
it, at a fraction of its cost where scipy is slow (pure).

scipy's ``wilcoxon`` decides the method from the data: the exact null
distribution without ties or zeros, and with them (up to 13 pairs) a
permutation test over all 2^n sign flips, which it runs one flip at a time
(about a second per test; the study's report makes 18 of them, mostly on
NASA-TLX scores, which tie). Here the same permutation test is given the
statistic vectorized over the flips, so the p-value is scipy's own,
computed in one pass. The power table's many draws go through one
vectorized call per size instead of one call per draw.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

# scipy's own limit for an exhaustive permutation test (2^13 < its 9999 resamples)
EXHAUSTIVE_PAIRS = 13


def _r_plus(d: np.ndarray, axis: int = -1) -> np.ndarray:
    """The sum of the ranks of |d| over the positive differences; zeros are
    dropped (Wilcoxon's treatment, scipy's default) and NaN is not ranked."""
    a = np.abs(np.where(d == 0, np.nan, d))
    r = stats.rankdata(a, axis=axis, nan_policy="omit")
    return np.where(d > 0, r, 0.0).sum(axis=axis)


def signed_rank(x, y) -> tuple[float, float]:
    """(statistic, p) of ``scipy.stats.wilcoxon(x, y)`` with its defaults
    (two-sided, zeros dropped), for finite x and y (the report drops a pair
    with a missing value before it asks)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    d = x - y
    nonzero = np.abs(d[d != 0])
    ties_or_zeros = len(nonzero) < len(d) or len(np.unique(nonzero)) < len(nonzero)
    if not ties_or_zeros or len(d) > EXHAUSTIVE_PAIRS:
        res = stats.wilcoxon(x, y)
        return float(res.statistic), float(res.pvalue)
    # scipy's permutation branch: the same test, the statistic vectorized
    r_plus = float(_r_plus(d))
    total = float(np.where(d != 0, stats.rankdata(np.abs(np.where(d == 0, np.nan, d)), nan_policy="omit"), 0.0).sum())
    p = stats.permutation_test((d,), _r_plus, permutation_type="samples", vectorized=True,
                               alternative="two-sided", axis=-1).pvalue
    return min(r_plus, total - r_plus), float(p)


def rejections(x: np.ndarray, y: np.ndarray, alpha: float, exact: bool) -> int:
    """How many rows of the paired samples ``x``, ``y`` (draws x subjects)
    the test rejects at ``alpha``: the exact null distribution (``exact``)
    or the normal one, as ``scipy.stats.wilcoxon`` with that method per
    row. A row without a non-zero difference is no rejection."""
    d = x - y
    live = np.any(d != 0, axis=1)
    if not live.any():
        return 0
    p = stats.wilcoxon(x[live], y[live], method="exact" if exact else "asymptotic", axis=1).pvalue
    return int(np.sum(p < alpha))
