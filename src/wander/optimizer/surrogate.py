"""The GLISp surrogate: radial basis functions fitted to preferences.

    f_hat(x) = sum_k beta_k phi(gamma r(x, x_k))                     (eq. 7)

with r the Euclidean distance in the unit box, as the GLISp library computes
it (the paper's text calls d the squared distance; phi(gamma d) with the
Gaussian phi(e) = exp(-e^2) is then the library's exp(-gamma^2 |x - x_k|^2)).
beta solves the convex QP of eq. 9:

    min  sum_h eps_h + lambda/2 |beta|^2
    s.t. f_hat(x_i) - f_hat(x_j) <= -sigma + eps_h     pi(x_i, x_j) = -1
         f_hat(x_i) - f_hat(x_j) >=  sigma - eps_h     pi(x_i, x_j) = +1
         |f_hat(x_i) - f_hat(x_j)| <= sigma + eps_h    pi(x_i, x_j) =  0  (eq. 8)
         eps_h >= 0

Conditioning. The surrogate's scale is arbitrary: (beta, eps) solves the
problem for (sigma, lambda) iff (beta, eps) / sigma solves it for
(1, lambda sigma). We therefore solve the normalised problem (sigma = 1) and
scale back. With the paper's lambda = 1e-6 the QP is still nearly an LP, which
ADMM (OSQP) solves slowly and sometimes inaccurately; so OSQP runs at tight
tolerances with polishing, every constraint is checked on the returned beta,
and if any is violated beyond tolerance the same problem is solved as a
linear program (L1 regularisation) by HiGHS, which is exact at vertices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.optimize import linprog

RBFS = {
    "gaussian": lambda e: np.exp(-(e * e)),
    "inverse_quadratic": lambda e: 1.0 / (1.0 + e * e),
}

# A constraint may be violated by this much (in units of sigma) before the
# OSQP answer is refused and HiGHS is asked instead.
CHECK_TOL = 1e-6


@dataclass(frozen=True)
class Preference:
    """pi(x_i, x_j) for sample indices i, j (eq. 6)."""

    i: int
    j: int
    pi: int


def rbf_matrix(xa: np.ndarray, xb: np.ndarray, gamma: float, rbf: str) -> np.ndarray:
    """phi(gamma r(a, b)) for every row a of xa and b of xb."""
    diff = xa[:, None, :] - xb[None, :, :]
    r = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    return RBFS[rbf](gamma * r)


def _constraints(phi: np.ndarray, prefs: list[Preference]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows a, bounds l <= a beta + s eps <= u of the normalised problem
    (sigma = 1), one or two per preference; returns (A, l, u) in beta, eps."""
    n, h = phi.shape[1], len(prefs)
    rows, lo, hi = [], [], []
    for k, p in enumerate(prefs):
        diff = phi[p.i] - phi[p.j]
        slack = np.zeros(h)
        if p.pi == -1:  # diff - eps <= -1
            slack[k] = -1.0
            rows.append(np.concatenate([diff, slack])); lo.append(-np.inf); hi.append(-1.0)
        elif p.pi == 1:  # diff + eps >= 1
            slack[k] = 1.0
            rows.append(np.concatenate([diff, slack])); lo.append(1.0); hi.append(np.inf)
        else:  # diff - eps <= 1 and diff + eps >= -1
            s1 = slack.copy(); s1[k] = -1.0
            s2 = slack.copy(); s2[k] = 1.0
            rows.append(np.concatenate([diff, s1])); lo.append(-np.inf); hi.append(1.0)
            rows.append(np.concatenate([diff, s2])); lo.append(-1.0); hi.append(np.inf)
    return np.array(rows).reshape(-1, n + h), np.array(lo), np.array(hi)


def _violation(a: np.ndarray, lo: np.ndarray, hi: np.ndarray, z: np.ndarray, h: int) -> float:
    v = a @ z
    worst = max(float(np.max(lo - v, initial=0.0)), float(np.max(v - hi, initial=0.0)))
    return max(worst, float(np.max(-z[len(z) - h:], initial=0.0)))


def _solve_osqp(phi, prefs, lam_n, a, lo, hi, tol: float = 1e-9) -> np.ndarray | None:
    n, h = phi.shape[1], len(prefs)
    # Small dense blocks: building them dense and converting once is far
    # cheaper than scipy's sparse stacking (this runs hundreds of times in
    # a cross-validation).
    p = sp.csc_matrix(np.diag(np.concatenate([np.full(n, lam_n), np.zeros(h)])))
    q = np.concatenate([np.zeros(n), np.ones(h)])
    a_all = sp.csc_matrix(np.vstack([a, np.hstack([np.zeros((h, n)), np.eye(h)])]))
    l_all = np.concatenate([lo, np.zeros(h)])
    u_all = np.concatenate([hi, np.full(h, np.inf)])
    solver = osqp.OSQP(algebra="builtin")  # naming the backend skips its discovery on every call
    solver.setup(p, q, a_all, l_all, u_all, verbose=False, eps_abs=tol, eps_rel=tol,
                 max_iter=20_000 if tol < 1e-6 else 4_000, polishing=tol < 1e-6, adaptive_rho=True)
    res = solver.solve(raise_error=False)  # a failed solve is our cue for HiGHS
    if res.x is None or res.info.status not in ("solved", "solved inaccurate"):
        return None
    return np.asarray(res.x, dtype=float)


def _solve_highs(phi, prefs, lam_n, a, lo, hi) -> np.ndarray:
    """The same problem with |beta|_1 for the regulariser: beta = bp - bm."""
    n, h = phi.shape[1], len(prefs)
    a_lp = np.hstack([a[:, :n], -a[:, :n], a[:, n:]])
    rows_ub, rhs_ub = [], []
    for row, low, high in zip(a_lp, lo, hi):
        if np.isfinite(high):
            rows_ub.append(row); rhs_ub.append(high)
        if np.isfinite(low):
            rows_ub.append(-row); rhs_ub.append(-low)
    c = np.concatenate([np.full(2 * n, max(lam_n, 1e-9)), np.ones(h)])
    res = linprog(c, A_ub=np.array(rows_ub), b_ub=np.array(rhs_ub), bounds=(0, None), method="highs")
    if res.x is None:
        raise RuntimeError(f"the preference LP failed: {res.message}")
    x = res.x
    return np.concatenate([x[:n] - x[n:2 * n], x[2 * n:]])


@dataclass
class Fit:
    beta: np.ndarray
    slacks: np.ndarray
    solver: str  # "osqp" or "highs"


def fit_surrogate(phi: np.ndarray, prefs: list[Preference], sigma: float, lam: float, rough: bool = False) -> Fit:
    """beta of eq. 9 for the RBF matrix phi (samples x samples). ``rough``
    (for cross-validation, which only counts orderings) solves to 1e-6
    without polishing and takes OSQP's answer unless it failed outright."""
    n = phi.shape[1]
    if not prefs:
        return Fit(np.zeros(n), np.zeros(0), "none")
    lam_n = lam * sigma  # the normalised problem's regularisation (sigma = 1)
    a, lo, hi = _constraints(phi, prefs)
    z = _solve_osqp(phi, prefs, lam_n, a, lo, hi, tol=1e-6 if rough else 1e-9)
    solver = "osqp"
    if z is None or (not rough and _violation(a, lo, hi, z, len(prefs)) > CHECK_TOL):
        z = _solve_highs(phi, prefs, lam_n, a, lo, hi)
        solver = "highs"
    return Fit(sigma * z[:n], sigma * np.maximum(z[n:], 0.0), solver)


def satisfied(values: np.ndarray, prefs: list[Preference], sigma: float, slacks: np.ndarray | None = None) -> list[bool]:
    """Whether the surrogate values at the samples respect each preference
    (with its slack, if given)."""
    out = []
    for k, p in enumerate(prefs):
        e = 0.0 if slacks is None else float(slacks[k])
        d = values[p.i] - values[p.j]
        tol = CHECK_TOL * sigma * 10
        if p.pi == -1:
            out.append(d <= -sigma + e + tol)
        elif p.pi == 1:
            out.append(d >= sigma - e - tol)
        else:
            out.append(abs(d) <= sigma + e + tol)
    return out


def loo_success(x: np.ndarray, prefs: list[Preference], best: int, gamma: float, rbf: str,
                sigma: float, lam: float) -> tuple[int, int]:
    """Leave-one-out cross-validation of gamma on the preferences: drop each
    sample but the best, refit, and count the dropped sample's preferences
    the refit surrogate predicts. Returns (successes, comparisons)."""
    n = len(x)
    phi_all = rbf_matrix(x, x, gamma, rbf)
    ok = total = 0
    for drop in range(n):
        if drop == best:
            continue
        keep = [k for k in range(n) if k != drop]
        index = {k: m for m, k in enumerate(keep)}
        kept = [Preference(index[p.i], index[p.j], p.pi) for p in prefs if drop not in (p.i, p.j)]
        tested = [p for p in prefs if drop in (p.i, p.j)]
        if not tested:
            continue
        fit = fit_surrogate(phi_all[np.ix_(keep, keep)], kept, sigma, lam, rough=True)
        values = phi_all[:, keep] @ fit.beta
        ok += sum(satisfied(values, tested, sigma))
        total += len(tested)
    return ok, total
