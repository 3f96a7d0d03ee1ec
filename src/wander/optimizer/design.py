"""Space-filling initial design: the maximin Latin hypercube."""

from __future__ import annotations

import numpy as np

CANDIDATE_DESIGNS = 200


def latin_hypercube(n: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    cells = np.array([rng.permutation(n) for _ in range(dim)]).T
    return (cells + rng.random((n, dim))) / n


def maximin_lhs(n: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """Of many random Latin hypercubes in [0, 1]^dim, the one whose closest
    pair of points is farthest apart."""
    best, best_d = None, -1.0
    for _ in range(CANDIDATE_DESIGNS):
        x = latin_hypercube(n, dim, rng)
        diff = x[:, None, :] - x[None, :, :]
        d = np.einsum("ijk,ijk->ij", diff, diff)
        d[np.diag_indices(n)] = np.inf
        if d.min() > best_d:
            best, best_d = x, float(d.min())
    return best
