"""Issue 32's pure rules: a page's rate, one e-stop for many, the hosts a
console answers to, a page's message checked, the subject rule, and the
configuration's secrets redacted."""

from __future__ import annotations

import json
import threading
from concurrent.futures import ThreadPoolExecutor

import pytest

from wander.config import load_config
from wander.config.section import REDACTED, is_replay_id, redacted
from wander.consoles.web import core
from wander.consoles.web.limits import Coalesced, TokenBucket, allowed_hosts, host_allowed
from wander.names import check_subject


def test_a_page_may_burst_then_only_at_its_rate():
    b = TokenBucket(rate_hz=10.0, burst=20)
    assert sum(b.take(0.0) for _ in range(30)) == 20
    assert b.take(0.05) is False  # half a token
    assert b.take(0.1) is True and b.take(0.1) is False
    assert sum(b.take(10.0) for _ in range(30)) == 20  # never more than the burst after a pause


def test_engages_while_one_runs_join_it_and_none_queue():
    release = threading.Event()
    with ThreadPoolExecutor(1) as pool:
        once = Coalesced(pool.submit)
        first, joined = once.run(lambda: release.wait(5) and "engaged")
        assert not joined
        futures = [once.run(lambda: "another") for _ in range(1000)]
        assert all(f is first and j for f, j in futures)
        release.set()
        assert first.result(5) == "engaged"
        again, joined = once.run(lambda: "next")
        assert again is not first and not joined and again.result(5) == "next"
    assert (once.started, once.joined) == (2, 1000)


class _Console:
    host, allowed_hosts = "0.0.0.0", ["tablet-cart.lab"]


def test_a_console_answers_to_its_names_and_any_address_only():
    allowed = allowed_hosts(_Console(), hostname="robot-pc")
    for ok in ("localhost:8080", "127.0.0.1:8080", "[::1]:8080", "10.0.0.5:8080", "robot-pc:8080",
               "robot-pc.local", "Tablet-Cart.lab:8080", "localhost."):
        assert host_allowed(ok, allowed), ok
    for bad in ("evil.example:8080", "localhost.evil.example", "", None, "robot-pc.evil:8080"):
        assert not host_allowed(bad, allowed), bad


@pytest.mark.parametrize("raw", ['{"op": ["estop"]}', "[1]", "nope", '{"op": "x" }' + "x",
                                 '{"op": "estop", "id": {"a": 1}}', '{"op": "estop", "id": true}',
                                 "[" * 5000 + "]" * 5000, json.dumps({"op": "a" * 33})])
def test_a_malformed_page_message_is_refused_in_one_line(raw):
    with pytest.raises(core.Refused) as exc:
        core.parse_request(raw)
    assert "\n" not in str(exc.value)


def test_a_page_number_is_never_a_boolean():
    assert core.number("30") == 30.0 and core.number(0.7) == 0.7
    assert core.number(True) is None and core.number([1]) is None and core.number("x" * 40) is None
    with pytest.raises(core.Refused, match="eta"):
        core.parse_params({"M": 30, "D": 80, "eta": True})
    with pytest.raises(core.Refused, match="seed"):
        core.parse_seed(float("inf"))
    assert core.parse_seed(None) == 0 and core.parse_seed("7") == 7
    with pytest.raises(core.Refused):
        core.parse_answer(["A"])


@pytest.mark.parametrize("bad", ["..", ".", ".hidden", "a/b", "../x", "nul\x00", "x" * 65, "", "a b", "é", None, 3])
def test_a_subject_that_could_be_a_path_is_refused_with_the_rule(bad):
    with pytest.raises(ValueError, match="starting with a letter or a digit"):
        check_subject(bad)


def test_subjects_that_are_names_pass():
    for ok in ("s01", "P1", "a..b", "pilot_2.v3", "x" * 64):
        assert check_subject(ok) == ok


def test_replay_ids_are_the_replay_prefixs():
    assert is_replay_id("replay") and is_replay_id("replay-2") and not is_replay_id("wander1")


def test_every_secret_of_the_configuration_is_redacted():
    cfg = load_config(env={}, overrides={"zenoh": {"user": "lab1", "password": "pw-123", "tls": {
        "root_ca": "ca.pem", "cert": "lab1.pem", "key": "/secret/lab1.key"}, "security": {"users_file": "u.txt"}},
        "console": {"token": "tok-12345678"}})
    text = json.dumps(redacted(cfg))
    for secret in ("pw-123", "tok-12345678", "/secret/lab1.key", "u.txt"):
        assert secret not in text
    doc = redacted(cfg)
    assert doc["zenoh"]["password"] == REDACTED and doc["zenoh"]["user"] == "lab1"
    assert doc["zenoh"]["tls"]["cert"] == "lab1.pem"  # a certificate is public
    assert load_config(env={}, overrides=json.loads(json.dumps({"robot_id": doc["robot_id"]}))).robot_id == "wander1"
