"""``wander bench pbo``: this optimizer against the reference GLISp package
(``glis``, a benchmark-only extra), on the same problems, oracles and seeds.

Gap of a run: (f(x_best) - f_min) / (f_median over the box - f_min); 0 is the
optimum, 1 is no better than a typical point. Ask time: the wall time of each
call that produces the next point (``ask()`` here, ``initialize()`` and
``update()`` in glis).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from wander.evaluation.bench.pbo_problems import PROBLEMS, reference_levels
from wander.optimizer.preference_optimizer import PreferenceOptimizer

# Noisy oracle: an answer flips with probability 0.5 exp(-|df| / (FLIP_SCALE R)),
# and is "comparable" when |df| < SAME_BELOW R, R = f_median - f_min.
FLIP_SCALE = 0.05
SAME_BELOW = 0.005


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


class Oracle:
    def __init__(self, f, kind: str, levels: tuple[float, float], seed: int):
        self.f, self.kind = f, kind
        self.range = max(levels[1] - levels[0], 1e-12)
        self.rng = np.random.default_rng(10_000 + seed)

    def __call__(self, a, b) -> int:
        df = self.f(a) - self.f(b)
        if self.kind == "exact":
            return -1 if df < 0 else 1 if df > 0 else 0
        if abs(df) < SAME_BELOW * self.range:
            return 0
        answer = -1 if df < 0 else 1
        if self.rng.random() < 0.5 * math.exp(-abs(df) / (FLIP_SCALE * self.range)):
            answer = -answer
        return answer


def run_wander(f, bounds, budget, oracle, seed):
    opt = PreferenceOptimizer(bounds, max_evals=budget, seed=seed)
    times = []
    t0 = time.perf_counter(); opt.ask(); times.append(time.perf_counter() - t0)
    while opt.remaining:
        t0 = time.perf_counter(); x = opt.ask(); times.append(time.perf_counter() - t0)
        opt.tell(oracle(x, opt.best))
    return opt.best, times


def run_glis(f, bounds, budget, oracle, seed):
    from glis.solvers import GLISp

    np.random.seed(seed)  # glis draws its initial samples from numpy's global generator
    b = np.array(bounds, dtype=float)
    prob = GLISp(bounds=(b[:, 0], b[:, 1]), n_initial_random=4, expected_max_evals=budget, display=0)
    times = []
    with contextlib.redirect_stdout(io.StringIO()):
        t0 = time.perf_counter(); xbest, x = prob.initialize(); times.append(time.perf_counter() - t0)
        for _ in range(budget - 1):
            pref = oracle(x, xbest)
            t0 = time.perf_counter(); x = prob.update(pref); times.append(time.perf_counter() - t0)
            xbest = prob.xbest
    return np.asarray(xbest, dtype=float), times


def _one(job):
    problem, levels, budget, oracle_kind, seed, optimizer = job
    f = problem["f"]
    oracle = Oracle(f, oracle_kind, levels, seed)
    runner = run_wander if optimizer == "wander" else run_glis
    best, times = runner(f, problem["bounds"], budget, oracle, seed)
    gap = (f(best) - levels[0]) / max(levels[1] - levels[0], 1e-12)
    return {"problem": problem["name"], "optimizer": optimizer, "oracle": oracle_kind, "budget": budget,
            "seed": seed, "x_best": [float(v) for v in best], "gap": float(gap), "ask_s": times}


def bench_pbo(problems, budgets, oracles, seeds, optimizers, workers: int = 2, progress: bool = True,
              problems_file: str | None = None) -> dict:
    levels = {p["name"]: reference_levels(p["f"], p["bounds"]) for p in problems}
    jobs = [(p, levels[p["name"]], b, o, s, opt) for p in problems for b in budgets for o in oracles
            for s in range(seeds) for opt in optimizers]
    runs = []
    # A user's problems file is loaded in the workers too (functions by reference).
    ctx_problems = problems_file
    with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(ctx_problems,)) as pool:
        named = [(j[0]["name"],) + j[1:] for j in jobs]
        for k, run in enumerate(pool.map(_one_named, named)):
            runs.append(run)
            if progress:
                frac = (k + 1) / len(jobs)
                print(f"\r[{'#' * int(40 * frac):<40}] {k + 1}/{len(jobs)} runs", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    return {"levels": {k: {"f_min": v[0], "f_median": v[1]} for k, v in levels.items()},
            "summary": summarize(runs), "runs": [{k: v for k, v in r.items() if k != "ask_s"} for r in runs]}


_WORKER_PROBLEMS: dict = {}


def _init_worker(problems_file):
    for p in load_problems(problems_file) + (PROBLEMS if problems_file else []):
        _WORKER_PROBLEMS[p["name"]] = p


def _one_named(job):
    name, *rest = job
    return _one((_WORKER_PROBLEMS[name], *rest))


def summarize(runs: list[dict]) -> list[dict]:
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault((r["problem"], r["budget"], r["oracle"], r["optimizer"]), []).append(r)
    out = []
    for (problem, budget, oracle, optimizer), rs in sorted(groups.items()):
        gaps = np.array([r["gap"] for r in rs])
        asks = 1e3 * np.concatenate([r["ask_s"] for r in rs])
        out.append({
            "problem": problem, "budget": budget, "oracle": oracle, "optimizer": optimizer, "runs": len(rs),
            "gap_median": float(np.median(gaps)), "gap_p90": float(np.percentile(gaps, 90)),
            "ask_ms_median": float(np.median(asks)), "ask_ms_p90": float(np.percentile(asks, 90)),
            "ask_ms_max": float(np.max(asks)),
        })
    return out


def table(summary: list[dict]) -> str:
    lines = [f"{'problem':<22} {'budget':>6} {'oracle':<6} {'optimizer':<8} {'gap med':>8} {'gap p90':>8} "
             f"{'ask med':>8} {'ask p90':>8} {'ask max':>8}  (ask in ms)"]
    for s in summary:
        lines.append(f"{s['problem']:<22} {s['budget']:>6} {s['oracle']:<6} {s['optimizer']:<8} "
                     f"{s['gap_median']:8.4f} {s['gap_p90']:8.4f} {s['ask_ms_median']:8.1f} "
                     f"{s['ask_ms_p90']:8.1f} {s['ask_ms_max']:8.1f}")
    return "\n".join(lines)


def glis_available() -> bool:
    return importlib.util.find_spec("glis") is not None
