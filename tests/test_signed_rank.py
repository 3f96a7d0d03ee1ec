"""The study's Wilcoxon tests give scipy's own p-values, only faster
(wander.evaluation.signed_rank): with ties and zeros (scipy's permutation
branch), without them (its exact branch), and for the power table's draws."""

import numpy as np
import pytest
from scipy import stats

from wander.evaluation.signed_rank import rejections, signed_rank


def _cases():
    rng = np.random.default_rng(7)
    out = []
    while len(out) < 40:  # integer scores like NASA-TLX's: ties and zeros
        n = int(rng.integers(4, 10))
        x, y = rng.integers(0, 6, n).astype(float), rng.integers(0, 6, n).astype(float)
        if not np.all(x == y):
            out.append((x, y))
    out += [(rng.normal(size=n), rng.normal(size=n)) for n in (5, 12, 20, 60)]  # no ties; scipy's exact and normal
    return out


@pytest.mark.parametrize("x,y", _cases())
def test_signed_rank_is_scipys_wilcoxon(x, y):
    expected = stats.wilcoxon(x, y)
    statistic, p = signed_rank(x, y)
    assert statistic == float(expected.statistic)
    assert p == float(expected.pvalue)


@pytest.mark.parametrize("n,exact", [(6, True), (12, True), (16, False), (40, False)])
def test_rejections_count_as_one_test_per_draw(n, exact):
    rng = np.random.default_rng(n)
    base = rng.normal(size=12)
    pbo = base + rng.normal(0.4, 1.0, 12)
    pbo[:2] = base[:2]  # some draws have zero differences, a few none at all
    idx = rng.integers(0, 12, size=(300, n))
    idx[:3] = 0  # rows of one subject twice-zero: no test possible
    one_by_one = sum(stats.wilcoxon(pbo[i], base[i], method="exact" if exact else "asymptotic").pvalue < 0.05
                     for i in idx if np.any(pbo[i] != base[i]))
    assert rejections(pbo[idx], base[idx], 0.05, exact) == one_by_one
