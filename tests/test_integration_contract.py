"""The bus contract against what the owners really send: the live stack's
services, as OS processes over real Zenoh, publish on each channel the
message the contract declares for it and answer each query with the reply it
declares (every sample heard on the robot's keys is parsed by its channel's
model, none is refused)."""

from __future__ import annotations

import threading
import time

import pytest

from wander.bus.contract import KEY_TABLE
from wander.bus.inputs import Fifo, Inputs
from wander.bus.messages import AdmittanceParams, ParamsRequest, SessionStart, SessionState
from wander.bus.session import request
from wander.consoles.robot import engage_estop, release_estop

pytestmark = pytest.mark.integration

SERVICES = ("base_bridge", "admittance", "sensor_bridge", "optimizer", "recorder")
HEARD_S = 3.0  # two diagnostics periods and a thousand and more wrenches


def test_every_owner_sends_what_its_channel_declares(make_stack, make_bus, tmp_path):
    stack = make_stack(SERVICES, recorder={"folder": str(tmp_path / "rec"), "autostart": False},
                       optimizer={"data_dir": str(tmp_path / "opt")})
    bus = make_bus(stack)
    keys = bus.keys
    heard: dict[str, list[bytes]] = {}
    lock = threading.Lock()

    def keep(key: str, payload: bytes, _ns: int) -> None:
        with lock:
            heard.setdefault(key, []).append(payload)

    with Inputs(bus.session, keys, name="contract-check") as inputs:
        inputs.tap(keys.everything, "bus", keep, Fifo(200_000))
        started = request(bus.session, keys.session_start, SessionStart(subject="contract", body_mass_kg=70,
                                                                         height_m=1.75), SessionState, timeout_s=20.0)
        assert isinstance(started, SessionState)
        now = request(bus.session, keys.params_get, None, AdmittanceParams)
        request(bus.session, keys.params_set, ParamsRequest(M=now.M, D=now.D + 1.0), AdmittanceParams)
        time.sleep(HEARD_S)
        assert engage_estop(bus.session, keys, "test", "contract").ok
        assert release_estop(bus.session, keys, "test", "contract").ok
        time.sleep(1.5)  # the safety state and the diagnostics after it
        assert inputs.counters.snapshot()["dropped_invalid"] == {}  # none over its bound

    with lock:
        samples = dict(heard)
    seen = set()
    for key, payloads in samples.items():
        spec = keys.spec(key)
        assert spec is not None and spec.kind == "pub", f"{key}: not a published channel of the contract"
        for payload in payloads:
            spec.model.from_bytes(payload)  # raises if the owner sent another message
        seen.add(spec.label)
    assert {"wrench", "cmd_vel", "odom", "safety", "params", "estop", "estop_released", "session_state",
            "diagnostics"} <= seen
    diagnosed = {key.rsplit("/", 1)[-1] for key in samples if keys.spec(key).label == "diagnostics"}
    assert set(SERVICES) <= diagnosed

    # every query that takes no request, answered with its declared reply
    for spec in KEY_TABLE:
        if spec.kind == "query" and spec.request is None and spec.owner in SERVICES and \
                spec.name not in ("session_undo", "session_finish", "record_stop", "session_surrogate"):
            # (not the ones that end or undo something, nor the picture, drawn after a first answer)
            reply = request(bus.session, getattr(keys, spec.name), None, spec.model, timeout_s=5.0)
            assert isinstance(reply, spec.model), spec.name
