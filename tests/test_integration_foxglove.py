"""The Foxglove live bridge on the sim stack, seen by an independent client
(tests/foxglove_ws_client.py, written from the ws-protocol specification):
channels under the recordings' topics with the shared JSON Schemas, messages
equal to the bus's, decimation rates, the odometry in foxglove.PoseInFrame,
and the parameters (read; a change refused read-only, or passed to the
controller's validated queryable and refused or applied there)."""

from __future__ import annotations

import json
import time

import pytest

from foxglove_ws_client import FoxgloveClient, pose_xy, schema_problems
from wander.bus.messages import AdmittanceParams, Odometry, SafetyState, Wrench
from wander.bus.schemas import json_schema
from wander.foxglove.decimation import Decimator

pytestmark = pytest.mark.integration

SERVICES = ("base_bridge", "admittance", "sensor_bridge", "foxglove")
WINDOW_S = 4.0


def _stack(make_stack, make_bus, **foxglove):
    stack = make_stack(SERVICES, foxglove={"port": 0, **foxglove})  # it binds one the system chooses
    port = stack.ready("foxglove")["port"]
    bus = make_bus(stack)
    return stack, bus, f"ws://127.0.0.1:{port}"


def _params(reply: list[dict]) -> dict:
    return {p["name"]: p.get("value") for p in reply}


def test_an_independent_client_sees_the_bus_decimated_with_the_recordings_schemas(make_stack, make_bus):
    stack, bus, url = _stack(make_stack, make_bus)
    k = bus.keys
    heard = {key: bus.record(key, model) for key, model in ((k.wrench, Wrench), (k.odom, Odometry),
                                                             (k.safety, SafetyState))}
    with FoxgloveClient(url) as fx:
        assert fx.wait_for(lambda: fx.server_info is not None, 5.0)
        assert "parameters" in fx.server_info["capabilities"]
        topics = (k.wrench, k.odom, k.safety, f"{k.prefix}/base/odom/pose")
        assert fx.wait_for(lambda: all(fx.channel_by_topic(t) for t in topics), 15.0), \
            sorted(c["topic"] for c in fx.channels.values())
        chans = {t: fx.channel_by_topic(t) for t in topics}
        for topic, model in ((k.wrench, Wrench), (k.odom, Odometry), (k.safety, SafetyState)):
            ch = chans[topic]
            # the recorder's definition: the same JSON Schema, JSON messages, named by the model
            assert ch["encoding"] == "json" and ch["schemaName"] == model.__name__, ch
            assert ch.get("schemaEncoding") == "jsonschema"
            assert json.loads(ch["schema"]) == json_schema(model)
        pose = chans[f"{k.prefix}/base/odom/pose"]
        assert pose["schemaName"] == "foxglove.PoseInFrame" and pose["encoding"] == "protobuf"
        standard = {c["topic"]: c["schemaName"] for c in fx.channels.values()}
        assert standard[f"{k.prefix}/base/odom/tf"] == "foxglove.FrameTransform"
        assert standard[f"{k.prefix}/base/odom/path"] == "foxglove.PosesInFrame"

        fx.subscribe([c["id"] for c in chans.values()])
        fx.pump(1.0)  # subscriptions in place
        fx.messages.clear()
        t0 = time.monotonic()
        fx.pump(WINDOW_S)
        elapsed = time.monotonic() - t0

    by_channel: dict[str, list] = {t: [m for m in fx.messages if m.channel_id == c["id"]] for t, c in chans.items()}
    rates = {t: len(v) / elapsed for t, v in by_channel.items()}
    print("\nrates seen by the Foxglove client [Hz]:", {t.rsplit("/", 2)[-2] + "/" + t.rsplit("/", 1)[-1]: round(r, 1)
                                                     for t, r in rates.items()})
    # decimation: 1 kHz wrench and 200 Hz odometry at most 50 a second (foxglove.max_hz), by stamps, and
    # nothing dropped beyond it: as many as the decimation keeps of what the bus carried in that span
    # (a starved sensor process on a loaded machine sends less; the bridge must not lose more)
    time.sleep(0.3)
    for topic in (k.wrench, k.odom):
        stamps = [json.loads(m.payload)["stamp"] for m in by_channel[topic]]
        span = stamps[-1] - stamps[0]
        assert span > 0.5 * WINDOW_S
        assert (len(stamps) - 1) / span <= 50 * 1.05, (topic, len(stamps), span)
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
        assert min(gaps) >= 0.5 / 50, (topic, min(gaps))  # never a burst
        with bus.lock:
            carried = sorted(h.msg.stamp for h in heard[topic] if stamps[0] <= h.msg.stamp <= stamps[-1])
        reference = Decimator(50.0)
        expected = sum(1 for t in carried if reference.keep(t))
        print(f"{topic}: {len(stamps)} at the client, {expected} kept by the decimation of the bus's {len(carried)}")
        assert abs(len(stamps) - expected) <= 0.05 * expected + 2, (topic, len(stamps), expected)
    assert len(by_channel[k.safety]) >= 2  # on change and at 1 Hz: undecimated at that rate
    # each odometry sample goes out as the sample and its pose, back to back: the
    # window may open or close between the two, never more
    assert abs(len(by_channel[f"{k.prefix}/base/odom/pose"]) - len(by_channel[k.odom])) <= 1

    # every message decodes with the advertised schema's model and equals the bus's sample of that seq
    for topic, model in ((k.wrench, Wrench), (k.odom, Odometry), (k.safety, SafetyState)):
        with bus.lock:
            on_bus = {h.msg.seq: h.msg for h in heard[topic]}
        advertised = json.loads(chans[topic]["schema"])
        for m in by_channel[topic]:
            assert not schema_problems(json.loads(m.payload), advertised), schema_problems(json.loads(m.payload),
                                                                                           advertised)
        got = [model.from_bytes(m.payload) for m in by_channel[topic]]
        matched = [g for g in got if g.seq in on_bus]
        assert len(matched) >= 0.9 * len(got) and matched, (topic, len(matched), len(got))
        assert all(g == on_bus[g.seq] for g in matched), topic
        # the message time is the message's stamp
        for m, g in zip(by_channel[topic], got):
            assert m.log_time_ns == int(g.stamp * 1e9)
    # the standard pose is the odometry's, in the odometry frame, at the same message time (paired by
    # it: when the window opened between a sample and its pose, the two lists are one apart)
    odom = {m.log_time_ns: Odometry.from_bytes(m.payload) for m in by_channel[k.odom]}
    poses = [m for m in by_channel[f"{k.prefix}/base/odom/pose"] if m.log_time_ns in odom]
    assert len(poses) >= len(odom) - 1, (len(poses), len(odom))
    for m in poses:
        frame, x, y = pose_xy(m.payload)
        o = odom[m.log_time_ns]
        assert frame == "odom" and abs(x - o.x) < 1e-9 and abs(y - o.y) < 1e-9


def test_parameters_are_read_and_a_change_is_refused_read_only(make_stack, make_bus):
    stack, bus, url = _stack(make_stack, make_bus)
    with FoxgloveClient(url) as fx:
        assert fx.wait_for(lambda: fx.server_info is not None, 5.0)
        deadline = time.monotonic() + 10
        values = {}
        while time.monotonic() < deadline and "admittance/M" not in values:
            values = _params(fx.get_parameters([], f"get-{time.monotonic()}") or [])
        from wander.bus.session import request

        live = request(bus.session, bus.keys.params_get, None, AdmittanceParams)
        assert {f: values[f"admittance/{f}"] for f in ("M", "D", "Jz", "Dz", "eta")} == live.model_dump()
        assert values["bridge/params_writable"] is False and values["admittance/refusal"] == ""
        reply = _params(fx.set_parameters([{"name": "admittance/M", "value": 55.0}], "set-1"))
        assert reply["admittance/M"] == live.M  # unchanged
        assert reply["admittance/refusal"].startswith("read-only")
    assert request(bus.session, bus.keys.params_get, None, AdmittanceParams) == live


def test_a_change_where_offered_goes_through_the_validated_queryable(make_stack, make_bus):
    stack, bus, url = _stack(make_stack, make_bus, allow_params_set=True)
    from wander.bus.session import request

    with FoxgloveClient(url) as fx:
        assert fx.wait_for(lambda: fx.server_info is not None, 5.0)
        deadline = time.monotonic() + 10
        values = {}
        while time.monotonic() < deadline and "admittance/M" not in values:
            values = _params(fx.get_parameters([], f"get-{time.monotonic()}") or [])
        before = request(bus.session, bus.keys.params_get, None, AdmittanceParams)
        # out of the controller's bounds: its refusal, with its reason, and nothing changes
        reply = _params(fx.set_parameters([{"name": "admittance/M", "value": 500.0}], "set-bad"))
        assert reply["admittance/refusal"].startswith("refused:") and "M" in reply["admittance/refusal"], reply
        assert reply["admittance/M"] == before.M
        assert request(bus.session, bus.keys.params_get, None, AdmittanceParams) == before
        # in bounds: applied whole by the controller (Jz and Dz by Table I's rule, as wander params)
        reply = _params(fx.set_parameters([{"name": "admittance/M", "value": 40.0}], "set-ok"))
        after = request(bus.session, bus.keys.params_get, None, AdmittanceParams)
        assert after.M == 40.0 and after.D == before.D and reply["admittance/M"] == 40.0, reply
        assert reply["admittance/refusal"] == ""
