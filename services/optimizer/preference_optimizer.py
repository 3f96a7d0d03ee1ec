"""Preference-based optimisation (GLISp, paper Section III) behind an
ask/tell API.

    opt = PreferenceOptimizer(bounds, max_evals=16, seed=0)
    x_best = opt.ask()            # the first point: the first x*
    while opt.remaining:
        x = opt.ask()             # a candidate to compare with opt.best
        opt.tell(pi)              # pi = pi(candidate, best), eq. 6

``max_evals`` counts points, so 16 evaluations are 15 comparisons (the
paper's H_max = 15). Everything is deterministic for a seed, and
``state_dict()`` / ``from_state()`` round-trip exactly (the random generator's
state included), so a session rebuilt from its log proposes the same points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from wander.optimizer.acquisition import Acquisition, pso_minimize
from wander.optimizer.design import maximin_lhs
from wander.optimizer.surrogate import RBFS, Preference, fit_surrogate, loo_success

STATE_VERSION = 1

# name: (default, the paper's value (Table I), meaning)
HYPERPARAMETERS: dict[str, tuple[object, str, str]] = {
    "gamma": (3.0, "3.0 (library default)", "RBF shape gamma of eq. 7, in the unit box"),
    "delta": (0.5, "0.5 (library default)", "exploration weight delta of eq. 11"),
    "rbf": ("gaussian", "Gaussian", "RBF phi: gaussian or inverse_quadratic"),
    "sigma": (1000.0, "1000", "separation sigma of eqs. 8-9"),
    "lam": (1e-6, "lambda (not stated; library 1e-6)", "regularisation lambda of eq. 9"),
    "n_initial": (6, "library: initial random samples", "points of the maximin Latin hypercube design (6 beat 4 on the p90 of wander bench pbo)"),
    "recalibrate_at": ((9, 12), "h = 9", "comparison counts h at which gamma is recalibrated by leave-one-out CV (a second at h = 12 helps the benchmark)"),
    "thetas": (tuple(np.round(np.logspace(-1, 1, 11), 6)), "library grid", "gamma multipliers tried by the CV"),
    "min_distance": (0.01, "-", "no proposal closer than this to a sample (unit box)"),
    "pso_swarm": (40, "PSO (Kennedy & Eberhart)", "particles in the swarm of eq. 12"),
    "pso_iters": (100, "-", "PSO iterations"),
}


class OptimizerError(Exception):
    """Misuse of the optimizer (a wrong answer, an out-of-order call, a corrupt state)."""


@dataclass
class Comparison:
    candidate: list[float]
    best: list[float]
    pi: int


@dataclass
class Result:
    best: np.ndarray
    history: list[Comparison] = field(default_factory=list)
    optimizer: "PreferenceOptimizer | None" = None


def _as_bounds(bounds) -> np.ndarray:
    b = np.asarray(bounds, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise OptimizerError("bounds must be a sequence of (low, high) pairs, one per variable")
    if not np.all(np.isfinite(b)) or not np.all(b[:, 0] < b[:, 1]):
        raise OptimizerError("every bound must be finite with low < high")
    return b


class PreferenceOptimizer:
    def __init__(self, bounds: Sequence[Sequence[float]], max_evals: int = 16, seed: int = 0, **hyperparameters):
        self.bounds = _as_bounds(bounds)
        if int(max_evals) != max_evals or max_evals < 2:
            raise OptimizerError("max_evals must be an integer >= 2 (one reference and one candidate)")
        unknown = set(hyperparameters) - set(HYPERPARAMETERS)
        if unknown:
            raise OptimizerError(f"unknown hyperparameters {sorted(unknown)}; known: {sorted(HYPERPARAMETERS)}")
        hp = {k: v[0] for k, v in HYPERPARAMETERS.items()}
        hp.update(hyperparameters)
        if hp["rbf"] not in RBFS:
            raise OptimizerError(f"rbf must be one of {sorted(RBFS)}")
        for k in ("gamma", "sigma", "lam", "min_distance"):
            if not (isinstance(hp[k], (int, float)) and hp[k] > 0):
                raise OptimizerError(f"{k} must be a positive number")
        if not (isinstance(hp["delta"], (int, float)) and hp["delta"] >= 0):
            raise OptimizerError("delta must be >= 0")
        hp["recalibrate_at"] = tuple(int(h) for h in hp["recalibrate_at"])
        hp["thetas"] = tuple(float(t) for t in hp["thetas"])
        self.hp = hp
        self.max_evals = int(max_evals)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        dim = len(self.bounds)
        self.design = maximin_lhs(min(int(hp["n_initial"]), self.max_evals), dim, self.rng)
        self.x: list[np.ndarray] = []  # samples, unit box
        self.prefs: list[Preference] = []
        self.best_index: int | None = None
        self.pending: int | None = None
        self.gamma = float(hp["gamma"])

    # ----- units -------------------------------------------------------------------
    def to_unit(self, x: np.ndarray) -> np.ndarray:
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        return (np.asarray(x, dtype=float) - lo) / (hi - lo)

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        return lo + np.asarray(u, dtype=float) * (hi - lo)

    # ----- the loop ----------------------------------------------------------------
    @property
    def n_evals(self) -> int:
        return len(self.x)

    @property
    def remaining(self) -> int:
        """Candidates still to be compared, the pending one included."""
        return self.max_evals - len(self.x) + (1 if self.pending is not None else 0)

    @property
    def best(self) -> np.ndarray:
        if self.best_index is None:
            raise OptimizerError("no point yet: call ask() first")
        return self.from_unit(self.x[self.best_index])

    @property
    def candidate(self) -> np.ndarray | None:
        return None if self.pending is None else self.from_unit(self.x[self.pending])

    def ask(self) -> np.ndarray:
        if self.pending is not None:
            return self.from_unit(self.x[self.pending])  # idempotent until told
        if not self.x:
            self.x.append(self.design[0])
            self.best_index = 0
            return self.from_unit(self.x[0])
        if len(self.x) >= self.max_evals:
            raise OptimizerError(f"the budget of {self.max_evals} evaluations is spent; read opt.best")
        u = self.design[len(self.x)] if len(self.x) < len(self.design) else self._propose()
        self.x.append(np.asarray(u, dtype=float))
        self.pending = len(self.x) - 1
        return self.from_unit(u)

    def tell(self, pi: int) -> None:
        if self.pending is None:
            raise OptimizerError("tell() without a candidate: call ask() for one first")
        if isinstance(pi, bool) or pi not in (-1, 0, 1) or int(pi) != pi:
            raise OptimizerError(f"the answer must be -1 (candidate preferred), 0 (comparable) or +1 (best preferred), not {pi!r}")
        pi = int(pi)
        self.prefs.append(Preference(self.pending, self.best_index, pi))
        if pi == -1:
            self.best_index = self.pending
        self.pending = None

    @property
    def history(self) -> list[Comparison]:
        out = []
        best = 0
        for p in self.prefs:
            out.append(Comparison(self.from_unit(self.x[p.i]).tolist(), self.from_unit(self.x[best]).tolist(), p.pi))
            if p.pi == -1:
                best = p.i
        return out

    # ----- GLISp --------------------------------------------------------------------
    def _samples(self) -> np.ndarray:
        return np.array(self.x)

    def _fit(self, gamma: float | None = None):
        from wander.optimizer.surrogate import rbf_matrix

        x = self._samples()
        g = self.gamma if gamma is None else gamma
        return fit_surrogate(rbf_matrix(x, x, g, self.hp["rbf"]), self.prefs, self.hp["sigma"], self.hp["lam"])

    def _recalibrate(self) -> None:
        """gamma = gamma_0 theta with theta maximising leave-one-out successes;
        ties keep the theta closest to the current gamma."""
        x = self._samples()
        scores = []
        for theta in self.hp["thetas"]:
            g = self.hp["gamma"] * theta
            ok, total = loo_success(x, self.prefs, self.best_index, g, self.hp["rbf"], self.hp["sigma"], self.hp["lam"])
            scores.append((ok, -abs(math.log(g / self.gamma)), g))
        if scores:
            self.gamma = max(scores)[2]

    def acquisition_function(self) -> Acquisition:
        fit = self._fit()
        return Acquisition(self._samples(), fit.beta, self.best_index, self.max_evals, self.gamma,
                           self.hp["rbf"], self.hp["delta"], self.hp["min_distance"])

    def _propose(self) -> np.ndarray:
        if len(self.prefs) in self.hp["recalibrate_at"]:
            self._recalibrate()
        acq = self.acquisition_function()
        dim = len(self.bounds)
        best = self.x[self.best_index]
        seeds = np.vstack([best + 0.05 * self.rng.standard_normal((4, dim))])
        u, val = pso_minimize(acq, dim, self.rng, swarm=int(self.hp["pso_swarm"]),
                              iters=int(self.hp["pso_iters"]), seeds=seeds)
        if not math.isfinite(val):  # everything the swarm saw was excluded
            pool = self.rng.random((4096, dim))
            vals = acq(pool)
            u = pool[int(np.argmin(vals))]
        return u

    # ----- for plots ---------------------------------------------------------------
    def surrogate(self, points: np.ndarray) -> np.ndarray:
        """f_hat at points (original units, one per row)."""
        acq = self.acquisition_function()
        return acq.surrogate(self.to_unit(np.atleast_2d(points)))

    def acquisition(self, points: np.ndarray) -> np.ndarray:
        """a_N at points (original units), without the exclusion zones."""
        acq = self.acquisition_function()
        return acq(self.to_unit(np.atleast_2d(points)), exclude=False)

    # ----- state -----------------------------------------------------------------
    def state_dict(self) -> dict:
        return {
            "version": STATE_VERSION,
            "bounds": self.bounds.tolist(),
            "max_evals": self.max_evals,
            "seed": self.seed,
            "hyperparameters": {k: list(v) if isinstance(v, tuple) else v for k, v in self.hp.items()},
            "design": self.design.tolist(),
            "x": [u.tolist() for u in self.x],
            "prefs": [[p.i, p.j, p.pi] for p in self.prefs],
            "best_index": self.best_index,
            "pending": self.pending,
            "gamma": self.gamma,
            "rng": self.rng.bit_generator.state,
        }

    @classmethod
    def from_state(cls, state: dict) -> "PreferenceOptimizer":
        try:
            if state["version"] != STATE_VERSION:
                raise OptimizerError(f"state version {state['version']} is not {STATE_VERSION}")
            opt = cls(state["bounds"], state["max_evals"], state["seed"], **state["hyperparameters"])
            opt.design = np.array(state["design"], dtype=float)
            opt.x = [np.array(u, dtype=float) for u in state["x"]]
            opt.prefs = [Preference(int(i), int(j), int(pi)) for i, j, pi in state["prefs"]]
            opt.best_index = state["best_index"]
            opt.pending = state["pending"]
            opt.gamma = float(state["gamma"])
            opt.rng.bit_generator.state = state["rng"]
        except OptimizerError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise OptimizerError(f"corrupt optimizer state: {exc!r}") from None
        n = len(opt.x)
        ok = (
            all(u.shape == (len(opt.bounds),) and np.all((u >= 0) & (u <= 1)) for u in opt.x)
            and (n == 0 or (opt.best_index is not None and 0 <= opt.best_index < n))
            and (opt.pending is None or 0 < opt.pending < n)
            and all(0 <= p.i < n and 0 <= p.j < n and p.pi in (-1, 0, 1) for p in opt.prefs)
            and n <= opt.max_evals
        )
        if not ok:
            raise OptimizerError("corrupt optimizer state: indices or samples out of range")
        return opt


def minimize_by_preference(
    compare: Callable[[np.ndarray, np.ndarray], int],
    bounds: Sequence[Sequence[float]],
    max_evals: int = 16,
    seed: int = 0,
    **hyperparameters,
) -> Result:
    """Run a whole optimisation; ``compare(a, b)`` returns pi(a, b)."""
    opt = PreferenceOptimizer(bounds, max_evals=max_evals, seed=seed, **hyperparameters)
    opt.ask()
    while opt.remaining:
        candidate = opt.ask()
        opt.tell(compare(candidate, opt.best))
    return Result(best=opt.best, history=opt.history, optimizer=opt)


def hyperparameter_table() -> str:
    """The README's hyperparameter table (a test keeps the two equal)."""
    rows = ["| hyperparameter | default | paper (Table I) | meaning |", "|---|---|---|---|"]
    for name, (default, paper, meaning) in HYPERPARAMETERS.items():
        shown = ", ".join(f"{v:g}" for v in default) if isinstance(default, tuple) else default
        rows.append(f"| `{name}` | {shown} | {paper} | {meaning} |")
    return "\n".join(rows)
