"""Tuning sessions: the event log, trials, replay, idempotent answers, undo, abandon, profiles."""

import time

import numpy as np
import pytest

from wander.bus.errors import RequestRejected
from wander.bus.messages import AdmittanceParams, Profile
from wander.optimizer.profiles import ProfileStore
from wander.optimizer.session import TuningSession, latest_open_session, read_events

BOX = [[10.0, 100.0], [40.0, 200.0]]


def cost(x):
    return ((x[0] - 70) / 90) ** 2 + ((x[1] - 60) / 160) ** 2


def answer_for(s: TuningSession) -> int:
    a, b = s.point("A"), s.point("B")
    return -1 if cost(b) < cost(a) else 1


MIN_TRIAL_S = 5.0


def params(x) -> AdmittanceParams:
    return AdmittanceParams(M=x[0], D=x[1], Jz=0.33 * x[0], Dz=0.33 * x[1], eta=0.7)


def walk(s: TuningSession, now: float) -> None:
    """Both sets of the open comparison on the robot for the minimum time, ending at ``now``."""
    s.record_apply("A", params(s.point("A")), now - 2 * MIN_TRIAL_S)
    s.record_apply("B", params(s.point("B")), now - MIN_TRIAL_S)


def answer(s: TuningSession, answer_id: str, iteration: int, pi: int) -> bool:
    """An answer after both sets were walked (as a console does)."""
    now = time.time()
    if iteration == s.iteration + 1 and answer_id not in s.seen_ids and s.optimizer.candidate is not None:
        walk(s, now)
    return s.answer(answer_id, iteration, pi, now, MIN_TRIAL_S)


def new(tmp_path, **kw):
    return TuningSession.create(tmp_path, "s01", 70.0, 1.75, BOX, kw.pop("max_evals", 8), kw.pop("seed", 0), kw)


def test_replay_rebuilds_the_same_session(tmp_path):
    s = new(tmp_path)
    for k in range(4):
        answer(s, f"id{k}", k + 1, answer_for(s))
    r = TuningSession.replay(s.path)
    assert r.iteration == 4
    assert r.point("A") == s.point("A") and r.point("B") == s.point("B")
    assert [a.answer_id for a in r.answers] == ["id0", "id1", "id2", "id3"]


def test_an_answer_id_is_applied_once(tmp_path):
    s = new(tmp_path)
    pi = answer_for(s)
    assert answer(s, "x1", 1, pi)
    assert not answer(s, "x1", 1, pi)  # retried after a lost reply
    assert s.iteration == 1
    assert sum(e["type"] == "answer" for e in read_events(s.path)) == 1
    with pytest.raises(RequestRejected, match="comparison 2 is open"):
        answer(s, "x2", 5, 1)


def test_undo_restores_the_previous_comparison(tmp_path):
    s = new(tmp_path)
    answer(s, "a1", 1, answer_for(s))
    b2 = s.point("B")
    answer(s, "a2", 2, -1)
    s.undo()
    assert s.iteration == 1 and s.point("B") == b2
    answer(s, "a3", 2, 1)
    r = TuningSession.replay(s.path)
    assert [a.answer_id for a in r.answers] == ["a1", "a3"]
    # an undone id stays spent: a late retry of it is not applied again
    assert not answer(r, "a2", 3, -1)


def test_finish_and_resume_rules(tmp_path):
    s = new(tmp_path, max_evals=3)
    assert latest_open_session(tmp_path) == s.path
    answer(s, "1", 1, answer_for(s))
    answer(s, "2", 2, answer_for(s))
    with pytest.raises(RequestRejected, match="every comparison"):
        s.point("B")
    best = s.finish()
    assert best == s.point("A")
    assert latest_open_session(tmp_path) is None
    with pytest.raises(RequestRejected, match="finished"):
        answer(s, "3", 3, 1)


def test_a_torn_last_line_is_ignored(tmp_path):
    s = new(tmp_path)
    answer(s, "1", 1, answer_for(s))
    with open(s.path, "a") as fh:
        fh.write('{"type": "answer", "answer_id": "2", "it')
    assert TuningSession.replay(s.path).iteration == 1


def test_bad_hyperparameters_write_no_log(tmp_path):
    with pytest.raises(Exception, match="unknown hyperparameters"):
        new(tmp_path, gama=3)
    assert not list(tmp_path.glob("*.jsonl"))


def test_profiles_and_population_prior(tmp_path):
    store = ProfileStore(tmp_path / "profiles")
    assert store.prior_point(70, BOX) is None
    for i, (mass, m) in enumerate([(50, 45), (70, 65), (90, 85), (60, 55)]):
        store.save(Profile(subject=f"s{i}", body_mass_kg=mass, height_m=1.7, date="2026-12-13",
                           params=AdmittanceParams(M=m, D=60 + i, Jz=0.33 * m, Dz=20, eta=0.7), session_id="x"))
    assert [p.subject for p in store.all()] == ["s0", "s1", "s2", "s3"]
    m, d = store.prior_point(80, BOX)
    assert m == pytest.approx(75.0) and d == pytest.approx(61.5)
    assert store.prior_point(500, BOX)[0] == 100.0  # clipped to the bounds
    s = TuningSession.create(tmp_path, "new", 80, 1.8, BOX, 6, 0, {}, first_point=[m, d])
    assert np.allclose(s.point("A"), [m, d])


def test_re_tests_are_recorded_and_replayed(tmp_path):
    rng = np.random.default_rng(2)
    found = False
    for seed in range(8):
        s = new(tmp_path / str(seed), max_evals=16, seed=seed, retest_share=0.15, disbelief=0.5)
        for k in range(15):
            pi = answer_for(s)
            if rng.random() < 0.3:  # a person who often answers wrong
                pi = -pi
            answer(s, f"id{k}", k + 1, pi)
        flags = [a.retest for a in s.answers]
        if any(flags):
            found = True
            r = TuningSession.replay(s.path)
            assert [a.retest for a in r.answers] == flags
            assert [(a.a, a.b) for a in r.answers] == [(a.a, a.b) for a in s.answers]
            k = flags.index(True)  # a re-test's B is a set tried before
            tried = {tuple(p) for a in s.answers[:k] for p in (a.a, a.b)}
            assert tuple(s.answers[k].b) in tried
            break
    assert found


def test_an_answer_needs_both_sets_for_the_minimum_time(tmp_path):
    s = new(tmp_path)
    t = time.time()
    with pytest.raises(RequestRejected, match="set A has not run.*set B has not run"):
        s.answer("x", 1, 1, t, MIN_TRIAL_S)
    s.record_apply("A", params(s.point("A")), t)
    s.record_apply("B", params(s.point("B")), t + 6.0)
    with pytest.raises(RequestRejected, match=r"set B still needs 3.8 s \(it ran 1.2 s of 5 s\)"):
        s.answer("x", 1, 1, t + 7.2, MIN_TRIAL_S)
    assert s.answer("x", 1, 1, t + 11.0, MIN_TRIAL_S)
    judged = s.answers[0].trials
    assert (judged["A"].applied_at, judged["A"].ended_at) == (t, t + 6.0)
    assert (judged["B"].applied_at, judged["B"].ended_at) == (t + 6.0, t + 11.0)  # the answer ended it
    assert s.running is None and s.open_trials() == []  # the next comparison starts from nothing
    r = TuningSession.replay(s.path)
    assert r.answers[0].trials == judged


def test_a_restart_discards_the_open_comparisons_trials(tmp_path):
    s = new(tmp_path)
    t = time.time()
    s.record_apply("A", params(s.point("A")), t)
    s.record_apply("B", params(s.point("B")), t + 6.0)  # B interrupted by the "restart"
    r = TuningSession.replay(s.path)
    gone = r.discard_open("the optimizer restarted")
    assert [g.which for g in gone] == ["A", "B"] and gone[-1].ended_at is None
    with pytest.raises(RequestRejected, match="set A has not run"):
        r.answer("x", 1, 1, t + 20.0, MIN_TRIAL_S)
    assert TuningSession.replay(s.path).open_trials() == []


def test_abandon_closes_without_a_result(tmp_path):
    s = new(tmp_path)
    answer(s, "1", 1, answer_for(s))
    s.abandon()
    assert latest_open_session(tmp_path) is None
    assert TuningSession.replay(s.path).abandoned
    with pytest.raises(RequestRejected, match="abandoned"):
        answer(s, "2", 2, 1)


def test_a_profile_keeps_its_history(tmp_path):
    store = ProfileStore(tmp_path / "profiles")
    first = Profile(subject="s1", body_mass_kg=70, height_m=1.7, date="2026-01-01", params=params([50, 80]),
                    session_id="one")
    assert store.save(first) is None
    previous = store.save(first.model_copy(update={"date": "2026-02-01", "params": params([60, 90]), "session_id": "two"}))
    assert previous.session_id == "one"
    p = store.get("s1")
    assert p.params.M == 60 and [(h.session_id, h.params.M) for h in p.history] == [("one", 50), ("two", 60)]
