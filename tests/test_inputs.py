"""The one way to listen (wander.bus.inputs), in one real Zenoh session
(samples a session publishes reach its own subscribers): every input
bounded, parsed, handled and counted in one place; nothing escapes a drain."""

from __future__ import annotations

import logging
import threading
import time

import pytest

from wander.bus import messages as m
from wander.bus.errors import InputRejected, RejectKind, RequestRejected
from wander.bus.inputs import Fifo, Inputs, Latest
from wander.bus.contract import Keys
from wander.bus.session import open_session, request
from wander.config import ZenohConfig

K = Keys("inputs-test")
T = 1.7e9
# No sample is lost in one session; this bounds only a wait for a thread to
# take what is already queued, however busy the machine.
SETTLE_S = 10.0


@pytest.fixture
def session():
    s = open_session(ZenohConfig(mode="peer", listen=[], connect=[], multicast_scouting=False))
    yield s
    s.close()


@pytest.fixture
def inputs(session):
    with Inputs(session, K, name="test") as i:
        yield i


def wrench(seq: int) -> bytes:
    return m.Wrench(stamp=T + seq, seq=seq, force=m.Vector3(), torque=m.Vector3()).to_bytes()


def until(predicate, what: str):
    deadline = time.monotonic() + SETTLE_S
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.01)
    raise AssertionError(f"not within {SETTLE_S} s: {what}")


def counts(inputs: Inputs, label: str) -> dict:
    snap = inputs.counters.snapshot()
    return {t: snap[t].get(label, 0) for t in ("received", "accepted", "dropped_invalid", "dropped_stale")}


def test_a_subscription_drops_and_counts_the_too_large_the_invalid_the_refused_and_the_buggy(session, inputs, caplog):
    got = []

    def handler(w: m.Wrench) -> None:
        if w.seq == 3:
            raise InputRejected(RejectKind.STALE, "too old")
        if w.seq == 4:
            raise ZeroDivisionError("a bug")
        got.append(w.seq)

    inputs.subscribe(K.wrench, handler)
    for payload in (wrench(1), b"x" * (K.max_bytes(K.wrench) + 1), b'{"stamp": "soon"}', wrench(3), wrench(4),
                    wrench(5)):
        session.put(K.wrench, payload)
    with caplog.at_level(logging.ERROR):
        until(lambda: counts(inputs, "wrench")["received"] == 6, "six samples settled")
    assert got == [1, 5]  # and the drain lived on after the bug
    assert counts(inputs, "wrench") == {"received": 6, "accepted": 2, "dropped_invalid": 3, "dropped_stale": 1}
    assert "handler for wrench failed" in caplog.text


def test_a_receipt_is_the_wall_time_the_sample_left_its_queue(session, inputs):
    got = []
    inputs.subscribe(K.wrench, lambda w, at: got.append(at), with_receipt=True)
    before = time.time()
    session.put(K.wrench, wrench(1))
    until(lambda: got, "the sample")
    assert before <= got[0] <= time.time()


def test_latest_keeps_the_newest_and_drops_the_oldest_without_pushing_back(session, inputs):
    release, got = threading.Event(), []

    def slow(key: str, payload: bytes, received_ns: int) -> None:
        release.wait(SETTLE_S)
        got.append(m.Wrench.from_bytes(payload).seq)

    inputs.tap(f"{K.prefix}/sensor/*", "bus", slow, Latest(capacity=4, poll_s=0.01))
    session.put(K.wrench, wrench(0))
    time.sleep(0.2)  # the drain takes the first sample and holds it in the handler
    t0 = time.monotonic()
    for seq in range(1, 101):
        session.put(K.wrench, wrench(seq))
    assert time.monotonic() - t0 < SETTLE_S  # a full ring never made the publisher wait
    release.set()
    until(lambda: got and got[-1] == 100, "the newest sample")
    assert len(got) <= 1 + 4 + 1 and got[-4:] == [97, 98, 99, 100]


def test_a_tap_bounds_each_key_by_its_own_limit(session, inputs):
    got = []
    inputs.tap(f"{K.prefix}/**", "bus", lambda key, payload, ns: got.append(key))
    big = b"{" + b" " * 100_000 + b"}"
    session.put(K.session_state, big)  # within its 1 MiB bound
    session.put(K.wrench, big)  # over its 4 KiB bound
    until(lambda: counts(inputs, "bus")["received"] == 2, "both settled")
    assert got == [K.session_state] and counts(inputs, "bus")["dropped_invalid"] == 1


def test_a_mailbox_gives_what_came_parsed_and_counts_what_was_not(session, inputs):
    box = inputs.mailbox(K.wrench, queue=Fifo(16))
    for payload in (wrench(1), b"not json", wrench(2)):
        session.put(K.wrench, payload)
    taken: list = []
    until(lambda: taken.extend(box.take()) or len(taken) == 2, "two wrenches")
    assert [w.seq for w in taken] == [1, 2] and counts(inputs, "wrench")["dropped_invalid"] == 1
    assert box.take() == []


def test_a_queryable_answers_its_exact_key_only_and_rejects_with_a_reason(session, inputs):
    def answer(req: m.TareRequest) -> m.TareReply:
        if req.samples == 2:
            raise RequestRejected("not now")
        if req.samples == 3:
            return m.TareRequest(samples=3)  # a bug: not the channel's reply
        return m.TareReply(force=m.Force(), torque=m.Torque(), samples=req.samples + 10)

    inputs.serve(K.tare, answer)  # the request's model and the reply's are the channel's
    assert request(session, K.tare, m.TareRequest(samples=1), m.TareReply).samples == 11
    with pytest.raises(RequestRejected, match="not now"):
        request(session, K.tare, m.TareRequest(samples=2), m.TareReply)
    with pytest.raises(RequestRejected, match="replies TareReply, not TareRequest"):
        request(session, K.tare, m.TareRequest(samples=3), m.TareReply)
    with pytest.raises(RequestRejected, match="samples"):
        request(session, K.tare, m.TareRequest.model_construct(samples=0), m.TareReply)  # invalid: ge=1
    with pytest.raises(RequestRejected, match="answers only a query on exactly"):
        request(session, f"{K.prefix}/admittance/*", m.TareRequest(samples=1), m.TareReply)


def test_a_model_other_than_the_channels_is_refused_where_it_is_declared(inputs):
    with pytest.raises(ValueError, match="carries Wrench"):
        inputs.subscribe(K.wrench, print, model=m.Odometry)
    with pytest.raises(ValueError, match="not a channel of the contract"):
        inputs.subscribe("rt/cmd_vel", print)  # a foreign key names its decoder


def test_a_channel_counts_under_its_keys_attribute_name(session, inputs):
    inputs.subscribe(K.odom, lambda o: None)
    session.put(K.odom, m.Odometry(stamp=T, seq=1, x=0, y=0, yaw=0, vx=0, vy=0, wz=0).to_bytes())
    until(lambda: counts(inputs, "odom")["accepted"] == 1, "the odometry, counted as odom")


def test_liveliness_tells_tokens_there_before_and_coming_and_going(session, inputs):
    first = session.liveliness().declare_token(K.alive("one"))
    seen: list[tuple[str, bool]] = []
    inputs.liveliness(K.alive("*"), lambda key, alive: seen.append((key, alive)))
    until(lambda: (K.alive("one"), True) in seen, "the token there before")
    second = session.liveliness().declare_token(K.alive("two"))
    until(lambda: (K.alive("two"), True) in seen, "a new token")
    second.undeclare()
    until(lambda: (K.alive("two"), False) in seen, "a token gone")
    first.undeclare()


def test_close_ends_every_drain(session):
    inputs = Inputs(session, K, name="closing")
    inputs.subscribe(K.wrench, lambda w: None)
    inputs.tap(f"{K.prefix}/**", "bus", lambda *a: None, Latest(8, 0.01))
    inputs.serve(K.safety_get, lambda: m.SafetyState(stamp=T, seq=1, state="ok"))
    threads = list(inputs._threads)
    inputs.close()
    assert threads and not any(t.is_alive() for t in threads)
