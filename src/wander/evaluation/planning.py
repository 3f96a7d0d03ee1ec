"""What a lab plans a study with, from per-subject values of the three
conditions (pure): the interval of the percent change of PBO against a
baseline (``report.percent_change``) over subject draws (a bootstrap of the subjects), and the power of
the paired Wilcoxon test at a number of subjects, with the fewest subjects
that reach 80 %. ``values`` is {metric: {condition: [value per subject]}}.
"""

from __future__ import annotations

import numpy as np

from wander.evaluation.signed_rank import rejections

ALPHA = 0.05  # Section IV-C's significance level
SIZES = (6, 8, 10, 12, 16, 20, 24, 32, 40)  # subjects, for the power table
POWER_DRAWS = 200  # the power to +-3 points at 80 %
BOOTSTRAP_DRAWS = 2000
TARGET_POWER = 0.8


def bootstrap_interval(values: dict, metric: str, base: str, draws: int = BOOTSTRAP_DRAWS, seed: int = 0,
                       level: float = 0.95) -> tuple[float, float]:
    """The percent change's interval over simulated subject draws (the
    subjects resampled with replacement)."""
    rng = np.random.default_rng(seed)
    pbo, ref = np.asarray(values[metric]["PBO"], dtype=float), np.asarray(values[metric][base], dtype=float)
    n = len(pbo)
    idx = rng.integers(0, n, size=(draws, n))
    ch = 100.0 * (pbo[idx].mean(axis=1) - ref[idx].mean(axis=1)) / ref[idx].mean(axis=1)
    lo, hi = np.quantile(ch, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def power(values: dict, metric: str, base: str, n: int, draws: int = POWER_DRAWS, seed: int = 0) -> float:
    """The chance that n subjects drawn like these (with replacement) give
    p < 0.05 (Wilcoxon, paired) for this relation."""
    rng = np.random.default_rng(seed)
    pbo, ref = np.asarray(values[metric]["PBO"], dtype=float), np.asarray(values[metric][base], dtype=float)
    # one draw of n subjects at a time, as drawn before the test was vectorized (the same draws for a seed)
    idx = np.array([rng.integers(0, len(pbo), size=n) for _ in range(draws)])
    # the exact null distribution for small samples, the normal one above
    # (scipy's exact one costs seconds per call at 40)
    return rejections(pbo[idx], ref[idx], ALPHA, exact=n <= 12) / draws


def subjects_needed(values: dict, metric: str, base: str, target: float = TARGET_POWER, sizes=SIZES) -> int | None:
    """The fewest subjects (of ``sizes``) whose power reaches ``target``; None past the largest."""
    for n in sizes:
        if power(values, metric, base, n, seed=n) >= target:
            return n
    return None


