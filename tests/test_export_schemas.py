"""Units in every message schema (one definition, wander.bus.schemas, shared
by the recorder and the Foxglove bridge), and the CSV export: values equal
to the MCAP's, units in the header; the replay's retargeting and stamps."""

from __future__ import annotations

import csv
import json
import re

import pytest
from mcap.reader import make_reader

from test_recorder import K, T, samples
from wander.bus import messages as m
from wander.bus.contract import Keys
from wander.bus.schemas import EVENT_SCHEMA, channel_schema, field_units, json_schema, unit_of
from wander.consoles.replay import replay, retarget, shift_stamps
from wander.evaluation.export import export_csv, export_parquet
from wander.recorder.mcap_log import McapLog

UNIT = re.compile(r"\[[^\[\]]+\]$")


def _properties(schema: dict):
    yield from schema.get("properties", {}).items()
    for d in schema.get("$defs", {}).values():
        yield from d.get("properties", {}).items()


@pytest.mark.parametrize("model", m.ALL_MESSAGES, ids=lambda x: x.__name__)
def test_every_field_of_every_message_states_its_unit(model):
    missing = [name for name, prop in _properties(model.model_json_schema())
               if not UNIT.search(prop.get("description", ""))]
    assert not missing, f"{model.__name__}: no [unit] at the end of the description of {missing}"


def test_units_follow_nested_fields_and_maps():
    units = field_units(json_schema(m.Wrench))
    assert units["force.x"] == "N" and units["torque.z"] == "N m" and units["stamp"] == "s"
    odom = field_units(json_schema(m.Odometry))
    assert (odom["x"], odom["vx"], odom["ax"], odom["yaw"], odom["alpha"]) == ("m", "m/s", "m/s^2", "rad", "rad/s^2")
    diag = field_units(json_schema(m.Diagnostics))
    assert diag["received.*"] == "-" and diag["uptime_s"] == "s"
    assert unit_of("planar speed [m/s]") == "m/s" and unit_of("no unit") is None
    assert all(UNIT.search(p["description"]) for p in EVENT_SCHEMA["properties"].values())


def test_the_recorder_writes_the_shared_definition(tmp_path):
    log = McapLog(tmp_path, "s", K.prefix, {})
    for key, msg in samples().items():
        log.write(key, msg.to_bytes(), time.time_ns())
    log.close()
    with open(log.files[0], "rb") as fh:
        for schema, channel, _ in make_reader(fh).iter_messages():
            name, want = channel_schema(channel.topic, K.prefix)
            assert schema.name == name and json.loads(schema.data) == want and channel.message_encoding == "json"


import time  # noqa: E402


def _recording(tmp_path):
    log = McapLog(tmp_path, "rec", K.prefix, {"robot_id": "r1"})
    sent = []
    for i in range(200):
        t = T + i * 1e-3
        w = m.Wrench(stamp=t, seq=i + 1, force=m.Vector3(x=i * 0.1, y=-1.25, z=1 / 3), torque=m.Vector3(z=0.01 * i),
                     saturated=i == 7)
        log.write(K.wrench, w.to_bytes(), int((t + 2e-4) * 1e9))
        sent.append(w)
        if i % 5 == 0:
            o = m.Odometry(stamp=t, seq=i // 5 + 1, x=0.001 * i, y=0.0, yaw=0.1, vx=0.5, vy=0.0, wz=0.0, ax=0.25)
            log.write(K.odom, o.to_bytes(), int((t + 3e-4) * 1e9))
    log.write(K.diagnostics("admittance"), m.Diagnostics(stamp=T + 0.1, seq=1, service="admittance", uptime_s=2.0,
                                                         received={"wrench": 100}).to_bytes(), int((T + 0.1) * 1e9))
    log.write(K.safety, m.SafetyState(stamp=T + 0.05, seq=1, state="fault", faults=["a", "b"]).to_bytes(),
              int((T + 0.05) * 1e9))
    log.event("condition_start", {"condition": "LT1"}, stamp=T + 0.01)
    log.close()
    return log.files[0], sent


def _read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def test_csv_values_equal_the_mcaps_with_units_in_the_header(tmp_path):
    path, sent = _recording(tmp_path)
    out = tmp_path / "csv"
    written = dict((p.name, n) for p, n in export_csv(path, out))
    assert written == {"sensor_wrench.csv": 200, "base_odom.csv": 40, "diag_admittance.csv": 1,
                       "safety_state.csv": 1, "events.csv": 1}
    header, rows = _read_csv(out / "sensor_wrench.csv")
    assert header == ["t [s]", "publish_time [s]", "log_time [s]", "stamp [s]", "seq [-]", "frame [-]",
                      "force.x [N]", "force.y [N]", "force.z [N]", "torque.x [N m]", "torque.y [N m]",
                      "torque.z [N m]", "saturated [-]", "status [-]"]
    col = {h.split(" [")[0]: i for i, h in enumerate(header)}
    with open(path, "rb") as fh:
        in_mcap = [json.loads(msg.data) for _, ch, msg in make_reader(fh).iter_messages(log_time_order=True)
                   if ch.topic == K.wrench]
    for row, doc, w in zip(rows, in_mcap, sent):
        assert float(row[col["force.x"]]) == doc["force"]["x"] == w.force.x  # exact, not rounded
        assert float(row[col["force.z"]]) == 1 / 3 and float(row[col["torque.z"]]) == w.torque.z
        assert float(row[col["stamp"]]) == w.stamp == pytest.approx(float(row[col["publish_time"]]), abs=1e-6)
        assert row[col["saturated"]] == ("1" if w.saturated else "0") and row[col["frame"]] == "ft_sensor"
        assert float(row[col["t"]]) == pytest.approx(w.stamp - T, abs=1e-6)  # from the recording's start
        assert float(row[col["log_time"]]) == pytest.approx(w.stamp + 2e-4, abs=1e-6)
    header, rows = _read_csv(out / "base_odom.csv")
    assert {"x [m]", "vx [m/s]", "ax [m/s^2]", "yaw [rad]", "wz [rad/s]"} <= set(header)
    header, rows = _read_csv(out / "diag_admittance.csv")
    assert "received.wrench [-]" in header and "uptime_s [s]" in header
    assert rows[0][header.index("received.wrench [-]")] == "100"
    header, rows = _read_csv(out / "safety_state.csv")
    assert json.loads(rows[0][header.index("faults [-]")]) == ["a", "b"]
    header, rows = _read_csv(out / "events.csv")
    assert header[3:] == ["stamp [s]", "kind [-]", "detail.condition [-]"] and rows[0][4] == "condition_start"


def test_parquet_carries_the_same_values_and_units(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    path, sent = _recording(tmp_path)
    written = dict((p.name, n) for p, n in export_parquet(path, tmp_path / "pq"))
    assert written["sensor_wrench.parquet"] == 200
    table = pq.read_table(tmp_path / "pq" / "sensor_wrench.parquet")
    assert table.column("force.x").to_pylist() == [w.force.x for w in sent]
    assert table.schema.field("force.x").metadata == {b"unit": b"N"}


def test_replay_moves_stamps_keeps_differences_and_retargets(tmp_path):
    path, sent = _recording(tmp_path)
    target = Keys("replay")
    assert retarget(K.wrench, target) == "wander/replay/sensor/wrench"
    assert retarget("/events", target) is None and retarget("wander/r1/not/a/key", target) is None
    p = m.AdmittanceParams(M=33, D=72.6, Jz=10.9, Dz=24.0, eta=0.7).to_bytes()
    assert shift_stamps(p, lambda s: s + 1) == p  # no stamp: the same bytes
    now = [1.8e9]
    got = []
    counts = replay(path, lambda k, b: got.append((k, json.loads(b), now[0])), target, rate=1.0,
                    clock=lambda: now[0], sleep=lambda d: now.__setitem__(0, now[0] + d))
    # telemetry only: /events, the diagnostics and the safety state (a robot service's own) are not replayed
    assert counts["published"] == 200 + 40 and counts["skipped"] == 3
    assert {k for k, _, _ in got} == {"wander/replay/sensor/wrench", "wander/replay/base/odom"}
    wrench = [(d, at) for k, d, at in got if k == "wander/replay/sensor/wrench"]
    assert [d["seq"] for d, _ in wrench] == [w.seq for w in sent]
    stamps = [d["stamp"] for d, _ in wrench]
    # every stamp difference is the recording's (to float precision), and each goes out at its time
    assert max(abs((b - a) - (w2.stamp - w1.stamp)) for a, b, w1, w2 in
               zip(stamps, stamps[1:], sent, sent[1:])) < 1e-6
    assert all(abs(at - d["stamp"] - 2e-4) < 1e-6 for d, at in wrench)
    assert [d["force"] for d, _ in wrench] == [w.force.model_dump() for w in sent]


def test_the_layout_in_the_repo_is_the_generated_one_and_names_served_topics():
    from pathlib import Path

    from wander.consoles.foxglove_layout import layout_json
    from wander.foxglove.node import PATH_SUFFIX, POSE_SUFFIX

    repo = Path(__file__).resolve().parents[1] / "deploy" / "foxglove" / "wander-layout.json"
    assert repo.read_text() == layout_json("wander1"), "regenerate: wander foxglove-layout -o " + str(repo)
    text = layout_json("lab7")
    k = Keys("lab7")
    for topic in (k.wrench, k.odom, k.safety, f"{k.prefix}/{POSE_SUFFIX}", f"{k.prefix}/{PATH_SUFFIX}"):
        assert topic in text, topic
    assert "wander1" not in text and '"panelType": "Parameters"' in text
