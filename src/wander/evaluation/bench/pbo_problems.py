"""Test problems for ``wander bench pbo``: each a dict with ``name``,
``bounds`` and ``f`` (a callable on one point, an array like (M, D))."""

from __future__ import annotations

import math

import numpy as np

from wander.params import MD_BOX

def branin(x) -> float:
    x1, x2 = x[0], x[1]
    b, c, t = 5.1 / (4 * math.pi**2), 5 / math.pi, 1 / (8 * math.pi)
    return (x2 - b * x1**2 + c * x1 - 6) ** 2 + 10 * (1 - t) * math.cos(x1) + 10


def six_hump_camel(x) -> float:
    x1, x2 = x[0], x[1]
    return (4 - 2.1 * x1**2 + x1**4 / 3) * x1**2 + x1 * x2 + (-4 + 4 * x2**2) * x2**2


def admittance_bowl(x) -> float:
    """A tilted quadratic comfort cost over (M, D), optimum inside the box."""
    m, d = (x[0] - 62.0) / 90.0, (x[1] - 75.0) / 160.0
    return m * m + 2.0 * d * d + 0.6 * m * d


def admittance_multimodal(x) -> float:
    """Two comfort basins: the global one near low damping (D close to its
    lower bound, as for 5 of 12 subjects in the paper's Table II) and a
    shallower one at low mass and high damping."""
    m, d = x[0], x[1]
    return (1.0 - 0.8 * math.exp(-((m - 80.0) ** 2 / 300.0 + (d - 48.0) ** 2 / 700.0))
            - 0.55 * math.exp(-((m - 28.0) ** 2 / 250.0 + (d - 150.0) ** 2 / 900.0))
            + 0.08 * ((m - 55.0) / 90.0) ** 2)


def admittance_on_bound(x) -> float:
    """Optimum on the lower damping bound D = 40."""
    m, d = (x[0] - 75.0) / 90.0, (x[1] - 10.0) / 160.0
    return m * m + d * d


ADMITTANCE_BOX = [list(r) for r in MD_BOX]

PROBLEMS = [
    {"name": "branin", "bounds": [[-5.0, 10.0], [0.0, 15.0]], "f": branin},
    {"name": "six_hump_camel", "bounds": [[-3.0, 3.0], [-2.0, 2.0]], "f": six_hump_camel},
    {"name": "admittance_bowl", "bounds": ADMITTANCE_BOX, "f": admittance_bowl},
    {"name": "admittance_multimodal", "bounds": ADMITTANCE_BOX, "f": admittance_multimodal},
    {"name": "admittance_on_bound", "bounds": ADMITTANCE_BOX, "f": admittance_on_bound},
]


def reference_levels(f, bounds, n: int = 301) -> tuple[float, float]:
    """(f_min, f_median) over the box: a dense grid, the minimum refined locally."""
    from scipy.optimize import minimize

    axes = [np.linspace(lo, hi, n) for lo, hi in bounds]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(bounds))
    values = np.array([f(p) for p in grid])
    start = grid[int(np.argmin(values))]
    res = minimize(lambda p: f(p), start, bounds=bounds, method="L-BFGS-B")
    return float(min(values.min(), res.fun)), float(np.median(values))
