"""Tuning sessions: the event log, replay, idempotent answers, undo, profiles."""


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


def new(tmp_path, **kw):
    return TuningSession.create(tmp_path, "s01", 70.0, 1.75, BOX, kw.pop("max_evals", 8), kw.pop("seed", 0), kw)


def test_replay_rebuilds_the_same_session(tmp_path):
    s = new(tmp_path)
    for k in range(4):
        s.answer(f"id{k}", k + 1, answer_for(s))
    r = TuningSession.replay(s.path)
    assert r.iteration == 4
    assert r.point("A") == s.point("A") and r.point("B") == s.point("B")
    assert [a.answer_id for a in r.answers] == ["id0", "id1", "id2", "id3"]


def test_an_answer_id_is_applied_once(tmp_path):
    s = new(tmp_path)
    pi = answer_for(s)
    assert s.answer("x1", 1, pi)
    assert not s.answer("x1", 1, pi)  # retried after a lost reply
    assert s.iteration == 1
    assert sum(e["type"] == "answer" for e in read_events(s.path)) == 1
    with pytest.raises(RequestRejected, match="comparison 2 is open"):
        s.answer("x2", 5, 1)


def test_undo_restores_the_previous_comparison(tmp_path):
    s = new(tmp_path)
    s.answer("a1", 1, answer_for(s))
    b2 = s.point("B")
    s.answer("a2", 2, -1)
    s.undo()
    assert s.iteration == 1 and s.point("B") == b2
    s.answer("a3", 2, 1)
    r = TuningSession.replay(s.path)
    assert [a.answer_id for a in r.answers] == ["a1", "a3"]
    # an undone id stays spent: a late retry of it is not applied again
    assert not r.answer("a2", 3, -1)


def test_finish_and_resume_rules(tmp_path):
    s = new(tmp_path, max_evals=3)
    assert latest_open_session(tmp_path) == s.path
    s.answer("1", 1, answer_for(s))
    s.answer("2", 2, answer_for(s))
    with pytest.raises(RequestRejected, match="every comparison"):
        s.point("B")
    best = s.finish()
    assert best == s.point("A")
    assert latest_open_session(tmp_path) is None
    with pytest.raises(RequestRejected, match="finished"):
        s.answer("3", 3, 1)


def test_a_torn_last_line_is_ignored(tmp_path):
    s = new(tmp_path)
    s.answer("1", 1, answer_for(s))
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
            s.answer(f"id{k}", k + 1, pi)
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
