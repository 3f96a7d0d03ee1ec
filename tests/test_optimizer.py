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
    gaps30 = [bowl(minimize_by_preference(oracle(bowl), BOX, max_evals=30, seed=s).best) for s in range(4)]
    assert np.median(gaps30) <= np.median(gaps) + 1e-9


def test_ask_tell_protocol_and_budget():
    opt = PreferenceOptimizer(BOX, max_evals=3, seed=0)
    with pytest.raises(OptimizerError, match="ask"):
        opt.tell(1)
    first = opt.ask()
    assert np.allclose(opt.best, first) and opt.remaining == 2
    c = opt.ask()
    assert np.array_equal(opt.ask(), c)  # idempotent until told
    for bad in (2, 0.5, "a", True, None):
        with pytest.raises(OptimizerError, match="must be -1"):
            opt.tell(bad)
    opt.tell(-1)
    assert np.allclose(opt.best, c)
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


def test_state_round_trip_is_exact_and_resumes_identically():
    compare = oracle(bowl)
    a = PreferenceOptimizer(BOX, max_evals=14, seed=3)
    a.ask()
    for _ in range(8):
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
