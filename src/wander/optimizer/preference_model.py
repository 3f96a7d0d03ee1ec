"""A preference model that expects wrong answers: a probit likelihood on the
difference of the eq. 7 surrogate, with the noise level estimated from the
answers.

The paper fits beta by the QP of eq. 9, whose slacks relax the constraints of
eq. 8 by a hinge: it carries no noise level, so one wrong answer moves the
surrogate as far as the evidence allows. Here the same RBF is the covariance
of a Gaussian prior on f (amplitude a^2), and each answer pi(x_i, x_j) of
eq. 6 is an observation of the felt difference f(x_i) - f(x_j) + e, with
e ~ N(0, 1) the person's answer noise (probit), answered -1 below -tau, 0
within tau and +1 above (tau = 0 when no answer was ever "comparable"):

    P(pi = -1) = Phi(-tau - d),  P(pi = 0) = Phi(tau - d) - Phi(-tau - d),
    P(pi = +1) = Phi(d - tau),   d = f(x_i) - f(x_j).

Graded answers (-2 / +2, "much better") make it ordinal: -2 below -kappa,
-1 between -kappa and -tau, +1 between tau and kappa, +2 above kappa, each
P = Phi(hi - d) - Phi(lo - d) over its interval (answer_bounds).

The unit of f is the noise, so the amplitude a says how far apart, in noise
units, the sets are: a small a is a noisy person. a, tau and kappa are
chosen by the Laplace approximation of the evidence p(answers | a, tau,
kappa, gamma) over a grid at every answer, i.e. the noise level is
estimated from the answers (gamma is the one eq. 9's cross-validation
recalibrates). The posterior mode f* is found by Newton's method on u,
f = L u (L L^T = a^2 K); its mean at any x is again eq. 7,
f_hat(x) = c(x)^T C^{-1} f*, and the Laplace posterior gives each
prediction a variance. The optimizer uses it for what a noisy answer must
not decide alone: the recommendation, whether an answer is believed, the
questions once one is not (the expected improvement), the re-tests, the
region of the optimum and the person's consistency; while every answer is
believed the questions come from the GLISp surrogate (eq. 9) and its
acquisition (eq. 11).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import product

import numpy as np
from scipy.linalg import cho_solve, cholesky, solve_triangular
from scipy.special import log_ndtr, ndtr

from wander.optimizer.surrogate import RBFS, Preference, rbf_matrix

JITTER = 1e-8  # relative to a^2, keeps C positive definite for close samples
NEWTON_TOL = 1e-9
NEWTON_ITERS = 60
_LOG_2PI_HALF = 0.5 * math.log(2.0 * math.pi)


def _log_pdf(z):
    return -0.5 * z * z - _LOG_2PI_HALF


def answer_bounds(pi: np.ndarray, tau: float, kappa: float) -> tuple[np.ndarray, np.ndarray]:
    """The interval of the felt difference that each answer says: -2 (B much
    better) below -kappa, -1 between -kappa and -tau, 0 within tau, +1
    between tau and kappa, +2 above kappa. kappa = inf for plain answers
    (no answer ever graded): then -1 and +1 are open-ended."""
    lo = np.select([pi <= -2, pi == -1, pi == 0, pi == 1], [-np.inf, -kappa, -tau, tau], default=kappa)
    hi = np.select([pi <= -2, pi == -1, pi == 0, pi == 1], [-kappa, -tau, tau, kappa], default=np.inf)
    return lo, hi


class AnswerLikelihood:
    """log P(pi | d) of a fixed list of answers, as a function of their
    felt differences d: the ordinal probit P = Phi(hi - d) - Phi(lo - d)
    over each answer's interval (answer_bounds). The intervals depend on the
    answers and widths only, so they are worked out once per fit, not at
    every Newton step (that was about a quarter of an ask's CPU time)."""

    def __init__(self, pi: np.ndarray, tau: float, kappa: float = math.inf):
        lo, hi = answer_bounds(pi, tau, kappa)
        # An open-ended interval: log Phi(s d - t), s = +1 above lo = t, s = -1 below hi = -t.
        self.s = np.where(np.isinf(hi), 1.0, -1.0)
        self.t = np.where(np.isinf(hi), lo, -hi)
        closed = np.isfinite(lo) & np.isfinite(hi)
        self.closed = closed if np.any(closed) else None
        self.lo, self.hi = lo[closed], hi[closed]

    def __call__(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """log P(pi | d) of each answer and its first and second derivatives in d."""
        s = self.s
        z = s * d - self.t
        lz = log_ndtr(z)
        r = np.exp(_log_pdf(z) - lz)  # phi(z) / Phi(z), stable in the tail
        ll, g, h = lz, s * r, -r * (z + r)
        closed = self.closed
        if closed is not None:
            dc = d[closed]
            b, a = self.hi - dc, self.lo - dc
            zt = np.maximum(ndtr(b) - ndtr(a), 1e-300)
            pb, pa = np.exp(_log_pdf(b)), np.exp(_log_pdf(a))
            g1 = -(pb - pa) / zt
            g2 = -(b * pb - a * pa) / zt - g1 * g1
            ll[closed], g[closed], h[closed] = np.log(zt), g1, g2
        return ll, g, h


@dataclass
class Posterior:
    """The Laplace posterior of f given the answers, for one (gamma, a, tau)."""

    x: np.ndarray  # samples (unit box)
    gamma: float
    rbf: str
    amplitude: float
    tau: float
    chol: np.ndarray  # L, L L^T = C = a^2 K + jitter
    u: np.ndarray  # the mode, f* = L u
    hess_chol: np.ndarray  # cholesky of I + L^T W L
    log_evidence: float
    kappa: float = math.inf  # the "much better" threshold (inf: no answer was graded)

    @property
    def f(self) -> np.ndarray:
        """The posterior mode at the samples (noise units)."""
        return self.chol @ self.u

    def mean(self, q: np.ndarray) -> np.ndarray:
        """The posterior mean of f at the rows of q (noise units)."""
        return self._v(q).T @ self.u

    def _v(self, q: np.ndarray) -> np.ndarray:
        c = self.amplitude ** 2 * rbf_matrix(self.x, q, self.gamma, self.rbf)
        return solve_triangular(self.chol, c, lower=True, check_finite=False)

    def _at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(v, w, mean, var) with v = L^-1 c(X, q), w = R^-1 v, R R^T = I + L^T W L."""
        v = self._v(q)
        w = solve_triangular(self.hess_chol, v, lower=True, check_finite=False)
        var = self.amplitude ** 2 - np.einsum("ij,ij->j", v, v) + np.einsum("ij,ij->j", w, w)
        return v, w, v.T @ self.u, var

    def difference(self, q: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance of f(q_k) - f(ref) for each row q_k of q."""
        key = tuple(ref)
        cached = getattr(self, "_ref", None)  # the reference is the same for a whole swarm
        if cached is None or cached[0] != key:  # (one tuple: a reader on another thread sees all or none)
            cached = self._ref = (key, self._at(ref[None, :]))
        rv, rw, rmean, rvar = cached[1]
        v, w, mean, var = self._at(q)
        cov = self.amplitude ** 2 * rbf_matrix(q, ref[None, :], self.gamma, self.rbf)[:, 0] - v.T @ rv[:, 0] + w.T @ rw[:, 0]
        return mean - rmean[0], np.maximum(var + rvar[0] - 2.0 * cov, 0.0)

    def joint(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and covariance of f at the rows of q, jointly."""
        v = self._v(q)
        w = solve_triangular(self.hess_chol, v, lower=True, check_finite=False)
        cov = self.amplitude ** 2 * rbf_matrix(q, q, self.gamma, self.rbf) - v.T @ v + w.T @ w
        return v.T @ self.u, cov

    def answer_probabilities(self, prefs: list[Preference]) -> np.ndarray:
        """How much the model believes each answer, by the posterior
        predictive: for a strict answer the probability of its direction
        (a graded one is not doubted for its grade); for "the same", its
        probability against the likelier strict answer, P(0) / (P(0) +
        max(P(-), P(+))). Below 0.5, the model disbelieves it."""
        if not prefs:
            return np.ones(0)
        mean, cov = self.joint(self.x)
        i, j = np.array([p.i for p in prefs]), np.array([p.j for p in prefs])
        pi = np.array([p.pi for p in prefs])
        d = mean[i] - mean[j]
        sd = np.sqrt(1.0 + np.maximum(cov[i, i] + cov[j, j] - 2.0 * cov[i, j], 0.0))
        below, above = ndtr((-self.tau - d) / sd), ndtr((d - self.tau) / sd)  # P(-), P(+) by direction
        tie = np.maximum(1.0 - below - above, 0.0)
        return np.where(pi < 0, below, np.where(pi > 0, above, tie / np.maximum(tie + np.maximum(below, above), 1e-300)))


def _difference_matrix(prefs: list[Preference], n: int) -> tuple[np.ndarray, np.ndarray]:
    dm = np.zeros((len(prefs), n))
    for h, p in enumerate(prefs):
        dm[h, p.i] += 1.0
        dm[h, p.j] -= 1.0
    return dm, np.array([p.pi for p in prefs], dtype=float)


def _factor(x: np.ndarray, prefs: list[Preference], gamma: float, rbf: str, amplitude: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(L, D L, pi): the prior's Cholesky factor L L^T = a^2 K + jitter, the
    answers' differences d = D L u and the answers; the same for every tie
    and grade width."""
    n = len(x)
    a2 = amplitude ** 2
    c = a2 * rbf_matrix(x, x, gamma, rbf) + JITTER * a2 * np.eye(n)
    chol = cholesky(c, lower=True, check_finite=False)
    dm, pi = _difference_matrix(prefs, n)
    return chol, dm @ chol, pi


def fit_posterior(x: np.ndarray, prefs: list[Preference], gamma: float, rbf: str, amplitude: float,
                  tau: float, kappa: float = math.inf, factor=None) -> Posterior:
    """The posterior mode by Newton's method with backtracking on
    psi(u) = -sum_h log P(pi_h | d_h) + |u|^2 / 2, and its Laplace evidence.
    ``factor``: ``_factor``'s result for these same (x, prefs, gamma, rbf,
    amplitude), which ``fit_grid`` shares between tie and grade widths."""
    n = len(x)
    chol, dl, pi = _factor(x, prefs, gamma, rbf, amplitude) if factor is None else factor  # d = dl u
    log_lik = AnswerLikelihood(pi, tau, kappa)

    def psi(u):
        return -float(np.sum(log_lik(dl @ u)[0])) + 0.5 * float(u @ u)

    u = np.zeros(n)
    val = psi(u)
    for _ in range(NEWTON_ITERS):
        _, g, h = log_lik(dl @ u)
        grad = u - dl.T @ g
        hess = np.eye(n) + dl.T @ (-h[:, None] * dl)
        step = cho_solve((cholesky(hess, lower=True, check_finite=False), True), grad, check_finite=False)
        t = 1.0
        while True:
            cand = u - t * step
            cval = psi(cand)
            if cval <= val - 1e-4 * t * float(grad @ step) or t < 1e-8:
                break
            t *= 0.5
        if cval > val:  # no descent left at machine precision
            break
        done = val - cval < NEWTON_TOL * (1.0 + abs(val))
        u, val = cand, cval
        if done:
            break
    _, _, h = log_lik(dl @ u)
    hess_chol = cholesky(np.eye(n) + dl.T @ (-h[:, None] * dl), lower=True, check_finite=False)
    log_ev = -val - float(np.sum(np.log(np.diag(hess_chol))))
    return Posterior(x, gamma, rbf, amplitude, tau, chol, u, hess_chol, log_ev, kappa)


def fit_grid(x: np.ndarray, prefs: list[Preference], gammas, rbf: str, amplitudes, taus,
             grades=(math.inf,)) -> list[Posterior]:
    """The posterior at every grid point (gamma, amplitude, tie width, and
    the width beyond it at which a difference is "much"), in grid order."""
    gammas, amplitudes = tuple(gammas), tuple(amplitudes)  # read twice below
    factors = {(g, a): _factor(x, prefs, g, rbf, a) for g, a in product(gammas, amplitudes)}
    return [fit_posterior(x, prefs, g, rbf, a, t, t + w, factors[(g, a)])
            for g, a, t, w in product(gammas, amplitudes, taus, grades)]


def most_evident(fits: list[Posterior]) -> Posterior:
    """The fit of highest Laplace evidence (the first on ties: the grids are
    ordered so that the first is the preferred default)."""
    best = fits[0]
    for post in fits[1:]:
        if post.log_evidence > best.log_evidence + 1e-12:
            best = post
    return best


def best_posterior(x: np.ndarray, prefs: list[Preference], gammas, rbf: str, amplitudes, taus,
                   grades=(math.inf,)) -> Posterior:
    return most_evident(fit_grid(x, prefs, gammas, rbf, amplitudes, taus, grades))


# The wrong share is judged on fixed random pairs of the unit box, as the
# benchmark calibrates its simulated people (bench/pbo.py, calibrate_noise).
CONSISTENCY_PAIRS = 256
CONSISTENCY_LEVEL = 0.9  # the interval's coverage


@dataclass(frozen=True)
class Consistency:
    """How often this person's answers disagree with what the model learnt:
    the share of comparisons of two random sets of the box that the person
    would answer wrong, for the noise level the answers show (eq. 6's pi
    read through the probit likelihood above), with its interval over the
    noise levels the answers allow."""

    wrong_share: float
    low: float
    high: float
    disbelieved: int  # answers so far the model disbelieves (Posterior.answer_probabilities below disbelief)
    answers: int

    def words(self) -> str:
        told = (f"{self.disbelieved} of your {self.answers} answers disagree with the model" if self.disbelieved
                else f"all {self.answers} answers agree with the model")
        return (f"consistency: you would answer about {100 * self.wrong_share:.0f} % of comparisons of two random "
                f"sets wrong ({100 * CONSISTENCY_LEVEL:.0f} % interval {100 * self.low:.0f}-{100 * self.high:.0f} %); "
                f"{told}")


def wrong_share(post: Posterior, pairs: np.ndarray) -> float:
    """The share of answers on the pairs (k, 2, dim) that a person whose f is
    drawn from this fit's prior (amplitude a, in units of the answer noise)
    gets wrong. For one pair d = f(a) - f(b) ~ N(0, s^2), s^2 = 2 a^2 (1 -
    k(a, b)), and the answer is the sign of d + e, e ~ N(0, 1): it is wrong
    with probability arccos(s / sqrt(1 + s^2)) / pi = atan(1 / s) / pi (the
    angle between d and d + e). The fit's posterior mean would say less: it
    is shrunk towards the prior's mean while the answers are few."""
    k = RBFS[post.rbf](post.gamma * np.linalg.norm(pairs[:, 0] - pairs[:, 1], axis=1))
    s = post.amplitude * np.sqrt(2.0 * np.maximum(1.0 - k, 1e-12))
    return float(np.mean(np.arctan(1.0 / s)) / math.pi)


def consistency(fits: list[Posterior], prefs: list[Preference], dim: int, disbelief: float = 0.5) -> Consistency:
    """The evidence-weighted wrong share over the fitted noise levels, and
    its interval (the weighted quantiles)."""
    pairs = np.random.default_rng(54321).random((CONSISTENCY_PAIRS, 2, dim))
    shares = np.array([wrong_share(p, pairs) for p in fits])
    ev = np.array([p.log_evidence for p in fits])
    w = np.exp(ev - ev.max())
    w /= w.sum()
    order = np.argsort(shares)
    cdf = np.cumsum(w[order])
    tail = (1.0 - CONSISTENCY_LEVEL) / 2
    low = float(shares[order][min(int(np.searchsorted(cdf, tail)), len(cdf) - 1)])
    high = float(shares[order][min(int(np.searchsorted(cdf, 1.0 - tail)), len(cdf) - 1)])
    best = most_evident(fits)
    disbelieved = int(np.sum(best.answer_probabilities(prefs) < disbelief))
    return Consistency(float(w @ shares), low, high, disbelieved, len(prefs))
