"""CoSpar, the benchmark's robotics anchor: this project's own
re-implementation from its paper, for ``wander bench pbo --anchors cospar``.

Reference: M. Tucker, E. Novoseller, C. Kann, Y. Sui, Y. Yue, J. W. Burdick,
A. D. Ames, "Preference-Based Learning for Exoskeleton Gait Optimization",
ICRA 2020 (CoSpar), whose model is the preference GP of W. Chu and
Z. Ghahramani, "Preference learning with Gaussian processes", ICML 2005.

- The utility r (higher is preferred) lives on a grid over the unit box
  (30 x 30 points in 2-D, as CoSpar's 2-D simulations), with the prior
  r ~ N(0, K), K = s2 exp(-|x - x'|^2 / (2 l^2)) + v I.
- "w preferred to l" has the likelihood Phi((r_w - r_l) / (sqrt(2) c))
  (Chu and Ghahramani's eq. 3 with noise c); "no preference" is dropped, as
  CoSpar drops it.
- The posterior is the Laplace approximation at the mode (Newton's method
  here; the paper's code uses L-BFGS for the same convex problem).
- Each question is Thompson sampling (self-sparring): one draw of r from the
  posterior over the grid; its argmax is the candidate B. Set A is the
  method's own recommendation, the argmax of the posterior mean, so every
  question is "B against your current best", as this project's protocol
  asks (CoSpar itself compares two draws).

Hyperparameters as published for the 2-D simulations (the repository
ernovoseller/CoSpar, "2D function simulations/"
Optimize_vary_2D_objective_multi_dueling.py and
Generate_and_plot_2D_objective_functions.py at commit b66b0aa): s2 = 1e-4,
l = 0.15 in each unit-box dimension, c = 0.01, v = 1e-5, a 30 x 30 grid.

The posterior is computed on the tested grid points only (the answers touch
no other) and carried to the grid by the GP's conditional, which is the same
Laplace posterior as one computed on all 900 points, at a fraction of the cost.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import cho_solve, cholesky, eigh, solve_triangular
from scipy.special import log_ndtr

SIGNAL_VARIANCE = 1e-4
LENGTHSCALE = 0.15
PREFERENCE_NOISE = 0.01
GP_NOISE_VAR = 1e-5
GRID_POINTS = 900  # 30 x 30 in 2-D
MAX_DRAWS = 20  # Thompson draws tried before a draw that lands on A is used for its runner-up
NEWTON_ITERS = 50

# name: (where the recommendation is taken, preference noise c)
VARIANTS = {
    "cospar": ("grid", PREFERENCE_NOISE),  # as published
    "cospar-tested": ("tested", PREFERENCE_NOISE),  # recommends a set the person has felt
    "cospar-calm": ("grid", PREFERENCE_NOISE / 2),  # a model that trusts the answers twice as much
}


def grid(dim: int) -> np.ndarray:
    per_axis = max(2, round(GRID_POINTS ** (1.0 / dim)))
    axes = [np.linspace(0.0, 1.0, per_axis)] * dim
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)


def _kernel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d2 = np.sum((a[:, None, :] - b[None, :, :]) ** 2, axis=-1)
    return SIGNAL_VARIANCE * np.exp(-0.5 * d2 / LENGTHSCALE ** 2)


def _log_phi_terms(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """log Phi(z), its derivative and minus its second derivative."""
    lz = log_ndtr(z)
    ratio = np.exp(-0.5 * z * z - 0.5 * math.log(2 * math.pi) - lz)  # phi / Phi, stable in the tail
    return lz, ratio, ratio * (z + ratio)


class CoSpar:
    """ask() gives the candidate's grid index, tell(pi) takes pi(candidate, A)
    as the benchmark's oracle answers it (-1: candidate preferred)."""

    def __init__(self, dim: int, seed: int, recommend: str = "grid", noise: float = PREFERENCE_NOISE):
        self.points = grid(dim)
        n = len(self.points)
        self.k = _kernel(self.points, self.points) + GP_NOISE_VAR * np.eye(n)
        self.recommend, self.scale = recommend, math.sqrt(2.0) * noise
        self.rng = np.random.default_rng(20_000 + seed)
        self.best = int(self.rng.integers(n))  # the prior's mean is flat: A starts anywhere
        self.tested = {self.best}
        self.pairs: list[tuple[int, int]] = []  # (winner, loser)
        self.mean = np.zeros(n)
        self._root: np.ndarray | None = None  # of the posterior covariance on the grid

    def ask(self) -> int:
        for _ in range(MAX_DRAWS):
            draw = self._draw()
            k = int(np.argmax(draw))
            if k != self.best:
                return k
        draw[self.best] = -np.inf
        return int(np.argmax(draw))

    def tell(self, candidate: int, pi: int) -> None:
        self.tested.add(candidate)
        if pi < 0:
            self.pairs.append((candidate, self.best))
        elif pi > 0:
            self.pairs.append((self.best, candidate))
        if not self.pairs:  # only "no preference" so far: nothing learnt, A stays
            return
        self._fit()
        if self.recommend == "tested":
            shown = sorted(self.tested)
            self.best = shown[int(np.argmax(self.mean[shown]))]
        else:
            self.best = int(np.argmax(self.mean))

    def _draw(self) -> np.ndarray:
        if self._root is None:
            self._root = _root(self.k)
        return self.mean + self._root @ self.rng.standard_normal(len(self.mean))

    def _fit(self) -> None:
        if not self.pairs:
            return
        obs = sorted({i for p in self.pairs for i in p})
        where = {g: k for k, g in enumerate(obs)}
        diff = np.zeros((len(self.pairs), len(obs)))
        for h, (winner, loser) in enumerate(self.pairs):
            diff[h, where[winner]], diff[h, where[loser]] = 1.0 / self.scale, -1.0 / self.scale
        k_oo = self.k[np.ix_(obs, obs)]
        chol = cholesky(k_oo, lower=True)
        a = diff @ chol  # z = a u, r_obs = L u
        u = np.zeros(len(obs))

        def psi(v):
            return 0.5 * float(v @ v) - float(np.sum(_log_phi_terms(a @ v)[0]))

        val = psi(u)
        for _ in range(NEWTON_ITERS):
            _, g, w = _log_phi_terms(a @ u)
            grad = u - a.T @ g
            step = cho_solve((cholesky(np.eye(len(obs)) + a.T @ (w[:, None] * a), lower=True), True), grad)
            t = 1.0
            while psi(u - t * step) > val - 1e-4 * t * float(grad @ step) and t > 1e-8:
                t *= 0.5
            new = u - t * step
            new_val = psi(new)
            if new_val > val:
                break
            done = val - new_val < 1e-10 * (1.0 + abs(val))
            u, val = new, new_val
            if done:
                break
        _, _, w = _log_phi_terms(a @ u)
        k_go = self.k[:, obs]
        self.mean = k_go @ solve_triangular(chol.T, u, lower=False)  # K_GO K_OO^-1 r_obs
        # Sigma = K - K_GO D^T (W^-1 + D K_OO D^T)^-1 D K_OG, W the answers' curvature at the mode
        dk = diff @ k_go.T  # D K_OG
        middle = np.diag(1.0 / np.maximum(w, 1e-300)) + diff @ k_oo @ diff.T
        self._root = _root(self.k - dk.T @ np.linalg.solve(middle, dk))


def _root(cov: np.ndarray) -> np.ndarray:
    """A matrix R with R R^T = cov (cov symmetrised; a near-singular one through its eigenvalues)."""
    cov = 0.5 * (cov + cov.T)
    try:
        return cholesky(cov + 1e-10 * SIGNAL_VARIANCE * np.eye(len(cov)), lower=True)
    except np.linalg.LinAlgError:
        vals, vecs = eigh(cov)
        return vecs * np.sqrt(np.maximum(vals, 0.0))
