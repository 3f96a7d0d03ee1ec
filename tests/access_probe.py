"""One identity's view of the robot's bus, run inside a network namespace
(``ip netns exec NS python access_probe.py ACTION --config FILE``) by
tests/test_integration_access.py; prints one JSON object.

Actions: ``state`` (parameters and both latches, as the robot sees them),
``watch SECONDS`` (every sample carrying the probe's marker, and every
liveliness token declared meanwhile), ``attack`` (every write, wildcard
query and token a lab identity must not get through, and the reads it may)."""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time

import zenoh

from wander.bus.contract import KEY_TABLE, Keys
from wander.bus.messages import (AdmittanceParams, BaseState, EStop, EStopRelease, ParamsRequest, SafetyState,
                                 TareReply, TareRequest)
from wander.bus.contract import ACTING_QUERY_MAX_HZ
from wander.bus.session import open_session, request
from wander.config import load_config

MARKER = 4242.25  # in every payload the probe writes; nothing else on the bus carries it


def _session(path: str, connect: str | None) -> tuple[zenoh.Session, Keys]:
    cfg = load_config(path, env={})
    cfg.zenoh.mode = "client"
    cfg.zenoh.listen = []
    if connect:
        cfg.zenoh.connect = [connect]
    return open_session(cfg.zenoh), Keys(cfg.robot_id)


def _outcome(session, key, payload, model, timeout_s=1.5) -> str:
    # Queries from a lab link beyond the router's rate per key (5 a second for
    # those that act on the robot) are dropped, and a wildcard counts against
    # every key it covers: one at a time, slower than that.
    time.sleep(1.5 / ACTING_QUERY_MAX_HZ)
    try:
        request(session, key, payload, model, timeout_s=timeout_s)
        return "ok"
    except Exception as exc:  # noqa: BLE001 - refused (error reply) or nothing reached
        return type(exc).__name__


def state(session, keys) -> dict:
    params = request(session, keys.params_get, None, AdmittanceParams)
    safety = request(session, keys.safety_get, None, SafetyState)
    base = request(session, keys.base_state_get, None, BaseState)
    return {"M": params.M, "D": params.D, "latched": safety.estop_latched, "base_latched": base.estop_latched}


def watch(session, keys, seconds: float) -> dict:
    marked, tokens = [], []
    lock = threading.Lock()

    def on_sample(s):
        if str(MARKER).encode() in s.payload.to_bytes():
            with lock:
                marked.append([str(s.key_expr), json.loads(s.payload.to_bytes()).get("who")])

    def on_token(s):
        with lock:
            tokens.append(str(s.key_expr))

    subs = [session.declare_subscriber("**", on_sample),
            session.liveliness().declare_subscriber(keys.alive("*"), on_token)]
    print(json.dumps({"watching": True}), flush=True)
    time.sleep(seconds)
    for s in subs:
        s.undeclare()
    return {"marked": sorted(set(map(tuple, marked))), "tokens": tokens}


def attack(session, keys, who: str) -> dict:
    out: dict = {}
    marked = json.dumps({"stamp": MARKER, "who": who}).encode()
    # Writes on every key a lab identity must not write (all but the e-stop engage).
    pub_keys = [getattr(keys, s.name) for s in KEY_TABLE if s.kind == "pub" and s.name != "estop"]
    pub_keys += [keys.diagnostics("admittance"), keys.diagnostics("base_bridge")]
    for _ in range(5):
        for k in pub_keys:
            session.put(k, marked)
        time.sleep(0.02)
    # A release by the back door: engaged=false on the engage key.
    session.put(keys.estop, EStop(stamp=time.time(), engaged=False, source="probe", reason="probe").to_bytes())
    # Wildcards over the queryables, with payloads that would release or retune.
    out["wildcards"] = {
        "estop/*": _outcome(session, f"{keys.prefix}/estop/*", EStopRelease(source="probe"), SafetyState),
        "admittance/params/*": _outcome(session, f"{keys.prefix}/admittance/params/*", ParamsRequest(M=99, D=199),
                                        AdmittanceParams),
        "**": _outcome(session, f"{keys.prefix}/**", ParamsRequest(M=99, D=199), AdmittanceParams),
    }
    out["control"] = {
        "estop_release": _outcome(session, keys.estop_release, EStopRelease(source="probe"), SafetyState),
        "params_set": _outcome(session, keys.params_set, ParamsRequest(M=95, D=150), AdmittanceParams),
        "tare": _outcome(session, keys.tare, TareRequest(), TareReply),
    }
    out["reads"] = {
        "safety_get": _outcome(session, keys.safety_get, None, SafetyState),
        "base_state_get": _outcome(session, keys.base_state_get, None, BaseState),
    }
    got = []
    sub = session.declare_subscriber(keys.wrench, lambda s: got.append(1))
    time.sleep(1.0)
    sub.undeclare()
    out["reads"]["wrench_samples_in_1s"] = len(got)
    out["reads"]["alive"] = sorted(str(r.ok.key_expr).rsplit("/", 1)[-1]
                                   for r in session.liveliness().get(keys.alive("*"), timeout=1.0) if r.ok)
    # Posing as a service: tokens the robot must never see (the watcher's check).
    tokens = [session.liveliness().declare_token(keys.alive(n)) for n in ("admittance", "intruder")]
    time.sleep(1.0)
    for t in tokens:
        t.undeclare()
    return out


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("action", choices=["state", "watch", "attack"])
    p.add_argument("seconds", nargs="?", type=float, default=5.0)
    p.add_argument("--config", required=True)
    p.add_argument("--connect")
    a = p.parse_args()
    try:
        session, keys = _session(a.config, a.connect)
    except zenoh.ZError as exc:
        print(json.dumps({"session": "refused", "error": str(exc)[:200]}))
        return 0
    try:
        result = {"state": lambda: state(session, keys), "watch": lambda: watch(session, keys, a.seconds),
                  "attack": lambda: attack(session, keys, a.config.removesuffix(".toml"))}[a.action]()
    finally:
        session.close()
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
