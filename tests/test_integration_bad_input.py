"""Every subscribed key of every service, fed bad payloads over real Zenoh:
no crash, no change in the command, every drop counted."""

from __future__ import annotations

import json
import math
import time

import pytest

from wander.bus.messages import Diagnostics, Odometry, SafetyState, VelocityCommand
from wander.bus.session import request

pytestmark = pytest.mark.integration

NOW = time.time


def wrench_json(**over):
    d = {"stamp": NOW(), "seq": 1, "frame": "ft_sensor", "force": {"x": 0.0, "y": 0.0, "z": 0.0},
         "torque": {"x": 0.0, "y": 0.0, "z": 0.0}, "saturated": False, "status": 0}
    d.update(over)
    return json.dumps(d).encode()


def cmd_json(**over):
    d = {"stamp": NOW(), "seq": 1, "vx": 0.0, "vy": 0.0, "wz": 0.0}
    d.update(over)
    return json.dumps(d).encode()


def odom_json(**over):
    d = {"stamp": NOW(), "seq": 1, "x": 0.0, "y": 0.0, "yaw": 0.0, "vx": 0.0, "vy": 0.0, "wz": 0.0}
    d.update(over)
    return json.dumps(d).encode()


MALFORMED = [b"", b"{", b"\xff\xfe garbage", b"[]", b"null", b'"text"', b"{}"]

# (service, key attribute, counter label, payload makers: (kind, payload))
CASES = {
    "wrench": ("admittance", "wrench", [
        *(("invalid", lambda p=p: p) for p in MALFORMED),
        ("invalid", lambda: wrench_json(force={"x": "big"})),
        ("invalid", lambda: wrench_json(seq="one")),
        ("invalid", lambda: wrench_json().replace(b'"x": 0.0', b'"x": NaN', 1)),
        ("invalid", lambda: wrench_json().replace(b'"x": 0.0', b'"x": Infinity', 1)),
        ("invalid", lambda: wrench_json(force={"x": 4500.0, "y": 0, "z": 0})),
        ("invalid", lambda: wrench_json(force={"x": 0, "y": -1900.0, "z": 0})),
        ("invalid", lambda: wrench_json(stamp=NOW() + 3600)),
        ("stale", lambda: wrench_json(stamp=NOW() - 10.0, force={"x": 300.0, "y": 0, "z": 0})),
        ("stale", lambda: wrench_json(stamp=1.0, force={"x": 300.0, "y": 0, "z": 0})),
    ]),
    "estop": ("admittance", "estop", [
        *(("invalid", lambda p=p: p) for p in MALFORMED[:-1]),
        ("invalid", lambda: json.dumps({"stamp": NOW(), "engaged": "yes please"}).encode()),
        ("invalid", lambda: json.dumps({"stamp": -5, "engaged": True}).encode()),
    ]),
    "cmd_vel": ("base_bridge", "cmd_vel", [
        *(("invalid", lambda p=p: p) for p in MALFORMED),
        ("invalid", lambda: cmd_json(vx="fast")),
        ("invalid", lambda: cmd_json().replace(b'"vx": 0.0', b'"vx": NaN')),
        ("invalid", lambda: cmd_json(vx=50.0)),
        ("invalid", lambda: cmd_json(wz=-9.0)),
        ("stale", lambda: cmd_json(stamp=NOW() - 30.0, vx=0.8)),
    ]),
    "odom": ("sensor_bridge", "odom", [
        *(("invalid", lambda p=p: p) for p in MALFORMED),
        ("invalid", lambda: odom_json(x="here")),
        ("invalid", lambda: odom_json().replace(b'"x": 0.0', b'"x": Infinity')),
        ("stale", lambda: odom_json(stamp=NOW() - 30.0, x=5.0)),
    ]),
}


def latest_diag(diags, service):
    for h in reversed(diags):
        if h.msg.service == service:
            return h.msg
    return None


@pytest.mark.parametrize("label", list(CASES))
def test_bad_payloads_are_dropped_and_counted(label, make_stack, make_bus, path_file):
    service, key_attr, payloads = CASES[label]
    stand = path_file([{"pause": 600.0}])
    stack = make_stack(sensor_bridge={"person": {"path": stand}})
    bus = make_bus(stack)
    cmds = bus.record(bus.keys.cmd_vel, VelocityCommand)
    odom = bus.record(bus.keys.odom, Odometry)
    diags = bus.record(bus.keys.diagnostics("*"), Diagnostics)
    bus.wait_for(lambda: request(bus.session, bus.keys.safety_get, None, SafetyState).state == "ok", 15.0,
                 "the supervisor to be ready (tared, at rest)")
    before = bus.wait_for(lambda: latest_diag(diags, service), 3.0, f"diagnostics of {service}")
    t_before = time.monotonic()
    bus.wait_for(lambda: (d := latest_diag(diags, service)) and d.seq > before.seq, 3.0, "a fresh diagnostics")
    base = latest_diag(diags, service)
    pub = bus.publisher(getattr(bus.keys, key_attr))
    expected = {"invalid": 0, "stale": 0}
    for kind, make in payloads * 3:
        pub.put(make())
        expected[kind] += 1
        time.sleep(0.002)
    want_invalid = base.dropped_invalid.get(label, 0) + expected["invalid"]
    want_stale = base.dropped_stale.get(label, 0) + expected["stale"]
    final = bus.wait_for(
        lambda: (d := latest_diag(diags, service)) and d.dropped_invalid.get(label, 0) >= want_invalid
        and d.dropped_stale.get(label, 0) >= want_stale and d,
        5.0, f"{service} to count {expected} rejections on {label}")
    assert final.dropped_invalid.get(label, 0) == want_invalid
    assert final.dropped_stale.get(label, 0) == want_stale
    assert final.last_rejection.startswith(label)
    # nothing was acted on: every command stayed zero, the base did not move, nobody crashed
    with bus.lock:
        after_cmds = [h.msg for h in cmds if h.rx > t_before]
        last_odom = odom[-1].msg
    moving = [c for c in after_cmds if c.wrench_seq is not None and (math.hypot(c.vx, c.vy) > 1e-9 or c.wz != 0)]
    assert after_cmds and not moving, moving[:3]
    assert math.hypot(last_odom.x, last_odom.y) < 1e-3
    st = request(bus.session, bus.keys.safety_get, None, SafetyState)
    assert not st.estop_latched
    for name, p in stack.procs.items():
        assert p.poll() is None, f"{name} died"
