"""Graded answers (A much better / A better / same / B better / B much
better): the ordinal likelihood, the optimizer, the bench's graded oracle and
the consoles' words."""

import math

import numpy as np
import pytest
from scipy.special import ndtr

from wander.optimizer.preference_model import AnswerLikelihood, answer_bounds
from wander.optimizer.preference_optimizer import OptimizerError, PreferenceOptimizer


def _log_lik(d, pi, tau, kappa=math.inf):
    return AnswerLikelihood(pi, tau, kappa)(d)


def test_the_five_answers_partition_the_felt_difference_and_plain_answers_are_unchanged():
    d = np.linspace(-4, 4, 33)
    for tau, kappa in ((0.0, 1.0), (0.5, 1.5), (0.25, 3.0)):
        p = sum(np.exp(_log_lik(d, np.full_like(d, a), tau, kappa)[0]) for a in (-2, -1, 0, 1, 2))
        if tau == 0.0:  # no ties: 0 has no mass, the four others make the whole
            p = p - np.exp(_log_lik(d, np.zeros_like(d), tau, kappa)[0])
        assert np.allclose(p, 1.0, atol=1e-9)
    # without grades, -1 / +1 are the probit of eq. 6 as before: Phi(-tau - d), Phi(d - tau)
    assert np.allclose(np.exp(_log_lik(d, -np.ones_like(d), 0.5)[0]), ndtr(-0.5 - d))
    assert np.allclose(np.exp(_log_lik(d, np.ones_like(d), 0.5)[0]), ndtr(d - 0.5))
    lo, hi = answer_bounds(np.array([-2, -1, 0, 1, 2]), 0.5, 1.5)
    assert list(lo) == [-math.inf, -1.5, -0.5, 0.5, 1.5] and list(hi) == [-1.5, -0.5, 0.5, 1.5, math.inf]


@pytest.mark.parametrize("answer", [-2, -1, 1, 2])
def test_the_ordinal_likelihood_s_derivatives_are_its_slopes(answer):
    d, step = np.linspace(-3, 3, 13), 1e-5
    pi = np.full_like(d, answer)
    ll, g, h = _log_lik(d, pi, 0.25, 1.25)
    up, down = _log_lik(d + step, pi, 0.25, 1.25), _log_lik(d - step, pi, 0.25, 1.25)
    assert np.allclose(g, (up[0] - down[0]) / (2 * step), atol=1e-5)
    assert np.allclose(h, (up[1] - down[1]) / (2 * step), atol=1e-4)


def test_the_optimizer_takes_graded_answers_and_a_much_better_set_weighs_more():
    opt = PreferenceOptimizer([[0, 1], [0, 1]], max_evals=10, seed=0)
    opt.ask()
    with pytest.raises(OptimizerError, match="graded"):
        opt.tell(3)
    opt.tell(-2)
    assert opt.prefs[-1].pi == -2 and opt.state_dict()["prefs"][-1][2] == -2
    twin = PreferenceOptimizer.from_state(opt.state_dict())
    assert np.array_equal(twin.best, opt.best)
    # the same comparison answered "B better" or "B much better": the graded answer makes the gap larger
    gaps = {}
    for a in (-1, -2):
        o = PreferenceOptimizer([[0, 1], [0, 1]], max_evals=10, seed=0)
        for answer in (a, 1, 1):
            o.ask()
            o.tell(answer)
        post = o.posterior()
        gaps[a] = post.f[1] - post.f[0]
    assert gaps[-2] < gaps[-1] < 0


def test_the_graded_oracle_says_much_beyond_its_width_with_the_same_signs():
    from wander.evaluation.bench.pbo import MUCH_WIDTH, Oracle

    f = lambda x: float(x[0])  # noqa: E731
    plain, graded = Oracle(f, "wrong20", (0.0, 1.0), 3, 0.1), Oracle(f, "wrong20-graded", (0.0, 1.0), 3, 0.1)
    rng = np.random.default_rng(0)
    pairs = [(rng.random(1), rng.random(1)) for _ in range(400)]
    a = np.array([plain(x, y) for x, y in pairs])
    b = np.array([graded(x, y) for x, y in pairs])
    assert np.array_equal(np.sign(a), np.sign(b)) and set(np.abs(b)) == {1, 2}
    assert plain.wrong == graded.wrong and MUCH_WIDTH > 0.5


def test_the_consoles_know_the_graded_words():
    from wander.bus.messages import Answer
    from wander.consoles.tuning import ANSWER_WORD, GRADED_ANSWER_KEYS, parse_answers
    from wander.consoles.web.core import parse_answer

    assert parse_answer("A much") == 2 and parse_answer("B much") == -2 and parse_answer("A") == 1
    assert parse_answers("A+\nB+\nsame\n") == [2, -2, 0]
    assert [ANSWER_WORD[GRADED_ANSWER_KEYS[k]] for k in "12345"] == [
        "A much better", "A better", "same", "B better", "B much better"]
    assert Answer(answer_id="x", iteration=1, pi=-2).pi == -2
