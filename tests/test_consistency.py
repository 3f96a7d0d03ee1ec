"""The person's consistency: how often their answers disagree with the model,
estimated from the answers, with its interval; and when more comparisons are
unlikely to change the best."""

import numpy as np

from wander.optimizer.preference_model import CONSISTENCY_LEVEL, Consistency
from wander.optimizer.preference_optimizer import PreferenceOptimizer


def _bowl(x):
    return float((x[0] - 0.3) ** 2 + (x[1] - 0.6) ** 2)


def _run(noise: float, seed: int, evals: int = 31) -> PreferenceOptimizer:
    opt = PreferenceOptimizer([[0, 1], [0, 1]], max_evals=evals, seed=seed)
    rng = np.random.default_rng(100 + seed)
    while opt.remaining:
        x = opt.ask()
        felt = _bowl(x) - _bowl(opt.best) + noise * rng.standard_normal()
        opt.tell(-1 if felt < 0 else 1)
    return opt


def test_a_noisier_person_is_estimated_less_consistent():
    exact = [_run(0.0, s).consistency for s in range(4)]
    noisy = [_run(0.15, s).consistency for s in range(4)]
    assert all(isinstance(c, Consistency) and 0 <= c.low <= c.wrong_share <= c.high <= 1 for c in exact + noisy)
    assert np.median([c.wrong_share for c in noisy]) > 2 * np.median([c.wrong_share for c in exact])
    # a smooth model may doubt an exact answer now and then, a noisy person's far more often
    assert sum(c.disbelieved for c in noisy) > 2 * sum(c.disbelieved for c in exact)
    words = noisy[0].words()
    assert f"{100 * CONSISTENCY_LEVEL:.0f} % interval" in words and "wrong" in words


def test_consistency_waits_for_the_design_and_settled_is_offered_when_nothing_noticeable_is_left():
    opt = PreferenceOptimizer([[0, 1], [0, 1]], max_evals=31, seed=0)
    opt.ask()
    opt.tell(1)
    assert opt.consistency is None and opt.settled is None  # one answer tells nothing yet
    assert _run(0.1, 2).settled is None  # the budget is spent: nothing left to offer
    seen = []
    opt = PreferenceOptimizer([[0, 1], [0, 1]], max_evals=31, seed=2)
    rng = np.random.default_rng(2)
    while opt.remaining:
        x = opt.ask()
        opt.tell(-1 if _bowl(x) - _bowl(opt.best) + 0.1 * rng.standard_normal() < 0 else 1)
        seen.append(opt.settled)
    assert all(s is None for s in seen[: len(opt.design) - 1])
    offered = [s for s in seen if s is not None]
    assert offered and all(0 <= s < 0.1 for s in offered)
