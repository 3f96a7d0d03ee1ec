"""Exploration (eq. 10), acquisition (eq. 11, or the expected improvement)
and its minimisation by particle swarm optimisation (eq. 12), vectorised over
the swarm (equations numbered as in the paper's source, wander-paper.tex).

    z_N(x) = (1 - N/N_max) atan(sum_k w_k(x*) / sum_k w_k(x)) + N/N_max atan(1 / sum_k w_k(x))
    w_k(x) = 1 / |x - x_k|^2,   z_N = 0 at the samples                      (eq. 10)
    a_N(x) = f_hat(x) / dF - delta z_N(x)                                   (eq. 11)

In sum_k w_k(x*) the term k = best (infinite) is left out, as the C-GLISp
library does. Distances are in the unit box.
"""

from __future__ import annotations

import numpy as np

from scipy.special import ndtr

from wander.optimizer.surrogate import rbf_matrix

PSO_INERTIA = 0.72
PSO_COGNITIVE = 1.49
PSO_SOCIAL = 1.49


def sq_dist(x: np.ndarray, samples: np.ndarray) -> np.ndarray:
    diff = x[:, None, :] - samples[None, :, :]
    return np.einsum("ijk,ijk->ij", diff, diff)


def exploration(x: np.ndarray, samples: np.ndarray, best: int, n_max: int) -> np.ndarray:
    """z_N at each row of x (eq. 10)."""
    n = len(samples)
    d = sq_dist(x, samples)
    at_sample = np.any(d <= 1e-24, axis=1)
    d = np.where(d <= 1e-24, 1.0, d)
    sw = np.sum(1.0 / d, axis=1)
    d_best = np.delete(np.sum((samples - samples[best]) ** 2, axis=1), best)
    sw_best = float(np.sum(1.0 / d_best)) if d_best.size else 0.0
    frac = n / n_max
    z = (1.0 - frac) * np.arctan(sw_best / sw) + frac * np.arctan(1.0 / sw)
    return np.where(at_sample, 0.0, z)


GAUSS_HERMITE = np.polynomial.hermite_e.hermegauss(16)  # nodes, weights for E over N(0, 1)


def answer_accuracy(d_mean: np.ndarray, d_var: np.ndarray) -> np.ndarray:
    """P(the answer has the sign of f(x) - f(x*)) for a person whose felt
    difference is f(x) - f(x*) + e, e ~ N(0, 1) (the likelihood of
    preference_model.py), averaged over the posterior d ~ N(d_mean, d_var): 0.5 is a
    coin flip, a comparison the person cannot distinguish."""
    t, w = GAUSS_HERMITE
    d = d_mean[:, None] + np.sqrt(d_var)[:, None] * t[None, :]
    return (ndtr(np.abs(d)) @ w) / w.sum()


class Acquisition:
    """a_N of eq. 11 for fixed samples and surrogate. Points closer than
    ``min_distance`` to a sample are excluded (+inf), so the minimiser can
    never return an already sampled point; and, given the noisy-answer
    posterior ``post``, so are points whose answer it predicts right with
    less than ``min_accuracy``: candidates the person cannot tell from x*."""

    def __init__(self, samples, beta, best, n_max, gamma, rbf, delta, min_distance, post=None,
                 min_accuracy=0.5, eps_df=1e-4):
        self.samples, self.beta, self.best = samples, beta, best
        self.n_max, self.gamma, self.rbf, self.delta = n_max, gamma, rbf, delta
        self.min_d2 = min_distance ** 2
        self.post, self.min_accuracy = post, min_accuracy
        at_samples = rbf_matrix(samples, samples, gamma, rbf) @ beta
        self.df = max(float(at_samples.max() - at_samples.min()), eps_df)

    def surrogate(self, x: np.ndarray) -> np.ndarray:
        return rbf_matrix(x, self.samples, self.gamma, self.rbf) @ self.beta

    def accuracy(self, x: np.ndarray) -> np.ndarray:
        """The predicted probability that the answer on (x, x*) is right."""
        if self.post is None:
            return np.ones(len(x))
        return answer_accuracy(*self.post.difference(x, self.samples[self.best]))

    def __call__(self, x: np.ndarray, exclude: bool = True, distinguishable: bool = True) -> np.ndarray:
        a = self.surrogate(x) / self.df - self.delta * exploration(x, self.samples, self.best, self.n_max)
        if exclude:
            too_close = np.min(sq_dist(x, self.samples), axis=1) < self.min_d2
            if distinguishable and self.post is not None:
                too_close |= self.accuracy(x) < self.min_accuracy
            a = np.where(too_close, np.inf, a)
        return a


def pso_minimize(f, dim: int, rng: np.random.Generator, swarm: int = 40, iters: int = 120,
                 seeds: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Minimise f (vectorised: rows in, values out) over [0, 1]^dim. Returns
    the best finite point seen."""
    x = rng.random((swarm, dim))
    if seeds is not None and len(seeds):
        x[: len(seeds)] = np.clip(seeds, 0.0, 1.0)[:swarm]
    v = 0.1 * (rng.random((swarm, dim)) - 0.5)
    fx = f(x)
    p_best, p_val = x.copy(), fx.copy()
    g = int(np.argmin(p_val))
    for _ in range(iters):
        r1, r2 = rng.random((swarm, dim)), rng.random((swarm, dim))
        v = PSO_INERTIA * v + PSO_COGNITIVE * r1 * (p_best - x) + PSO_SOCIAL * r2 * (p_best[g] - x)
        x = np.clip(x + v, 0.0, 1.0)
        fx = f(x)
        better = fx < p_val
        p_best[better], p_val[better] = x[better], fx[better]
        g = int(np.argmin(p_val))
    return p_best[g].copy(), float(p_val[g])


class ExpectedImprovement:
    """The questions once the person's answers disagree with each other (the
    noisy-answer posterior disbelieves one): the expected improvement of a
    candidate x over the reference x*, E[max(0, f(x*) - f(x))] under the
    Laplace posterior of preference_model.py, whose noise level is learnt
    from the answers. With d = f(x) - f(x*) ~ N(m, s^2):

        EI(x) = s phi(m / s) - m Phi(-m / s)

    It is EUBO's choice of B for a fixed A (the expected utility of the best
    of the two, less that of A), and it asks what the model is unsure about
    and likely better, not the sets next to x* that GLISp's eq. 11 exploits:
    on those a noisy person's answers are near coin flips. Minimised as
    -EI; points closer than ``min_distance`` to a sample are excluded."""

    def __init__(self, post, samples, best, min_distance, min_accuracy=0.5):
        self.post, self.samples, self.ref = post, samples, samples[best]
        self.min_d2, self.min_accuracy = min_distance ** 2, min_accuracy

    @staticmethod
    def _improvement(m: np.ndarray, var: np.ndarray) -> np.ndarray:
        s = np.sqrt(np.maximum(var, 1e-18))
        z = m / s
        return s * np.exp(-0.5 * z * z) / np.sqrt(2.0 * np.pi) - m * ndtr(-z)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        m, var = self.post.difference(x, self.ref)
        excluded = np.min(sq_dist(x, self.samples), axis=1) < self.min_d2
        if self.min_accuracy > 0.5:  # opt-in: no candidate the person cannot tell from x*
            excluded |= answer_accuracy(m, var) < self.min_accuracy
        return np.where(excluded, np.inf, -self._improvement(m, var))
