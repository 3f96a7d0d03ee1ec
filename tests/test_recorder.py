"""MCAP recording: every message type round-trips; truncated files recover."""

import json
import time

from mcap.reader import make_reader

from wander.bus import messages as m
from wander.bus.contract import KEY_TABLE, Keys
from wander.recorder.mcap_log import EVENTS_TOPIC, McapLog, is_complete, model_for_key, recover

K = Keys("r1")
T = 1.7e9


def samples():
    """One valid message for every published key."""
    p = m.AdmittanceParams(M=33, D=72.6, Jz=10.9, Dz=24.0, eta=0.7)
    return {
        K.wrench: m.Wrench(stamp=T, seq=1, force=m.Vector3(x=1), torque=m.Vector3(z=0.1)),
        K.cmd_vel: m.VelocityCommand(stamp=T, seq=1, wrench_seq=1, wrench_stamp=T, vx=0.1, vy=0, wz=0),
        K.odom: m.Odometry(stamp=T, seq=1, x=1, y=2, yaw=0.3, vx=0.1, vy=0, wz=0),
        K.params: p,
        K.safety: m.SafetyState(stamp=T, seq=1, state="ok"),
        K.fault: m.FaultEvent(stamp=T, source="admittance", code="wrench_timeout"),
        K.estop: m.EStop(stamp=T, source="console"),
        K.estop_released: m.EStop(stamp=T, engaged=False, source="console"),
        K.diagnostics("admittance"): m.Diagnostics(stamp=T, seq=1, service="admittance", uptime_s=1.0),
        K.session_state: m.SessionState(stamp=T, seq=1, session_id="s", a=p, b=p),
    }


def test_every_published_key_has_its_model():
    pubs = [s for s in KEY_TABLE if s.kind == "pub"]
    assert {model_for_key(f"{K.prefix}/{s.suffix.format(service='x')}", K.prefix).__name__ for s in pubs} == \
        {s.message for s in pubs}
    assert set(samples()) >= {f"{K.prefix}/{s.suffix.format(service='admittance')}" for s in pubs}


def test_every_message_type_round_trips_with_its_schema(tmp_path):
    log = McapLog(tmp_path, "all", K.prefix, {"robot_id": "r1", "subject": "s01"})
    for key, msg in samples().items():
        log.write(key, msg.to_bytes(), time.time_ns())
    log.event("condition_start", {"condition": "LT1"}, T + 1)
    log.close()
    path = log.files[0]
    assert is_complete(path)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        seen = {}
        for schema, channel, message in reader.iter_messages():
            seen[channel.topic] = (schema, message)
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
    assert meta["session"]["subject"] == "s01"
    for key, msg in samples().items():
        schema, message = seen[key]
        assert schema.encoding == "jsonschema" and json.loads(schema.data)["title"] == type(msg).__name__
        assert type(msg).model_validate_json(message.data) == msg
        stamped = "stamp" in type(msg).model_fields
        assert message.publish_time == int(T * 1e9) if stamped else message.publish_time == message.log_time
    schema, message = seen[EVENTS_TOPIC]
    assert json.loads(message.data)["kind"] == "condition_start"


def test_truncated_at_many_offsets_loses_nothing_before_the_damage(tmp_path):
    log = McapLog(tmp_path, "cut", K.prefix, {}, chunk_size=1 << 20)
    flushed = []  # (bytes on disk, messages in them)
    for i in range(3000):
        w = m.Wrench(stamp=T + i * 1e-3, seq=i + 1, force=m.Vector3(x=i), torque=m.Vector3())
        log.write(K.wrench, w.to_bytes(), time.time_ns())
        if i % 250 == 249:
            log.flush()
            flushed.append((log._fh.tell(), i + 1))
    log.close()
    data = log.files[0].read_bytes()
    for cut in range(0, len(data), max(1, len(data) // 60)):
        broken = tmp_path / "broken.mcap"
        broken.write_bytes(data[:cut])
        out = tmp_path / "recovered.mcap"
        kept = recover(broken, out)
        assert is_complete(out)
        with open(out, "rb") as fh:
            seqs = [json.loads(msg.data)["seq"] for _, _, msg in make_reader(fh).iter_messages()]
        safe = max([n for offset, n in flushed if offset <= cut], default=0)
        assert kept["messages"] == len(seqs) >= safe, cut
        assert seqs == list(range(1, len(seqs) + 1))  # in order, nothing invented
