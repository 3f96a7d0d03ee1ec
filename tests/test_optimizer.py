"""GLISp core: the surrogate QP, exploration, proposals, API and state."""

import json

import numpy as np
import pytest

import wander.optimizer.surrogate as surrogate_mod
from wander.optimizer.acquisition import exploration
from wander.optimizer.preference_optimizer import (
    HYPERPARAMETERS,
    OptimizerError,
    PreferenceOptimizer,
    minimize_by_preference,
)
from wander.optimizer.surrogate import Preference, fit_surrogate, rbf_matrix, satisfied

BOX = [[10.0, 100.0], [40.0, 200.0]]


def oracle(f):
    def compare(a, b):
        fa, fb = f(a), f(b)
        return -1 if fa < fb else 1 if fa > fb else 0
    return compare


def bowl(x):
    return ((x[0] - 70) / 90) ** 2 + ((x[1] - 60) / 160) ** 2


def test_qp_solution_satisfies_the_preferences_with_its_slacks():
    rng = np.random.default_rng(0)
    for trial in range(30):
        n = rng.integers(3, 12)
        x = rng.random((n, 2))
        f = rng.random(n)
        prefs = [Preference(k, int(rng.integers(0, k)), 0) for k in range(1, n)]
        prefs = [Preference(p.i, p.j, -1 if f[p.i] < f[p.j] else 1) for p in prefs]
        phi = rbf_matrix(x, x, 3.0, "gaussian")
        fit = fit_surrogate(phi, prefs, sigma=1000.0, lam=1e-6)
        assert all(satisfied(phi @ fit.beta, prefs, 1000.0, fit.slacks)), trial


def test_qp_solution_on_well_separated_samples_needs_no_slack():
    rng = np.random.default_rng(0)
    grid = np.array([[i / 3, j / 3] for i in range(4) for j in range(4)])
    for trial in range(30):
        n = rng.integers(3, 12)
        x = grid[rng.choice(16, size=n, replace=False)]
        f = rng.random(n)  # a hidden ranking: every preference consistent with it
        prefs = []
        for k in range(1, n):
            j = int(rng.integers(0, k))
            pi = -1 if f[k] < f[j] else 1
            prefs.append(Preference(k, j, pi))
        phi = rbf_matrix(x, x, 3.0, "gaussian")
        fit = fit_surrogate(phi, prefs, sigma=1000.0, lam=1e-6)
        values = phi @ fit.beta
        assert all(satisfied(values, prefs, 1000.0)), trial
        assert np.all(fit.slacks < 1e-3)


def test_contradictory_preferences_are_absorbed_by_slacks():
    x = np.array([[0.1, 0.1], [0.9, 0.9]])
    prefs = [Preference(1, 0, -1), Preference(1, 0, 1)]  # both ways
    phi = rbf_matrix(x, x, 3.0, "gaussian")
    fit = fit_surrogate(phi, prefs, sigma=1.0, lam=1e-6)
    values = phi @ fit.beta
    assert all(satisfied(values, prefs, 1.0, fit.slacks))
    assert fit.slacks.sum() == pytest.approx(2.0, abs=1e-4)


def test_comparable_answers_bound_the_difference():
    x = np.array([[0.2, 0.3], [0.7, 0.6], [0.4, 0.9]])
    prefs = [Preference(1, 0, 0), Preference(2, 0, -1)]
    phi = rbf_matrix(x, x, 3.0, "inverse_quadratic")
    fit = fit_surrogate(phi, prefs, sigma=1.0, lam=1e-6)
    v = phi @ fit.beta
    assert abs(v[1] - v[0]) <= 1.0 + 1e-6 and v[2] <= v[0] - 1.0 + 1e-6


def test_highs_fallback_when_osqp_answer_is_wrong(monkeypatch):
    def broken(phi, prefs, lam_n, a, lo, hi, tol=1e-9):
        return np.zeros(a.shape[1])  # violates every strict preference
    monkeypatch.setattr(surrogate_mod, "_solve_osqp", broken)
    x = np.array([[0.1, 0.2], [0.8, 0.3], [0.5, 0.9]])
    prefs = [Preference(1, 0, -1), Preference(2, 1, 1)]
    phi = rbf_matrix(x, x, 3.0, "gaussian")
    fit = fit_surrogate(phi, prefs, sigma=1000.0, lam=1e-6)
    assert fit.solver == "highs"
    assert all(satisfied(phi @ fit.beta, prefs, 1000.0))


def test_exploration_is_zero_at_samples_and_positive_elsewhere():
    samples = np.array([[0.1, 0.1], [0.5, 0.8], [0.9, 0.3]])
    z = exploration(samples, samples, best=1, n_max=16)
    assert np.all(z == 0.0)
    others = np.random.default_rng(1).random((500, 2))
    assert np.all(exploration(others, samples, best=1, n_max=16) > 0.0)


@pytest.mark.parametrize("corner", [(10.0, 40.0), (100.0, 200.0), (10.0, 200.0)])
def test_never_proposes_a_sampled_point_even_with_the_optimum_on_a_corner(corner):
    def f(x):
        return abs(x[0] - corner[0]) / 90 + abs(x[1] - corner[1]) / 160

    for seed in range(6):
        r = minimize_by_preference(oracle(f), BOX, max_evals=30, seed=seed)
        u = np.array(r.optimizer.x)
        d = np.sqrt(((u[:, None, :] - u[None, :, :]) ** 2).sum(-1))
        d[np.diag_indices(len(u))] = np.inf
        assert d.min() >= HYPERPARAMETERS["min_distance"][0] * (1 - 1e-9), seed
        assert f(r.best) < 0.1


def test_exact_oracle_on_a_convex_bowl_approaches_the_optimum():
    gaps = [bowl(minimize_by_preference(oracle(bowl), BOX, max_evals=16, seed=s).best) for s in range(8)]
    assert np.median(gaps) < 0.005
    # the same seeds with more answers (an earlier form compared 4 seeds here with 8 above)
    gaps30 = [bowl(minimize_by_preference(oracle(bowl), BOX, max_evals=30, seed=s).best) for s in range(8)]
    assert np.median(gaps30) <= np.median(gaps) + 1e-9


def test_ask_tell_protocol_and_budget():
    opt = PreferenceOptimizer(BOX, max_evals=3, seed=0)
    with pytest.raises(OptimizerError, match="ask"):
        opt.tell(1)
    x0 = opt.best  # the reference is known before any ask
    assert opt.remaining == 2 and opt.n_evals == 1
    c = opt.ask()
    assert np.array_equal(opt.ask(), c) and not np.array_equal(c, x0)  # idempotent until told
    assert np.array_equal(opt.best, x0) and opt.remaining == 2
    for bad in (3, -3, 0.5, "a", True, None):
        with pytest.raises(OptimizerError, match="must be"):
            opt.tell(bad)
    opt.tell(-1)
    assert np.allclose(opt.best, c)  # two sets, one answer: the model follows it
    opt.ask()
    opt.tell(1)
    assert opt.remaining == 0
    with pytest.raises(OptimizerError, match="budget"):
        opt.ask()
    assert [h.pi for h in opt.history] == [-1, 1]
    with pytest.raises(OptimizerError, match="low < high"):
        PreferenceOptimizer([[1, 0]])
    with pytest.raises(OptimizerError, match="unknown hyperparameters"):
        PreferenceOptimizer(BOX, gama=2)


def test_the_first_ask_is_repeatable_and_remaining_counts_comparisons():
    opt = PreferenceOptimizer(BOX, max_evals=16, seed=1)
    assert opt.remaining == 15
    x0 = opt.best
    first = opt.ask()
    assert np.array_equal(opt.ask(), first) and np.array_equal(opt.best, x0)
    assert opt.remaining == 15  # the pending comparison is one of the 15
    # the old loop (an ask before the loop) still asks the same 15 comparisons
    a, b = PreferenceOptimizer(BOX, max_evals=8, seed=4), PreferenceOptimizer(BOX, max_evals=8, seed=4)
    a.ask()
    told = 0
    while a.remaining:
        ca, cb = a.ask(), b.ask()
        assert np.array_equal(ca, cb)
        a.tell(oracle(bowl)(ca, a.best)); b.tell(oracle(bowl)(cb, b.best)); told += 1
    assert told == 7 and np.array_equal(a.best, b.best)


@pytest.mark.parametrize("bad", [np.True_, np.False_, np.array(1), np.array([1]), 1 + 0j, 1.0, True, "1"])
def test_tell_accepts_integers_only(bad):
    opt = PreferenceOptimizer(BOX, max_evals=4, seed=0)
    opt.ask()
    with pytest.raises(OptimizerError, match="must be"):
        opt.tell(bad)
    assert opt.prefs == [] and opt.pending is not None  # nothing was recorded
    opt.tell(np.int64(-1))  # a numpy integer is an integer
    assert opt.prefs[-1].pi == -1 and type(opt.prefs[-1].pi) is int


@pytest.mark.parametrize("setting", [
    {"gamma": float("inf")}, {"gamma": float("nan")}, {"gamma": -1.0}, {"delta": float("inf")},
    {"n_initial": 0}, {"n_initial": 1.5}, {"n_initial": True},
    {"pso_swarm": 0}, {"pso_iters": -1}, {"pso_iters": 2.5},
    {"thetas": []}, {"thetas": [1.0, -2.0]}, {"thetas": "abc"}, {"amplitudes": []}, {"taus": [0.0]},
    {"recalibrate_at": [0]}, {"recalibrate_at": 9}, {"min_accuracy": 0.3}, {"retest_share": 2.0}, {"disbelief": 0.7},
    {"rbf": "cubic"}, {"sigma": float("inf")}, {"lam": 0},
])
def test_every_setting_is_validated(setting):
    with pytest.raises(OptimizerError):
        PreferenceOptimizer(BOX, max_evals=16, seed=0, **setting)


def test_from_state_refuses_a_design_or_gamma_that_cannot_be_resumed():
    opt = PreferenceOptimizer(BOX, max_evals=8, seed=0)
    opt.ask()
    opt.tell(1)
    state = json.loads(json.dumps(opt.state_dict()))
    for mutate in (lambda s: s.update(design=[[0.1, 0.2, 0.3]] * 3),  # 3-D design in a 2-D box
                   lambda s: s.update(gamma=-3.0), lambda s: s.update(gamma=0.0),
                   lambda s: s.update(design=[]), lambda s: s.update(design=[[1.5, 0.2]] * 3),
                   lambda s: s.update(pending=True), lambda s: s.update(best_index=0.0),
                   lambda s: s.update(prefs=[[1, 0, 3]]), lambda s: s.update(prefs=[[1, 1, 1]]),
                   lambda s: s["hyperparameters"].update(pso_iters=-1)):
        s = json.loads(json.dumps(state))
        mutate(s)
        with pytest.raises(OptimizerError, match="corrupt"):
            PreferenceOptimizer.from_state(s)
    again = PreferenceOptimizer.from_state(state)
    assert np.array_equal(again.ask(), opt.ask())


def test_state_round_trip_is_exact_and_resumes_identically():
    compare = oracle(bowl)
    a = PreferenceOptimizer(BOX, max_evals=14, seed=3)
    for _ in range(9):
        a.tell(compare(a.ask(), a.best))
    state = json.loads(json.dumps(a.state_dict()))
    b = PreferenceOptimizer.from_state(state)
    assert json.dumps(b.state_dict(), sort_keys=True) == json.dumps(a.state_dict(), sort_keys=True)
    while a.remaining:
        ca, cb = a.ask(), b.ask()
        assert np.array_equal(ca, cb)
        a.tell(compare(ca, a.best))
        b.tell(compare(cb, b.best))
    assert np.array_equal(a.best, b.best)


def test_corrupt_state_is_refused_clearly():
    opt = PreferenceOptimizer(BOX, seed=0)
    opt.ask()
    state = opt.state_dict()
    for mutate in (lambda s: s.pop("x"), lambda s: s.update(best_index=7), lambda s: s.update(version=99),
                   lambda s: s.update(prefs=[[0, 5, 1]]), lambda s: s.update(x=[[2.0, 0.5]])):
        s = json.loads(json.dumps(state))
        mutate(s)
        with pytest.raises(OptimizerError):
            PreferenceOptimizer.from_state(s)


def test_surrogate_and_acquisition_on_a_grid():
    r = minimize_by_preference(oracle(bowl), BOX, max_evals=10, seed=0)
    m, d = np.meshgrid(np.linspace(10, 100, 30), np.linspace(40, 200, 30))
    grid = np.column_stack([m.ravel(), d.ravel()])
    f = r.optimizer.surrogate(grid)
    a = r.optimizer.acquisition(grid)
    assert f.shape == a.shape == (900,) and np.all(np.isfinite(a))
    # the learnt surrogate is lower near the optimum than at the far corner
    assert r.optimizer.surrogate([[70, 60]])[0] < r.optimizer.surrogate([[10, 200]])[0]


# ----- answers that may be wrong -----------------------------------------------------------------
def _samples_and_prefs(consistent: bool, ties: bool = False):
    rng = np.random.default_rng(5)
    x = rng.random((12, 2))
    f = ((x - 0.4) ** 2).sum(axis=1)
    prefs = []
    for k in range(1, 12):
        for j in range(k):
            if rng.random() < 0.4:
                if ties and abs(f[k] - f[j]) < 0.03:
                    pi = 0
                else:
                    pi = -1 if f[k] < f[j] else 1
                if not consistent:
                    pi = int(rng.choice([-1, 1]))
                prefs.append(Preference(k, j, pi))
    return x, prefs


def test_the_noise_level_is_estimated_from_the_answers():
    from wander.optimizer.preference_model import best_posterior

    amps = HYPERPARAMETERS["amplitudes"][0]
    x, exact = _samples_and_prefs(consistent=True)
    _, coin = _samples_and_prefs(consistent=False)
    a_exact = best_posterior(x, exact, (3.0,), "gaussian", amps, (0.0,)).amplitude
    a_coin = best_posterior(x, coin, (3.0,), "gaussian", amps, (0.0,)).amplitude
    assert a_exact > 2 * a_coin  # consistent answers: the function is large against the noise


def test_ties_are_their_own_observation():
    from wander.optimizer.preference_model import best_posterior, fit_posterior

    x, prefs = _samples_and_prefs(consistent=True, ties=True)
    tied = [p for p in prefs if p.pi == 0]
    assert tied
    post = best_posterior(x, prefs, (3.0,), "gaussian", (4.0,), HYPERPARAMETERS["taus"][0])
    assert post.tau > 0
    believed = post.answer_probabilities(tied)
    for p, prob in zip(tied, believed):  # a tie is a likely answer on its pair: the two are close
        assert prob > 0.3 and abs(post.f[p.i] - post.f[p.j]) < 2 * post.tau
    strict = fit_posterior(x, [p for p in prefs if p.pi != 0], 3.0, "gaussian", 4.0, 0.0)
    assert np.mean([abs(post.f[p.i] - post.f[p.j]) for p in tied]) < np.mean(
        [abs(strict.f[p.i] - strict.f[p.j]) for p in tied])


def _liar(f, lie_from: int):
    """Truthful, except that once (from comparison lie_from on) it says a
    clearly worse candidate is preferred."""
    state = {"lied": None}

    def compare(opt, c, b):
        h = len(opt.prefs)
        if state["lied"] is None and h >= lie_from and f(c) > f(b) + 0.02:
            state["lied"] = h
            return -1
        return -1 if f(c) < f(b) else 1
    return compare, state


def test_one_wrong_answer_does_not_promote_a_point_the_other_answers_contradict():
    x, prefs = _samples_and_prefs(consistent=True)
    f = ((x - 0.4) ** 2).sum(axis=1)
    best, bad = int(np.argmin(f)), int(np.argmax(f))
    # The model's choice stands against an answer only while a re-test can follow (issue 33): these
    # hand-made answers compare most sets several times, so the re-test budget is the whole session's.
    # Issue 27: whether the model believes every answer (disbelief 0: always, as GLISp) changes how it
    # asks, not what it recommends: x* following the last answer was a random walk under wrong answers.
    for disbelief, trusting in ((0.5, False), (0.0, True)):
        opt = PreferenceOptimizer([[0.0, 1.0], [0.0, 1.0]], max_evals=40, seed=0, disbelief=disbelief,
                                  retest_share=1.0)
        opt.design[0] = x[0]
        opt.x = [u.copy() for u in x]
        opt.prefs = prefs + [Preference(bad, best, -1)]  # the worst set "preferred" to the best, once
        assert not np.array_equal(opt.best, x[bad])
        assert opt.trusting == trusting
        assert opt.doubt is not None and opt.doubt.retest  # said, and asked again
    opt = PreferenceOptimizer([[0.0, 1.0], [0.0, 1.0]], max_evals=40, seed=0, disbelief=0.5, retest_share=1.0)
    opt.design[0] = x[0]
    opt.x, opt.prefs = [u.copy() for u in x], prefs + [Preference(bad, best, -1)]
    pick = next(k for k in range(len(x)) if np.array_equal(opt.best, x[k]))
    assert f[pick] <= np.sort(f)[2]  # the model's pick is one of the three best sets


def test_a_conflict_is_re_tested_and_shown_as_a_re_test():
    seen = 0
    for seed in range(6):
        opt = PreferenceOptimizer(BOX, max_evals=16, seed=seed, retest_share=0.15, min_accuracy=0.6, disbelief=0.5)
        compare, _ = _liar(bowl, lie_from=5)
        while opt.remaining:
            n = len(opt.x)
            c = opt.ask()
            if opt.retest:  # a set already compared, no new sample
                assert len(opt.x) == n
                assert any(np.allclose(c, h.candidate) or np.allclose(c, h.best) for h in opt.history)
            opt.tell(compare(opt, c, opt.best))
        flags = [h.retest for h in opt.history]
        seen += sum(flags)
        assert sum(flags) <= opt.retest_budget
        u = np.array(opt.x)
        assert len(u) == 16 - sum(flags)  # a re-test adds no sample
    assert seen > 0


def test_schedules_scale_with_the_budget_when_asked():
    auto = {"n_initial": None, "recalibrate_at": None}
    small, large = PreferenceOptimizer(BOX, max_evals=16, **auto), PreferenceOptimizer(BOX, max_evals=31, **auto)
    assert small.n_initial == 6 and small.recalibrate_at == (9, 12)  # the defaults' values at 16
    assert large.n_initial == 12 and large.recalibrate_at == (18, 24)
    fixed = PreferenceOptimizer(BOX, max_evals=31)
    assert fixed.n_initial == 6 and fixed.recalibrate_at == (9, 12)  # the defaults (measured better at 31)
    assert PreferenceOptimizer(BOX, max_evals=31, retest_share=0.15).max_retests > PreferenceOptimizer(
        BOX, max_evals=16, retest_share=0.15).max_retests
    assert PreferenceOptimizer(BOX, max_evals=3).n_initial == 3


def test_the_optimum_region_narrows_with_answers_and_holds_the_recommendation():
    opt = PreferenceOptimizer(BOX, max_evals=16, seed=0)
    assert opt.optimum_region() == [(10.0, 100.0), (40.0, 200.0)]
    while opt.remaining:
        opt.tell(oracle(bowl)(opt.ask(), opt.best))
    region = opt.optimum_region()
    width = [hi - lo for lo, hi in region]
    assert width[0] * width[1] < 0.9 * 90 * 160
    assert all(lo <= v <= hi for v, (lo, hi) in zip(opt.best, region))
    p = opt.optimum_probability(opt.from_unit(np.array(opt.x)))
    # the lowest posterior mean (the recommendation) is among the likeliest optima of the draws
    assert p.sum() == pytest.approx(1.0) and p[opt.best_index] >= 0.5 * p.max()
    # asking for the region does not touch the proposals' random stream
    twin = PreferenceOptimizer.from_state(json.loads(json.dumps(opt.state_dict())))
    assert twin.rng.bit_generator.state == opt.rng.bit_generator.state


def test_hyperparameters_a_request_can_set_are_bounded_and_so_is_the_work_of_one_ask():
    from wander.optimizer.preference_optimizer import MAX_PSO_EVALUATIONS, OptimizerError, PreferenceOptimizer

    box = [(20.0, 150.0), (20.0, 200.0)]
    for hp, said in [({"pso_swarm": 200_000}, "pso_swarm must lie in"),
                     ({"pso_swarm": 400, "pso_iters": 1000}, f"at most {MAX_PSO_EVALUATIONS}"),
                     ({"thetas": [1.0] * 1000}, "at most 32 values"),
                     ({"gamma": 1e9}, "gamma must lie in"),
                     ({"recalibrate_at": [10 ** 9]}, "recalibrate_at must lie in")]:
        with pytest.raises(OptimizerError, match=said):
            PreferenceOptimizer(box, **hp)
    PreferenceOptimizer(box, pso_swarm=400, pso_iters=100)  # 40,000: allowed


def _winner(opt, pi, a, b):
    return b if pi == -1 else a


@pytest.mark.parametrize("seed", range(8))
def test_the_best_is_the_set_just_preferred_or_the_optimizer_says_why_and_asks_again(seed):
    """Issue 33: after every answer the best is the set it preferred (kept on
    "same"), or ``doubt`` names the answer, what favours the model's choice,
    and the re-test it asks next; A of every comparison is the best shown
    before it; the result is a set the person preferred."""
    rng = np.random.default_rng(seed)
    opt = PreferenceOptimizer(BOX, max_evals=16, seed=seed)
    shown = opt.best
    doubts = retests_after_doubt = 0
    while opt.remaining:
        a = opt.best
        assert np.allclose(a, shown)  # A is the best shown after the last answer
        b = opt.ask()
        pi = int(rng.choice([-1, 0, 1], p=[0.45, 0.1, 0.45]))  # a person answering at random
        opt.tell(pi)
        shown = opt.best
        preferred = _winner(opt, pi, a, b)
        d = opt.doubt
        if np.allclose(shown, preferred):
            assert d is None
            continue
        doubts += 1
        assert d is not None and d.answer == len(opt.prefs)
        assert np.allclose(d.preferred, preferred) and np.allclose(d.best, shown)
        words = d.words(lambda p: f"({p[0]:.1f}, {p[1]:.1f})")
        assert f"doubts answer {d.answer}" in words and f"({preferred[0]:.1f}, {preferred[1]:.1f})" in words
        if d.retest:
            assert np.allclose(opt.ask(), preferred) and opt.retest  # the two again, the person decides
            retests_after_doubt += 1
    ever = [np.asarray(_winner(opt, h.pi, h.best, h.candidate)) for h in opt.history if h.pi != 0]
    assert any(np.allclose(opt.best, w) for w in ever) or np.allclose(opt.best, opt.from_unit(opt.x[0]))
    assert retests_after_doubt <= opt.retest_budget


def test_a_pair_asked_twice_ends_with_the_person_followed_or_the_model_saying_why():
    # Issue 27: the model's choice may stand against a twice-given answer (its other answers outweigh
    # them), but never silently: either the best is the set the person preferred twice, or the doubt
    # says that there are no more re-tests of the two and what the model keeps.
    opt = PreferenceOptimizer(BOX, max_evals=16, seed=4)
    rng = np.random.default_rng(4)  # random answers that make it doubt answer 14 (found by search)
    for _ in range(14):
        opt.ask()
        opt.tell(-1 if rng.random() < 0.5 else 1)
        d = opt.doubt
        if d is not None and d.retest:
            winner = opt.ask()  # the re-test: the person keeps the answer the model doubted
            opt.tell(-1)
            d = opt.doubt
            assert np.allclose(opt.best, winner) and d is None or (
                d is not None and not d.retest and "no more re-tests of these two" in d.words(str))
            return
    raise AssertionError("no doubted answer in this run")


def test_with_no_re_test_left_the_models_choice_stands_and_says_why():
    """The same wrong answer as the last of the budget: nothing can ask again, so the model's choice
    stands (the other answers contradict this one), and the doubt says so."""
    x, prefs = _samples_and_prefs(consistent=True)
    f = ((x - 0.4) ** 2).sum(axis=1)
    best, bad = int(np.argmin(f)), int(np.argmax(f))
    opt = PreferenceOptimizer([[0.0, 1.0], [0.0, 1.0]], max_evals=len(prefs) + 2, seed=0, disbelief=0.5,
                              retest_share=1.0)
    opt.design[0] = x[0]
    opt.x = [u.copy() for u in x]
    opt.prefs = prefs + [Preference(bad, best, -1)]
    assert opt.remaining == 0
    assert not np.array_equal(opt.best, x[bad])
    assert opt.doubt is not None and not opt.doubt.retest and "no more re-tests of these two" in opt.doubt.words(str)
