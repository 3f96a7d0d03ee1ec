"""Opening Zenoh sessions from configuration, and the request helper every
console and test uses to talk to a queryable."""

from __future__ import annotations

import json
import time
from typing import TypeVar

import zenoh

from wander.config import DEFAULT_ROUTER_PORT, ZenohConfig
from wander.bus.errors import RequestRejected
from wander.bus.contract import CONTROL_QOS, STATE_QOS, TELEMETRY_QOS
from wander.bus.messages import Message, Rejection
from wander.ready import ephemeral

M = TypeVar("M", bound=Message)

# Congestion control is chosen per key: control data must never be dropped
# silently under a burst (BLOCK), telemetry may be (DROP).
CONTROL = dict(
    congestion_control=zenoh.CongestionControl.BLOCK,
    priority=zenoh.Priority.REAL_TIME,
    express=True,
)
STATE = dict(congestion_control=zenoh.CongestionControl.BLOCK, priority=zenoh.Priority.INTERACTIVE_HIGH)
TELEMETRY = dict(congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.DATA_LOW)
# The contract's QoS names (KeySpec.qos), as Zenoh settings.
QOS = {CONTROL_QOS: CONTROL, STATE_QOS: STATE, TELEMETRY_QOS: TELEMETRY}


class Unreachable(Exception):
    """No reply arrived: the service is not running or not reachable."""


def zenoh_config(cfg: ZenohConfig, keys=None) -> zenoh.Config:
    conf = zenoh.Config.from_file(cfg.config_file) if cfg.config_file else zenoh.Config()
    if cfg.lease_ms is not None:
        # Keep-alives every lease / 4: three may be lost before the link is dropped.
        conf.insert_json5("transport/link/tx/lease", json.dumps(cfg.lease_ms))
        conf.insert_json5("transport/link/tx/keep_alive", "4")
    if cfg.tls is not None:
        t = cfg.tls
        if t.key:
            from wander.config import warn_if_readable

            warn_if_readable(t.key, "it is this host's private key")
        conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(t.root_ca))
        conf.insert_json5("transport/link/tls/enable_mtls", json.dumps(t.mtls))
        if t.cert and t.key:
            side = "listen" if cfg.mode == "router" else "connect"
            conf.insert_json5(f"transport/link/tls/{side}_certificate", json.dumps(t.cert))
            conf.insert_json5(f"transport/link/tls/{side}_private_key", json.dumps(t.key))
    if cfg.user is not None:
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(cfg.user))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(cfg.password or ""))
    if cfg.security.users_file:
        from wander.config import warn_if_readable

        warn_if_readable(cfg.security.users_file, "it holds every identity's password")
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(cfg.security.users_file))
    if cfg.security.enabled and keys is not None and cfg.mode == "router":
        from wander.bus.security import access_control, rate_limits, size_limits

        mtls = cfg.tls is not None and cfg.tls.mtls
        conf.insert_json5("access_control", json.dumps(access_control(cfg.security, keys, tls=mtls)))
        conf.insert_json5("downsampling", json.dumps(rate_limits(keys)))
        conf.insert_json5("low_pass_filter", json.dumps(size_limits(keys)))
    conf.insert_json5("mode", json.dumps(cfg.mode))
    if cfg.connect:
        conf.insert_json5("connect/endpoints", json.dumps(cfg.connect))
    # Nothing listens beyond this computer unless asked: Zenoh's own default
    # is every interface, with no authentication (tcp/[::]:0 for a peer).
    listen = cfg.listen or {"peer": ["tcp/127.0.0.1:0"], "router": [f"tcp/127.0.0.1:{DEFAULT_ROUTER_PORT}"]}.get(
        cfg.mode, [])
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if cfg.mode == "router" and any(map(ephemeral, listen)):
        # A router told to bind port 0 (tests, benchmarks) says which port it
        # got from its own admin space (listening_endpoints); a router on
        # configured ports, the robot's, keeps the admin space closed.
        conf.insert_json5("adminspace", json.dumps({"enabled": True, "permissions": {"read": True, "write": False}}))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    return conf


def open_session(cfg: ZenohConfig, keys=None) -> zenoh.Session:
    """``keys`` (the robot's) is needed where access control is enforced: the router."""
    return zenoh.open(zenoh_config(cfg, keys))


def open_session_within(cfg: ZenohConfig, timeout_s: float, period_s: float = 0.2) -> zenoh.Session:
    """open_session, retried until ``timeout_s``: a client fails at once while
    its router is not listening yet (a stack being started)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return open_session(cfg)
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            time.sleep(period_s)


def listening_endpoints(session: zenoh.Session, timeout_s: float = 2.0) -> list[str]:
    """The endpoints a router listens on, with the ports the system chose
    (its admin space, open only on a router given port 0)."""
    for reply in session.get(f"@/{session.info.zid()}/router", timeout=timeout_s):
        if reply.ok is not None:
            return list(json.loads(reply.ok.payload.to_bytes()).get("locators", []))
    return []


ZENOH_TIMEOUT = b"Timeout"  # the error reply zenoh delivers to a query whose deadline passed (zenoh-python 1.x)


def request(
    session: zenoh.Session,
    key: str,
    payload: Message | None,
    reply_model: type[M],
    timeout_s: float = 2.0,
) -> M:
    """Send a query and return the parsed reply. Raises RequestRejected with
    the service's reason, or Unreachable if nobody answered in time."""
    kwargs = {"timeout": timeout_s}
    if payload is not None:
        kwargs["payload"] = payload.to_bytes()
    start = time.monotonic()
    for reply in session.get(key, **kwargs):
        if reply.ok is not None:
            return reply_model.from_bytes(reply.ok.payload.to_bytes())
        err = reply.err.payload.to_bytes()
        if err == ZENOH_TIMEOUT:
            # Zenoh's own reply when the deadline passed: nobody answered, no service refused.
            break
        try:
            rej = Rejection.from_bytes(err)
        except ValueError:
            raise RequestRejected(err.decode(errors="replace")) from None
        raise RequestRejected(rej.reason, rej.field, rej.code)
    waited = time.monotonic() - start
    if waited < timeout_s / 2:
        # The query was finished before its deadline with no answer: no
        # queryable matched on this bus, or the router's access control refused it.
        raise Unreachable(f"no reply on {key}: the query ended after {waited:.2f} s with nothing answering "
                          "(no such service reachable, or this identity may not ask it)")
    raise Unreachable(f"no reply on {key} after {waited:.2f} s (waiting up to {timeout_s:g} s; "
                      "is the service running and reachable?)")


def alive_services(session: zenoh.Session, alive_key: str, timeout_s: float = 1.0) -> set[str]:
    """Names of the services whose liveliness tokens match ``alive_key``."""
    replies = session.liveliness().get(alive_key, timeout=timeout_s)
    return {str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok is not None}


def wait_alive(session: zenoh.Session, alive_key: str, names, timeout_s: float = 20.0) -> None:
    """Until every named service is alive (its token is declared once it is
    ready), or TimeoutError naming the missing ones."""
    want = set(names)
    deadline = time.monotonic() + timeout_s
    seen: set[str] = set()
    while time.monotonic() < deadline:
        seen = alive_services(session, alive_key)
        if want <= seen:
            return
        time.sleep(0.1)
    raise TimeoutError(f"services {sorted(want - seen)} not alive after {timeout_s:g} s")
