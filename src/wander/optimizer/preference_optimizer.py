"""Preference-based optimisation (GLISp, paper Section III) that expects
wrong answers, behind an ask/tell API.

    opt = PreferenceOptimizer(bounds, max_evals=H_MAX + 1, seed=0)
    opt.best                      # the reference point x0 (set "A")
    while opt.remaining:          # H_MAX comparisons for H_MAX + 1 evaluations
        x = opt.ask()             # set "B", to compare with opt.best (same until told)
        opt.tell(pi)              # pi = pi(candidate, best), eq. 6

``max_evals`` counts evaluations, so H_MAX + 1 are the paper's H_max
comparisons (``wander.params.H_MAX``). ``best`` is, of the sets the person preferred in some
comparison, the one of lowest posterior mean under the noisy-answer model
(preference_model.py, whose noise level is learnt from the answers), so a
wrong answer that the other answers contradict does not promote a set. With
consistent answers that is usually GLISp's x*, the set the last answer
preferred.
When it contradicts the last answer, ``doubt`` says so (which answer, what
favours the model's choice, how likely the model thinks it wrong) and the
next comparison asks the same two sets again while re-tests are left (3 of
the 15); past them the model's choice stands and ``doubt`` says so. While
the model believes every answer (predicts each with probability at least
``disbelief``), the questions come from GLISp's acquisition (eq. 11); once
it disbelieves one, from the expected improvement over ``best`` under the
same posterior (acquisition.ExpectedImprovement), which asks sets a person
can tell apart from A instead of its neighbours. ``consistency`` estimates
how often the person's answers are wrong, with its interval, and
``settled`` says when more comparisons are unlikely to change ``best``.
Opt-in (``retest_share``), a comparison may then re-test x* against the set
that beat it (``retest`` is true and the candidate is a set already
tested). Everything is deterministic for a seed, and ``state_dict()`` /
``from_state()`` round-trip exactly (the random generator's state included),
so a session rebuilt from its log proposes the same points.
"""

from __future__ import annotations

import math
import numbers
import threading
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.linalg import cholesky, eigh
from scipy.special import ndtr

from wander.optimizer.acquisition import Acquisition, ExpectedImprovement, pso_minimize
from wander.optimizer.design import maximin_lhs
from wander.optimizer.preference_model import Consistency, Posterior, consistency, fit_grid, most_evident
from wander.optimizer.surrogate import RBFS, Fit, Preference, fit_surrogate, loo_success, rbf_matrix
from wander.params import H_MAX

STATE_VERSION = 2

# name: (default, the paper's value (Table I), meaning)
HYPERPARAMETERS: dict[str, tuple[object, str, str]] = {
    "gamma": (3.0, "3.0 (library default)", "RBF shape gamma of eq. 7, in the unit box"),
    "delta": (0.5, "0.5 (library default)", "exploration weight delta of eq. 11"),
    "rbf": ("gaussian", "Gaussian", "RBF phi of eq. 7 (and the noisy-answer model's prior covariance): gaussian or inverse_quadratic"),
    "sigma": (1000.0, "1000", "separation sigma of eqs. 8-9"),
    "lam": (1e-6, "lambda (not stated; library 1e-6)", "regularisation lambda of eq. 9"),
    "n_initial": (6, "library: initial random samples", "points of the maximin Latin hypercube design (6 beat 4 on the p90 of wander bench pbo); None: 3/8 of max_evals, at least dim + 2 (12 of 31 did worse there)"),
    "recalibrate_at": ((9, 12), "h = 9", "comparison counts h at which gamma is recalibrated by leave-one-out CV (a second at h = 12 helps the benchmark); None: at 3/5 and 4/5 of the comparisons (9 and 12 of 15, 18 and 24 of 30, which did worse there)"),
    "thetas": (tuple(np.round(np.logspace(-1, 1, 11), 6)), "library grid", "gamma multipliers tried by the CV"),
    "amplitudes": ((0.5, 1.0, 2.0, 4.0, 8.0, 16.0), "- (eq. 9 has none)", "prior amplitudes of f in units of the answer noise; the evidence picks one at every answer"),
    "taus": ((0.25, 0.5, 1.0), "- (eq. 8: sigma)", "tie widths tried once an answer was 0 (comparable), in noise units"),
    "grades": ((0.5, 1.0, 2.0), "- (eq. 6 has three answers)", "widths beyond the tie width at which a difference is \"much\" better, tried once an answer was graded (-2 or +2), in noise units"),
    "disbelief": (0.5, "-", "an answer the model predicts with less than this probability is disbelieved: then the questions come from the expected improvement under the noisy-answer model instead of eq. 11 (0.5 against 0.35 on wander bench pbo, wrong20, 40 seeds: p90 0.62 and 0.63 at 16, 0.49 and 0.55 at 31; exact answers lose a little either way)"),
    "min_accuracy": (0.5, "-", "no candidate whose answer the model predicts right with less than this probability, once an answer is disbelieved (0.5: off; 0.6 raised the median gap of wander bench pbo)"),
    "retest_share": (0.0, "-", "at most this share of the comparisons re-test x* against a set that beat it, when that answer is disbelieved (0: off; 0.15 raised the p90 of wander bench pbo)"),
    "min_distance": (0.01, "-", "no proposal closer than this to a sample (unit box)"),
    "pso_swarm": (40, "PSO (Kennedy & Eberhart)", "particles in the swarm of eq. 12"),
    "pso_iters": (100, "-", "PSO iterations"),
}

# Upper (and lower) bounds on what a request may set. A session's ask runs
# while the optimizer holds its lock and is replayed on every restart, so its
# work is bounded too: pso_swarm = 200000 once made one ask take 66 s.
LIMITS: dict[str, tuple[float, float]] = {
    "gamma": (1e-3, 1e3), "delta": (0.0, 100.0), "sigma": (1e-6, 1e9), "lam": (1e-12, 1.0),
    "n_initial": (1, 100), "recalibrate_at": (1, 100), "thetas": (1e-3, 1e3), "amplitudes": (1e-3, 1e3),
    "taus": (1e-3, 1e3), "grades": (1e-3, 1e3), "min_distance": (1e-6, 0.5), "pso_swarm": (2, 400), "pso_iters": (1, 1000),
}
MAX_SEQUENCE = 32  # entries of a list-valued hyperparameter (each one a fit per answer)
MAX_PSO_EVALUATIONS = 40_000  # pso_swarm x pso_iters per ask: 10 times the default 40 x 100
MAX_FITS = 256  # amplitudes x taus x grades: noisy-answer fits per answer (the default at most 6 x 3 x 3)

# At most this share of the comparisons re-test an answer the recommendation
# contradicts (3 of the paper's 15); past it the person's answers stand as given.
DOUBT_RETEST_SHARE = 0.2
RETEST_DOUBT = 0.2  # re-test only while P(runner-up better than the recommendation) is at least this
REGION_LEVEL = 0.8  # the optimum region holds this much of the posterior's argmin mass
REGION_DRAWS = 256
# "Settled": no set has more than SETTLED_CHANCE of being better than A by NOTICEABLE (in units of the
# answer noise: Phi(0.5) = 69 % right answers on such a pair); judged on the tested sets and SETTLED_POOL
# fixed random points of the box.
NOTICEABLE = 0.5
SETTLED_CHANCE = 0.1
SETTLED_POOL = 256


class OptimizerError(Exception):
    """Misuse of the optimizer (a wrong answer, an out-of-order call, a corrupt state)."""


@dataclass
class Comparison:
    candidate: list[float]
    best: list[float]
    pi: int
    retest: bool = False


@dataclass
class Doubt:
    """Why ``best`` is not the set the last answer preferred (paper eq. 6's
    pi taken as possibly wrong), in numbers; ``words`` says it."""

    answer: int  # the doubted answer, 1-based: the last one
    preferred: list[float]  # the set that answer preferred (or kept, on "same")
    best: list[float]  # the model's recommendation instead
    supporting: list[int]  # answers (1-based) in which ``best`` was preferred
    chance: float  # the model's probability that ``preferred`` is in fact better
    retest: bool  # the next comparison asks the two again

    def words(self, fmt: Callable[[list[float]], str]) -> str:
        why = (f"answer{'s' if len(self.supporting) > 1 else ''} {_numbers(self.supporting)} preferred "
               f"{fmt(self.best)}" if self.supporting else f"the answers together favour {fmt(self.best)}")
        then = ("next: the same two again, one more answer on the two" if self.retest
                else f"no more re-tests of these two: A stays {fmt(self.best)}, the model's choice")
        return (f"doubts answer {self.answer}, which preferred {fmt(self.preferred)}: {why}, and the model puts the "
                f"chance that {fmt(self.preferred)} is better at {100 * self.chance:.0f} %; {then}")


def _preferred(p: Preference) -> int:
    """The set an answer preferred: the candidate on -1, the reference on +1 and 0 (kept)."""
    return p.i if p.pi < 0 else p.j


def _numbers(ns: list[int]) -> str:
    return ", ".join(map(str, ns[:-1])) + (" and " if len(ns) > 1 else "") + str(ns[-1])


@dataclass
class Result:
    best: np.ndarray
    history: list[Comparison] = field(default_factory=list)
    optimizer: "PreferenceOptimizer | None" = None


def _as_bounds(bounds) -> np.ndarray:
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise OptimizerError("bounds must be a sequence of (low, high) pairs, one per variable") from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise OptimizerError("bounds must be a sequence of (low, high) pairs, one per variable")
    if not np.all(np.isfinite(b)) or not np.all(b[:, 0] < b[:, 1]):
        raise OptimizerError("every bound must be finite with low < high")
    return b


# ----- validation: one rule per kind of value ---------------------------------------------------
def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) and math.isfinite(v)


def _positive(name, v):
    if not (_is_real(v) and v > 0):
        raise OptimizerError(f"{name} must be a finite number > 0, not {v!r}")
    return float(v)


def _count(name, v, lowest=1):
    if not (_is_int(v) and v >= lowest):
        raise OptimizerError(f"{name} must be an integer >= {lowest}, not {v!r}")
    return int(v)


def _positives(name, v):
    if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or not v:
        raise OptimizerError(f"{name} must be a non-empty sequence of numbers > 0, not {v!r}")
    return tuple(_positive(name, t) for t in v)


def _fraction(name, v, lo, hi):
    if not (_is_real(v) and lo <= v <= hi):
        raise OptimizerError(f"{name} must be a number in [{lo}, {hi}], not {v!r}")
    return float(v)


def _choice(name, v, options):
    if v not in options:
        raise OptimizerError(f"{name} must be one of {sorted(options)}, not {v!r}")
    return v


def _validate(hp: dict, max_evals: int, dim: int) -> dict:
    out = dict(hp)
    out["gamma"] = _positive("gamma", hp["gamma"])
    out["min_distance"] = _positive("min_distance", hp["min_distance"])
    if not (_is_real(hp["delta"]) and hp["delta"] >= 0):
        raise OptimizerError(f"delta must be a finite number >= 0, not {hp['delta']!r}")
    out["delta"] = float(hp["delta"])
    out["sigma"] = _positive("sigma", hp["sigma"])
    out["lam"] = _positive("lam", hp["lam"])
    out["rbf"] = _choice("rbf", hp["rbf"], RBFS)
    if hp["n_initial"] is not None:  # (more than max_evals: the whole budget is the design)
        out["n_initial"] = _count("n_initial", hp["n_initial"])
    if hp["recalibrate_at"] is not None:
        if isinstance(hp["recalibrate_at"], (str, bytes)) or not isinstance(hp["recalibrate_at"], Sequence):
            raise OptimizerError(f"recalibrate_at must be None or a sequence of comparison counts, not {hp['recalibrate_at']!r}")
        out["recalibrate_at"] = tuple(_count("recalibrate_at", h) for h in hp["recalibrate_at"])
    out["thetas"] = _positives("thetas", hp["thetas"])
    out["amplitudes"] = _positives("amplitudes", hp["amplitudes"])
    out["taus"] = _positives("taus", hp["taus"])
    out["grades"] = _positives("grades", hp["grades"])
    fits = len(out["amplitudes"]) * len(out["taus"]) * len(out["grades"])
    if fits > MAX_FITS:  # each a Newton fit at every answer, under the lock, replayed on every restart
        raise OptimizerError(f"amplitudes x taus x grades = {fits} noisy-answer fits per answer: at most {MAX_FITS}")
    out["min_accuracy"] = _fraction("min_accuracy", hp["min_accuracy"], 0.5, 0.99)
    out["disbelief"] = _fraction("disbelief", hp["disbelief"], 0.0, 0.5)
    out["retest_share"] = _fraction("retest_share", hp["retest_share"], 0.0, 1.0)
    out["pso_swarm"] = _count("pso_swarm", hp["pso_swarm"])
    out["pso_iters"] = _count("pso_iters", hp["pso_iters"])
    for name, (lo, hi) in LIMITS.items():
        v = out[name]
        values = v if isinstance(v, tuple) else () if v is None else (v,)
        if len(values) > MAX_SEQUENCE:
            raise OptimizerError(f"{name}: at most {MAX_SEQUENCE} values, not {len(values)}")
        if any(not lo <= x <= hi for x in values):
            raise OptimizerError(f"{name} must lie in [{lo:g}, {hi:g}], not {v!r}")
    if out["pso_swarm"] * out["pso_iters"] > MAX_PSO_EVALUATIONS:
        raise OptimizerError(f"pso_swarm x pso_iters = {out['pso_swarm'] * out['pso_iters']} evaluations per "
                             f"proposal: at most {MAX_PSO_EVALUATIONS}")
    return out


ANSWERS = (-2, -1, 0, 1, 2)  # graded: -2 the candidate much better ... +2 the best much better


def _answer(pi) -> int:
    if not _is_int(pi) or int(pi) not in ANSWERS:
        raise OptimizerError("the answer must be the integer -1 (candidate preferred), 0 (comparable) "
                             f"or +1 (best preferred), or graded -2 / +2 (much better), not {pi!r}")
    return int(pi)


def _plain(prefs: list[Preference]) -> list[Preference]:
    """The answers as eq. 6 has them (-1, 0, +1): GLISp's surrogate (eq. 8-9) knows no grades."""
    return [Preference(p.i, p.j, int(np.sign(p.pi))) for p in prefs]


class PreferenceOptimizer:
    def __init__(self, bounds: Sequence[Sequence[float]], max_evals: int = H_MAX + 1, seed: int = 0,
                 **hyperparameters):
        self.bounds = _as_bounds(bounds)
        if not _is_int(max_evals) or max_evals < 2:
            raise OptimizerError("max_evals must be an integer >= 2 (one reference and one candidate)")
        if not _is_int(seed) or seed < 0:
            raise OptimizerError(f"seed must be an integer >= 0, not {seed!r}")
        unknown = set(hyperparameters) - set(HYPERPARAMETERS)
        if unknown:
            raise OptimizerError(f"unknown hyperparameters {sorted(unknown)}; known: {sorted(HYPERPARAMETERS)}")
        hp = {k: v[0] for k, v in HYPERPARAMETERS.items()}
        hp.update(hyperparameters)
        self.max_evals = int(max_evals)
        dim = len(self.bounds)
        self.hp = _validate(hp, self.max_evals, dim)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.design = maximin_lhs(self.n_initial, dim, self.rng)
        self.x: list[np.ndarray] = []  # samples, unit box; x[0] is design[0]
        self.prefs: list[Preference] = []
        self.best_index = 0
        self.pending: int | None = None
        self.gamma = self.hp["gamma"]
        self.calibrated: int | None = None  # the comparison count of the last recalibration
        # derived from (x, prefs, gamma), never stored: eq. 9's fit and the noisy-answer posterior
        self._fit: Fit | None = None
        self._post: Posterior | None = None
        self._fits: list[Posterior] = []  # the posterior at every noise level and tie width tried
        self._fitted_at: int | None = None  # the comparison count they were fitted at
        self._trust = True
        self._region: tuple[int, list] | None = None
        self._consistency: tuple[int, Consistency] | None = None
        self._settled: tuple[int, float | None] | None = None
        # A service reads the state (a status query) on one thread while an answer is told on another:
        # one refit at a time, and none seen half done.
        self._fitting = threading.RLock()

    # ----- schedules (scaled with the budget when set to None) ---------------------------------
    @property
    def n_initial(self) -> int:
        n = self.hp["n_initial"]
        if n is None:
            n = max(len(self.bounds) + 2, round(3 * self.max_evals / 8))
        return min(n, self.max_evals)

    @property
    def recalibrate_at(self) -> tuple[int, ...]:
        """Comparison counts h at which gamma is re-chosen (eq. 9's CV); with
        None, at 3/5 and 4/5 of the comparisons (9 and 12 of the paper's 15)."""
        if self.hp["recalibrate_at"] is not None:
            return self.hp["recalibrate_at"]
        total = self.max_evals - 1
        return tuple(sorted({max(1, round(3 * total / 5)), max(1, round(4 * total / 5))}))

    @property
    def max_retests(self) -> int:
        return int(self.hp["retest_share"] * (self.max_evals - 1))

    @property
    def retest_budget(self) -> int:
        """Re-tests in all: the opt-in ones and those of a doubted answer."""
        return max(self.max_retests, math.ceil(DOUBT_RETEST_SHARE * (self.max_evals - 1)))

    # ----- units -------------------------------------------------------------------------------
    def to_unit(self, x: np.ndarray) -> np.ndarray:
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        return (np.asarray(x, dtype=float) - lo) / (hi - lo)

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        return lo + np.asarray(u, dtype=float) * (hi - lo)

    # ----- the loop ----------------------------------------------------------------------------
    @property
    def n_evals(self) -> int:
        """Evaluations so far: the reference, every answered candidate and the pending one."""
        return 1 + len(self.prefs) + (self.pending is not None)

    @property
    def remaining(self) -> int:
        """Comparisons still to be answered, the pending one included."""
        return self.max_evals - 1 - len(self.prefs)

    def _start(self) -> None:
        if not self.x:
            self.x.append(np.asarray(self.design[0], dtype=float))

    @property
    def best(self) -> np.ndarray:
        """The recommendation: set "A" of the next comparison, and the result."""
        self._start()
        self._update()
        return self.from_unit(self.x[self.best_index])

    @property
    def candidate(self) -> np.ndarray | None:
        return None if self.pending is None else self.from_unit(self.x[self.pending])

    @property
    def retest(self) -> bool:
        """Whether the pending comparison re-tests a set already tested."""
        return self.pending is not None and self._seen_before(self.pending, len(self.prefs))

    def _seen_before(self, i: int, h: int) -> bool:
        return i == 0 or any(i in (p.i, p.j) for p in self.prefs[:h])

    def ask(self) -> np.ndarray:
        """The candidate to compare with ``best``; the same until told."""
        if self.pending is not None:
            return self.from_unit(self.x[self.pending])
        if self.remaining <= 0:
            raise OptimizerError(f"the budget of {self.max_evals} evaluations is spent; read opt.best")
        self._start()
        self._update()
        doubted = self._doubt_retest()
        if doubted is not None:  # the person decides again between the model's choice and their answer
            self.pending = doubted
        elif len(self.x) < len(self.design):
            self.pending = self._add(self.design[len(self.x)])
        else:
            runner_up = self._retest_candidate()
            self.pending = runner_up if runner_up is not None else self._add(self._propose())
        return self.from_unit(self.x[self.pending])

    def tell(self, pi) -> None:
        if self.pending is None:
            raise OptimizerError("tell() without a candidate: call ask() for one first")
        pi = _answer(pi)
        self.prefs.append(Preference(self.pending, self.best_index, pi))
        self.pending = None

    def _add(self, u) -> int:
        self.x.append(np.asarray(u, dtype=float))
        return len(self.x) - 1

    @property
    def history(self) -> list[Comparison]:
        return [Comparison(self.from_unit(self.x[p.i]).tolist(), self.from_unit(self.x[p.j]).tolist(), p.pi,
                           self._seen_before(p.i, h)) for h, p in enumerate(self.prefs)]

    # ----- the model -------------------------------------------------------------------------
    def _samples(self) -> np.ndarray:
        return np.array(self.x)

    def _model_samples(self) -> np.ndarray:
        """The samples that have answers: all but a pending new one."""
        return np.array(self.x[: 1 + max((max(p.i, p.j) for p in self.prefs), default=0)])

    def _update(self) -> None:
        """Refit after new answers: gamma at the recalibration points (eq. 9's
        leave-one-out CV), the GLISp surrogate (eq. 9) for the acquisition,
        and the noisy-answer posterior (noise level, tie width and grade
        width by the evidence at every answer), whose lowest posterior mean
        over the preferred sets (and the last one) is the recommendation."""
        with self._fitting:
            self._refit()

    def _refit(self) -> None:
        h = len(self.prefs)
        if self._fitted_at == h:
            return
        hp, x = self.hp, self._model_samples()
        if not self.prefs:
            self._fit, self._post, self._trust = fit_surrogate(np.zeros((1, 1)), [], hp["sigma"], hp["lam"]), None, True
            self._fits = []
            self._fitted_at = h
            return
        if h in self.recalibrate_at and self.calibrated != h:
            self._recalibrate()
            self.calibrated = h
        self._fit = fit_surrogate(rbf_matrix(x, x, self.gamma, hp["rbf"]), _plain(self.prefs), hp["sigma"], hp["lam"])
        taus = hp["taus"] if any(p.pi == 0 for p in self.prefs) else (0.0,)
        grades = hp["grades"] if any(abs(p.pi) == 2 for p in self.prefs) else (math.inf,)
        self._fits = fit_grid(x, self.prefs, (self.gamma,), hp["rbf"], hp["amplitudes"], taus, grades)
        self._post = most_evident(self._fits)
        self._trust = bool(np.all(self._post.answer_probabilities(self.prefs) >= hp["disbelief"]))
        last = self.last_preferred_index
        # Of the sets the person preferred somewhere, the lowest posterior mean: x* does not follow a
        # wrong answer that the others contradict (taking answers as exact, as GLISp does, it is the
        # set the last answer preferred: a random walk under wrong answers; on wander bench pbo,
        # wrong20, 79 of 200 runs ended worse after 30 answers than after 15, 39 with this rule).
        # When it contradicts the last answer, ``doubt`` says why and the two are asked again while
        # re-tests are left (past them, the model's choice stands and ``doubt`` says so).
        f = self._post.f
        self.best_index = min(self._preferred_sets() | {last}, key=lambda k: (f[k], k))
        self._fitted_at = h  # last: a fit cut short is done again, never taken as done

    @property
    def last_preferred_index(self) -> int:
        """The set the last answer preferred: B on -1, A on +1 or 0 (kept)."""
        return _preferred(self.prefs[-1]) if self.prefs else 0

    def _preferred_sets(self) -> set[int]:
        """Every set preferred to another in a comparison."""
        return {_preferred(p) for p in self.prefs if p.pi != 0}

    def _times_asked(self, a: int, b: int) -> int:
        return sum({p.i, p.j} == {a, b} for p in self.prefs)

    def _can_retest(self, b: int, last: int) -> bool:
        """Whether a comparison is left to ask ``b`` against ``last`` (again)."""
        if self.remaining <= 0 or self._times_asked(b, last) >= 2:
            return False
        return sum(self._seen_before(p.i, h) for h, p in enumerate(self.prefs)) < self.retest_budget

    def _doubt_retest(self) -> int | None:
        """The set to ask again when the recommendation contradicts the last
        answer: that answer's preferred set, against the recommendation."""
        last = self.last_preferred_index
        if not self.prefs or self.best_index == last or not self._can_retest(self.best_index, last):
            return None
        return last

    @property
    def doubt(self) -> Doubt | None:
        """Why the recommendation is not the set the last answer preferred, or None when it is."""
        with self._fitting:
            self._start()
            self._update()
            last, b, post = self.last_preferred_index, self.best_index, self._post
        if not self.prefs or b == last or post is None:
            return None
        d_mean, d_var = post.difference(self._model_samples()[[last]], self.x[b])
        chance = float(ndtr(-d_mean[0] / math.sqrt(max(float(d_var[0]), 1e-12))))  # P(f(last) < f(best))
        supporting = [h + 1 for h, p in enumerate(self.prefs) if p.pi != 0 and _preferred(p) == b]
        retest = (self.pending == last) if self.pending is not None else self._doubt_retest() is not None
        return Doubt(len(self.prefs), self.from_unit(self.x[last]).tolist(), self.from_unit(self.x[b]).tolist(),
                     supporting, chance, retest)

    @property
    def trusting(self) -> bool:
        """Whether the model, which expects wrong answers, still believes
        every answer (predicts each with probability >= ``disbelief``). Then the
        questions are GLISp's (eq. 11), no candidate is refused as
        indistinguishable and nothing is re-tested by choice."""
        return self._trust

    def _recalibrate(self) -> None:
        """gamma = gamma_0 theta with theta maximising leave-one-out successes;
        ties keep the theta closest to the current gamma."""
        x = self._model_samples()
        scores = []
        for theta in self.hp["thetas"]:
            g = self.hp["gamma"] * theta
            ok, _ = loo_success(x, _plain(self.prefs), self.best_index, g, self.hp["rbf"], self.hp["sigma"],
                                self.hp["lam"])
            scores.append((ok, -abs(math.log(g / self.gamma)), g))
        self.gamma = max(scores)[2]

    @property
    def consistency(self) -> Consistency | None:
        """How often this person's answers disagree with the model, with its
        interval (None before the design's comparisons are answered: too few to tell)."""
        with self._fitting:
            self._start()
            self._update()
            if len(self.prefs) < max(2, len(self.design) - 1) or not self._fits:
                return None
            h = len(self.prefs)
            if self._consistency is None or self._consistency[0] != h:  # a state is built often, an answer is rare
                self._consistency = (h, consistency(self._fits, self.prefs, len(self.bounds), self.hp["disbelief"]))
            return self._consistency[1]

    @property
    def settled(self) -> float | None:
        """When more comparisons are unlikely to change the recommendation:
        the largest chance the model gives any set (the tested ones and a
        fixed spread of SETTLED_POOL others) of being noticeably better than
        A (by NOTICEABLE noise units: a difference this person would tell
        right 69 % of the times), once it is below SETTLED_CHANCE; None
        otherwise, before the design's comparisons are answered and when
        the budget is spent."""
        with self._fitting:
            self._start()
            self._update()
            post, h = self._post, len(self.prefs)
            if post is None or h < len(self.design) or self.remaining <= 0:
                return None
            if self._settled is not None and self._settled[0] == h:  # a state is built often, an answer is rare
                return self._settled[1]
            x = self._model_samples()
            pool = np.vstack([x, np.random.default_rng([self.seed, 2]).random((SETTLED_POOL, len(self.bounds)))])
            mean, var = post.difference(pool, x[self.best_index])
            chance = ndtr((-NOTICEABLE - mean) / np.sqrt(np.maximum(var, 1e-12)))
            chance[self.best_index] = 0.0
            top = float(chance.max())
            self._settled = (h, top if top < SETTLED_CHANCE else None)
        return self._settled[1]

    def posterior(self) -> Posterior | None:
        """The current posterior (None before any answer)."""
        self._start()
        self._update()
        return self._post

    def _retest_candidate(self) -> int | None:
        """When the answers conflict with the recommendation (the model keeps
        x* although a strict answer preferred another set to it), the set that
        beat it with the lowest posterior mean: a re-test of the two, while
        the model still doubts, the pair was asked fewer than twice and the
        re-test budget lasts."""
        post = self._post
        if self.trusting or sum(self._seen_before(p.i, h) for h, p in enumerate(self.prefs)) >= self.max_retests:
            return None
        b, f = self.best_index, post.f
        beat_b = {_preferred(p) for p in self.prefs if p.pi != 0 and b in (p.i, p.j) and _preferred(p) != b}
        if not beat_b:
            return None
        r = min(beat_b, key=lambda k: (f[k], k))
        if sum({p.i, p.j} == {r, b} for p in self.prefs) >= 2:
            return None
        d_mean, d_var = post.difference(self._model_samples()[[r]], self.x[b])
        doubt = float(ndtr(-d_mean[0] / math.sqrt(max(float(d_var[0]), 1e-12))))  # P(f(r) < f(x*))
        return r if doubt >= RETEST_DOUBT else None

    def acquisition_function(self) -> Acquisition:
        self._start()
        self._update()
        return Acquisition(self._model_samples(), self._fit.beta, self.best_index, self.max_evals, self.gamma,
                           self.hp["rbf"], self.hp["delta"], self.hp["min_distance"],
                           None if self.trusting else self._post,
                           self.hp["min_accuracy"])

    def _propose(self) -> np.ndarray:
        dim = len(self.bounds)
        best = self.x[self.best_index]
        if not self.trusting:  # answers that disagree: ask where the model expects improvement
            ei = ExpectedImprovement(self._post, self._model_samples(), self.best_index, self.hp["min_distance"],
                                     self.hp["min_accuracy"])
            seeds = best + 0.05 * self.rng.standard_normal((4, dim))
            u, val = pso_minimize(ei, dim, self.rng, swarm=self.hp["pso_swarm"], iters=self.hp["pso_iters"],
                                  seeds=seeds)
            if math.isfinite(val):
                return u
        acq = self.acquisition_function()
        seeds = np.vstack([best + 0.05 * self.rng.standard_normal((4, dim))])
        u, val = pso_minimize(acq, dim, self.rng, swarm=self.hp["pso_swarm"], iters=self.hp["pso_iters"],
                              seeds=seeds)
        if not math.isfinite(val):  # everything the swarm saw was excluded
            pool = self.rng.random((4096, dim))
            vals = acq(pool)
            if not np.isfinite(vals).any():  # then only the distance to the samples counts
                vals = acq(pool, distinguishable=False)
            u = pool[int(np.argmin(vals))]
        return u

    # ----- for plots and the operator -------------------------------------------------------
    def surrogate(self, points: np.ndarray) -> np.ndarray:
        """f_hat at points (original units, one per row), eq. 7 with eq. 9's beta."""
        return self.acquisition_function().surrogate(self.to_unit(np.atleast_2d(points)))

    def acquisition(self, points: np.ndarray) -> np.ndarray:
        """The acquisition at points (original units), without the exclusion zones."""
        return self.acquisition_function()(self.to_unit(np.atleast_2d(points)), exclude=False)

    def optimum_probability(self, points: np.ndarray) -> np.ndarray:
        """For each point (original units), the share of posterior draws of f
        over these points whose minimum it is. Deterministic (its own random
        stream per answer count) and leaves the proposal stream untouched."""
        q = self.to_unit(np.atleast_2d(points))
        post = self.posterior()
        if post is None:
            return np.full(len(q), 1.0 / len(q))
        mean, cov = post.joint(q)
        cov = 0.5 * (cov + cov.T)
        try:
            root = cholesky(cov + 1e-9 * post.amplitude ** 2 * np.eye(len(q)), lower=True)
        except np.linalg.LinAlgError:
            w, v = eigh(cov)
            root = v * np.sqrt(np.maximum(w, 0.0))
        rng = np.random.default_rng([self.seed, len(self.prefs), 1])
        draws = mean[None, :] + rng.standard_normal((REGION_DRAWS, len(q))) @ root.T
        return np.bincount(np.argmin(draws, axis=1), minlength=len(q)) / REGION_DRAWS

    def optimum_region(self) -> list[tuple[float, float]]:
        """Per variable, the (low, high) range that likely holds the optimum:
        the tested sets that together are the best in REGION_LEVEL of the
        posterior draws, widened by half the distance from the recommendation
        to its nearest tested neighbour (the resolution the answers have)."""
        h = len(self.prefs)
        if self._region is None or self._region[0] != h:
            x = self._model_samples()
            if len(x) < 2:
                lo, hi = np.zeros(len(self.bounds)), np.ones(len(self.bounds))
            else:
                p = self.optimum_probability(self.from_unit(x))
                order = np.argsort(-p, kind="stable")
                keep = order[: int(np.searchsorted(np.cumsum(p[order]), REGION_LEVEL - 1e-12)) + 1]
                b = x[self.best_index]
                others = np.delete(x, self.best_index, axis=0)
                near = others[np.argmin(np.sum((others - b) ** 2, axis=1))]
                pad = 0.5 * np.abs(near - b)
                lo = np.clip(np.minimum(x[keep].min(axis=0), b) - pad, 0.0, 1.0)
                hi = np.clip(np.maximum(x[keep].max(axis=0), b) + pad, 0.0, 1.0)
            self._region = (h, [(float(u), float(v)) for u, v in zip(self.from_unit(lo), self.from_unit(hi))])
        return self._region[1]

    # ----- state -------------------------------------------------------------------------------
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
            "calibrated": self.calibrated,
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
            opt.prefs = [Preference(*(_answer(v) if k == 2 else _index(v) for k, v in enumerate(p)))
                         for p in state["prefs"]]
            opt.best_index = _index(state["best_index"])
            opt.pending = None if state["pending"] is None else _index(state["pending"])
            opt.gamma = _positive("gamma", state["gamma"])
            opt.calibrated = None if state["calibrated"] is None else _index(state["calibrated"])
            opt.rng.bit_generator.state = state["rng"]
        except OptimizerError as exc:
            raise OptimizerError(f"corrupt optimizer state: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise OptimizerError(f"corrupt optimizer state: {exc!r}") from None
        opt._check()
        return opt

    def _check(self) -> None:
        n, dim = len(self.x), len(self.bounds)
        in_box = lambda a: np.all(np.isfinite(a)) and np.all((a >= 0) & (a <= 1))  # noqa: E731
        checks = [  # in order: each may assume the ones before it
            (lambda: self.design.ndim == 2 and self.design.shape[1] == dim and 1 <= len(self.design) <= self.max_evals
             and in_box(self.design), f"the design must be k x {dim} points of the unit box, 1 <= k <= max_evals"),
            (lambda: all(u.shape == (dim,) and in_box(u) for u in self.x), f"every sample must be {dim} numbers in [0, 1]"),
            (lambda: n == 0 or np.array_equal(self.x[0], self.design[0]), "the first sample must be the design's first point"),
            (lambda: n == 0 or 0 <= self.best_index < n, "best_index out of range"),
            (lambda: self.pending is None or (0 <= self.pending < n and self.pending != self.best_index), "pending out of range"),
            (lambda: all(0 <= p.i < n and 0 <= p.j < n and p.i != p.j for p in self.prefs), "a preference's indices are out of range"),
            (lambda: len(self.prefs) <= self.max_evals - 1 and n <= self.max_evals, "more comparisons than the budget"),
            (lambda: len(self.prefs) + (self.pending is not None) < self.max_evals, "a pending candidate past the budget"),
        ]
        for ok, why in checks:
            if not ok():
                raise OptimizerError(f"corrupt optimizer state: {why}")


def _index(v) -> int:
    if not (_is_int(v) and v >= 0):
        raise OptimizerError(f"an index must be an integer >= 0, not {v!r}")
    return int(v)


def minimize_by_preference(
    compare: Callable[[np.ndarray, np.ndarray], int],
    bounds: Sequence[Sequence[float]],
    max_evals: int = H_MAX + 1,
    seed: int = 0,
    **hyperparameters,
) -> Result:
    """Run a whole optimisation; ``compare(a, b)`` returns pi(a, b)."""
    opt = PreferenceOptimizer(bounds, max_evals=max_evals, seed=seed, **hyperparameters)
    while opt.remaining:
        candidate = opt.ask()
        opt.tell(compare(candidate, opt.best))
    return Result(best=opt.best, history=opt.history, optimizer=opt)


def hyperparameter_table() -> str:
    """docs/tuning.md's hyperparameter table (a test keeps the two equal)."""
    rows = ["| hyperparameter | default | allowed | paper (Table I) | meaning |", "|---|---|---|---|---|"]
    for name, (default, paper, meaning) in HYPERPARAMETERS.items():
        shown = ", ".join(f"{v:g}" for v in default) if isinstance(default, tuple) else default
        lo, hi = LIMITS.get(name, (None, None))
        allowed = (f"{lo:g} to {hi:g}" + (f", at most {MAX_SEQUENCE} values" if isinstance(default, tuple) else "")
                   if lo is not None else "see meaning")
        rows.append(f"| `{name}` | {shown} | {allowed} | {paper} | {meaning} |")
    rows.append(f"\nAt most {MAX_PSO_EVALUATIONS:,} PSO evaluations per proposal (`pso_swarm` x `pso_iters`).")
    return "\n".join(rows)
