"""``wander bench pbo``: this optimizer against the reference GLISp package
(``glis``, a benchmark-only extra) and, with ``--anchors cospar``, against
CoSpar (cospar.py, three variants), on the same problems, oracles and seeds;
every question is a candidate against the method's own best, as the tuning
protocol asks.

Gap of a run: (f(x_best) - f_min) / (f_median over the box - f_min); 0 is the
optimum, 1 is no better than a typical point. Each run keeps its trace (the
gap of the recommendation after 0, 1, ... answers), so the summary also
counts the runs whose end is worse than their halfway point ("more answers
made it worse"). Pooled medians and 90th percentiles carry bootstrap 95 %
intervals (runs resampled within each problem). Ask time: the CPU time from
an answer to the next question (the refit included; ``initialize()`` and
``update()`` in glis; CoSpar's Thompson draw and posterior update); "model"
asks are those past the initial design.

Oracles. ``exact`` answers the sign of f(a) - f(b). ``wrongP`` is a person
with probit answer noise: the felt difference is f(a) - f(b) + s e, e ~ N(0, 1),
and the answer its sign; s is calibrated per problem so that P % of the
answers on uniformly random pairs of the box are wrong. ``wrongP-ties`` is the
same person who answers "comparable" (0) when the felt difference is below
TIE_WIDTH s, so the closest calls become ties instead of coin flips;
``-graded``, who says "much better" (-2 / +2) beyond MUCH_WIDTH s. ``noisy``
is the older ad-hoc oracle (flip probability 0.5 exp(-|df| / (0.05 R))).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import math
import sys
import time

import numpy as np

from wander.evaluation.workers import worker_pool

from wander.evaluation.bench.cospar import VARIANTS as COSPAR_VARIANTS, CoSpar
from wander.evaluation.bench.oracle_names import CALIBRATED
from wander.evaluation.bench.pbo_problems import PROBLEMS, reference_levels
from wander.optimizer.preference_optimizer import PreferenceOptimizer

# Noisy oracle: an answer flips with probability 0.5 exp(-|df| / (FLIP_SCALE R)),
# and is "comparable" when |df| < SAME_BELOW R, R = f_median - f_min.
FLIP_SCALE = 0.05
SAME_BELOW = 0.005

TIE_WIDTH = 0.5  # a felt difference below 0.5 s is "comparable"
MUCH_WIDTH = 1.5  # -graded: a felt difference beyond 1.5 s is "much better" (answers -2 / +2)
CALIBRATION_PAIRS = 4000


def load_problems(path: str | None) -> list[dict]:
    if path is None:
        return PROBLEMS
    spec = importlib.util.spec_from_file_location("wander_user_problems", path)
    if spec is None or spec.loader is None:
        raise ValueError(f"cannot load problems from {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    problems = getattr(module, "PROBLEMS", None)
    if not isinstance(problems, list) or not all({"name", "bounds", "f"} <= set(p) for p in problems):
        raise ValueError(f"{path} must define PROBLEMS, a list of dicts with name, bounds and f")
    return problems


def calibrate_noise(f, bounds, wrong: float, pairs: int = CALIBRATION_PAIRS) -> float:
    """The probit scale s at which a share ``wrong`` of the answers on random
    pairs of the box are wrong: mean Phi(-|df| / s) = wrong (fixed pairs)."""
    from scipy.optimize import brentq
    from scipy.stats import norm

    b = np.asarray(bounds, dtype=float)
    rng = np.random.default_rng(12345)
    pts = b[:, 0] + rng.random((2 * pairs, len(b))) * (b[:, 1] - b[:, 0])
    df = np.abs(np.array([f(p) for p in pts[:pairs]]) - np.array([f(p) for p in pts[pairs:]]))
    df = df[df > 0]
    share = lambda s: float(np.mean(norm.cdf(-df / s))) - wrong  # noqa: E731
    return float(brentq(share, 1e-9 * df.max() + 1e-300, 1e3 * df.max(), xtol=1e-12 * df.max()))


class Oracle:
    """pi(a, b) as a person would answer it; counts its wrong answers."""

    def __init__(self, f, kind: str, levels: tuple[float, float], seed: int, noise: float | None = None):
        if kind in CALIBRATED and noise is None:
            raise ValueError(f"oracle {kind} needs its calibrated noise scale")
        self.f, self.kind, self.noise = f, kind, noise
        self.range = max(levels[1] - levels[0], 1e-12)
        self.rng = np.random.default_rng(10_000 + seed)
        self.answers = self.wrong = 0
        self.wrong_by_answer: list[int] = []  # wrong answers so far, after each answer

    def __call__(self, a, b) -> int:
        df = self.f(a) - self.f(b)
        answer = self._answer(df)
        self.answers += 1
        self.wrong += int(answer != 0 and df != 0 and (answer < 0) != (df < 0))
        self.wrong_by_answer.append(self.wrong)
        return answer

    def _answer(self, df: float) -> int:
        if self.kind == "exact":
            return -1 if df < 0 else 1 if df > 0 else 0
        if self.kind in CALIBRATED:
            felt = df + self.noise * self.rng.standard_normal()
            _, ties, graded = CALIBRATED[self.kind]
            if ties and abs(felt) < TIE_WIDTH * self.noise:
                return 0
            much = 2 if graded and abs(felt) > MUCH_WIDTH * self.noise else 1
            return -much if felt < 0 else much
        if abs(df) < SAME_BELOW * self.range:
            return 0
        answer = -1 if df < 0 else 1
        if self.rng.random() < 0.5 * math.exp(-abs(df) / (FLIP_SCALE * self.range)):
            answer = -answer
        return answer


def _gap(f, x, levels) -> float:
    return float((f(x) - levels[0]) / max(levels[1] - levels[0], 1e-12))


def run_wander(f, bounds, budget, oracle, seed):
    """The recommendation after each answer (0 to budget - 1 of them) and
    (CPU time, model-based?) per ask. An ask is everything between an answer
    and the next question (the refit the recommendation needs included); it
    is model-based once the initial design is used up."""
    opt = PreferenceOptimizer(bounds, max_evals=budget, seed=seed)
    times, trace = [], []
    while True:
        t0 = time.process_time()
        best = opt.best
        if not opt.remaining:
            trace.append(best)
            break
        model = len(opt.x) >= len(opt.design)
        x = opt.ask()
        times.append((time.process_time() - t0, model))
        trace.append(best)
        opt.tell(oracle(x, opt.best))
    return trace, times


def run_glis(f, bounds, budget, oracle, seed):
    from glis.solvers import GLISp

    np.random.seed(seed)  # glis draws its initial samples from numpy's global generator
    b = np.array(bounds, dtype=float)
    prob = GLISp(bounds=(b[:, 0], b[:, 1]), n_initial_random=4, expected_max_evals=budget, display=0)
    times, trace = [], []
    with contextlib.redirect_stdout(io.StringIO()):
        t0 = time.process_time(); xbest, x = prob.initialize(); times.append((time.process_time() - t0, False))
        trace.append(np.asarray(xbest, dtype=float))
        for _ in range(budget - 1):
            pref = int(np.sign(oracle(x, xbest)))  # glis reads anything but -1 and +1 as "comparable"
            t0 = time.process_time(); x = prob.update(pref); times.append((time.process_time() - t0, True))
            xbest = prob.xbest
            trace.append(np.asarray(xbest, dtype=float))
    return trace, times


def run_cospar(f, bounds, budget, oracle, seed, variant: str = "cospar"):
    recommend, noise = COSPAR_VARIANTS[variant]
    b = np.asarray(bounds, dtype=float)
    shown = lambda k: b[:, 0] + model.points[k] * (b[:, 1] - b[:, 0])  # noqa: E731
    model = CoSpar(len(b), seed, recommend, noise)
    times, trace = [], [shown(model.best)]
    for _ in range(budget - 1):
        t0 = time.process_time(); k = model.ask(); spent = time.process_time() - t0
        pi = oracle(shown(k), shown(model.best))
        t0 = time.process_time(); model.tell(k, pi); times.append((spent + time.process_time() - t0, True))
        trace.append(shown(model.best))
    return trace, times


def _one(job):
    problem, (levels, noise), budget, oracle_kind, seed, optimizer = job
    f = problem["f"]
    oracle = Oracle(f, oracle_kind, levels, seed, noise.get(oracle_kind))
    if optimizer in COSPAR_VARIANTS:
        trace, times = run_cospar(f, problem["bounds"], budget, oracle, seed, optimizer)
    else:
        trace, times = (run_wander if optimizer == "wander" else run_glis)(f, problem["bounds"], budget, oracle, seed)
    gaps = [_gap(f, x, levels) for x in trace]
    return {"problem": problem["name"], "optimizer": optimizer, "oracle": oracle_kind, "budget": budget,
            "seed": seed, "x_best": [float(v) for v in trace[-1]], "gap": gaps[-1], "trace": gaps,
            "x_by_answer": [[float(v) for v in x] for x in trace],
            "wrong": oracle.wrong, "answers": oracle.answers, "wrong_by_answer": oracle.wrong_by_answer,
            "ask_s": [t for t, _ in times], "model_ask_s": [t for t, m in times if m]}


def problem_constants(problem: dict, oracles) -> tuple[tuple[float, float], dict[str, float]]:
    """(f_min, f_median) and the calibrated noise scale of each oracle that has one."""
    noise = {o: calibrate_noise(problem["f"], problem["bounds"], CALIBRATED[o][0]) for o in oracles if o in CALIBRATED}
    return reference_levels(problem["f"], problem["bounds"]), noise


def seed_range(first_seed: int, seeds: int) -> range:
    """Seeds first_seed to first_seed + seeds - 1 (ValueError when there are none or one is negative)."""
    if first_seed < 0 or seeds < 1:
        raise ValueError(f"the first seed must be >= 0 and the number of seeds >= 1, not {first_seed} and {seeds}")
    return range(first_seed, first_seed + seeds)


def bench_pbo(problems, budgets, oracles, seeds, optimizers, workers: int = 2, progress: bool = True,
              problems_file: str | None = None, first_seed: int = 0) -> dict:
    """Every run of ``seed_range(first_seed, seeds)`` per problem, budget,
    oracle and optimizer. A run depends on its seed only, so seeds 40-79
    are the same runs in any command that reaches them: a rule chosen on
    seeds 0-39 can be judged on runs it was not chosen on."""
    seed_list = seed_range(first_seed, seeds)
    consts = {p["name"]: problem_constants(p, oracles) for p in problems}
    # CoSpar does not know its budget (a question does not depend on how many follow), so one run of the
    # largest budget gives every smaller one: its first answers are the smaller run, answer for answer.
    jobs = [(p, consts[p["name"]], b, o, s, opt) for p in problems for b in budgets for o in oracles
            for s in seed_list for opt in optimizers if opt not in COSPAR_VARIANTS or b == max(budgets)]
    runs = []
    # A user's problems file is loaded in the workers too (functions by reference).
    ctx_problems = problems_file
    with worker_pool(workers, initializer=_init_worker, initargs=(ctx_problems,)) as pool:
        named = [(j[0]["name"],) + j[1:] for j in jobs]
        for k, run in enumerate(pool.map(_one_named, named)):
            runs.extend(_cut(run, budgets) if run["optimizer"] in COSPAR_VARIANTS else [run])
            if progress:
                frac = (k + 1) / len(jobs)
                print(f"\r[{'#' * int(40 * frac):<40}] {k + 1}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    return {"seeds": {"first": first_seed, "count": seeds},
            "levels": {k: {"f_min": v[0][0], "f_median": v[0][1], "noise": v[1]} for k, v in consts.items()},
            "summary": summarize(runs),
            "runs": [{k: v for k, v in r.items() if k not in ("ask_s", "model_ask_s", "wrong_by_answer", "x_by_answer")} for r in runs]}


def _cut(run: dict, budgets) -> list[dict]:
    """The run as it stood at each budget (a budget-free optimizer's runs only)."""
    out = []
    for b in sorted(budgets):
        n = b - 1  # answers
        out.append({**run, "budget": b, "gap": run["trace"][n], "x_best": run["x_by_answer"][n], "trace": run["trace"][:b],
                    "wrong": run["wrong_by_answer"][n - 1] if n else 0, "answers": n,
                    "ask_s": run["ask_s"][:n], "model_ask_s": run["model_ask_s"][:n]})
    return out


_WORKER_PROBLEMS: dict = {}


def _init_worker(problems_file):
    for p in load_problems(problems_file) + (PROBLEMS if problems_file else []):
        _WORKER_PROBLEMS[p["name"]] = p


def _one_named(job):
    name, *rest = job
    return _one((_WORKER_PROBLEMS[name], *rest))


POOLED = "pooled"
BOOTSTRAP = 2000  # resamples for the 95 % intervals
MORE_HELPS_TOL = 1e-9  # a gap that rose by less is not "worse"


def interval(gaps_by_problem: list[np.ndarray], stat, seed: int = 0) -> tuple[float, float]:
    """The bootstrap 95 % interval of ``stat`` over the pooled runs, the runs
    resampled within each problem (so every resample pools the same problems)."""
    rng = np.random.default_rng(seed)
    values = np.empty(BOOTSTRAP)
    for k in range(BOOTSTRAP):
        values[k] = stat(np.concatenate([g[rng.integers(len(g), size=len(g))] for g in gaps_by_problem]))
    lo, hi = np.percentile(values, [2.5, 97.5])
    return float(lo), float(hi)


def _p90(g):
    return np.percentile(g, 90)


def halfway(budget: int) -> int:
    """The answers at which a run of ``budget`` evaluations is compared with
    its end: half of them (H_max of the 2 H_max answers at 2 H_max + 1 evaluations)."""
    return (budget - 1) // 2


def _stats(problem, budget, oracle, optimizer, rs) -> dict:
    gaps = np.array([r["gap"] for r in rs])
    by_problem = {}
    for r in rs:
        by_problem.setdefault(r["problem"], []).append(r["gap"])
    strata = [np.array(v) for _, v in sorted(by_problem.items())]
    asks = 1e3 * np.concatenate([r["ask_s"] for r in rs])
    model = 1e3 * np.concatenate([r.get("model_ask_s", []) for r in rs] + [np.zeros(0)])
    answers = sum(r.get("answers", 0) for r in rs)
    traced = [r["trace"] for r in rs if len(r.get("trace", ())) == budget]
    h = halfway(budget)
    return {
        "problem": problem, "budget": budget, "oracle": oracle, "optimizer": optimizer, "runs": len(rs),
        "gap_median": float(np.median(gaps)), "gap_median_ci": interval(strata, np.median),
        "gap_p90": float(_p90(gaps)), "gap_p90_ci": interval(strata, _p90),
        "worse_at_end": sum(t[-1] > t[h] + MORE_HELPS_TOL for t in traced) if h >= 1 else 0,
        "halfway_answers": h,
        "wrong_share": sum(r.get("wrong", 0) for r in rs) / answers if answers else 0.0,
        "ask_ms_median": float(np.median(asks)), "ask_ms_p90": float(np.percentile(asks, 90)),
        "ask_ms_max": float(np.max(asks)),
        "model_ask_ms_p90": float(np.percentile(model, 90)) if model.size else float("nan"),
        "model_ask_ms_max": float(np.max(model)) if model.size else float("nan"),
    }


def summarize(runs: list[dict]) -> list[dict]:
    """Median / p90 (each with its bootstrap 95 % interval) per problem,
    budget, oracle and optimizer, and pooled over the problems (problem =
    "pooled"); and how many runs ended worse than they were halfway."""
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault((r["problem"], r["budget"], r["oracle"], r["optimizer"]), []).append(r)
        groups.setdefault((POOLED, r["budget"], r["oracle"], r["optimizer"]), []).append(r)
    order = lambda k: (k[0] == POOLED, k)  # noqa: E731 -- pooled rows last
    return [_stats(*key, rs) for key, rs in sorted(groups.items(), key=lambda kv: order(kv[0]))]


def _ci(v: tuple[float, float]) -> str:
    return f"[{v[0]:.3f}, {v[1]:.3f}]"


def table(summary: list[dict], pooled_only: bool = False) -> str:
    lines = [f"{'problem':<22} {'budget':>6} {'oracle':<12} {'optimizer':<13} {'gap med':>8} {'95% CI':>16} "
             f"{'gap p90':>8} {'95% CI':>16} {'worse':>7} {'wrong':>6} {'ask p90':>8} {'ask max':>8}"
             "  (ask: CPU ms; worse: runs whose end is worse than halfway; wrong: share of answers)"]
    for s in summary:
        if pooled_only and s["problem"] != POOLED:
            continue
        lines.append(f"{s['problem']:<22} {s['budget']:>6} {s['oracle']:<12} {s['optimizer']:<13} "
                     f"{s['gap_median']:8.4f} {_ci(s['gap_median_ci']):>16} {s['gap_p90']:8.4f} "
                     f"{_ci(s['gap_p90_ci']):>16} {s['worse_at_end']:>3}/{s['runs']:<3} {s['wrong_share']:6.1%} "
                     f"{s['ask_ms_p90']:8.1f} {s['ask_ms_max']:8.1f}")
    return "\n".join(lines)


def more_answers_table(summary: list[dict]) -> str:
    """Per problem and oracle, each optimizer's median at the smallest and
    the largest budget: more answers should never raise it."""
    cells: dict[tuple, dict[int, float]] = {}
    for s in summary:
        cells.setdefault((s["optimizer"], s["oracle"], s["problem"]), {})[s["budget"]] = s["gap_median"]
    lines = [f"{'optimizer':<13} {'oracle':<12} {'problem':<22} {'median, fewest':>14} {'median, most':>12}  verdict"]
    for (opt, oracle, problem), by in sorted(cells.items()):
        if len(by) < 2:
            continue
        lo, hi = min(by), max(by)
        verdict = "more answers helped" if by[hi] <= by[lo] + MORE_HELPS_TOL else "WORSE with more answers"
        lines.append(f"{opt:<13} {oracle:<12} {problem:<22} {by[lo]:8.4f} ({lo:>2}) {by[hi]:8.4f} ({hi:>2})  {verdict}")
    return "\n".join(lines)


def glis_available() -> bool:
    return importlib.util.find_spec("glis") is not None
