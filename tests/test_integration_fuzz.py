"""Fuzzing every key each service subscribes to over real Zenoh: 10,000
random and mutated payloads per key. No crash, no command outside the
limits, and every sample accounted for (accepted or counted as dropped)."""

from __future__ import annotations

import json
import math
import random
import time

import pytest
from pydantic import ValidationError

from wander.bus.messages import Diagnostics, EStop, Odometry, SessionState, VelocityCommand, Wrench

pytestmark = pytest.mark.integration

N = 10_000

SEEDS = {
    "wrench": {"stamp": 1.0, "seq": 1, "frame": "ft_sensor", "force": {"x": 1.0, "y": 0.0, "z": -137.0},
               "torque": {"x": 0.0, "y": 0.0, "z": 0.1}, "saturated": False, "status": 0},
    "cmd_vel": {"stamp": 1.0, "seq": 1, "vx": 0.1, "vy": 0.0, "wz": 0.0},
    "odom": {"stamp": 1.0, "seq": 1, "x": 0.0, "y": 0.0, "yaw": 0.0, "vx": 0.0, "vy": 0.0, "wz": 0.0},
    "estop": {"stamp": 1.0, "engaged": False, "source": "fuzz", "reason": ""},
    "session_state": {"stamp": 1.0, "seq": 1, "state": "x"},
}
MODELS = {"wrench": Wrench, "cmd_vel": VelocityCommand, "odom": Odometry, "estop": EStop, "session_state": SessionState}
WEIRD = [float("nan"), float("inf"), -1e308, 1e308, -0.0, 2**63, -(2**63), "1", None, [], {}, True, "NaN", 5000.0, -3.5]


def mutate(rng: random.Random, seed: dict) -> bytes:
    kind = rng.randrange(5)
    if kind == 0:  # random bytes
        return bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 200)))
    doc = json.loads(json.dumps(seed))
    if kind == 1:  # a field set to something odd
        key = rng.choice(list(doc))
        doc[key] = rng.choice(WEIRD) if not isinstance(doc[key], dict) else {k: rng.choice(WEIRD) for k in doc[key]}
    elif kind == 2:  # a field dropped or an extra one
        if rng.random() < 0.5:
            doc.pop(rng.choice(list(doc)))
        else:
            doc["extra"] = 1
    elif kind == 3:  # plausible values: fresh stamps, random magnitudes (some valid)
        doc["stamp"] = time.time() + rng.uniform(-2, 0.1)
        for k, v in doc.items():
            if isinstance(v, float) and k != "stamp":
                doc[k] = rng.uniform(-3, 3)
            elif isinstance(v, dict):
                doc[k] = {kk: rng.uniform(-3000, 3000) for kk in v}
    text = json.dumps(doc, allow_nan=True).encode()
    if kind == 4:  # byte-level damage
        b = bytearray(text)
        for _ in range(rng.randrange(1, 4)):
            b[rng.randrange(len(b))] = rng.getrandbits(8)
        text = bytes(b)
    return text


def last_diag(diags, service):
    for h in reversed(diags):
        if h.msg.service == service:
            return h.msg
    return None


def test_fuzz_every_subscribed_key(make_stack, make_bus, path_file):
    stand = path_file([{"pause": 600.0}])
    stack = make_stack(("base_bridge", "admittance", "sensor_bridge", "simulated_subject"),
                       sensor_bridge={"person": {"path": stand}})
    bus = make_bus(stack)
    cmds = bus.record(bus.keys.cmd_vel, VelocityCommand)
    diags = bus.record(bus.keys.diagnostics("*"), Diagnostics)
    targets = {  # key label -> the services subscribing to it
        "wrench": ["admittance", "simulated_subject"], "estop": ["admittance", "base_bridge"],
        "cmd_vel": ["base_bridge"], "odom": ["sensor_bridge", "simulated_subject"],
        "session_state": ["simulated_subject"],
    }
    rng = random.Random(1234)
    sent_invalid = {}
    t0 = time.monotonic()
    for label in targets:
        pub = bus.publisher(getattr(bus.keys, label))
        bad = 0
        for _ in range(N):
            data = mutate(rng, SEEDS[label])
            try:
                MODELS[label].from_bytes(data)
            except (ValidationError, ValueError):
                bad += 1
            pub.put(data)
        sent_invalid[label] = bad
    print(f"\nfuzz: {N} payloads on each of {len(targets)} keys in {time.monotonic() - t0:.1f} s; "
          f"schema-invalid: {sent_invalid}")
    time.sleep(2.5)  # two diagnostics periods
    for name, p in stack.procs.items():
        assert p.poll() is None, f"{name} crashed under fuzzing"
    def dropped(d):
        return d.dropped_invalid.get(label, 0) + d.dropped_stale.get(label, 0)

    for label, services in targets.items():
        for svc in services:
            # Waiting for the count of drops, not of receipts: a real stream on
            # the key (the base's odometry, the sensor's wrenches) fills
            # "received" too, and on a busy machine the last report can come
            # before the service has worked through the fuzz.
            try:
                d = bus.wait_for(lambda: (x := last_diag(diags, svc)) and x.received.get(label, 0) >= N
                                 and dropped(x) >= sent_invalid[label] and x, 15.0,
                                 f"{svc} to have dropped the {sent_invalid[label]} schema-invalid payloads on {label}")
            except AssertionError as exc:
                raise AssertionError(f"{exc}\nits last report: {last_diag(diags, svc)}") from None
            # every sample is accounted for, and at least every schema-invalid one was dropped
            assert d.received[label] == d.accepted.get(label, 0) + dropped(d), (svc, label, d)
    # the robot was never commanded outside its limits
    for h in cmds:
        c = h.msg
        if c.wrench_seq is not None or c.stopping:  # the controller's commands, not the fuzzed ones
            assert math.hypot(c.vx, c.vy) <= 1.0 + 1e-9 and abs(c.wz) <= 1.0 + 1e-9
