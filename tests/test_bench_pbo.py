"""The pbo benchmark's own machinery (the glis comparison itself is a command)."""

import numpy as np
import pytest

from wander.evaluation.bench.pbo_problems import PROBLEMS, branin, reference_levels, six_hump_camel
from wander.evaluation.bench.pbo import CALIBRATED, TIE_WIDTH, Oracle, bench_pbo, calibrate_noise, load_problems, summarize


def test_reference_levels_find_the_known_minima():
    assert abs(reference_levels(branin, [[-5, 10], [0, 15]], n=101)[0] - 0.397887) < 1e-5
    assert abs(reference_levels(six_hump_camel, [[-3, 3], [-2, 2]], n=101)[0] + 1.0316285) < 1e-5


def test_noisy_oracle_flips_close_calls_only():
    f = lambda x: float(x[0])  # noqa: E731
    o = Oracle(f, "noisy", (0.0, 1.0), seed=0)
    far = [o(np.array([0.0]), np.array([1.0])) for _ in range(200)]
    assert far.count(-1) >= 199  # a clear difference is (almost) never flipped
    close = [o(np.array([0.0]), np.array([0.02])) for _ in range(400)]
    assert 40 < close.count(1) < 200  # a close call often is
    assert o(np.array([0.0]), np.array([0.001])) == 0  # below the threshold: comparable


def test_user_problems_file_runs_through_the_benchmark(tmp_path):
    f = tmp_path / "mine.py"
    f.write_text("PROBLEMS = [{'name': 'lab_bowl', 'bounds': [[10, 100], [40, 200]],"
                 " 'f': lambda x: ((x[0] - 50) / 90) ** 2 + ((x[1] - 90) / 160) ** 2}]\n")
    problems = load_problems(str(f))
    out = bench_pbo(problems, [6], ["exact"], 2, ["wander"], workers=1, progress=False, problems_file=str(f))
    row, pooled = out["summary"]
    assert pooled["problem"] == "pooled" and pooled["gap_median"] == row["gap_median"]
    assert row["problem"] == "lab_bowl" and row["runs"] == 2 and 0 <= row["gap_median"] < 1
    assert {r["seed"] for r in out["runs"]} == {0, 1}
    assert len(PROBLEMS) >= 4


def test_calibrated_oracles_are_wrong_as_often_as_named_on_random_pairs():
    f = lambda x: float((x[0] - 0.3) ** 2 + x[1])  # noqa: E731
    bounds = [[0.0, 1.0], [0.0, 1.0]]
    rng = np.random.default_rng(3)
    for name, (wrong, ties, _) in CALIBRATED.items():
        s = calibrate_noise(f, bounds, wrong)
        o = Oracle(f, name, (0.0, 1.0), seed=1, noise=s)
        answers = [o(rng.random(2), rng.random(2)) for _ in range(4000)]
        assert abs(o.wrong / o.answers - wrong) < (0.03 if not ties else wrong)  # ties replace some wrong answers
        assert (answers.count(0) > 0) == ties
        if not ties:
            assert abs(o.wrong / o.answers - wrong) < 0.03
    assert TIE_WIDTH > 0


def test_the_summary_pools_the_problems():
    runs = [{"problem": p, "budget": 16, "oracle": "exact", "optimizer": "wander", "seed": s, "gap": g,
             "wrong": 1, "answers": 15, "ask_s": [0.01], "model_ask_s": [0.02]}
            for p, gaps in (("a", [0.0, 0.1]), ("b", [0.2, 0.3])) for s, g in enumerate(gaps)]
    rows = {r["problem"]: r for r in summarize(runs)}
    assert rows["pooled"]["runs"] == 4 and rows["pooled"]["gap_median"] == pytest.approx(0.15)
    assert rows["a"]["gap_median"] == pytest.approx(0.05) and abs(rows["pooled"]["wrong_share"] - 1 / 15) < 1e-12
    assert list(rows)[-1] == "pooled"


def test_cospar_posterior_on_the_tested_points_is_the_full_grid_laplace_posterior():
    """The anchor computes its posterior on the tested points and carries it to
    the grid; CoSpar's own way is Newton on all grid points at once
    (Chu and Ghahramani's objective). Both must give the same mean."""
    from scipy.special import log_ndtr, ndtr
    from wander.evaluation.bench.cospar import CoSpar

    model = CoSpar(2, seed=3)
    rng = np.random.default_rng(0)
    for _ in range(8):
        k = model.ask()
        model.tell(k, int(rng.choice([-1, 1])))
    n, scale = len(model.points), model.scale
    kinv = np.linalg.inv(model.k)
    r = np.zeros(n)
    for _ in range(40):  # Newton on the whole grid
        grad, hess = kinv @ r, kinv.copy()
        for w, lo in model.pairs:  # winner, loser
            z = (r[w] - r[lo]) / scale
            ratio = np.exp(-0.5 * z * z - 0.5 * np.log(2 * np.pi) - log_ndtr(z))
            grad[w] -= ratio / scale
            grad[lo] += ratio / scale
            c = ratio * (z + ratio) / scale ** 2
            hess[w, w] += c; hess[lo, lo] += c; hess[w, lo] -= c; hess[lo, w] -= c
        r -= np.linalg.solve(hess, grad)
    assert np.max(np.abs(r - model.mean)) < 1e-6 * np.max(np.abs(r))
    assert ndtr(0) == 0.5


def test_cospar_finds_a_bowls_bottom_with_exact_answers():
    from wander.evaluation.bench.pbo import run_cospar

    f = lambda x: float((x[0] - 0.3) ** 2 + (x[1] - 0.7) ** 2)  # noqa: E731
    o = Oracle(f, "exact", (0.0, 0.5), seed=0)
    trace, times = run_cospar(f, [[0, 1], [0, 1]], 31, o, seed=0)
    assert len(trace) == 31 and len(times) == 30
    assert f(trace[-1]) < 0.25 * f(trace[0])  # its noisy-answer model moves slowly, but it moves downhill


def test_the_summary_gives_intervals_and_counts_runs_that_got_worse():
    runs = [{"problem": p, "budget": 5, "oracle": "wrong20", "optimizer": "wander", "seed": s, "gap": t[-1],
             "trace": t, "wrong": 0, "answers": 4, "ask_s": [0.01], "model_ask_s": []}
            for p in ("a", "b") for s, t in enumerate([[1, .5, .2, .3, .4], [1, .5, .4, .3, .1], [1, .9, .8, .7, .6]])]
    pooled = [r for r in summarize(runs) if r["problem"] == "pooled"][0]
    assert pooled["worse_at_end"] == 2  # halfway is after 2 answers: 0.2 -> 0.4 is worse, the others improve
    lo, hi = pooled["gap_median_ci"]
    assert lo <= pooled["gap_median"] <= hi and lo < hi


def test_one_cospar_run_of_the_largest_budget_is_every_smaller_run():
    from wander.evaluation.bench.pbo import _one, problem_constants
    from wander.evaluation.bench.pbo_problems import PROBLEMS

    p = PROBLEMS[2]
    out = bench_pbo([p], [6, 11], ["wrong20"], 1, ["cospar"], workers=1, progress=False)
    cut = {r["budget"]: r for r in out["runs"]}
    direct = _one((p, problem_constants(p, ["wrong20"]), 6, "wrong20", 0, "cospar"))
    assert cut[6]["trace"] == direct["trace"] and cut[6]["wrong"] == direct["wrong"] and cut[6]["answers"] == 5
    assert cut[11]["trace"][:6] == direct["trace"] and len(cut[11]["trace"]) == 11


def test_a_later_seed_range_gives_the_same_runs_as_a_longer_one():
    # --first-seed 40 --seeds 40 must be seeds 40-79 of any command, not a re-seeded copy of 0-39
    bowl = [p for p in PROBLEMS if p["name"] == "admittance_bowl"]
    both = bench_pbo(bowl, [6], ["wrong20"], 2, ["wander"], workers=1, progress=False)
    later = bench_pbo(bowl, [6], ["wrong20"], 1, ["wander"], workers=1, progress=False, first_seed=1)
    assert later["seeds"] == {"first": 1, "count": 1}
    (run,) = later["runs"]
    same = [r for r in both["runs"] if r["seed"] == 1][0]
    assert run["seed"] == 1 and run["trace"] == same["trace"] and run["x_best"] == same["x_best"]
    assert [r for r in both["runs"] if r["seed"] == 0][0]["trace"] != run["trace"]
    with pytest.raises(ValueError):
        bench_pbo(bowl, [6], ["wrong20"], 1, ["wander"], workers=1, progress=False, first_seed=-1)
